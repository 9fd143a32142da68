# The release's settings. Validated at start-up against src/mmid/schemas/ (unknown keys are
# errors); every setting left out takes the default its schema gives (`mmid config --show`
# prints the whole resolved configuration).
version: "0.1.0"
sequences: sequences.tsv
calibration: calibration/rig.yaml
work_dir: work
release_dir: release
cameras: [davis, evk4]
