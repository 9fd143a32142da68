title: export section of config.yaml
description: >
  What each recording's release folder (work/{rec}/export/, published as
  release/{version}/recordings/{rec}/) contains and how it is stored. Per recording; changing it
  re-exports every recording. The sample-file keys (representations, aligned, dtypes,
  deflate, deflate_level) are applied by the render stage, which writes the sample files:
  changing one of them renders again.
type: object
additionalProperties: false
properties:
  representations:
    type: array
    items: {enum: [acc, sae, behi, tencode, eros, voxel]}
    uniqueItems: true
    default: [acc, sae, behi, tencode, eros, voxel]
    description: Event representations stored in every sample's .npz; each must be rendered (render.representations).
  aligned:
    type: array
    items: {enum: [depth, rgb]}
    uniqueItems: true
    default: [depth, rgb]
    description: Reprojected arrays stored in every sample's .npz (read from work/{rec}/aligned/{cam}/).
  frames:
    type: array
    items: {enum: [d435i_color, d435i_depth, davis]}
    uniqueItems: true
    default: [d435i_color, d435i_depth, davis]
    description: Native frame streams exported (with reference-clock timestamps and intrinsics).
  frames_as_recorded:
    type: boolean
    default: true
    description: >
      A frame stream recorded compressed (JPEG or PNG colour, compressedDepth) goes into the
      release as its messages' bytes, untouched (frames/recorded/{stream}.parquet: index,
      format, data), instead of the decoded stack (frames/{stream}.npy): no lossier than the
      recording, and a JPEG stream is about a tenth of its decoded pixels. Raw streams are
      released decoded either way. false: every stream as its decoded .npy.
  imu:
    type: boolean
    default: true
    description: Export the IMU streams of both devices (reference clock).
  events:
    type: boolean
    default: true
    description: Export the native event streams of the configured cameras (reference clock, ms index).
  dtypes:
    type: object
    additionalProperties: {enum: [float32, float16]}
    default: {}
    description: >
      Per sample member (sae, voxel) a floating-point dtype to store it as, e.g.
      {voxel: float16} to halve its size. Only floating-point representations may change
      dtype; the depth, stored as uint32 steps of 0.1 mm, may not be listed.
  sparse:
    type: array
    items: {enum: [acc, sae, behi, tencode, voxel]}
    uniqueItems: true
    default: [acc, sae, behi, tencode, voxel]
    description: >
      Representations stored at their support: the sample file lists the pixels where any of
      them is not zero (`support`, flat indices, and `frame_shape`) and holds each one's values
      there; mmid.dataset gives them dense again, bit for bit. They are mostly empty in a
      window, and writing (deflating) their zeros was three quarters of the render stage at
      the EVK4's resolution. [] stores them dense, as numpy.load then reads them directly.
  deflate:
    type: array
    items: {enum: [depth, rgb, acc, sae, behi, tencode, eros, voxel]}
    uniqueItems: true
    default: [depth, rgb, acc, sae, behi, tencode, eros, voxel]
    description: >
      Sample members stored deflated in the per-sample .npz (standard zip deflate, which
      numpy.load reads without any plugin); the others are stored raw, which loads fastest.
      The default deflates every member: the representations are mostly empty in a window
      (events touch a few percent of the pixels), the dense depth (integer 0.1-mm steps),
      rgb and eros deflate to 25-50% (BENCHMARKS.md, "Render"). [] stores every member raw.
      Names of members a file does not hold are ignored.
  deflate_level:
    type: integer
    minimum: 1
    maximum: 12
    default: 1
    description: >
      libdeflate level (1 fastest, 12 smallest) of the deflated members. The bytes are a
      function of the arrays, the level and the pinned libdeflate (the `deflate` package).
  events_row_group:
    type: integer
    minimum: 1024
    default: 1048576
    description: Rows per Parquet row group (and per streamed batch) of exported events.
  zstd_level:
    type: integer
    minimum: 1
    maximum: 22
    default: 3
    description: zstd level of every exported Parquet file.
