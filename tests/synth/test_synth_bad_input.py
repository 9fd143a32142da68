"""Bad synthetic rows: each refused with a typed error naming the sequence-sheet row."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import yaml

from mmid.config import load_sequences
from mmid.errors import ConfigError
from mmid.rig import load_rig
from mmid.synth import make_arrays
from mmid.synth.scene import FLOOR_Y, make_scene
from mmid.synth.spec import ACTIVITIES, DEFAULTS, ENVIRONMENTS, LIGHTINGS, resolve_spec
from mmid.synth.trajectory import BODY_RADIUS_M, check_path, make_trajectory

ROOT = Path(__file__).resolve().parents[2]
SHEET_HEADER = "id\tsource\tenvironment\tlighting\tseed\tactivity\n"


def test_the_sheet_schema_allows_what_the_synth_knows():
    props = yaml.safe_load((ROOT / "src/mmid/schemas/sequences.schema.yaml").read_text())[
        "properties"]
    assert tuple(props["activity"]["enum"]) == ACTIVITIES
    assert tuple(props["environment"]["enum"]) == ENVIRONMENTS
    assert tuple(props["lighting"]["enum"]) == LIGHTINGS


@pytest.mark.parametrize("bad, key", [({"environment": "garden"}, "environment"),
                                      ({"lighting": "dark"}, "lighting"),
                                      ({"activity": "dancing"}, "activity"),
                                      ({"duration_s": -2.0}, "duration_s"),
                                      ({"clocks": {"session_clock": "daily"}},
                                       "session_clock")])
def test_a_bad_row_value_names_the_row(bad, key):
    with pytest.raises(ConfigError, match=key) as err:
        resolve_spec({"id": "row_x", "seed": 1, **bad})
    assert "'row_x'" in str(err.value)


def test_a_synthetic_row_asks_for_people_by_its_activity():
    assert resolve_spec({"id": "row_p", "seed": 1, "activity": "people"})["people"]["count"] == 2
    with pytest.raises(ConfigError, match="people.count") as err:
        resolve_spec({"id": "row_p", "seed": 1, "activity": "people", "people": {"count": 0}})
    assert "'row_p'" in str(err.value)
    # without the column a synthetic row is static
    assert resolve_spec({"id": "row_s", "seed": 1})["activity"] == "static"


def test_the_sheet_takes_activity_and_refuses_unknown_values(tmp_path):
    (tmp_path / "walk.bag").write_bytes(b"")
    sheet = tmp_path / "sequences.tsv"
    sheet.write_text(SHEET_HEADER + "s1\tsynth:ros1\toffice\tbright\t1\t\n"
                     "r1\twalk.bag\tcorridor\tdim\t\tpeople\n")
    rows = load_sequences(sheet)
    assert "activity" not in rows["s1"] and rows["r1"]["activity"] == "people"
    sheet.write_text(SHEET_HEADER + "s2\tsynth:ros1\toffice\tbright\t1\tcrowd\n")
    with pytest.raises(ConfigError, match="s2"):
        load_sequences(sheet)


def _walk(environment: str, duration_s: float, seed: int = 0):
    traj = make_trajectory(np.random.default_rng(seed), environment, duration_s,
                           DEFAULTS["trajectory"])
    scene = make_scene(np.random.default_rng(seed), environment, 1.0, 0.7)
    return traj, scene


def test_a_walk_past_the_far_wall_names_the_row():
    traj, scene = _walk("office", 20.0)
    with pytest.raises(ConfigError, match="leaves the room") as err:
        check_path(traj, scene, 20.0, "row_far")
    assert "row_far" in str(err.value)
    # the same 20 s walk fits the 25 m corridor, and 5 s fit the office
    check_path(*_walk("corridor", 20.0), 20.0, "row_far")
    check_path(*_walk("office", 5.0), 5.0, "row_far")


def test_a_walk_through_a_side_wall_is_refused():
    traj, scene = _walk("corridor", 3.0)
    off = dataclasses.replace(traj, start=np.array([scene.room[1] - 0.1, 0.0, 0.5]))
    with pytest.raises(ConfigError, match="leaves the room"):
        check_path(off, scene, 3.0, "row_side")


def test_a_walk_through_furniture_names_the_row():
    traj, scene = _walk("office", 5.0, seed=1)
    check_path(traj, scene, 5.0, "row_desk")
    # a box standing on the floor away from the walls, and the walk started 1 m before it
    # (the one nearest the room's middle, so the walk meets the box before any wall)
    mid = (scene.room[0] + scene.room[1]) / 2
    box = min((b for b in scene.boxes if b[3] == FLOOR_Y),
              key=lambda b: abs((b[0] + b[1]) / 2 - mid))
    start = np.array([(box[0] + box[1]) / 2, 0.0, box[4] - BODY_RADIUS_M - 0.5])
    into = dataclasses.replace(traj, start=start)
    with pytest.raises(ConfigError, match="passes through furniture") as err:
        check_path(into, scene, 5.0, "row_desk")
    assert "row_desk" in str(err.value)


def test_synthesis_refuses_a_walk_out_of_the_room_naming_the_row(tmp_path):
    rig = load_rig(ROOT / "calibration/rig.yaml")
    with pytest.raises(ConfigError, match="leaves the room") as err:
        make_arrays({"id": "syn_far", "seed": 3, "environment": "office", "duration_s": 30.0},
                    rig)
    assert "'syn_far'" in str(err.value)
