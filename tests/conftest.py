"""Fixtures several test folders share."""

from __future__ import annotations

# The tests run at the CPU level every stage runs at (mmid.cpu_level), so what they see is
# what the stages make: held before anything imports numpy.
from mmid.cpu_level import pin_environment

pin_environment()

from pathlib import Path  # noqa: E402

import pytest  # noqa: E402
from helpers.export_intermediates import make_intermediates  # noqa: E402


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
