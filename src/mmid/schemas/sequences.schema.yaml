$schema: "https://json-schema.org/draft/2020-12/schema"
title: one row of sequences.tsv
description: >
  One recording. `source` is a path to a raw bag (ROS 1 .bag, ROS 2 directory, .mcap or .db3),
  relative to the project root, or `synth:<format>` (format ros1, mcap or db3) for a synthetic
  recording of the rig made by the workflow. Empty cells are treated as absent.
type: object
additionalProperties: false
required: [id, source, environment, lighting]
properties:
  id:
    type: string
    pattern: "^[A-Za-z0-9][A-Za-z0-9_-]*$"
    description: Unique recording id (letters, digits, '_' and '-').
  source:
    type: string
    pattern: "^(synth:(ros1|mcap|db3)|[^:]+)$"
    description: >
      Raw bag path, or synth:ros1 / synth:mcap / synth:db3. A recording split into several
      files (rosbag record --split, rosbag2 splits) is its directory, or its files listed
      separated by ';' (read as one recording, in time order).
  environment:
    enum: [corridor, classroom, office]
    description: Indoor environment; splits are stratified by it.
  lighting:
    enum: [bright, dim]
    description: Lighting condition.
  activity:
    enum: [static, people]
    description: >
      What moves in the scene besides the rig: static (nothing) or people. Real rows: metadata
      (absent: not stated). Synthetic rows: absent means static; people is refused while the
      synthetic world cannot draw them (mmid.errors.SynthUnsupported).
  seed:
    type: integer
    minimum: 0
    description: Seed of a synthetic recording (required for synth rows).
  split:
    enum: [train, val, test]
    description: Pins the recording to a split; otherwise the split is assigned deterministically.
  rig_session:
    type: string
    pattern: "^[A-Za-z0-9][A-Za-z0-9_-]*$"
    description: Recordings sharing a mounting share one extrinsic calibration.
  davis_offset_us:
    type: integer
    description: Manual DAVIS clock offset (t_ref = offset + t_davis), replaces the estimate.
  evk4_offset_us:
    type: integer
    description: Manual EVK4 clock offset, replaces the estimate.
  evk4_driver:
    enum: [prophesee, metavision_evt3]
    description: Synthetic rows only, the EVK4 driver whose messages are written.
  recorder:
    type: string
    description: >
      Synthetic rows only: how the recording was recorded, as key=value pairs separated by
      ';' (mmid.synth.spec.RECORDER): the realsense2_camera layouts (color=rgb8|bgr8|yuyv|jpeg|png,
      depth=16UC1|32FC1|png|rvl|png_ros1, aligned_depth, imu=unified|split), the container
      (chunks, chunked, indexed, schemas, metadata, metadata_version, split_s) and injected
      faults. Empty: recorded as the other rows.
  lights:
    type: string
    description: >
      Synthetic rows only: the room's light over time, as key=value pairs separated by ';'
      (mmid.synth.lights): flicker (ripple amplitude, 0-1, at twice mains_hz, 50 or 60),
      switch_s (comma-separated times in s at which the lamps go off, on, off ...), off_level
      (light left when off, 0-1), ramp_ms. Empty: the config's synth.lights (steady by default).
  notes:
    type: string
    description: Free text.
