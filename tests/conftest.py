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


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """The files that hold slow tests go first. `make test` hands a whole file to a worker
    (`--dist loadfile`) in collection order, so a slow file collected last (tests/workflow)
    ran on one worker while the other sat idle: the run's last two minutes."""
    slow_files = {item.path for item in items if item.get_closest_marker("slow")}
    items.sort(key=lambda item: item.path not in slow_files)  # stable: order kept within each
