"""Progress of long loops, in the rule's log and on a terminal alike."""

from __future__ import annotations

import logging
import time

log = logging.getLogger(__name__)


class Progress:
    """Progress for long loops: a log line every ``every_s`` seconds, and at the end.

    Logging reaches the rule's log file; a terminal additionally sees the same lines.
    """

    def __init__(self, what: str, total: int | None = None, every_s: float = 5.0,
                 logger: logging.Logger | None = None) -> None:
        self.what, self.total, self.every_s = what, total, every_s
        self.done = 0
        self.log = logger or log
        self.t0 = self.t_last = time.monotonic()

    def update(self, n: int = 1) -> None:
        self.done += n
        now = time.monotonic()
        if now - self.t_last >= self.every_s:
            self.t_last = now
            self._emit(now)

    def close(self) -> None:
        self._emit(time.monotonic(), final=True)

    def _emit(self, now: float, final: bool = False) -> None:
        el = now - self.t0
        rate = self.done / el if el > 0 else 0.0
        of = f"/{self.total}" if self.total else ""
        state = "done" if final else "..."
        self.log.info("%s: %d%s in %.1f s (%.0f/s) %s", self.what, self.done, of, el, rate, state)


class Phases:
    """Where a loop's time goes: wall seconds summed per named phase, logged per item at the
    end ("read depth 12.1 ms, splat 7.0 ms, ... per frame").

    ``mark(name)`` charges the time since the previous mark (or since ``start``) to ``name``.
    The times are wall time: a phase's CPU time where the loop is single-threaded, as
    reproject's and render's are; where a phase waits (on the disk, or on worker threads, as
    ingest's frame streams wait on their decoders) the wait counts as that phase's.
    """

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}
        self.t0 = self.t = time.perf_counter()

    def start(self) -> None:
        """Begin a new stretch: the time since the last mark is charged to nothing."""
        self.t = time.perf_counter()

    def mark(self, name: str) -> None:
        now = time.perf_counter()
        self.seconds[name] = self.seconds.get(name, 0.0) + now - self.t
        self.t = now

    def summary(self, items: int) -> dict[str, float]:
        """Milliseconds per item of every phase, in the order the phases first appeared."""
        return {k: 1e3 * v / max(items, 1) for k, v in self.seconds.items()}

    def log_totals(self, what: str, wall_s: float | None = None,
                   logger: logging.Logger | None = None) -> None:
        """Seconds of every phase, and what of ``wall_s`` (the loop's; by default the time
        since this was made) none was charged."""
        if wall_s is None:
            wall_s = time.perf_counter() - self.t0
        parts = ", ".join(f"{k} {v:.2f} s" for k, v in self.seconds.items())
        rest = max(wall_s - sum(self.seconds.values()), 0.0)
        (logger or log).info("%s: %.2f s, of which %s; the rest %.2f s", what, wall_s, parts,
                             rest)

    def log(self, what: str, items: int, unit: str, logger: logging.Logger | None = None
            ) -> None:
        ms = self.summary(items)
        total = sum(ms.values())
        parts = ", ".join(f"{k} {v:.2f} ms" for k, v in ms.items())
        (logger or log).info("%s: %d %ss, per %s: %s (%.2f ms in all)", what, items, unit,
                             unit, parts, total)
