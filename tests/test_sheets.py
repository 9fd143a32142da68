"""The bench sheets in benchmarks/sheets/: each loads with its config, and every row is a
synthetic recording the synth accepts."""

from pathlib import Path

import pytest

from mmid.config import load_config, load_sequences
from mmid.synth.spec import resolve_spec, row_spec

SHEETS = Path(__file__).resolve().parents[1] / "benchmarks" / "sheets"


@pytest.mark.parametrize("name", sorted(p.stem for p in SHEETS.glob("*.tsv")))
def test_a_bench_sheet_loads_with_its_config(name):
    config = load_config(SHEETS / f"{name}.yaml")
    rows = load_sequences(SHEETS / f"{name}.tsv")
    for rec, row in rows.items():
        # the synth's own checks: known keys and values, lamp switches within the recording
        resolve_spec(row_spec(config["synth"], row, rec))


def test_the_seed_scale_sheet_is_the_papers_size_and_mix():
    config = load_config(SHEETS / "seed_scale.yaml")
    rows = load_sequences(SHEETS / "seed_scale.tsv")
    assert len(rows) == 50  # Table II: 50 rosbag sequences
    frames = len(rows) * config["synth"]["duration_s"] * 30
    assert 15_980 <= frames < 16_200  # 15.98K frames a camera at 30 Hz
    assert config["synth"]["scale"] == {"d435i_color": 1.0, "d435i_depth": 1.0, "evk4": 1.0,
                                        "davis": 1.0}
    envs = [r["environment"] for r in rows.values()]
    assert {e: envs.count(e) for e in set(envs)} == {"corridor": 17, "classroom": 17,
                                                     "office": 16}
    assert {r["lighting"] for r in rows.values()} == {"bright", "dim"}
    assert {r.get("activity") for r in rows.values()} == {"people", "static"}
    assert all("color=jpeg" in r["recorder"] for r in rows.values())
