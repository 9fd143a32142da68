"""IMU streams: one ``sensor_msgs/Imu`` topic, or realsense2_camera's separate gyro and accel
topics (``unite_imu_method`` off: each at its own rate), to ``imu/{imu}.parquet``.

A message that does not deserialize is skipped and counted (``policies.undecodable``), one
repeating a recent sample's stamp dropped (``policies.duplicate_stamps``); the stamp faults of
each topic (``mmid.ingest.faults``) are counted.
"""

from __future__ import annotations

import collections
import concurrent.futures as cf
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from mmid.errors import BagCorrupt
from mmid.formats import arrow
from mmid.formats.ingest_layout import IngestLayout
from mmid.ingest.bagio import Bag
from mmid.ingest.faults import StampLog, apply_policies, stamp_faults
from mmid.ingest.frames import stamp_us
from mmid.ingest.report import Repairs, rate_hz
from mmid.ingest.store import IMU_SCHEMA, SortedWriter, parquet_options

IMU_FLUSH = 4096
RECENT_STAMPS = 4096  # a repeated stamp is looked for among this many of the topic's last


def _imu_row(msg: object, t_rec: int) -> tuple:
    a, g = msg.linear_acceleration, msg.angular_velocity  # type: ignore[attr-defined]
    return (stamp_us(msg.header), t_rec // 1000,  # type: ignore[attr-defined]
            g.x, g.y, g.z, a.x, a.y, a.z)


def _imu_cols(rows: list[tuple]) -> dict[str, np.ndarray]:
    arr = np.array(rows, dtype=np.float64) if rows else np.zeros((0, 8))
    ints = np.array([r[:2] for r in rows], dtype=np.int64).reshape(-1, 2)
    cols = {"t": ints[:, 0], "t_record": ints[:, 1]}
    for k, c in enumerate(("gx", "gy", "gz", "ax", "ay", "az")):
        cols[c] = np.ascontiguousarray(arr[:, 2 + k])
    return cols


class _ImuTopic:
    """One IMU topic's messages as rows: deserialized, screened, their stamps kept for the
    fault checks."""

    def __init__(self, stream: str, topic: str, bag: Bag, opts: dict, repairs: Repairs) -> None:
        self.stream, self.topic, self.bag, self.opts, self.repairs = (stream, topic, bag, opts,
                                                                      repairs)
        self.policies = opts["policies"]
        self.seen = StampLog()
        self.recent: collections.deque[int] = collections.deque()
        self.recent_set: set[int] = set()

    def where(self, i: int, t_rec: int) -> str:
        return f"{self.bag.path}: topic {self.topic}: message {i} (record time {t_rec} ns)"

    def _skip(self, kind: str, policy: str, where: str, what: str) -> None:
        if self.policies[policy] == "error":
            raise BagCorrupt(f"{where}: {what}")
        self.repairs.add(self.stream, self.topic, kind, self.policies[policy], 1, where)

    def row(self, raw: bytes | memoryview, t_rec: int, i: int) -> tuple | None:
        """The sample's row, or None where it is skipped."""
        try:
            row = _imu_row(self.bag.deserialize(raw, "sensor_msgs/msg/Imu"), t_rec)
        except Exception as exc:  # a message cut short or damaged: rosbags raises many kinds
            self._skip("undecodable_messages", "undecodable", self.where(i, t_rec),
                       f"not a valid sensor_msgs/msg/Imu: {type(exc).__name__}: {exc}")
            return None
        stamp = row[0]
        self.seen.add(stamp, t_rec // 1000, i)
        if stamp in self.recent_set:
            self._skip("duplicate_stamps", "duplicate_stamps", self.where(i, t_rec),
                       f"header stamp {stamp} µs repeats an earlier sample's")
            return None
        self.recent.append(stamp)
        self.recent_set.add(stamp)
        if len(self.recent) > RECENT_STAMPS:
            self.recent_set.discard(self.recent.popleft())
        return row

    def faults(self) -> dict:
        checks = self.opts["stream_checks"]
        faults = stamp_faults(*self.seen.columns()[:2],
                              checks["gap_periods"], checks["record_bound_us"],
                              checks["clock_jump_us"])
        apply_policies(self.stream, self.topic, faults,
                       lambda k: self.where(self.seen.index[k], self.seen.rec[k] * 1000),
                       self.opts, self.repairs, handled=("duplicate_stamps",))
        return faults


class ImuHandler:
    """A unified sensor_msgs/Imu topic, sorted and written in chunks."""

    def __init__(self, name: str, topic: str, msgtype: str, bag: Bag, out: Path, opts: dict,
                 executor: cf.Executor, repairs: Repairs) -> None:
        self.name, self.topic, self.msgtype, self.bag = name, topic, msgtype, bag
        self.repairs, self.opts = repairs, opts
        self.screen = _ImuTopic(name, topic, bag, opts, repairs)
        self.rows: list[tuple] = []
        self.idx: list[int] = []
        self.writer = SortedWriter(IngestLayout(out).imu(name), IMU_SCHEMA,
                                   window_us=opts["sort_window_us"],
                                   row_group_rows=opts["row_group_rows"],
                                   late_policy=opts["policies"]["late_events"],
                                   what=f"{name} IMU samples", executor=executor,
                                   zstd_level=opts["zstd_level"])

    def feed(self, raw: bytes, t_rec: int, i: int) -> None:
        row = self.screen.row(raw, t_rec, i)
        if row is None:
            return
        self.rows.append(row)
        self.idx.append(i)
        if len(self.rows) >= IMU_FLUSH:
            self.flush()

    def flush(self) -> None:
        if self.rows:
            idx = self.idx
            self.writer.add(_imu_cols(self.rows),
                            lambda row: f"{self.bag.path}: topic {self.topic}: message "
                                        f"{idx[row]}")
            self.rows, self.idx = [], []

    def close(self) -> dict:
        self.flush()
        s = self.writer.close()
        if s["late_dropped"]:
            self.repairs.add(self.name, self.topic, "late_samples",
                             self.opts["policies"]["late_events"], s["late_dropped"],
                             s["late_first_position"])
        return {"kind": "imu", "topic": self.topic, "layout": "one sensor_msgs/Imu topic",
                "count": s["count"], "t0_us": s["t0_us"], "t1_us": s["t1_us"],
                "reordered": s["reordered"],
                "rate_hz": rate_hz(s["count"], s["t0_us"], s["t1_us"]),
                "faults": self.screen.faults()}


class SplitImuHandler:
    """Separate gyro and accel topics: accel linearly interpolated onto the gyro times.

    Both streams are held in memory until the end (a few hundred Hz: ~10 MB an hour).
    """

    def __init__(self, name: str, topics: dict[str, str], bag: Bag, out: Path, opts: dict,
                 repairs: Repairs) -> None:
        self.name, self.topics, self.bag, self.out = name, topics, bag, out
        self.opts, self.repairs = opts, repairs
        self.rows: dict[str, list[tuple]] = {"gyro": [], "accel": []}
        self.role = {t: r for r, t in topics.items()}
        self.screens = {r: _ImuTopic(name, t, bag, opts, repairs) for r, t in topics.items()}

    def feed(self, topic: str, raw: bytes, t_rec: int, i: int) -> None:
        role = self.role[topic]
        row = self.screens[role].row(raw, t_rec, i)
        if row is not None:
            self.rows[role].append(row)

    def close(self) -> dict:
        g = _imu_cols(self.rows["gyro"])
        a = _imu_cols(self.rows["accel"])
        for cols in (g, a):
            order = np.argsort(cols["t"], kind="stable")
            for k in cols:
                cols[k] = cols[k][order]
        where = f"{self.bag.path}: topics {self.topics['gyro']} + {self.topics['accel']}"
        if len(a["t"]) == 0 or len(g["t"]) == 0:
            raise BagCorrupt(f"{where}: cannot merge split IMU, gyro has {len(g['t'])} and accel "
                             f"{len(a['t'])} samples")
        faults = {role: s.faults() for role, s in self.screens.items()}
        inside = (g["t"] >= a["t"][0]) & (g["t"] <= a["t"][-1])
        outside = int((~inside).sum())
        if outside:
            pol = self.opts["policies"]["imu_merge_outside"]
            if pol == "error":
                raise BagCorrupt(f"{where}: {outside} gyro samples outside the accel time span")
            self.repairs.add(self.name, self.topics["gyro"], "imu_merge_outside_accel", pol,
                             outside, where)
            g = {k: v[inside] for k, v in g.items()}
        tg = g["t"].astype(np.float64)
        ta = a["t"].astype(np.float64)
        for c in ("ax", "ay", "az"):
            g[c] = np.interp(tg, ta, a[c])
        table = arrow.table(g, IMU_SCHEMA)
        pq.write_table(table, IngestLayout(self.out).imu(self.name),
                       **parquet_options(IMU_SCHEMA, self.opts["zstd_level"]))
        n = len(g["t"])
        t0 = int(g["t"][0]) if n else None
        t1 = int(g["t"][-1]) if n else None
        rates = {r: f["period_us"] and round(1e6 / f["period_us"], 3) for r, f in faults.items()}
        return {"kind": "imu", "topics": dict(self.topics),
                "layout": f"separate gyro ({rates['gyro']} Hz) and accel ({rates['accel']} Hz) "
                          "topics",
                "count": n, "t0_us": t0, "t1_us": t1, "accel_samples": len(a["t"]),
                "rate_hz": rate_hz(n, t0, t1),
                "merge": "accel linearly interpolated onto gyro times", "faults": faults}
