title: calibrate section of config.yaml
description: >
  Extrinsic calibration of the event cameras (mmid.calibrate): the rig's physical offsets
  refined by homography-based (coarse) and depth-aware photometric (fine) alignment of the
  D435i RGB, reprojected with its depth, against DAVIS APS frames and EVK4 event images.
  A refinement beyond the bounds, or one that does not improve the edge alignment, is refused
  and the prior kept, flagged. The defaults mirror mmid.calibrate.DEFAULTS.
type: object
additionalProperties: false
properties:
  intrinsics:
    enum: [rig, camera_info]
    default: rig
    description: >
      Where intrinsics come from: calibration/rig.yaml (rescaled to each stream's resolution),
      or the bag's camera_info where the ingest has one for the stream (rig otherwise); the
      source used is recorded per camera in calibration.json.
  pairs:
    type: integer
    minimum: 1
    default: 8
    description: Frame pairs per camera and rig session, spread over its recordings and time.
  estimate:
    enum: [pose, rotation, auto, held_out, null]
    default: null
    description: >
      How every camera is refined, where `estimate_by_camera` names none for it; null (the
      default) leaves each camera its own (`estimate_by_camera`'s description). `rotation`
      refines the rotation only, about the camera centre (translation kept from the rig);
      `pose` rotation and translation (translation under a Gaussian prior); `auto` pose where
      the camera's focal length reaches `pose_min_focal_px`, rotation below it; `held_out`
      whichever of the two aligns better the pairs left out of its fit (two interleaved
      folds; rotation-only with fewer than four pairs; five fits for one). `held_out` is for
      recordings with turns and stops whose mounting translation is known to about a
      centimetre; set it per camera (`estimate_by_camera: {evk4: held_out}`) with `pairs:
      12`. On 27 teleoperated 10.7-s rows with the EVK4 at 320x180 it cut the median rotation
      error by 40 % (0.072 against 0.124 deg; with 8 pairs it did worse), but where the
      translation is right it can take pose wrongly (a 0.6-3 s walk: 0.11-0.24 deg against
      0.02-0.04), since the events of the walk's own translation, which the prediction leaves
      out, trail edges by depth as a mounting translation would
      (benchmarks/history/calibrate.md). The choice made is recorded per camera in
      calibration.json (`estimate`, and `estimate_held_out`).
  estimate_by_camera:
    type: object
    additionalProperties: {enum: [pose, rotation, auto, held_out]}
    default: {}
    description: >
      Per-camera estimate, over `estimate`; a camera named in neither gets its own default:
      the DAVIS `pose`, the EVK4 `auto` (mmid.calibrate.options.CAMERA_ESTIMATE). The DAVIS's
      grey frames show edges in every direction, so its pose is observable: on the demo rows
      (translation perturbed by up to 1 cm) pose brings it within 0.016-0.061 deg where
      rotation-only reaches up to 0.101 (benchmarks/history/calibrate.md). The EVK4's event
      images show only the edges across the motion: at the demo's 320x180 pose makes it worse
      (0.07-0.27 against 0.09-0.18 deg), at its native 1280x720 pose is what reaches 0.1 deg
      (0.017-0.077 against 0.054-0.149), hence `auto`.
  pose_min_focal_px:
    type: number
    exclusiveMinimum: 0
    default: 500.0
    description: >
      Focal length (pixels) from which `auto` estimates the pose: the parallax a translation
      error makes (about f * dt / z) must stand well above the event image's localisation
      error. The EVK4 has f = 1000 px at 1280x720, 250 px at the demo's 320x180.
  max_rotation_deg:
    type: number
    exclusiveMinimum: 0
    default: 3.0
    description: A refinement rotating further than this from the prior is refused.
  max_translation_m:
    type: number
    exclusiveMinimum: 0
    default: 0.03
    description: A refinement moving the camera further than this (metres) is refused.
  translation_prior_m:
    type: number
    exclusiveMinimum: 0
    default: 0.01
    description: Standard deviation (metres) of the Gaussian prior on the translation correction.
  min_improvement:
    type: number
    minimum: 0
    default: 0.005
    description: >
      The refinement must raise the edge-alignment score (mean correlation of prediction and
      observation over the pairs) by at least this much, or the prior is kept.
  min_alignment:
    type: number
    minimum: -1
    maximum: 1
    default: 0.15
    description: >
      The edge-alignment score after refinement must reach at least this (a correlation;
      aligned recordings score 0.5 to 0.9), or the observations are taken not to show what
      the D435i saw and the prior is kept: any optimiser raises the score a little on noise.
  min_pairs:
    type: integer
    minimum: 1
    default: 2
    description: With fewer usable pairs than this the prior is kept, flagged.
  event_window_us:
    type: integer
    minimum: 1
    default: 10000
    description: Length (µs) of the EVK4 event window centred on the RGB frame's time.
  max_frame_dt_us:
    type: integer
    minimum: 0
    default: 20000
    description: Largest gap (µs, reference clock) between an RGB frame and its DAVIS APS frame.
  min_events:
    type: integer
    minimum: 1
    default: 2000
    description: An EVK4 window with fewer events is not used as a pair.
  blur_px:
    type: array
    items: {type: number, minimum: 0}
    minItems: 1
    default: [3.0, 1.5, 0.8]
    description: >
      Blur levels (Gaussian sigma, pixels at a DAVIS346-like focal length of 255 px; scaled
      with the camera's focal length) of the coarse-to-fine photometric alignment.
  max_points:
    type: integer
    minimum: 100
    default: 20000
    description: >
      Most predicted pixels used per pair and level (the strongest gradients), and for the
      edge-alignment scores before and after the refinement.
  iterations:
    type: integer
    minimum: 1
    default: 15
    description: Most Gauss-Newton iterations per blur level.
  step_tol_px:
    type: number
    exclusiveMinimum: 0
    default: 0.005
    description: >
      A blur level ends once an iteration moves the image by less than this (pixels; at the
      finest level, scaled up with the blur at the coarser ones): far below what the edges
      locate, so iterating on changes nothing but the time.
  event_lag_prior_s:
    type: number
    minimum: 0
    default: 0.005
    description: >
      Standard deviation (s) of the Gaussian prior on the event lag (events fire after the
      log intensity has changed by the threshold, so an event image shows edges a moment
      late), estimated jointly with the extrinsics from the gyro; 0 turns the estimate off.
