"""Every container a recorder writes reads as its plain twin: ROS 1 chunks and no index,
rosbag2 metadata versions and inference, mcap chunking and summary, split recordings."""

from __future__ import annotations

import shutil

import numpy as np
import pyarrow.parquet as pq
import pytest
from helpers.ingest_bags import rig_bag, rig_messages, write_bag

from mmid.errors import BagError
from mmid.ingest import inspect_bag, run_ingest
from mmid.synth.bags import Container

SPLIT_NS = 70_000_000  # 70 ms files: three of the 0.2 s rig recording


def outputs(out):
    """Every file ingest wrote but the report (which names the container)."""
    return {p.relative_to(out).as_posix(): p.read_bytes() for p in sorted(out.rglob("*"))
            if p.is_file() and p.name != "report.json"}


def snapshot(path):
    """A recording's files and bytes, to show it was only read."""
    files = [path] if path.is_file() else sorted(p for p in path.rglob("*") if p.is_file())
    return {str(p): p.read_bytes() for p in files}


@pytest.fixture(scope="module")
def twins(tmp_path_factory):
    """The plain recording of each format and its ingest."""
    root = tmp_path_factory.mktemp("twins")
    out = {}
    for fmt in ("ros1", "mcap", "db3"):
        bag, _ = rig_bag(root / ("rig.bag" if fmt == "ros1" else f"rig_{fmt}"), fmt)
        run_ingest(bag, root / f"out_{fmt}", {})
        out[fmt] = outputs(root / f"out_{fmt}")
    return out


def ingest_variant(tmp_path, twins, fmt, container, name="v"):
    path = tmp_path / (f"{name}.bag" if fmt == "ros1" and not container.split_ns else name)
    rig_bag(path, fmt, container=container)
    before = snapshot(path)
    report = run_ingest(path, tmp_path / "out", {})
    assert outputs(tmp_path / "out") == twins[fmt]
    assert snapshot(path) == before  # opened read-only, nothing written beside it
    return path, report


@pytest.mark.parametrize("chunks", ["none", "bz2", "lz4"])
def test_ros1_bag_without_index_is_indexed_in_memory(tmp_path, twins, chunks):
    path, report = ingest_variant(tmp_path, twins, "ros1", Container(chunks=chunks,
                                                                     indexed=False))
    (note,) = report["container"]["notes"]
    assert note["kind"] == "ros1_indexed_in_memory" and "stopped" not in note
    assert note["messages"] == sum(t["messages"] for t in report["topics"].values())
    with pytest.raises(BagError, match=r"v\.bag: the bag has no index .*rosbag reindex"):
        run_ingest(path, tmp_path / "out2", {"policies": {"unindexed": "error"}})


@pytest.mark.parametrize("chunks", ["none", "bz2", "lz4"])
def test_ros1_chunk_compression(tmp_path, twins, chunks):
    _, report = ingest_variant(tmp_path, twins, "ros1", Container(chunks=chunks))
    assert report["container"]["notes"] == []


@pytest.mark.parametrize("fmt", ["ros1", "mcap", "db3"])
def test_split_recording_reads_as_one_from_its_directory_or_a_list(tmp_path, twins, fmt):
    path, report = ingest_variant(tmp_path, twins, fmt, Container(split_ns=SPLIT_NS))
    splits = report["container"]["splits"]
    assert len(splits) == 3 and splits[0]["gap_ns"] is None
    assert all(s["gap_ns"] > 0 for s in splits[1:])  # files follow each other
    assert sum(s["messages"] for s in splits) == sum(
        t["messages"] for t in report["topics"].values())
    files = [s["file"] for s in splits]
    if fmt == "ros1":
        assert [f.rsplit("/", 1)[1] for f in files] == ["v_0.bag", "v_1.bag", "v_2.bag"]
    # the same files listed (as a sequence sheet row lists them), in any order
    run_ingest(list(reversed(files)), tmp_path / "listed", {})
    assert outputs(tmp_path / "listed") == twins[fmt]


def test_overlapping_files_are_merged_in_record_time_and_the_overlap_reported(tmp_path, twins):
    msgs, _ = rig_messages("ros1")
    d = tmp_path / "rec"
    d.mkdir()
    # two files whose spans overlap (a recorder restarted while the first still wrote)
    half = len(msgs) // 2
    write_bag(d / "a_0.bag", "ros1", msgs[:half:2] + msgs[half:][::2])
    write_bag(d / "a_1.bag", "ros1", msgs[1:half:2] + msgs[half + 1:][::2])
    report = run_ingest(d, tmp_path / "out", {})
    assert outputs(tmp_path / "out") == twins["ros1"]
    assert report["container"]["splits"][1]["gap_ns"] < 0
    text = inspect_bag(d)["container"]["splits"][1]
    assert text["gap_ns"] < 0


@pytest.mark.parametrize("version", [1, 2, 3, 4, 5, 6, 7, 8, 9])
def test_rosbag2_metadata_of_every_version(tmp_path, twins, version):
    _, report = ingest_variant(tmp_path, twins, "db3", Container(metadata_version=version))
    assert report["container"]["metadata_version"] == version
    assert report["container"]["notes"] == []


@pytest.mark.parametrize("fmt", ["mcap", "db3"])
def test_empty_storage_identifier_and_missing_metadata_are_inferred(tmp_path, twins, fmt):
    _, report = ingest_variant(tmp_path, twins, fmt, Container(metadata="empty_storage_id"))
    (note,) = report["container"]["notes"]
    assert note["kind"] == "storage_inferred" and note["declared"] == ""
    assert note["storage"] == ("mcap" if fmt == "mcap" else "sqlite3")
    shutil.rmtree(tmp_path / "out")
    _, report = ingest_variant(tmp_path, twins, fmt, Container(metadata="missing"), name="m")
    assert [n["kind"] for n in report["container"]["notes"]][0] == "metadata_inferred"


@pytest.mark.parametrize("container", [
    Container(chunks="zstd"), Container(chunks="lz4"), Container(chunks="none"),
    Container(chunked=False), Container(indexed=False), Container(chunked=False, indexed=False),
    Container(schemas="ros2idl"), Container(schemas="none")],
    ids=["zstd", "lz4", "uncompressed", "unchunked", "no_summary", "unchunked_no_summary",
         "ros2idl", "no_schemas"])
def test_mcap_variants(tmp_path, twins, container):
    _, report = ingest_variant(tmp_path, twins, "mcap", container)
    kinds = [n["kind"] for n in report["container"]["notes"]]
    assert kinds == ([] if container.indexed and container.chunked else ["mcap_read_linearly"])
    defs = {r["definition"] for r in report["topics"].values()}
    assert defs == {"known"}  # the rig's types are the project's own, carried or not


def test_ros2idl_schemas_in_sqlite3(tmp_path, twins):
    ingest_variant(tmp_path, twins, "db3", Container(schemas="ros2idl"))


def test_mcap_cut_short_reads_up_to_the_cut(tmp_path):
    bag, _ = rig_bag(tmp_path / "r", "mcap", container=Container(chunked=False))
    f = next(bag.glob("*.mcap"))
    data = f.read_bytes()
    f.write_bytes(data[: len(data) * 2 // 3])  # killed: no summary, no footer
    report = run_ingest(bag, tmp_path / "out", {})
    (note,) = report["container"]["notes"]
    assert note["kind"] == "mcap_read_linearly" and "EndOfFile" in note["stopped"]
    read = sum(t["read"] for t in report["topics"].values())
    assert 0 < read == note["messages"] < len(rig_messages("mcap")[0])
    t = pq.read_table(tmp_path / "out" / "events" / "davis.parquet")["t"].to_numpy()
    assert len(t) and np.all(np.diff(t) >= 0)


def test_a_sheet_row_lists_the_split_files_of_one_recording(tmp_path, twins):
    from mmid.config import load_sequences, source_files
    from mmid.errors import ConfigError
    from mmid.export import raw_digest

    rig_bag(tmp_path / "rec", "ros1", container=Container(split_ns=SPLIT_NS))
    head = "id\tsource\tenvironment\tlighting\n"
    sheet = tmp_path / "sequences.tsv"
    sheet.write_text(head + "r1\trec/rec_1.bag; rec/rec_0.bag;rec/rec_2.bag\toffice\tdim\n")
    (row,) = load_sequences(sheet).values()
    files = source_files(row)
    assert files == ["rec/rec_1.bag", "rec/rec_0.bag", "rec/rec_2.bag"]
    run_ingest([tmp_path / f for f in files], tmp_path / "out", {})
    assert outputs(tmp_path / "out") == twins["ros1"]
    digest = raw_digest([tmp_path / f for f in files])
    assert digest["size"] == sum((tmp_path / f).stat().st_size for f in files)
    assert digest == raw_digest([tmp_path / f for f in files])
    sheet.write_text(head + "r1\trec/rec_0.bag;rec/rec_9.bag\toffice\tdim\n")
    with pytest.raises(ConfigError, match=r"sequences.tsv:2 \(recording r1\): raw recording "
                                          r".*rec_9.bag does not exist"):
        load_sequences(sheet)
    sheet.write_text(head.replace("\n", "\trecorder\n") + "r1\trec\toffice\tdim\tcolor=jpeg\n")
    with pytest.raises(ConfigError, match=r"recorder is for synthetic rows only"):
        load_sequences(sheet)
