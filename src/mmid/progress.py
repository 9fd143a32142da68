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
