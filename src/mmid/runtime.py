"""How a stage's process is set up: its log, its libraries held to one CPU level
(``mmid.cpu_level``), its threads held to what the rule declares, and the line it ends its log
with: the CPU time and peak memory the kernel counted for it."""

from __future__ import annotations

import atexit
import logging
import os
import re
import resource
import sys
from collections.abc import Iterable
from pathlib import Path

from mmid.cpu_level import pin_environment, require_pinned

# The last line of every stage's log. Snakemake's benchmark figures are sampled (a job's
# first seconds are not, and a short job may get no sample at all); the kernel's are exact.
RESOURCES_LINE = ("resources (kernel): cpu {cpu_s:.2f} s, peak rss {max_rss_mb:.1f} MB, "
                  "read {read_mb:.1f} MB, written {written_mb:.1f} MB")
_RESOURCES_RE = re.compile(r"resources \(kernel\): cpu ([0-9.]+) s, peak rss ([0-9.]+) MB, "
                           r"read ([0-9.]+) MB, written ([0-9.]+) MB")
_RESOURCES_KEYS = ("cpu_s", "max_rss_mb", "read_mb", "written_mb")
# A job's size, logged at its start: what its rule's cluster runtime scales by.
JOB_SIZE_LINE = "job size: {size:.3f}"
_JOB_SIZE_RE = re.compile(r"job size: ([0-9.]+)")


def setup_logging(log_file: str | Path | None = None, level: int = logging.INFO,
                  inputs: Iterable[str | Path] | None = None) -> None:
    """Log to ``log_file`` (a rule's log) and to stderr, the way every workflow script does,
    and hold the libraries to mmid's CPU level (the script's first call, so before any of them
    is imported; ``CpuLevelUnmet`` where the machine or an earlier import prevents it).

    With ``inputs`` (the job's input files and directories), the log records their size as the
    job's size: what a cluster's runtime request scales by (``mmid.cluster.resources``)."""
    handlers: list[logging.Handler] = [logging.StreamHandler(sys.stderr)]
    if log_file:
        Path(log_file).parent.mkdir(parents=True, exist_ok=True)
        handlers.append(logging.FileHandler(log_file, mode="w"))
    logging.basicConfig(level=level, handlers=handlers, force=True,
                        format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    # A stage that fails says why in its own log too, not only on the terminal that ran it.
    sys.excepthook = _log_uncaught
    atexit.unregister(_log_resources)
    atexit.register(_log_resources)
    # after the handlers, so that a machine below the level is told so in the log too
    pin_environment()
    require_pinned()
    if inputs is not None:
        log_job_size(input_size_mb(inputs))


def input_size_mb(paths: Iterable[str | Path]) -> float:
    """The bytes (in MB, 10^6) of ``paths``, directories counted by their files; a path that
    does not exist (yet) counts 0."""
    total = 0
    for p in paths:
        p = Path(p)
        if p.is_dir():
            total += sum(f.stat().st_size for f in p.rglob("*") if f.is_file())
        elif p.is_file():
            total += p.stat().st_size
    return total / 1e6


def log_job_size(size: float) -> None:
    """Record the job's size (its inputs' MB, or a rule's own measure of its work) in its log."""
    logging.getLogger("mmid").info(JOB_SIZE_LINE.format(size=size))


def parse_job_size(log_text: str) -> float | None:
    """The size a stage log records (the last one), or None if it records none."""
    found = _JOB_SIZE_RE.findall(log_text)
    return float(found[-1]) if found else None


def process_resources() -> dict[str, float]:
    """CPU seconds (user + system), peak resident MB (10^6 bytes), and MB read and written by
    this process, its waited-for children included (their peak is the largest child's, not a
    sum).

    Read and written are the bytes through read/write system calls (``rchar``/``wchar`` of
    /proc/self/io), from the page cache or the disk alike: what the stage moved, which is what
    its throughput is set against. Pages of a memory-mapped file are not counted; on a system
    without /proc both are 0.
    """
    me = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime
    io = _proc_fields("/proc/self/io", {"rchar": 0, "wchar": 0})
    # Linux keeps RUSAGE_SELF's ru_maxrss across execve: a job exec'd from a fork of Snakemake
    # would report Snakemake's own size as its floor. VmHWM is this program's peak alone.
    hwm_kib = _proc_fields("/proc/self/status", {"VmHWM": me.ru_maxrss})["VmHWM"]
    # counts in KiB (Linux); a child's figure starts from our size when it forked, a floor
    # that is never above our own peak
    return {"cpu_s": cpu, "max_rss_mb": max(hwm_kib, kids.ru_maxrss) * 1024 / 1e6,
            "read_mb": io["rchar"] / 1e6, "written_mb": io["wchar"] / 1e6}


def _proc_fields(path: str, fields: dict[str, int]) -> dict[str, int]:
    """The integer fields of a /proc file of ``key: value [unit]`` lines; the defaults given
    where the file or a field is missing."""
    try:
        for line in Path(path).read_text().splitlines():
            key, _, value = line.partition(":")
            if key in fields:
                fields[key] = int(value.split()[0])
    except (OSError, ValueError, IndexError):
        pass
    return fields


def parse_resources(log_text: str) -> dict[str, float] | None:
    """The figures of a stage log's resources line (the last one), or None if it has none."""
    found = _RESOURCES_RE.findall(log_text)
    if not found:
        return None
    return dict(zip(_RESOURCES_KEYS, map(float, found[-1]), strict=True))


def _log_resources() -> None:
    logging.getLogger("mmid").info(RESOURCES_LINE.format(**process_resources()))


def _log_uncaught(kind: type[BaseException], value: BaseException, tb: object) -> None:
    if issubclass(kind, KeyboardInterrupt):
        sys.__excepthook__(kind, value, tb)
        return
    logging.getLogger("mmid").critical("failed: %s: %s", kind.__name__, value,
                                       exc_info=(kind, value, tb))


def limit_threads(n: int) -> None:
    """Hold OpenCV, the BLAS under numpy and numba's parallel loops to ``n`` threads: a rule's
    declared ``threads``.

    All three otherwise start a thread per core in every job, so two single-threaded jobs on a
    two-core machine (or a one-core cluster slot) would each run several; OpenBLAS's idle
    threads also spin: calibration spent 10 of its 35 CPU-seconds that way.
    """
    import cv2
    from threadpoolctl import threadpool_limits

    n = max(1, int(n))
    cv2.setNumThreads(n)
    threadpool_limits(limits=n)
    if "numba" in sys.modules:
        import numba

        numba.set_num_threads(min(n, numba.config.NUMBA_NUM_THREADS))
    else:
        # numba reads it when it is imported; a stage that never imports numba (sync, export,
        # the baseline) does not pay its import here
        os.environ["NUMBA_NUM_THREADS"] = str(n)


def import_numba() -> None:
    """Import numba without the scipy.linalg it imports only to see whether a BLAS is there
    (0.2-0.3 s of every process that imports it, half of numba's own import).

    numba uses that answer only to pick the inner product of np.correlate and np.convolve,
    which no kernel here calls; a kernel calling BLAS (np.dot) still imports scipy when it
    is compiled, and a later ``import scipy.linalg`` is unaffected. Without effect where
    numba or scipy.linalg is loaded already.
    """
    blas = "scipy.linalg.cython_blas"
    if "numba" in sys.modules or blas in sys.modules:
        return
    sys.modules[blas] = None  # type: ignore[assignment]  # numba's probe: ImportError
    try:
        import numba  # noqa: F401
        import numba.np.arraymath  # noqa: F401  # the probe, else run at the first kernel
    finally:
        del sys.modules[blas]
