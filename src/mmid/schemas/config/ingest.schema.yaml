title: ingest section of config.yaml
description: >
  How raw bags are read into work/{rec}/ingest/: which topics feed which stream (candidates in
  order of preference; the first present in a bag is used), what to do with bad input
  (every repair is counted in report.json, nothing is dropped silently) and chunk sizes.
type: object
additionalProperties: false
properties:
  topics:
    type: object
    additionalProperties: false
    description: >
      Stream name -> candidate topics, per kind. Defaults are the drivers' topics
      (realsense-ros 2 and 4, whose ROS 2 releases from 4.54 put them under /camera/camera/,
      RealSense SDK bags, rpg_dvs_ros, prophesee_ros_driver, metavision_driver).
      d435i_aligned_depth is realsense-ros' depth aligned to the colour camera (its geometry and
      intrinsics: camera_info d435i_aligned_depth), ingested beside d435i_depth where a bag has it.
      What is given here is merged onto the defaults per stream (a listed stream replaces its
      candidates, [] switches it off). Event topics no stream claims become camera streams
      named after their topic.
    default:
      events:
        davis: [/dvs/events]
        evk4: [/prophesee/camera/cd_events_buffer, /event_camera/events]
      frames:
        d435i_color: [/camera/color/image_raw, /camera/color/image_raw/compressed,
                      /device_0/sensor_1/Color_0/image/data, /camera/camera/color/image_raw,
                      /camera/camera/color/image_raw/compressed]
        d435i_depth: [/camera/depth/image_rect_raw, /camera/depth/image_rect_raw/compressedDepth,
                      /device_0/sensor_0/Depth_0/image/data, /camera/camera/depth/image_rect_raw,
                      /camera/camera/depth/image_rect_raw/compressedDepth]
        d435i_aligned_depth: [/camera/aligned_depth_to_color/image_raw,
                              /camera/aligned_depth_to_color/image_raw/compressedDepth,
                              /camera/camera/aligned_depth_to_color/image_raw,
                              /camera/camera/aligned_depth_to_color/image_raw/compressedDepth]
        davis: [/dvs/image_raw]
      imu:
        d435i_imu: [/camera/imu, /camera/camera/imu]
        davis_imu: [/dvs/imu]
      imu_split:
        d435i_imu:
          - {gyro: /camera/gyro/sample, accel: /camera/accel/sample}
          - {gyro: /device_0/sensor_2/Gyro_0/imu/data, accel: /device_0/sensor_2/Accel_0/imu/data}
          - {gyro: /camera/camera/gyro/sample, accel: /camera/camera/accel/sample}
      camera_info:
        d435i_color: [/camera/color/camera_info, /device_0/sensor_1/Color_0/info/camera_info,
                      /camera/camera/color/camera_info]
        d435i_depth: [/camera/depth/camera_info, /device_0/sensor_0/Depth_0/info/camera_info,
                      /camera/camera/depth/camera_info]
        d435i_aligned_depth: [/camera/aligned_depth_to_color/camera_info,
                              /camera/camera/aligned_depth_to_color/camera_info]
        davis: [/dvs/camera_info]
      depth_units:
        d435i_depth: ["/device_0/sensor_0/option/Depth Units/value"]
    properties:
      events: {type: object, default: {}, additionalProperties: {type: array, items: {type: string}}, description: "Event camera streams (dvs/prophesee EventArray, EventPacket)."}
      frames: {type: object, default: {}, additionalProperties: {type: array, items: {type: string}}, description: "Image streams (sensor_msgs/Image: rgb8, bgr8, rgba8, bgra8, mono8, 16UC1, mono16, 32FC1, yuv422_yuy2/yuyv, yuv422/uyvy; CompressedImage: image_transport compressed jpeg/png, compressedDepth png/rvl)."}
      imu: {type: object, default: {}, additionalProperties: {type: array, items: {type: string}}, description: "IMU streams from one sensor_msgs/Imu topic."}
      imu_split:
        type: object
        default: {}
        description: >
          IMU streams from separate gyro and accel topics (realsense-ros unite_imu off):
          accel is linearly interpolated onto the gyro times; gyro samples outside the accel
          time span are dropped and counted.
        additionalProperties:
          type: array
          items:
            type: object
            additionalProperties: false
            required: [gyro, accel]
            properties:
              gyro: {type: string, description: "Gyro topic."}
              accel: {type: string, description: "Accel topic."}
      camera_info: {type: object, default: {}, additionalProperties: {type: array, items: {type: string}}, description: "sensor_msgs/CameraInfo per stream (first message kept)."}
      depth_units: {type: object, default: {}, additionalProperties: {type: array, items: {type: string}}, description: "Float topic with the depth unit in metres (RealSense SDK bags)."}
  recording_topics:
    type: object
    default: {}
    additionalProperties:
      type: object
      additionalProperties: false
      properties:
        events: {type: object, default: {}, description: "Event streams of this recording."}
        frames: {type: object, default: {}, description: "Frame streams of this recording."}
        imu: {type: object, default: {}, description: "IMU streams of this recording."}
        imu_split: {type: object, default: {}, description: "Split IMU streams of this recording."}
        camera_info: {type: object, default: {}, description: "camera_info of this recording."}
        depth_units: {type: object, default: {}, description: "Depth unit topic of this recording."}
    description: >
      Recording id -> topic overrides for that recording only (same shape as topics), merged
      per stream onto topics, e.g. {rec7: {events: {davis: [/davis_left/events]}}}.
  required_streams:
    type: array
    items: {type: string}
    uniqueItems: true
    default: []
    description: >
      Streams a recording must have (missing or empty is an error naming the topics tried).
      The workflow rule adds the config's cameras and d435i_color, d435i_depth, d435i_imu.
  depth_scale_m:
    type: number
    exclusiveMinimum: 0
    default: 0.001
    description: >
      Metres per depth count when the bag does not say (D435i default 1 mm); 32FC1 depth (in
      metres) is stored as counts of it (rounded; NaN, 0 and what does not fit 16 bits: 0).
  sensor_size:
    type: object
    default: {}
    additionalProperties:
      type: array
      items: {type: integer, minimum: 1}
      minItems: 2
      maxItems: 2
    description: >
      Event camera -> [width, height], for messages that carry no geometry (width 0) or to
      override it; events outside it are handled by out_of_sensor.
  policies:
    type: object
    additionalProperties: false
    default: {}
    description: What to do with each kind of bad input; 'error' refuses the bag naming file, topic and position.
    properties:
      duplicates:
        enum: [drop, error]
        default: drop
        description: A message byte-identical to one of the last 16 on its topic (a recorder re-sent it).
      late_events:
        enum: [drop, error]
        default: drop
        description: Events (or IMU samples) older than rows already written, beyond the reorder window.
      out_of_sensor:
        enum: [drop, error]
        default: drop
        description: Events with x >= width or y >= height.
      evt3_orphans:
        enum: [drop, error]
        default: drop
        description: >
          evt3 events before the stream has a full time base, a row or a vector base (a stream
          starting mid-packet).
      evt3_unknown_words:
        enum: [skip, error]
        default: skip
        description: evt3 words with a code the format does not define.
      empty_topic:
        enum: [warn, error]
        default: warn
        description: A mapped topic with no messages or no events (required streams always error).
      frame_stamps_backwards:
        enum: [sort, error]
        default: sort
        description: Frames whose header stamp is older than the previous frame's; 'sort' orders the frame table by stamp.
      imu_merge_outside:
        enum: [drop, error]
        default: drop
        description: Gyro samples outside the accel time span when merging split IMU topics.
      undecodable:
        enum: [skip, error]
        default: skip
        description: >
          A frame, IMU or camera_info message that does not decode (a corrupt JPEG, a bad
          PNG or RVL, a message cut short): 'skip' leaves it out (never in the release) and
          counts it with its position. Event messages always refuse (their decoder state runs
          across messages).
      duplicate_stamps:
        enum: [drop, error]
        default: drop
        description: >
          A frame or IMU sample whose header stamp repeats an earlier one of its stream (not a
          byte-identical re-send, which 'duplicates' handles): the later one is dropped.
      stream_gaps:
        enum: [warn, error]
        default: warn
        description: Frame and IMU streams with gaps longer than stream_checks.gap_periods nominal periods.
      record_outliers:
        enum: [warn, error]
        default: warn
        description: Header stamps further than stream_checks.record_bound_us from their record time (against the stream's median lag).
      clock_jumps:
        enum: [warn, error]
        default: error
        description: >
          A sensor's header stamps jump against the record time by more than
          stream_checks.clock_jump_us and stay there (its clock was reset or stepped): such a
          stream cannot be synchronized.
      camera_info_mismatch:
        enum: [warn, error]
        default: warn
        description: A camera_info that disagrees with calibration/rig.yaml beyond camera_info_tolerance (checked where the rig is given).
      unindexed:
        enum: [repair, error]
        default: repair
        description: >
          A ROS 1 bag without an index (a recording that was not closed, never `rosbag
          reindex`ed): 'repair' indexes it in memory by walking its chunks (the file is not
          touched; the report notes it and what a cut-off last chunk lost), 'error' refuses it
          with the reindex hint.
  stream_checks:
    type: object
    additionalProperties: false
    default: {}
    description: Bounds of the stream fault checks on header stamps and record times (counted per topic in report.json).
    properties:
      gap_periods:
        type: number
        exclusiveMinimum: 1
        default: 2.5
        description: A frame or IMU stream has a gap where two stamps are more than this many nominal periods (the median step) apart.
      record_bound_us:
        type: integer
        minimum: 1
        default: 1000000
        description: A header stamp this far (µs) from its record time, against the stream's median lag, is a record outlier.
      clock_jump_us:
        type: integer
        minimum: 1
        default: 100000
        description: A step of the record-minus-stamp lag larger than this (µs) that persists is a clock jump.
  camera_info_tolerance:
    type: object
    additionalProperties: false
    default: {}
    description: How far camera_info may be from rig.yaml's camera (scaled to the camera_info's resolution).
    properties:
      focal_rel: {type: number, minimum: 0, default: 0.03, description: "Focal length, relative."}
      principal_rel: {type: number, minimum: 0, default: 0.02, description: "Principal point, as a fraction of the image width / height."}
      distortion_abs: {type: number, minimum: 0, default: 0.05, description: "Each plumb_bob coefficient, absolute."}
  keep_decoded_frames:
    type: boolean
    default: false
    description: >
      A frame stream recorded compressed (JPEG or PNG colour, compressedDepth) is kept as
      recorded (frames/recorded/{stream}.parquet) and decoded where a later stage reads it
      (mmid.formats.frame_rows), the same pixels; true also writes its decoded stack
      (frames/{stream}.npy), which reads faster and takes about ten times the disk (2.6 GB a
      10.7-s recording of the native D435i). Raw streams are always stacked decoded.
  sort_window_us:
    type: integer
    minimum: 0
    default: 50000
    description: Reorder window of the streaming sort (events, IMU), µs of sensor time.
  row_group_rows:
    type: integer
    minimum: 1024
    default: 1048576
    description: Parquet row-group size (and the sort chunk), rows.
  zstd_level:
    type: integer
    minimum: -7
    maximum: 22
    default: 1
    description: >
      zstd level of every Parquet output (events, triggers, IMU, frame tables). Event and
      trigger pages are delta-binary-packed (mmid.ingest.pqint); a column chunk whose first
      page this level shrinks by less than 1% (packed coordinate deltas) has its other pages
      compressed at the fastest level. Higher levels are smaller and slower
      (benchmarks/history/ingest.md).
  decode_batch_events:
    type: integer
    minimum: 1
    default: 262144
    description: Events gathered from consecutive messages before one batch decode.
  index_step_us:
    type: integer
    minimum: 1
    default: 1000
    description: Step of events/{camera}.index.npy, µs.
  evt3_time_anchor:
    enum: [header, sensor]
    default: header
    description: >
      evt3 time origin: 'header' adds the whole number of 2^24 µs counter wraps that puts the
      first event nearest the first message's header stamp (so t reads in the clock that
      stamps the headers); 'sensor' keeps the unwrapped counter from 0.
