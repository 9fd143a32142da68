"""Configuration and sequence sheet: loaded, validated against JSON Schema, defaults filled in.

The schemas ship inside the package (``mmid/schemas/``, read with ``importlib.resources``, so
an installed mmid validates outside a checkout): ``config.schema.yaml`` for the top level and
one ``config/<section>.schema.yaml`` per stage, merged here so that each stage owns its
section; ``sequences.schema.yaml`` for the sheet. The workflow validates through this module,
against the same files.
"""

from __future__ import annotations

import copy
import csv
from dataclasses import dataclass
from importlib import resources
from importlib.resources.abc import Traversable
from pathlib import Path
from typing import Any

import jsonschema
import yaml

from mmid.errors import ConfigError
from mmid.formats.files import json_sha256

SCHEMA_DIR: Traversable = resources.files("mmid") / "schemas"

_INT_COLUMNS = ("seed", "davis_offset_us", "evk4_offset_us")


def _load_yaml(path: Path | Traversable) -> Any:
    try:
        return yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise ConfigError(f"{path}: cannot read: {exc}") from exc


def section_schema(section: str, schema_dir: Path | Traversable = SCHEMA_DIR) -> dict:
    """The schema of one config section (``ingest``, ``baseline``, ...) as the file has it."""
    return _load_yaml(schema_dir / "config" / f"{section}.schema.yaml")


def config_schema(schema_dir: Path | Traversable = SCHEMA_DIR) -> dict:
    """The full config schema: the top level plus every stage's section schema."""
    schema = _load_yaml(schema_dir / "config.schema.yaml")
    sections = [p for p in (schema_dir / "config").iterdir() if p.name.endswith(".schema.yaml")]
    for section in sorted(sections, key=lambda p: p.name):
        name = section.name.removesuffix(".schema.yaml")
        sub = _load_yaml(section)
        # A nested $schema makes jsonschema validate the section with a plain validator of that
        # dialect, which would skip the default filling.
        sub.pop("$schema", None)
        sub.setdefault("type", "object")
        sub.setdefault("default", {})
        schema["properties"][name] = sub
    return schema


def _with_defaults(validator_class: type) -> type:
    """A validator that fills in ``default`` values (objects default to ``{}`` then recurse)."""
    validate_properties = validator_class.VALIDATORS["properties"]

    def set_defaults(validator, properties, instance, schema):  # noqa: ANN001, ANN202
        if isinstance(instance, dict):
            for prop, sub in properties.items():
                if prop in instance:
                    continue
                if "default" in sub:
                    instance[prop] = copy.deepcopy(sub["default"])
                elif sub.get("type") == "object" and "properties" in sub:
                    instance[prop] = {}
        yield from validate_properties(validator, properties, instance, schema)

    return jsonschema.validators.extend(validator_class, {"properties": set_defaults})


_Validator = _with_defaults(jsonschema.Draft202012Validator)


def _where(error: jsonschema.ValidationError) -> str:
    path = ".".join(str(p) for p in error.absolute_path)
    return path or "(top level)"


def validate(instance: dict, schema: dict, what: str) -> dict:
    """Validate ``instance`` (a copy is returned with defaults filled in)."""
    data = copy.deepcopy(instance)
    validator = _Validator(schema)
    # Two passes: the first fills defaults, so the second sees nested defaults as well.
    for _ in range(2):
        errors = sorted(validator.iter_errors(data), key=lambda e: list(e.absolute_path))
    if errors:
        lines = [f"{what}: key {_where(e)}: {e.message}" for e in errors[:10]]
        raise ConfigError("\n".join(lines))
    return data


def load_config(config: dict | str | Path | None = None,
                schema_dir: Path | Traversable = SCHEMA_DIR) -> dict:
    """Validate a config (a dict, or a YAML path; None = all defaults) and fill in defaults."""
    what = "config"
    if config is None:
        raw: dict = {}
    elif isinstance(config, dict):
        raw = config
    else:
        what = str(config)
        raw = _load_yaml(Path(config)) or {}
        if not isinstance(raw, dict):
            raise ConfigError(f"{config}: the config must be a mapping")
    return validate(raw, config_schema(schema_dir), what)


def config_hash(config: dict) -> str:
    """SHA256 of the canonical JSON form of a (validated) config."""
    return json_sha256(config)


@dataclass(frozen=True)
class ResolvedConfig:
    """A config validated with its defaults filled in, and its hash, computed once."""

    values: dict
    hash: str


def resolve_config(config: dict | str | Path | None = None) -> ResolvedConfig:
    """:func:`load_config`, then the hash the release's manifest records."""
    values = load_config(config)
    return ResolvedConfig(values, config_hash(values))


def is_synthetic(row: dict) -> bool:
    return str(row.get("source", "")).startswith("synth:")


def synth_format(row: dict) -> str:
    return str(row["source"]).split(":", 1)[1]


def source_files(row: dict) -> list[str]:
    """A raw row's recording: its one path, or the files of a split recording listed
    separated by ';' (in the order given; ingest reads them in time order)."""
    return [p.strip() for p in str(row["source"]).split(";") if p.strip()]


def load_sequences(path: str | Path, root: str | Path | None = None,
                   schema_dir: Path | Traversable = SCHEMA_DIR) -> dict[str, dict]:
    """Read and validate the sequence sheet; returns id -> row (ordered as in the sheet).

    Errors name the sheet, the line and the recording id: duplicate ids, unknown columns or
    values, synthetic rows without a seed, raw bags that do not exist.
    """
    path = Path(path)
    root = Path(root) if root is not None else path.parent
    schema = _load_yaml(schema_dir / "sequences.schema.yaml")
    try:
        text = path.read_text()
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read the sequence sheet: {exc}") from exc
    lines = [(n, line) for n, line in enumerate(text.splitlines(), start=1)
             if line.strip() and not line.lstrip().startswith("#")]
    if not lines:
        raise ConfigError(f"{path}: the sequence sheet is empty")
    header_no, header_line = lines[0]
    reader = csv.reader([line for _, line in lines], delimiter="\t")
    header = [h.strip() for h in next(reader)]
    known = set(schema["properties"])
    unknown = [h for h in header if h not in known]
    if unknown:
        raise ConfigError(f"{path}:{header_no}: unknown column(s) {', '.join(unknown)}; "
                          f"known columns: {', '.join(sorted(known))}")
    rows: dict[str, dict] = {}
    for (line_no, _), cells in zip(lines[1:], reader, strict=True):
        where = f"{path}:{line_no}"
        if len(cells) > len(header):
            raise ConfigError(f"{where}: {len(cells)} cells but {len(header)} columns")
        row: dict[str, Any] = {}
        for key, cell in zip(header, cells, strict=False):
            cell = cell.strip()
            if cell == "":
                continue
            if key in _INT_COLUMNS:
                try:
                    row[key] = int(cell)
                except ValueError:
                    raise ConfigError(f"{where}: column {key} must be an integer, got {cell!r}") \
                        from None
            else:
                row[key] = cell
        rid = row.get("id", "?")
        row = validate(row, schema, f"{where} (recording {rid})")
        if rid in rows:
            raise ConfigError(f"{where}: duplicate recording id {rid!r}")
        if is_synthetic(row):
            if "seed" not in row:
                raise ConfigError(f"{where} (recording {rid}): a synthetic row needs a seed")
        else:
            if "recorder" in row:
                raise ConfigError(f"{where} (recording {rid}): recorder is for synthetic rows "
                                  "only (how mmid.synth records them)")
            for bag in source_files(row):
                if not (root / bag).exists():
                    raise ConfigError(f"{where} (recording {rid}): raw recording {root / bag} "
                                      "does not exist")
        rows[rid] = row
    return rows
