"""Config and sequence-sheet validation: defaults filled in, errors that name the key or row."""

from pathlib import Path

import pytest

from mmid.config import SCHEMA_DIR, config_hash, load_config, load_sequences
from mmid.errors import ConfigError

HEADER = "id\tsource\tenvironment\tlighting\tseed\tnotes\n"

ROOT = Path(__file__).resolve().parents[1]


def test_defaults_are_filled_in():
    cfg = load_config({})
    assert cfg["version"] == "0.1.0"
    assert cfg["cameras"] == ["davis", "evk4"]
    # every stage section exists after validation, even when the file leaves it out
    for section in Path(SCHEMA_DIR, "config").glob("*.schema.yaml"):
        assert section.name.removesuffix(".schema.yaml") in cfg


def test_shipped_config_is_valid():
    cfg = load_config(ROOT / "config.yaml")
    assert cfg["sequences"] == "sequences.tsv"


def test_unknown_key_is_named():
    with pytest.raises(ConfigError, match="bogus"):
        load_config({"bogus": 1})


def test_wrong_value_names_the_key():
    with pytest.raises(ConfigError, match="cameras"):
        load_config({"cameras": ["kinect"]})


def test_config_hash_is_stable_and_sensitive():
    a = load_config({})
    assert config_hash(a) == config_hash(load_config({}))
    assert config_hash(a) != config_hash(load_config({"version": "9.9"}))


def _sheet(tmp_path: Path, body: str) -> Path:
    p = tmp_path / "sequences.tsv"
    p.write_text(HEADER + body)
    return p


def test_shipped_sheet_is_valid():
    rows = load_sequences(ROOT / "sequences.tsv")
    assert len(rows) >= 3
    assert {r["environment"] for r in rows.values()} == {"corridor", "classroom", "office"}


def test_sheet_parses_types(tmp_path):
    rows = load_sequences(_sheet(tmp_path, "a\tsynth:ros1\tcorridor\tbright\t7\thello\n"))
    assert rows["a"]["seed"] == 7
    assert rows["a"]["notes"] == "hello"


def test_duplicate_id_names_the_row(tmp_path):
    body = "a\tsynth:ros1\tcorridor\tbright\t1\t\na\tsynth:ros1\toffice\tdim\t2\t\n"
    with pytest.raises(ConfigError, match=r"sequences.tsv:3.*duplicate.*'a'"):
        load_sequences(_sheet(tmp_path, body))


def test_missing_bag_names_the_row(tmp_path):
    with pytest.raises(ConfigError, match=r"sequences.tsv:2 \(recording b\).*does not exist"):
        load_sequences(_sheet(tmp_path, "b\traw/nothing.bag\tcorridor\tbright\t\t\n"))


def test_unknown_value_names_the_row_and_key(tmp_path):
    with pytest.raises(ConfigError, match=r"sequences.tsv:2 \(recording c\).*environment"):
        load_sequences(_sheet(tmp_path, "c\tsynth:ros1\tkitchen\tbright\t1\t\n"))


def test_unknown_column(tmp_path):
    p = tmp_path / "sequences.tsv"
    p.write_text("id\tsource\tenvironment\tlighting\tcolour\n")
    with pytest.raises(ConfigError, match="unknown column.*colour"):
        load_sequences(p)


def test_synthetic_row_needs_seed(tmp_path):
    with pytest.raises(ConfigError, match="needs a seed"):
        load_sequences(_sheet(tmp_path, "d\tsynth:mcap\toffice\tbright\t\t\n"))


def test_bad_integer_names_the_column(tmp_path):
    with pytest.raises(ConfigError, match="seed must be an integer"):
        load_sequences(_sheet(tmp_path, "e\tsynth:db3\toffice\tbright\tx\t\n"))


def test_section_schema_with_dialect_line_still_gets_defaults(tmp_path):
    import shutil

    schemas = tmp_path / "schemas"
    shutil.copytree(Path(SCHEMA_DIR), schemas)
    (schemas / "config/zz.schema.yaml").write_text(
        '$schema: "https://json-schema.org/draft/2020-12/schema"\n'
        "type: object\nadditionalProperties: false\n"
        "properties:\n  k: {type: integer, default: 3}\n")
    assert load_config({}, schema_dir=schemas)["zz"] == {"k": 3}
