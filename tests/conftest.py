"""Fixtures several test folders share."""

from __future__ import annotations

from pathlib import Path

import pytest
from helpers.export_intermediates import make_intermediates


@pytest.fixture(scope="session")
def small_release(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A two-recording release built from known intermediates, under ``ROOT/release``, with
    the intermediates under ``ROOT/work``; returns ``ROOT``. Read it, never change it."""
    from mmid.export import export_recording
    from mmid.release import build_release

    root = tmp_path_factory.mktemp("small_release")
    rows = {}
    for i, rec in enumerate(("ra", "rb")):
        kw = make_intermediates(root, rec, seed=10 + i)
        kw["out_dir"] = root / "release" / "recordings" / rec
        export_recording(**kw)
        rows[rec] = dict(kw["row"], split="train" if rec == "ra" else "test")
    build_release("1", rows, root / "release" / "recordings", root / "release", {}, {})
    return root
