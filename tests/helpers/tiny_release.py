"""The tiny release the end-to-end tests build: three short recordings, one a container, at
small scales, and a one-epoch baseline (tests/workflow builds it locally; tests/cluster builds
two of its rows locally and through SLURM)."""

from __future__ import annotations


def tiny_config(calibration: str = "calibration/rig.yaml") -> str:
    """config.yaml of the tiny release; ``calibration``: the rig file as the build sees it."""
    return f"""
version: "0.0.1-tiny"
sequences: sequences.tsv
calibration: {calibration}
cameras: [davis, evk4]
synth:
  duration_s: 3.0
  render_rate_hz: 300
  scale: {{d435i_color: 0.1, d435i_depth: 0.125, davis: 0.5, evk4: 0.125}}
baseline:
  epochs: 1
  batch_size: 2
  ngf: 4
  ndf: 4
  n_blocks: 1
  width: 32
  height: 24
"""


HEADER = ("id\tsource\tenvironment\tlighting\tseed\tsplit\tevk4_driver\trig_session"
          "\trecorder\n")
# All bright: in dim light a 3-s recording at these scales is below what the EVK4 sync is
# built for (a 160x90 EVK4, a quarter of the demo's): of the classroom's seeds 14-20 its gate
# refuses 2 and 3 of the 5 it accepts are off by 0.8-1.9 ms (14 passed until the background
# activity came to be drawn step by step, 1483306), while bright seeds 14-16 are within
# 0.66 ms. The demo's dim rows (320x180, 5 s) and the 10.7-s ones are measured against the
# truth in BENCHMARKS.md.
# The office and the classroom are one rig session: one calibration, one drift per clock.
# The classroom's D435i goes through image_transport (JPEG colour, compressedDepth PNG), so its
# frames are kept as recorded and decoded where calibration and reprojection read them.
ROWS = (
    "t_corridor\tsynth:ros1\tcorridor\tbright\t11\ttrain\tprophesee\t\t\n",
    "t_office\tsynth:mcap\toffice\tbright\t13\ttest\tmetavision_evt3\ttiny_rig\t\n",
    "t_classroom\tsynth:db3\tclassroom\tbright\t14\tval\tmetavision_evt3\ttiny_rig"
    "\tcolor=jpeg;depth=png\n",
)


def tiny_sheet(rows: int = len(ROWS)) -> str:
    """sequences.tsv of the tiny release: its first ``rows`` recordings."""
    return HEADER + "".join(ROWS[:rows])
