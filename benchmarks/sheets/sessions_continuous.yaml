# A bench sheet: two rig sessions of four 10.7-s teleoperated recordings, drivers running through
# each session (one clock per sensor). Build in a checkout with this file as config.yaml and
# sessions_continuous.tsv as sequences.tsv, then `snakemake --cores 2 work/{rec}/sync.json ...`
# and `benchmarks/bench_sync.py --demo . --built` (benchmarks/history/sync.md).
version: "0.1.0-bench"
sequences: sequences.tsv  # benchmarks/sheets/sessions_continuous.tsv
calibration: calibration/rig.yaml
work_dir: work
release_dir: release
cameras: [davis, evk4]
synth:
  duration_s: 10.7
  trajectory: {mode: teleop}
  clocks: {session_clock: continuous}
