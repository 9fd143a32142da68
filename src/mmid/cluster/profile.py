"""What the SLURM profile (``profiles/slurm/config.yaml``) says of how jobs are made: its job
groups. The profile owns them; the accounting reads them back to name the rules a group job ran.
"""

from __future__ import annotations

from pathlib import Path

import yaml

from mmid.errors import ConfigError


def profile_groups(profile: Path) -> dict[str, tuple[str, ...]]:
    """Each job group of the profile (its directory) and its rules, in the profile's order
    (``RULE=GROUP`` entries)."""
    path = Path(profile) / "config.yaml"
    try:
        doc = yaml.safe_load(path.read_text()) or {}
    except (OSError, yaml.YAMLError) as exc:
        raise ConfigError(f"{path}: cannot read the SLURM profile: {exc}") from exc
    groups: dict[str, list[str]] = {}
    for entry in doc.get("groups") or []:
        rule, sep, group = str(entry).partition("=")
        if not sep or not rule or not group:
            raise ConfigError(f"{path}: groups entry {entry!r} is not RULE=GROUP")
        groups.setdefault(group, []).append(rule)
    return {g: tuple(rules) for g, rules in groups.items()}
