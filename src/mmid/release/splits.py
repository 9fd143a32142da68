"""Splits by recording: the sheet's pin, else a hash of the id against its stratum's fractions."""

from __future__ import annotations

import hashlib

from mmid.errors import ReleaseConfigError
from mmid.formats.release_layout import SPLITS, split_list
from mmid.release.options import release_options


def unit_hash(seed: str, rec_id: str) -> float:
    """The recording id mapped to [0, 1): independent of every other recording."""
    h = hashlib.sha256(f"{seed}\0{rec_id}".encode()).digest()
    return int.from_bytes(h[:8], "big") / 2.0**64


def assign_splits(rows: dict[str, dict], options: dict) -> dict[str, str]:
    """Split per recording: the sheet's pin, else its hash against its stratum's fractions.

    Each recording's split depends only on its own id, its environment and the configured
    fractions, so adding recordings never moves an existing one.
    """
    opts = release_options(options)
    out: dict[str, str] = {}
    for rec in sorted(rows):
        row = rows[rec]
        pin = row.get("split")
        if pin not in (None, ""):
            if pin not in SPLITS:
                raise ReleaseConfigError(f"sequences row {rec!r}: split {pin!r} is not one of "
                                         f"{', '.join(SPLITS)}")
            out[rec] = pin
            continue
        env = row.get("environment") or ""
        fr = {**opts["fractions"], **opts["fractions_by_environment"].get(env, {})}
        total = sum(float(fr.get(s, 0.0)) for s in SPLITS)
        if total <= 0:
            raise ReleaseConfigError(f"release.fractions for environment {env!r} sum to "
                                     f"{total}")
        u = unit_hash(f"{opts['split_seed']}\0{env}", rec) * total
        acc = 0.0
        out[rec] = SPLITS[-1]
        for s in SPLITS:
            acc += float(fr.get(s, 0.0))
            if u < acc:
                out[rec] = s
                break
    return out


def split_texts(splits: dict[str, str]) -> dict[str, str]:
    """``splits/{split}.txt`` of every split: its recording ids, sorted, one per line."""
    return {split_list(s): "".join(f"{r}\n" for r in sorted(splits) if splits[r] == s)
            for s in SPLITS}
