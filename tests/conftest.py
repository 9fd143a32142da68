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



def _slow_minutes(item: pytest.Item) -> float:
    """About how long the test's file takes, from its ``slow`` marker's ``minutes`` (1 if the
    marker names none; 0 for a file with no slow test)."""
    return max((float(m.kwargs.get("minutes", 1.0)) for m in item.iter_markers("slow")),
               default=0.0)


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """The files that hold slow tests go first, the longest first. `make test` hands a whole
    file to a worker (`--dist loadfile`, with `--no-loadscope-reorder` so that xdist keeps this
    order rather than putting the files with the most tests first) and the next file to
    whichever worker runs low: the long files overlap, and the run ends on short ones instead
    of one worker building a release while the other sits idle."""
    minutes: dict = {}
    for item in items:
        minutes[item.path] = max(minutes.get(item.path, 0.0), _slow_minutes(item))
    items.sort(key=lambda item: -minutes[item.path])  # stable: each file's order kept
