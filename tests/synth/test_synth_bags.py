"""Tiny synthetic recordings written as bags, read back with rosbags and checked against truth."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from rosbags.highlevel import AnyReader

from mmid import cli
from mmid.formats.rosmsgs import typestore
from mmid.rig import CameraModel, load_rig
from mmid.synth import make_arrays, run_synth
from mmid.synth import messages as msgs

ROOT = Path(__file__).resolve().parents[2]
RIG = ROOT / "calibration" / "rig.yaml"

TINY = {
    "duration_s": 0.6,
    # The EVK4 clock (offset -345678 us) then crosses its 24-bit evt3 wrap at 16.777216 s.
    "t0_us": 16_200_000,
    "scale": {"d435i_color": 0.05, "d435i_depth": 0.05, "davis": 0.25, "evk4": 0.05},
    "clocks": {"davis_offset_us": 123_456.0, "davis_drift_ppm": 60.0,
               "evk4_offset_us": -345_678.0, "evk4_drift_ppm": -40.0},
}
# (name, bag_format, evk4_driver, environment, lighting, seed)
CASES = [("r1p", "ros1", "prophesee", "corridor", "bright", 11),
         ("r1e", "ros1", "metavision_evt3", "classroom", "dim", 12),
         ("mc", "mcap", "metavision_evt3", "office", "bright", 13),
         ("db", "db3", "prophesee", "corridor", "dim", 14)]

EXPECTED_TOPICS = {
    "/camera/color/image_raw": "sensor_msgs/msg/Image",
    "/camera/color/camera_info": "sensor_msgs/msg/CameraInfo",
    "/camera/depth/image_rect_raw": "sensor_msgs/msg/Image",
    "/camera/depth/camera_info": "sensor_msgs/msg/CameraInfo",
    "/camera/imu": "sensor_msgs/msg/Imu",
    "/dvs/events": "dvs_msgs/msg/EventArray",
    "/dvs/image_raw": "sensor_msgs/msg/Image",
    "/dvs/camera_info": "sensor_msgs/msg/CameraInfo",
    "/dvs/imu": "sensor_msgs/msg/Imu",
}
EVK4 = {"prophesee": ("/prophesee/camera/cd_events_buffer", "prophesee_event_msgs/msg/EventArray"),
        "metavision_evt3": ("/event_camera/events", "event_camera_msgs/msg/EventPacket")}


def _spec(name, fmt, driver, env, light, seed, **over):
    return {**TINY, "id": name, "bag_format": fmt, "evk4_driver": driver, "environment": env,
            "lighting": light, "seed": seed, **over}


def _digest(folder: Path) -> dict[str, str]:
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def recordings(tmp_path_factory):
    """Each case written once through run_synth (the first through the CLI) and read back."""
    out = {}
    for k, case in enumerate(CASES):
        d = tmp_path_factory.mktemp(case[0])
        spec = _spec(*case)
        if k == 0:
            cfg = d / "config.yaml"
            cfg.write_text(yaml.safe_dump({"synth": {kk: v for kk, v in spec.items()
                                                     if kk in TINY or kk == "evk4_driver"}}))
            rc = cli.main(["synth", "--id", case[0], "--seed", str(case[5]), "--environment",
                           case[3], "--lighting", case[4], "--format", case[1], "--config",
                           str(cfg), "--rig", str(RIG), str(d / "out")])
            assert rc == 0
        else:
            run_synth(spec, RIG, d / "out" / "bag", d / "out" / "truth.npz",
                      d / "out" / "truth.json")
        out[case[0]] = (spec, d / "out")
    return out


def _read(bag_dir: Path, ros2: bool) -> dict[str, list]:
    paths = sorted(bag_dir.glob("*.bag")) if not ros2 else [bag_dir]
    by_topic: dict[str, list] = {}
    with AnyReader(paths, default_typestore=typestore(ros2)) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        for conn, t, raw in reader.messages():
            by_topic.setdefault(conn.topic, []).append((t, reader.deserialize(raw, conn.msgtype)))
    by_topic["__types__"] = types
    return by_topic


@pytest.fixture(scope="module")
def read_back(recordings):
    return {name: _read(out / "bag", spec["bag_format"] != "ros1")
            for name, (spec, out) in recordings.items()}


def _us(stamp) -> int:
    return stamp.sec * 1_000_000 + stamp.nanosec // 1000


def _truth(out: Path) -> tuple[dict, dict]:
    doc = json.loads((out / "truth.json").read_text())
    with np.load(out / "truth.npz") as z:
        arrays = {k: z[k] for k in z.files}
    return doc, arrays


def test_layout_of_the_outputs(recordings):
    for name, (spec, out) in recordings.items():
        assert (out / "truth.npz").is_file() and (out / "truth.json").is_file()
        if spec["bag_format"] == "ros1":
            assert [p.name for p in (out / "bag").iterdir()] == [f"{name}.bag"]
        else:
            names = sorted(p.name for p in (out / "bag").iterdir())
            assert "metadata.yaml" in names
            assert any(n.endswith(".mcap" if spec["bag_format"] == "mcap" else ".db3") for n in names)
        assert not list(out.parent.glob(".*stage*"))


def test_topics_and_types_as_the_drivers_write_them(read_back, recordings):
    for name, r in read_back.items():
        driver = recordings[name][0]["evk4_driver"]
        want = dict(EXPECTED_TOPICS)
        want[EVK4[driver][0]] = EVK4[driver][1]
        assert r["__types__"] == want, name
        img = r["/camera/color/image_raw"][0][1]
        assert img.encoding == "rgb8" and img.step == 3 * img.width
        depth = r["/camera/depth/image_rect_raw"][0][1]
        assert depth.encoding == "16UC1" and depth.step == 2 * depth.width
        assert r["/dvs/image_raw"][0][1].encoding == "mono8"
        info = r["/dvs/camera_info"][0][1]
        assert info.distortion_model == "plumb_bob"


def test_rates_counts_and_clock_offsets(read_back, recordings):
    for name, r in read_back.items():
        spec, out = recordings[name]
        doc, truth = _truth(out)
        assert doc["clocks"]["davis"] == {"offset_us": 123456.0, "drift": pytest.approx(60e-6)}
        assert doc["clocks"]["evk4"]["offset_us"] == -345678.0
        t_imu = np.array([_us(m.header.stamp) for _, m in r["/camera/imu"]])
        t_dimu = np.array([_us(m.header.stamp) for _, m in r["/dvs/imu"]])
        assert np.median(np.diff(t_imu)) == 5000 and np.median(np.diff(t_dimu)) == 1000
        t_depth = np.array([_us(m.header.stamp) for _, m in r["/camera/depth/image_rect_raw"]])
        assert np.allclose(np.diff(t_depth), 1e6 / 30, atol=1) and len(t_depth) == 18
        assert np.array_equal(t_depth, truth["depth_t_ref"])
        # DAVIS stamps are in the DAVIS clock: mapped by the truth they give the true times.
        c = doc["clocks"]["davis"]
        assert np.array_equal(t_dimu, truth["davis_imu_t"])
        assert np.allclose(c["offset_us"] + (1 + c["drift"]) * t_dimu, truth["davis_imu_t_ref"],
                           atol=0.6)
        assert abs(t_dimu[0] - (doc["t0_us"] - 123456.0) / (1 + 60e-6)) < 1000
        # Record times: host clock = reference + offset, after latency and jitter.
        host = doc["clocks"]["host"]["offset_us"]
        rec_t = np.array([t for t, _ in r["/camera/imu"]]) // 1000 - host
        delay = rec_t - t_imu
        assert delay.min() >= 1500 and np.median(delay) < 1500 + 3 * 800
        counts = doc["counts"]["messages"]
        assert counts["d435i_imu"] == len(t_imu) and counts["davis_imu"] == len(t_dimu)


def _evk4_events(r: dict, driver: str) -> tuple[np.ndarray, ...]:
    """EVK4 events from the bag, times in the EVK4 clock (evt3 unwrapped on header stamps)."""
    ts, xs, ys, ps = [], [], [], []
    for _, m in r[EVK4[driver][0]]:
        if driver == "prophesee":
            ts.append([_us(e.ts) for e in m.events])
            xs.append([e.x for e in m.events])
            ys.append([e.y for e in m.events])
            ps.append([int(e.polarity) for e in m.events])
            continue
        assert m.encoding == "evt3" and m.time_base == 0
        t, x, y, p = msgs.evt3_decode_reference(np.asarray(m.events, dtype=np.uint8))
        head = _us(m.header.stamp)
        assert t[0] == head % 2**24  # the header stamp is the first event's time
        ts.append(t + ((head - t + 2**23) // 2**24) * 2**24)
        xs.append(x)
        ys.append(y)
        ps.append(p)
    return tuple(np.concatenate([np.asarray(a, dtype=np.int64) for a in v]) for v in (ts, xs, ys, ps))


def test_bag_events_are_the_synthesised_events(read_back, recordings):
    name = "r1e"  # ROS 1 with evt3: its counter wraps inside this recording
    spec, out = recordings[name]
    rec = make_arrays(spec, load_rig(RIG))
    r = read_back[name]
    e = rec.events["evk4"]
    t, x, y, p = _evk4_events(r, "metavision_evt3")
    assert (e.t[0] >> 24) != (e.t[-1] >> 24), "the test recording should cross a 24-bit wrap"
    assert np.array_equal(t, e.t) and np.array_equal(x, e.x) and np.array_equal(y, e.y)
    assert np.array_equal(p, e.p)
    d = rec.events["davis"]
    dv = [m for _, m in r["/dvs/events"]]
    dt = np.array([_us(ev.ts) for m in dv for ev in m.events])
    assert np.array_equal(dt, d.t)
    assert all(_us(m.header.stamp) == _us(m.events[-1].ts) for m in dv)  # rpg_dvs_ros stamps
    frames = np.stack([np.frombuffer(m.data, np.uint8).reshape(m.height, m.width)
                       for _, m in r["/dvs/image_raw"]])
    assert np.array_equal(frames, rec.frames["davis"].images)


def test_prophesee_and_ros2_events_match_truth_clock(read_back, recordings):
    for name in ("r1p", "mc", "db"):
        spec, out = recordings[name]
        doc, _ = _truth(out)
        t, x, y, p = _evk4_events(read_back[name], spec["evk4_driver"])
        assert len(t) == doc["counts"]["events"]["evk4"] and np.all(np.diff(t) >= 0)
        w, h = doc["intrinsics"]["evk4"]["width"], doc["intrinsics"]["evk4"]["height"]
        assert x.max() < w and y.max() < h
        c = doc["clocks"]["evk4"]
        t_ref = c["offset_us"] + (1 + c["drift"]) * t
        assert t_ref.min() >= doc["t0_us"] - 1 and t_ref.max() <= doc["t1_us"] + 1


def test_depth_in_mm_with_invalid_pixels_and_consistent_with_truth(read_back, recordings):
    name = "mc"
    spec, out = recordings[name]
    doc, truth = _truth(out)
    r = read_back[name]
    rig = load_rig(RIG)
    zero_frac = []
    errs = []
    dcam = CameraModel.from_dict(doc["intrinsics"]["d435i_depth"])
    vcam = CameraModel.from_dict(doc["intrinsics"]["davis"])
    t_v_d = np.array(doc["T_cam_ref"]["davis"]) @ rig.T_rig_sensor("d435i_depth")
    rays = dcam.rays().reshape(-1, 3)
    for k, (_, m) in enumerate(r["/camera/depth/image_rect_raw"]):
        mm = np.frombuffer(m.data, "<u2").reshape(m.height, m.width)
        zero_frac.append((mm == 0).mean())
        assert mm[mm > 0].min() >= 200 and mm.max() <= 8000
        z = mm.ravel() * 1e-3
        ok = z > 0
        pts = rays[ok] * z[ok, None]
        pv = pts @ t_v_d[:3, :3].T + t_v_d[:3, 3]
        uv, zv = vcam.project(pv)
        u, v = np.rint(uv[:, 0]).astype(int), np.rint(uv[:, 1]).astype(int)
        inside = (u >= 0) & (u < vcam.width) & (v >= 0) & (v < vcam.height)
        zt = truth["depth_davis"][k][v[inside], u[inside]]
        errs.append(np.median(np.abs(zv[inside] - zt) / zt))
    assert 0.005 < np.mean(zero_frac) < 0.6
    assert np.median(errs) < 0.03


def test_same_seed_same_bytes(recordings, tmp_path):
    for name in ("r1p", "mc", "db"):
        spec, out = recordings[name]
        again = tmp_path / name
        run_synth(spec, RIG, again / "bag", again / "truth.npz", again / "truth.json")
        assert _digest(again) == {k: v for k, v in _digest(out).items()}, name


def test_the_ros1_writer_forgets_the_index_of_written_chunks(tmp_path):
    """Ros1Writer writes rosbags' bytes but keeps only each written chunk's counts, so its
    memory does not grow with the messages of a long recording."""
    from rosbags.rosbag1 import Writer

    from mmid.synth.bags import Ros1Writer

    store = typestore(False)
    raw = [msgs.imu(False, 1000 * k, "imu", k, np.full(3, 0.1 * k), np.ones(3))
           for k in range(3000)]
    written = []
    for cls, name in ((Writer, "rosbags.bag"), (Ros1Writer, "ours.bag")):
        writer = cls(tmp_path / name)
        writer.chunk_threshold = 16 * 1024  # many chunks
        with writer:
            imu = writer.add_connection("/imu", "sensor_msgs/msg/Imu", typestore=store)
            info = writer.add_connection("/info", "std_msgs/msg/String", typestore=store)
            for k, r in enumerate(raw):
                writer.write(imu, 1_000_000 + k * 5_000_000, r)
                if k % 100 == 0:
                    writer.write(info, 1_000_000 + k * 5_000_000, b"\x02\0\0\0a\0")
            done = [c for c in writer.chunks if c.pos != -1]
            written.append(all(isinstance(v, range) for c in done for v in c.connections.values()))
        assert len(done) > 10
    assert written == [False, True]
    assert (tmp_path / "rosbags.bag").read_bytes() == (tmp_path / "ours.bag").read_bytes()
