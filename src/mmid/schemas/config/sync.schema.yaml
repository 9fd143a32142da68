title: sync section of config.yaml
description: >
  Clock synchronization (mmid.sync): DAVIS onto the D435i clock by gyro-norm cross-correlation,
  EVK4 by event-rate correlation against the DAVIS (checked against the gyro norm). The
  thresholds decide when the evidence is too weak; a weak recording stops unless the sequence
  sheet gives a manual offset. The defaults mirror mmid.sync.DEFAULT_OPTIONS.
type: object
additionalProperties: false
properties:
  rate_hz:
    type: number
    exclusiveMinimum: 0
    default: 1000.0
    description: Common rate (Hz) both gyro norms are resampled to before correlating.
  gyro_smooth_ms:
    type: number
    minimum: 0
    default: 10.0
    description: Sigma (ms) of the zero-phase Gaussian smoothing of each gyro axis before the norm.
  max_imu_gap_ms:
    type: number
    exclusiveMinimum: 0
    default: 20.0
    description: IMU gaps longer than this (ms) are left out of the correlation, not interpolated.
  lag_range_s:
    type: number
    exclusiveMinimum: 0
    default: 1.0
    description: Plausible clock offsets searched, +/- this many seconds around the lag centre.
  lag_center:
    enum: [zero, record_time]
    default: zero
    description: >
      Centre of the DAVIS offset search: zero, or the offset the bag record times suggest
      (host-clock arrival minus header stamp, median per IMU).
  min_overlap:
    type: number
    exclusiveMinimum: 0
    maximum: 1
    default: 0.5
    description: Least overlap (fraction of the shorter signal) for a lag to be scored.
  window_s:
    type: number
    exclusiveMinimum: 0
    default: 0.5
    description: Length (s) of the windows along the recording whose offsets give the drift; shortened for short recordings so that min_windows fit.
  window_search_ms:
    type: number
    exclusiveMinimum: 0
    default: 20.0
    description: Each window searches +/- this (ms) around the global offset.
  min_windows:
    type: integer
    minimum: 2
    default: 4
    description: Least number of consistent windows for an offset and drift to hold.
  min_window_fraction:
    type: number
    minimum: 0
    maximum: 1
    default: 0.75
    description: >
      Least fraction of the windows that must agree with the offset and drift (clear peak,
      inlier of the line); fewer means a clock that jumped part way through or a long rest.
  min_motion_rad_s:
    type: number
    minimum: 0
    default: 0.1
    description: Least standard deviation of the reference gyro norm (rad/s); less is too little motion.
  min_gyro_peak:
    type: number
    minimum: -1
    maximum: 1
    default: 0.7
    description: Least normalized correlation peak of the two gyro norms.
  min_window_peak:
    type: number
    minimum: -1
    maximum: 1
    default: 0.5
    description: Least correlation peak of a gyro window for it to count.
  min_peak_ratio:
    type: number
    minimum: 1
    default: 1.1
    description: Least ratio of the main peak to the highest peak outside its main lobe (ambiguity).
  max_peak_width_ms:
    type: number
    exclusiveMinimum: 0
    default: 1000.0
    description: Largest full width at half maximum (ms) of the main peak (a flat peak is too weak).
  max_residual_us:
    type: number
    exclusiveMinimum: 0
    default: 10000.0
    description: Largest robust residual (us) of the window offsets about the drift fit (windows scattered wider found no common offset).
  max_offset_stderr_us:
    type: number
    exclusiveMinimum: 0
    default: 1000.0
    description: Largest standard error (us) of the offset from the windows (their residual over the square root of their number).
  max_drift_ppm:
    type: number
    exclusiveMinimum: 0
    default: 200.0
    description: >
      Largest plausible clock drift (ppm; crystal clocks drift by tens of ppm). A fitted drift
      beyond it by more than twice its standard error is refused as a wrong alignment.
  max_error_stderr_us:
    type: number
    exclusiveMinimum: 0
    default: 2000.0
    description: >
      Largest stated uncertainty (us, 1 sigma) of a mapping at the ends of the recording: the
      offset's standard error combined with the drift's (after the prior) over half the span.
  drift_prior_ppm:
    type: number
    minimum: 0
    default: 100.0
    description: >
      Spread (ppm) of a Gaussian prior on the drift: the fitted drift is shrunk towards 0 by
      prior^2 / (prior^2 + stderr^2), which matters only when the recording is too short to pin
      the drift; the stated drift_stderr_ppm is then the posterior's. 0 = the fit as it is.
  record_time_drift:
    type: boolean
    default: true
    description: >
      Also measure the DAVIS drift from the bag's record times (the lower envelope of record
      time minus header stamp of each IMU, against the host clock both share) and join it with
      the correlation windows' drift; false = the windows alone.
  event_bin_us:
    type: integer
    minimum: 1
    default: 1000
    description: Bin width (us) of the event-rate signals.
  event_smooth_ms:
    type: number
    minimum: 0
    default: 5.0
    description: Sigma (ms) of the zero-phase Gaussian smoothing of the event rates.
  event_rate_view:
    enum: [shared, whole]
    default: shared
    description: >
      Which events the EVK4's event-rate route correlates: shared = each camera's events at
      the pixels whose ray the other camera sees too (the rig's mounting in rig.yaml; the
      DAVIS sees 14 deg more floor and ceiling), whole = every event.
  session_drift:
    enum: [pooled, own]
    default: pooled
    description: >
      The DAVIS and EVK4 drift of a rig session's recordings (rows sharing rig_session):
      pooled = the members' measured drifts pooled by inverse variance, a member far from the
      rest left out (mmid.sync.session), each member's own offset kept unless session_clock
      finds one clock through the session; own = every recording its own drift and offset.
  session_clock:
    enum: [auto, restart]
    default: auto
    description: >
      With session_drift pooled: auto = where the members' middle offsets lie on one line
      (the drivers ran through the session, one clock each), the offsets come from that line,
      pinned by every member, and the drift from their spread in time (a member off the line
      keeps its own offset); restart = every recording its own offset.
  event_transform:
    enum: [none, sqrt, log]
    default: log
    description: >
      Transform of the smoothed event rates before correlating: log turns the slowly changing
      gain between the cameras (each sees its own part of the scene) into an offset.
  event_highpass_ms:
    type: number
    minimum: 0
    default: 100.0
    description: Sigma (ms) of the Gaussian whose output is subtracted from the transformed event rates (0 = none).
  min_event_peak:
    type: number
    minimum: -1
    maximum: 1
    default: 0.5
    description: Least correlation peak of the EVK4 and DAVIS event rates.
  min_event_window_peak:
    type: number
    minimum: -1
    maximum: 1
    default: 0.3
    description: Least correlation peak of an event-rate window for it to count.
  min_gyro_event_peak:
    type: number
    minimum: -1
    maximum: 1
    default: 0.3
    description: Least correlation peak of the EVK4 event rate and the reference gyro norm.
  max_loop_closure_us:
    type: number
    exclusiveMinimum: 0
    default: 30000.0
    description: >
      Largest disagreement (us) at mid-recording between the EVK4's two routes to the reference
      (event rate vs DAVIS event rate, and vs the gyro norm). The gyro route is a coarse check
      (the scene's texture modulates the event rate), so this catches a wrong lobe, not a few ms.
