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
      (realsense-ros, RealSense SDK bags, rpg_dvs_ros, prophesee_ros_driver, metavision_driver).
      What is given here is merged onto the defaults per stream (a listed stream replaces its
      candidates, [] switches it off). Event topics no stream claims become camera streams
      named after their topic.
    default:
      events:
        davis: [/dvs/events]
        evk4: [/prophesee/camera/cd_events_buffer, /event_camera/events]
      frames:
        d435i_color: [/camera/color/image_raw, /camera/color/image_raw/compressed,
                      /device_0/sensor_1/Color_0/image/data]
        d435i_depth: [/camera/depth/image_rect_raw, /camera/depth/image_rect_raw/compressedDepth,
                      /device_0/sensor_0/Depth_0/image/data]
        davis: [/dvs/image_raw]
      imu:
        d435i_imu: [/camera/imu]
        davis_imu: [/dvs/imu]
      imu_split:
        d435i_imu:
          - {gyro: /camera/gyro/sample, accel: /camera/accel/sample}
          - {gyro: /device_0/sensor_2/Gyro_0/imu/data, accel: /device_0/sensor_2/Accel_0/imu/data}
      camera_info:
        d435i_color: [/camera/color/camera_info, /device_0/sensor_1/Color_0/info/camera_info]
        d435i_depth: [/camera/depth/camera_info, /device_0/sensor_0/Depth_0/info/camera_info]
        davis: [/dvs/camera_info]
      depth_units:
        d435i_depth: ["/device_0/sensor_0/option/Depth Units/value"]
    properties:
      events: {type: object, default: {}, additionalProperties: {type: array, items: {type: string}}, description: "Event camera streams (dvs/prophesee EventArray, EventPacket)."}
      frames: {type: object, default: {}, additionalProperties: {type: array, items: {type: string}}, description: "Image streams (sensor_msgs/Image or CompressedImage)."}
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
    description: Metres per depth count when the bag does not say (D435i default 1 mm).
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
