# The seed-scale sheet (issue 21): 50 synthetic 10.7-s recordings at the rig's native
# resolutions, standing in for the paper's 50 rosbags (Table II: 15.98K frames a camera,
# 282.88M DAVIS and 1.414B EVK4 events). Build in a checkout with this file as config.yaml and
# seed_scale.tsv as sequences.tsv, then `make release`.
#
# How the rows map to the paper's: the paper names corridors, classrooms and offices "with
# different lighting conditions and human activity" and no mix, so the sheet spreads its 50 rows
# evenly (corridor 17, classroom 17, office 16; 29 bright, 21 dim; 26 with people), with mains
# flicker on a third of the dim rows and the lamps switched off at 6 s on two bright ones; five
# rig sessions (day1-day5, ten rows each) as five days of recording; the D435i through
# image_transport (JPEG colour, compressedDepth PNG), as a robot records it; the EVK4 through
# both drivers, the bags in all three containers. 50 x 10.7 s = 535 s at 30 Hz is Table II's
# 15.98K frames. The event thresholds were set by measuring (`benchmarks/bench_seed_rates.py`,
# 2-s excerpts of every fifth row, projected to the sheet): bench_scale.py's EVK4 0.5 / DAVIS
# 0.27, which give the rig's real rates on its corridor, gave 0.82x / 0.73x Table II's events;
# 0.46 / 0.24 gave 0.98x / 0.90x; the DAVIS then lowered to 0.227 (BENCHMARKS.md, "Release
# build", has what that gives).
version: "0.1.0-seed"
sequences: sequences.tsv  # benchmarks/sheets/seed_scale.tsv
calibration: calibration/rig.yaml
work_dir: work
release_dir: release
cameras: [davis, evk4]
synth:
  duration_s: 10.7
  trajectory: {mode: teleop}
  scale: {d435i_color: 1.0, d435i_depth: 1.0, evk4: 1.0}
  events:
    camera_thresholds: {evk4: 0.46, davis: 0.227}
  lighting_presets:
    bright: {background_rate_hz: 0.2}
