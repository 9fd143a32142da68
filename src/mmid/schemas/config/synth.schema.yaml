title: synth section of config.yaml
description: >
  Synthetic recordings of the rig (mmid.synth): a procedural indoor scene seen by every sensor
  from its own pose, at its own rate and resolution, written as a bag with the real drivers'
  topics and types, plus truth.npz / truth.json. The sequence row gives id, seed, environment,
  lighting, the bag format (source synth:ros1|mcap|db3) and optionally evk4_driver. The
  defaults mirror mmid.synth.spec.DEFAULTS and are sized for the demo: 5 s recordings with
  D435i RGB 480x270, depth 320x180, DAVIS 346x260 (full) and EVK4 320x180, so the four demo
  recordings take about a minute each on one core and the whole release stays near 15 minutes
  on 2 cores.
type: object
additionalProperties: false
properties:
  duration_s:
    type: number
    exclusiveMinimum: 0
    default: 5.0
    description: Length of each synthetic recording in seconds.
  t0_us:
    type: integer
    minimum: 0
    default: 14000000
    description: >
      Reference-clock (D435i) time of the recording's start in µs: sensor clocks count from
      about their power-up, so an offset (defined at t_sensor = 0) is not inflated by drift
      times a large epoch. At the default, with offsets up to 0.5 s, the EVK4's 24-bit evt3
      counter (wrapping at 16.78 s) wraps during a 5 s recording. Must exceed max_offset_us.
  render_rate_hz:
    type: number
    exclusiveMinimum: 0
    default: 400.0
    description: >
      Render steps per second of the event cameras; the contrast-threshold model interpolates
      log intensity linearly between steps (keep motion under ~1-2 pixels per step).
  scale:
    type: object
    additionalProperties: false
    description: >
      Resolution of each camera as a fraction of its native one (rig.yaml), intrinsics scaled
      with CameraModel.scaled. Native: D435i RGB 1920x1080, depth 1280x720, DAVIS 346x260,
      EVK4 1280x720.
    properties:
      d435i_color: {type: number, exclusiveMinimum: 0, maximum: 1, default: 0.25, description: "D435i RGB scale (0.25 = 480x270)."}
      d435i_depth: {type: number, exclusiveMinimum: 0, maximum: 1, default: 0.25, description: "D435i depth scale (0.25 = 320x180)."}
      davis: {type: number, exclusiveMinimum: 0, maximum: 1, default: 1.0, description: "DAVIS346 scale (1 = 346x260, 0.5 = 173x130)."}
      evk4: {type: number, exclusiveMinimum: 0, maximum: 1, default: 0.25, description: "EVK4 scale (0.25 = 320x180)."}
  rates:
    type: object
    additionalProperties: false
    description: Sensor rates in Hz, each regular in the sensor's own clock.
    properties:
      d435i_frames_hz: {type: number, exclusiveMinimum: 0, default: 30.0, description: "D435i colour and depth frame rate."}
      d435i_imu_hz: {type: number, exclusiveMinimum: 0, default: 200.0, description: "D435i IMU rate (unified gyro + accel topic)."}
      davis_frames_hz: {type: number, exclusiveMinimum: 0, default: 20.0, description: "DAVIS APS grey frame rate."}
      davis_imu_hz: {type: number, exclusiveMinimum: 0, default: 1000.0, description: "DAVIS IMU rate."}
  trajectory:
    type: object
    additionalProperties: false
    description: The robot's drive and head turns (smooth, non-periodic, drawn from the seed).
    properties:
      mode: {enum: [walk, teleop], default: walk, description: "walk: straight down the room with head turns (as long as the room allows); teleop: a joystick-driven humanoid that drives, stops, turns in place and pans its head, any duration in every room (mmid.synth.teleop)."}
      speed_mps: {type: number, minimum: 0, default: 0.4, description: "Mean forward speed (m/s), +/-20 % per seed."}
      yaw_rate_peak: {type: number, minimum: 0, default: 1.5, description: "Peak yaw rate of the head turns (rad/s)."}
      pitch_rate_peak: {type: number, minimum: 0, default: 0.6, description: "Peak pitch rate (rad/s); roll peaks at 15 % of it."}
  events:
    type: object
    additionalProperties: false
    description: The contrast-threshold event model.
    properties:
      contrast_threshold: {type: number, exclusiveMinimum: 0, default: 0.3, description: "Mean ON/OFF threshold C on log intensity."}
      threshold_sigma: {type: number, minimum: 0, default: 0.03, description: "Per-pixel threshold mismatch (std of C across pixels)."}
      refractory_us: {type: number, minimum: 0, default: 100, description: "Refractory period (µs): crossings sooner after a pixel's last event are lost."}
      texture_contrast: {type: number, minimum: 0, default: 0.7, description: "Scale of the surface textures (0 = flat surfaces, only edges and shading)."}
      camera_thresholds:
        type: object
        additionalProperties: false
        description: "A camera's own mean threshold, as its bias setting would set it (null: contrast_threshold). Raising it lowers that camera's event rate."
        properties:
          davis: {type: [number, "null"], exclusiveMinimum: 0, default: null, description: "DAVIS mean threshold."}
          evk4: {type: [number, "null"], exclusiveMinimum: 0, default: null, description: "EVK4 mean threshold."}
  lighting_presets:
    type: object
    additionalProperties: false
    description: What the row's lighting (bright or dim) means. Dim is darker, lower contrast and noisier.
    properties:
      bright:
        type: object
        additionalProperties: false
        description: Bright lighting.
        properties:
          illumination: {type: number, exclusiveMinimum: 0, default: 1.0, description: "Scene radiance scale."}
          log_noise_sigma: {type: number, minimum: 0, default: 0.005, description: "Temporal noise (std) of each pixel's log intensity per render step."}
          background_rate_hz: {type: number, minimum: 0, default: 0.05, description: "Background-activity noise events per pixel per second."}
          image_noise_sigma: {type: number, minimum: 0, default: 1.5, description: "Std of the APS/RGB read noise in grey levels (RGB gets half)."}
          exposure_ms: {type: number, exclusiveMinimum: 0, default: 4.0, description: "Frame cameras' exposure (ms): they see the light's mean over it."}
      dim:
        type: object
        additionalProperties: false
        description: Dim lighting.
        properties:
          illumination: {type: number, exclusiveMinimum: 0, default: 0.15, description: "Scene radiance scale."}
          log_noise_sigma: {type: number, minimum: 0, default: 0.02, description: "Temporal noise (std) of each pixel's log intensity per render step."}
          background_rate_hz: {type: number, minimum: 0, default: 0.5, description: "Background-activity noise events per pixel per second."}
          image_noise_sigma: {type: number, minimum: 0, default: 5.0, description: "Std of the APS/RGB read noise in grey levels (RGB gets half)."}
          exposure_ms: {type: number, exclusiveMinimum: 0, default: 16.0, description: "Frame cameras' exposure (ms): they see the light's mean over it."}
  imu:
    type: object
    additionalProperties: false
    description: IMU errors (both IMUs); a constant bias per recording plus white noise.
    properties:
      gyro_noise_density: {type: number, minimum: 0, default: 0.0003, description: "Gyro white noise density (rad/s/sqrt(Hz)); datasheets: BMI055 (D435i) 0.014 deg/s/sqrt(Hz) = 2.4e-4, MPU-6150 (DAVIS) 0.005 deg/s/sqrt(Hz)."}
      gyro_bias_max: {type: number, minimum: 0, default: 0.01, description: "Gyro bias per axis drawn uniformly within +/- this (rad/s)."}
      accel_noise_density: {type: number, minimum: 0, default: 0.004, description: "Accelerometer white noise density (m/s^2/sqrt(Hz)); BMI055 150 ug/sqrt(Hz), MPU-6150 400 ug/sqrt(Hz)."}
      accel_bias_max: {type: number, minimum: 0, default: 0.1, description: "Accelerometer bias per axis within +/- this (m/s^2)."}
  depth:
    type: object
    additionalProperties: false
    description: D435i-like invalid pixels and noise of the raw depth (16UC1 mm, 0 = invalid; range limits from rig.yaml).
    properties:
      hole_fraction: {type: number, minimum: 0, maximum: 1, default: 0.01, description: "Fraction of pixels lost in random blob-shaped holes."}
      edge_dropout_px: {type: integer, minimum: 0, default: 2, description: "Width (px) of the band dropped around depth discontinuities."}
      edge_jump_m: {type: number, exclusiveMinimum: 0, default: 0.15, description: "Depth step between neighbours (m) that counts as a discontinuity."}
      noise_rel: {type: number, minimum: 0, default: 0.001, description: "Depth noise std = noise_rel * z^2 (z in m)."}
  clocks:
    type: object
    additionalProperties: false
    description: >
      Sensor clocks, t_ref = offset_us + (1 + drift) * t_sensor. Offsets and drifts left null
      are drawn from the seed, DAVIS and EVK4 independently; the drifts of a rig_session's
      recordings from the session name (plus a small wander).
    properties:
      davis_offset_us: {type: [number, "null"], default: null, description: "DAVIS clock offset (µs); null = drawn."}
      davis_drift_ppm: {type: [number, "null"], default: null, description: "DAVIS clock drift (ppm); null = drawn."}
      evk4_offset_us: {type: [number, "null"], default: null, description: "EVK4 clock offset (µs); null = drawn."}
      evk4_drift_ppm: {type: [number, "null"], default: null, description: "EVK4 clock drift (ppm); null = drawn."}
      max_offset_us: {type: number, minimum: 0, default: 500000, description: "Drawn offsets lie within +/- this (µs)."}
      max_drift_ppm: {type: number, minimum: 0, default: 100.0, description: "Drawn drifts lie within +/- this (ppm)."}
      session_clock: {enum: [restart, continuous], default: restart, description: "A rig_session's clocks: restart = the drivers restart between recordings (each recording its own offsets, the session's drift with its wander); continuous = they ran through the session (one offset and drift per clock, no wander; each recording starts at a time drawn within session_span_s)."}
      session_span_s: {type: number, exclusiveMinimum: 0, default: 600.0, description: "With session_clock continuous: the recordings' starts lie within this span of the session (s)."}
      session_drift_wander_ppm: {type: number, minimum: 0, default: 0.2, description: "Recordings of one rig_session share their clocks' drawn drift; each recording's differs from it by a Gaussian wander of this std (ppm), the crystal's temperature between bags."}
      host_offset_us: {type: integer, minimum: 0, default: 1700000000000000, description: "Host (bag record time) clock minus the reference clock (µs)."}
  latency_us:
    type: object
    additionalProperties: false
    description: Transport latency from the sensor to the bag recorder (µs), plus exponential jitter.
    properties:
      d435i_image: {type: number, minimum: 0, default: 12000, description: "D435i colour/depth frames."}
      d435i_imu: {type: number, minimum: 0, default: 1500, description: "D435i IMU samples."}
      davis: {type: number, minimum: 0, default: 2500, description: "Every DAVIS message."}
      evk4: {type: number, minimum: 0, default: 1500, description: "EVK4 event packets (after the packet's time slice closes)."}
      jitter: {type: number, minimum: 0, default: 800, description: "Mean of the exponential jitter added to every latency."}
  perturbation:
    type: object
    additionalProperties: false
    description: True extrinsics of the DAVIS and the EVK4 = rig.yaml pose times a random perturbation (drawn from the seed, between 25 % and 100 % of these bounds).
    properties:
      max_rotation_deg: {type: number, minimum: 0, default: 2.0, description: "Largest rotation of the perturbation (degrees)."}
      max_translation_m: {type: number, minimum: 0, default: 0.01, description: "Largest translation of the perturbation (m)."}
  people:
    type: object
    additionalProperties: false
    description: People walking through the room in a row whose activity is people (articulated figures on paths clear of the furniture and the robot, drawn from the seed).
    properties:
      count: {type: integer, minimum: 1, default: 2, description: "How many people walk through the scene."}
  lights:
    type: object
    additionalProperties: false
    description: The room's light over time (mmid.synth.lights); a row's lights column overrides it key by key.
    properties:
      mains_hz: {type: number, exclusiveMinimum: 0, default: 50.0, description: "Mains frequency; the lamps ripple at twice it."}
      flicker: {type: number, minimum: 0, maximum: 1, default: 0.0, description: "Ripple amplitude as a fraction of the lamps' mean light (0 = steady)."}
      switch_s: {type: array, items: {type: number, minimum: 0}, default: [], description: "Times (s since the start) at which the lamps go off, on, off, ..."}
      off_level: {type: number, minimum: 0, exclusiveMaximum: 1, default: 0.2, description: "Fraction of the light left while the lamps are off."}
      ramp_ms: {type: number, exclusiveMinimum: 0, default: 5.0, description: "How long a switch takes (ms)."}
  packets:
    type: object
    additionalProperties: false
    description: Time slice of one event message in each driver (µs of the camera's clock).
    properties:
      davis_us: {type: integer, minimum: 1, default: 1000, description: "rpg_dvs_ros dvs_msgs/EventArray."}
      prophesee_us: {type: integer, minimum: 1, default: 100, description: "prophesee_ros_driver cd_events_buffer."}
      evt3_us: {type: integer, minimum: 1, default: 1000, description: "metavision_driver evt3 EventPacket."}
  evk4_driver:
    enum: [auto, prophesee, metavision_evt3]
    default: auto
    description: >
      EVK4 driver whose messages are written, unless the sequence row names one: auto =
      prophesee for ROS 1 bags, metavision_evt3 (event_camera_msgs/EventPacket) for ROS 2.
