"""Message definitions: the rig's types never depend on the bag; carried ones are read as
ros2msg, ros2idl or ROS 1 connection headers; topics nobody needs never stop a recording."""

from __future__ import annotations

import numpy as np
import pytest
from helpers.ingest_bags import rig_bag, rig_messages, store, write_bag
from rosbags.typesys import get_types_from_msg

from mmid.cli import main
from mmid.errors import BagUnsupported
from mmid.formats.rosmsgs import bag_typestore, ros2idl_definition
from mmid.ingest import inspect_bag, run_ingest
from mmid.ingest.bagio import open_bag
from mmid.synth.bags import Container

SERVICE = ("/add_two_ints/_service_event", "example_interfaces/srv/AddTwoInts_Event")
UNKNOWN = ("/lidar/custom", "vendor_msgs/msg/Sweep")
JSON = ("/status/json", "std_msgs/msg/String")
POSE = ("/robot/pose2d", "vendor_msgs/msg/Pose2")


def _pose_store():
    ts = bag_typestore(True)
    ts.register(get_types_from_msg("float64 x\nfloat64 y\nstring label\n", POSE[1]))
    return ts


def _extra_topics():
    """Topics the rig does not use: a service event (its ros2msg has '---'), a type neither
    known nor carried, a JSON-serialized topic, and a type carried as ros2idl."""
    ts = _pose_store()
    pose = ts.serialize_cdr(ts.types[POSE[1]](x=1.5, y=-2.0, label="dock"), POSE[1])
    msgs = [(*SERVICE, 1_000_000_050_000, b"\x00\x01\x00\x00" + b"\0" * 16),
            (*UNKNOWN, 1_000_000_060_000, b"\x00\x01\x00\x00" + b"\7" * 8),
            (*JSON, 1_000_000_070_000, b'{"data": "ok"}'),
            (*POSE, 1_000_000_080_000, bytes(pose))]
    definitions = {SERVICE[0]: ("ros2msg", "int64 a\nint64 b\n---\nint64 sum\n"),
                   UNKNOWN[0]: ("", ""), POSE[0]: ("ros2idl", ros2idl_definition(ts, POSE[1]))}
    return msgs, definitions, {JSON[0]: "json"}


@pytest.mark.parametrize("fmt", ["mcap", "db3"])
def test_unreadable_topics_are_listed_with_the_reason_and_the_rest_reads(tmp_path, fmt):
    msgs, _ = rig_messages(fmt)
    extra, definitions, ser = _extra_topics()
    plain = write_bag(tmp_path / "plain", fmt, msgs, container=Container())
    bag = write_bag(tmp_path / "bag", fmt, sorted(msgs + extra, key=lambda m: m[2]),
                    container=Container(), serialization=ser, definitions=definitions)
    run_ingest(plain, tmp_path / "a", {})
    report = run_ingest(bag, tmp_path / "b", {})
    for rel in ("events/davis.parquet", "events/evk4.parquet", "frames/d435i_color.npy",
                "imu/d435i_imu.parquet"):
        assert (tmp_path / "a" / rel).read_bytes() == (tmp_path / "b" / rel).read_bytes()
    rows = report["topics"]
    assert "does not parse" in rows[SERVICE[0]]["ignored"]
    assert rows[UNKNOWN[0]]["ignored"] == ("type vendor_msgs/msg/Sweep is not known and the "
                                           "recording carries no definition of it")
    assert rows[JSON[0]]["ignored"] == "serialization 'json' is not CDR"
    # a type carried as ros2idl (with #include lines) is read
    assert rows[POSE[0]] | {"ignored": None} == {
        "type": POSE[1], "messages": 1, "kind": None, "stream": None,
        "definition": "carried ros2idl", "ignored": None}
    assert rows[POSE[0]]["ignored"] == "no stream reads it"
    with open_bag(bag) as b:
        ((_, _, raw),) = list(b.messages({POSE[0]}))
        msg = b.deserialize(raw, POSE[1])
    assert (msg.x, msg.y, msg.label) == (1.5, -2.0, "dock")


def test_inspect_names_what_it_ignores_and_why(tmp_path, capsys):
    msgs, _ = rig_messages("mcap")
    extra, definitions, ser = _extra_topics()
    bag = write_bag(tmp_path / "bag", "mcap", sorted(msgs + extra, key=lambda m: m[2]),
                    container=Container(), serialization=ser, definitions=definitions)
    assert main(["inspect", str(bag)]) == 0
    text = capsys.readouterr().out
    assert "ignored, cannot be read:" in text
    for topic in (SERVICE[0], UNKNOWN[0], JSON[0]):
        assert f"  {topic}: " in text
    assert f"  {POSE[0]}: " not in text


def test_a_stream_on_an_unreadable_topic_is_an_error_naming_topic_and_type(tmp_path):
    msgs, _ = rig_messages("mcap")
    bag = write_bag(tmp_path / "bag", "mcap", msgs, container=Container(),
                    serialization={"/camera/imu": "json"})
    with pytest.raises(BagUnsupported, match=r"topic /camera/imu: type sensor_msgs/msg/Imu "
                                             r"cannot be read for imu stream 'd435i_imu': "
                                             r"serialization 'json' is not CDR"):
        run_ingest(bag, tmp_path / "out", {})
    extra, definitions, ser = _extra_topics()
    bag = write_bag(tmp_path / "bag2", "mcap", sorted(msgs + extra, key=lambda m: m[2]),
                    container=Container(), serialization=ser, definitions=definitions)
    with pytest.raises(BagUnsupported, match=r"topic /lidar/custom: type vendor_msgs/msg/Sweep "
                                             r"cannot be read for frames stream 'davis': type "
                                             r"vendor_msgs/msg/Sweep is not known"):
        run_ingest(bag, tmp_path / "out2", {"topics": {"frames": {"davis": [UNKNOWN[0]]}}})


def test_rig_types_never_depend_on_the_bag_carrying_them(tmp_path):
    # no schemas at all (as recorders before rosbag2 Iron write): every rig topic reads
    bag, truth = rig_bag(tmp_path / "bare", "mcap", container=Container(schemas="none"))
    s = inspect_bag(bag)
    assert {r["definition"] for r in s["topics"].values()} == {"known"}
    run_ingest(bag, tmp_path / "out", {})


def test_ros1_connection_header_definitions(tmp_path):
    msgs, _ = rig_messages("ros1")
    ts = store(False)
    ts2 = bag_typestore(False)
    ts2.register(get_types_from_msg("float64 x\nfloat64 y\nstring label\n",
                                    "vendor_msgs/msg/Pose2"))
    pose = ts2.serialize_ros1(ts2.types["vendor_msgs/msg/Pose2"](x=3.0, y=4.0, label="a"),
                              "vendor_msgs/msg/Pose2")
    bag = write_bag(tmp_path / "r.bag", "ros1", msgs, container=Container())
    # a second file of the recording with a custom type and a service-like definition
    from rosbags.rosbag1 import Writer

    other = tmp_path / "rec"
    other.mkdir()
    bag.rename(other / "r_0.bag")
    with Writer(other / "r_1.bag") as w:
        c1 = w.add_connection("/robot/pose2d", "vendor_msgs/msg/Pose2",
                              msgdef="float64 x\nfloat64 y\nstring label\n", md5sum="0" * 32)
        c2 = w.add_connection("/svc", "vendor_msgs/msg/Call",
                              msgdef="int64 a\n---\nint64 b\n", md5sum="1" * 32)
        w.write(c1, 2_000_000_000_000, bytes(pose))
        w.write(c2, 2_000_000_000_001, b"\0" * 8)
    report = run_ingest(other, tmp_path / "out", {})
    rows = report["topics"]
    assert rows["/robot/pose2d"]["definition"] == "carried ros1msg"
    assert "does not parse" in rows["/svc"]["ignored"]
    assert ts.fielddefs  # the rig's store is unchanged by the bag's types
    assert "vendor_msgs/msg/Pose2" not in ts.fielddefs


@pytest.mark.parametrize("ros2", [False, True])
def test_every_rig_package_type_is_known_without_the_bag(ros2):
    from mmid.formats.rosmsgs import EVENT_ARRAY_TYPES, EVENT_PACKET_TYPES, typestore

    pkg = "realsense2_camera_msgs" if ros2 else "realsense2_camera"
    want = [*EVENT_ARRAY_TYPES, *EVENT_PACKET_TYPES, f"{pkg}/msg/Extrinsics",
            f"{pkg}/msg/IMUInfo", f"{pkg}/msg/Metadata", "sensor_msgs/msg/CompressedImage",
            "sensor_msgs/msg/CameraInfo", "sensor_msgs/msg/Imu", "std_msgs/msg/Float32"]
    assert [t for t in want if t not in typestore(ros2).fielddefs] == []


def test_a_realsense_wrapper_topic_reads_without_a_carried_definition(tmp_path):
    msgs, _ = rig_messages("mcap")
    ts = store(True)
    name = "realsense2_camera_msgs/msg/Extrinsics"
    ext = ts.types[name](rotation=np.eye(3).ravel(), translation=np.array([0.015, 0.0, 0.0]))
    topic = "/camera/extrinsics/depth_to_color"
    bag = write_bag(tmp_path / "bag", "mcap", [*msgs, (topic, name, msgs[-1][2] + 1, ext)],
                    container=Container(schemas="none"))
    row = run_ingest(bag, tmp_path / "out", {})["topics"][topic]
    assert (row["type"], row["messages"], row["stream"], row["definition"], row["ignored"]) == \
        (name, 1, None, "known", "no stream reads it")
    with open_bag(bag) as b:
        ((_, _, raw),) = list(b.messages({topic}))
        assert b.deserialize(raw, name).translation.tolist() == [0.015, 0.0, 0.0]
