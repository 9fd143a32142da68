"""How a stage's process is set up: its log, and its threads held to what the rule declares."""

from __future__ import annotations

import logging
import sys
from pathlib import Path


def setup_logging(log_file: str | Path | None = None, level: int = logging.INFO) -> None:
    """Log to ``log_file`` (a rule's log) and to stderr, the way every workflow script does."""
    handlers: list[logging.Handler] = [logging.StreamHandler(sys.stderr)]
    if log_file:
        Path(log_file).parent.mkdir(parents=True, exist_ok=True)
        handlers.append(logging.FileHandler(log_file, mode="w"))
    logging.basicConfig(level=level, handlers=handlers, force=True,
                        format="%(asctime)s %(levelname)s %(name)s: %(message)s")


def limit_threads(n: int) -> None:
    """Hold OpenCV and the BLAS under numpy to ``n`` threads: a rule's declared ``threads``.

    Both otherwise start a thread per core in every job, so two single-threaded jobs on a
    two-core machine (or a one-core cluster slot) would each run several; OpenBLAS's idle
    threads also spin: calibration spent 10 of its 35 CPU-seconds that way.
    """
    import cv2
    from threadpoolctl import threadpool_limits

    n = max(1, int(n))
    cv2.setNumThreads(n)
    threadpool_limits(limits=n)
