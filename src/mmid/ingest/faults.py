"""Stream faults found in a sensor's header stamps and the bag's record times (pure functions).

Per stream, in arrival order, with ``t`` the header stamps and ``r`` the record times (µs):

- *gaps*: consecutive stamps (sorted, distinct) further apart than ``gap_periods`` nominal
  periods (the median step); ``missing`` estimates the samples they lost;
- *duplicate stamps*: a stamp equal to an earlier one of the stream;
- *backwards*: a stamp older than the one before it (arrival order);
- *clock jumps*: the stamps step by more than ``clock_jump_us`` off their usual step while
  the record times do not, and the lag ``r - t`` stays moved (the medians of the
  ``JUMP_WINDOW`` samples either side differ by as much): the sensor's clock was reset or
  stepped, which a gap (both advance) or a stalled recorder (the record times lag) is not;
- *record outliers*: samples whose lag is further than ``record_bound_us`` from the median
  lag of its stretch between clock jumps (a stamp far from when the bag recorded it).

``apply_policies`` counts each in the report by its policy (``ingest.policies``), or refuses.
"""

from __future__ import annotations

from array import array
from collections.abc import Callable

import numpy as np

from mmid.errors import BagCorrupt
from mmid.ingest.report import Repairs

JUMP_WINDOW = 16


class StampLog:
    """Every message's header stamp and record time (µs) and its index on the topic, for the
    fault checks at the stream's end: three int64 columns of 8 bytes a message.

    Python lists of ints cost 40-90 bytes a message (an int object each, a tuple for three):
    a 300-s recording's million messages held 90 MB that way, and ingest's memory grew with
    the recording's length.
    """

    def __init__(self) -> None:
        self.t, self.rec, self.index = array("q"), array("q"), array("q")

    def add(self, stamp_us: int, record_us: int, index: int) -> None:
        self.t.append(stamp_us)
        self.rec.append(record_us)
        self.index.append(index)

    def __len__(self) -> int:
        return len(self.t)

    def columns(self) -> np.ndarray:
        """(3, n) int64: stamps, record times, indices (a copy)."""
        if not self.t:
            return np.zeros((3, 0), dtype=np.int64)
        return np.stack([np.frombuffer(c, dtype=np.int64) for c in (self.t, self.rec,
                                                                    self.index)])


def nominal_period(t: np.ndarray) -> float | None:
    """The median step between distinct sorted stamps (None for fewer than three)."""
    u = np.unique(np.asarray(t, dtype=np.int64))
    if len(u) < 3:
        return None
    return float(np.median(np.diff(u)))


def clock_jumps(t: np.ndarray, r: np.ndarray, jump_us: float, window: int = JUMP_WINDOW
                ) -> list[tuple[int, int]]:
    """(index, size µs) of each clock jump: where the stamps step by more than ``jump_us``
    off their usual step while the record times do not (a recorder that stalls delays the
    record times instead, a gap moves both), and the lag stays moved (its medians over
    ``window`` samples either side differ by more than ``jump_us``)."""
    t = np.asarray(t, dtype=np.int64)
    lag = np.asarray(r, dtype=np.int64) - t
    if len(t) < 3:
        return []
    dt = np.diff(t)
    usual = np.median(dt)
    steps = np.flatnonzero((np.abs(dt - usual) > jump_us) & (np.abs(np.diff(lag)) > jump_us)) + 1
    out = []
    for i in steps.tolist():
        before = np.median(lag[max(0, i - window):i])
        after = np.median(lag[i:i + window])
        if abs(after - before) > jump_us:
            out.append((i, int(dt[i - 1] - usual)))  # the stamps' step beyond their usual
    return out


def stamp_faults(t: np.ndarray, r: np.ndarray, gap_periods: float | None, record_bound_us: float,
                 clock_jump_us: float) -> dict:
    """The faults of one stream (see the module doc): counts, the first index of each (arrival
    order) and their sizes. ``gap_periods`` None: no gap check (event streams)."""
    t = np.asarray(t, dtype=np.int64)
    r = np.asarray(r, dtype=np.int64)
    n = len(t)
    out: dict = {"samples": n}
    if n == 0:
        return out
    d = np.diff(t)
    back = np.flatnonzero(d < 0) + 1
    out["backwards"] = len(back)
    out["first_backwards"] = int(back[0]) if len(back) else None
    dup = duplicate_stamps(t)
    out["duplicate_stamps"] = int(dup.sum())
    out["first_duplicate_stamp"] = int(np.argmax(dup)) if dup.any() else None
    if gap_periods is not None:
        period = nominal_period(t)
        out["period_us"] = None if period is None else round(period, 3)
        if period:
            order = np.argsort(t, kind="stable")
            st = t[order]
            dd = np.diff(st)
            big = np.flatnonzero(dd > gap_periods * period)
            out["gaps"] = len(big)
            out["missing"] = int(np.sum(np.rint(dd[big] / period) - 1)) if len(big) else 0
            out["longest_gap_us"] = int(dd[big].max()) if len(big) else 0
            out["first_gap"] = int(order[big[0] + 1]) if len(big) else None
        else:
            out.update(gaps=0, missing=0, longest_gap_us=0, first_gap=None)
    lag = r - t
    jumps = clock_jumps(t, r, clock_jump_us)
    out["clock_jumps"] = len(jumps)
    out["jumps"] = [{"at": i, "size_us": s} for i, s in jumps]
    bounds = [0, *[i for i, _ in jumps], n]
    dev = np.zeros(n, dtype=np.int64)
    for a, b in zip(bounds[:-1], bounds[1:], strict=True):
        if b > a:
            dev[a:b] = lag[a:b] - int(np.median(lag[a:b]))
    far = np.flatnonzero(np.abs(dev) > record_bound_us)
    out["record_outliers"] = len(far)
    out["first_record_outlier"] = int(far[0]) if len(far) else None
    out["max_record_deviation_us"] = int(np.abs(dev).max())
    return out


def duplicate_stamps(t: np.ndarray) -> np.ndarray:
    """Per sample (arrival order): its stamp equals an earlier sample's."""
    t = np.asarray(t, dtype=np.int64)
    out = np.zeros(len(t), dtype=bool)
    if len(t) < 2:
        return out
    order = np.argsort(t, kind="stable")
    st = t[order]
    same = np.zeros(len(t), dtype=bool)
    same[1:] = st[1:] == st[:-1]  # stable: the later arrival is the repeat
    out[order[same]] = True
    return out


# fault -> (its count, its first index, the policy deciding it) in a stamp_faults dict
FAULTS = {"stream_gaps": ("gaps", "first_gap", "stream_gaps"),
          "duplicate_stamps": ("duplicate_stamps", "first_duplicate_stamp", "duplicate_stamps"),
          "record_outliers": ("record_outliers", "first_record_outlier", "record_outliers"),
          "clock_jumps": ("clock_jumps", None, "clock_jumps")}


def describe(kind: str, f: dict, opts: dict) -> str:
    c = opts["stream_checks"]
    if kind == "stream_gaps":
        return (f"{f['gaps']} gaps longer than {c['gap_periods']} periods of {f['period_us']} µs "
                f"({f['missing']} samples missing, the longest {f['longest_gap_us']} µs)")
    if kind == "duplicate_stamps":
        return f"{f['duplicate_stamps']} header stamps repeat an earlier one"
    if kind == "record_outliers":
        return (f"{f['record_outliers']} header stamps further than {c['record_bound_us']} µs "
                "from their record time (against the stream's median lag; up to "
                f"{f['max_record_deviation_us']} µs)")
    jump = f["jumps"][0]
    return (f"the sensor's clock jumps by {jump['size_us']} µs against the record time "
            f"({f['clock_jumps']} jumps of more than {c['clock_jump_us']} µs)")


def apply_policies(stream: str, topic: str, faults: dict, where: Callable[[int], str],
                   opts: dict, repairs: Repairs, handled: tuple[str, ...] = ()) -> None:
    """Each fault found: counted in ``repairs`` under its policy, or the ingest refused
    (``error``) naming the first place. ``handled``: faults the stream's handler already
    decided sample by sample (e.g. a duplicate stamp dropped as it came)."""
    for kind, (count, first, policy) in FAULTS.items():
        n = faults.get(count) or 0
        if not n or kind in handled:
            continue
        at = faults["jumps"][0]["at"] if first is None else faults[first]
        position = where(at)
        pol = opts["policies"][policy]
        if pol == "error":
            raise BagCorrupt(f"{position}: {describe(kind, faults, opts)}")
        repairs.add(stream, topic, kind, pol, n, position)
