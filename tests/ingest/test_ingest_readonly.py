"""Raw recordings are only read: after an ingest (or an inspect, or a refused ingest) every
file of the recording has its bytes and modification time, and its directory the same entries
and modification time (no journal, index or lock written beside it). The test runs as whoever
runs the suite, root included, so file modes prove nothing: the recording itself is compared.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from helpers.ingest_bags import REAL, rig_bag

from mmid.errors import BagError
from mmid.ingest import inspect_bag, run_ingest
from mmid.synth.bags import Container


def state(path: Path) -> dict:
    """Bytes and mtime of every file, entries and mtime of every directory, under ``path``."""
    paths = [path] if path.is_file() else [path, *sorted(path.rglob("*"))]
    out = {}
    for p in paths:
        st = os.stat(p)
        if p.is_dir():
            out[str(p)] = ("dir", st.st_mtime_ns, sorted(os.listdir(p)))
        else:
            out[str(p)] = ("file", st.st_mtime_ns, st.st_size, p.read_bytes())
    if path.is_file():  # a single file's directory must gain nothing either
        parent = path.parent
        out[str(parent)] = ("dir", os.stat(parent).st_mtime_ns, sorted(os.listdir(parent)))
    return out


VARIANTS = {
    "ros1": ("ros1", Container()),
    "ros1_bz2_unindexed": ("ros1", Container(chunks="bz2", indexed=False)),
    "ros1_split": ("ros1", Container(split_ns=70_000_000)),
    "db3": ("db3", Container()),
    "db3_split_no_metadata": ("db3", Container(split_ns=70_000_000, metadata="missing")),
    "mcap": ("mcap", Container()),
    "mcap_lz4_no_summary": ("mcap", Container(chunks="lz4", indexed=False)),
}


@pytest.mark.parametrize("variant", list(VARIANTS))
def test_ingest_and_inspect_leave_the_recording_as_it_was(tmp_path, variant):
    fmt, container = VARIANTS[variant]
    rec_dir = tmp_path / "raw"
    rec_dir.mkdir()
    single_ros1 = fmt == "ros1" and not container.split_ns
    bag = rec_dir / ("r.bag" if single_ros1 else "r")
    rig_bag(bag, fmt, container=container)
    # an mtime in the past, so a write within the test's second would still show
    for p in [bag, *bag.rglob("*")] if bag.is_dir() else [bag]:
        os.utime(p, ns=(1_000_000_000_000_000_000, 1_000_000_000_000_000_000))
    os.utime(rec_dir, ns=(1_000_000_000_000_000_000, 1_000_000_000_000_000_000))
    before = state(rec_dir)
    inspect_bag(bag)
    run_ingest(bag, tmp_path / "out", {})
    # a refused ingest (a required stream missing) reads it too
    with pytest.raises(BagError, match="required stream 'nope' missing"):
        run_ingest(bag, tmp_path / "refused", {"required_streams": ["nope"]})
    assert not (tmp_path / "refused").exists()
    assert state(rec_dir) == before


@pytest.mark.skipif(not REAL.is_dir(), reason="real recordings not present")
def test_real_recordings_are_left_as_they_were(tmp_path):
    before = state(REAL)
    for k, bag in enumerate(sorted(p for p in REAL.iterdir() if p.is_dir())):
        src = bag if (bag / "metadata.yaml").exists() else next(bag.glob("*.bag"))
        inspect_bag(src)
        run_ingest(src, tmp_path / f"out{k}", {})
    assert state(REAL) == before
