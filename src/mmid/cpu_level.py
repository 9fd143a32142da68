"""One code path per library on every machine of an architecture: the CPU level mmid's bytes
are defined at.

numpy, numba, OpenCV, OpenBLAS, PyTorch (its oneDNN and MKL) and Arrow each pick their SIMD
kernels for the CPU they run on. Kernels of different widths round differently: on an AVX-512
machine numpy's exp, log and power, OpenBLAS's gemm and solve and oneDNN's convolutions give
other last bits than on an AVX2 one (benchmarks/history/determinism.md), so a synthetic
recording's events, and every byte after them, would depend on the machine that made them. So
every process that writes holds all of them to x86-64-v3 (AVX2 and FMA: Intel from Haswell,
2013, AMD from Zen) through their own environment variables, which each reads when it is
loaded:

- ``pin_environment(environ)``: the variables, into ``environ`` (the process's by default):
  the Snakefile, the ``mmid`` command and each workflow script set them before numpy is
  imported, and every process they start inherits them.
- ``require_pinned()``: what a stage checks at its start: the machine reaches the level, and
  the libraries it has already loaded run at it; ``CpuLevelUnmet`` says which does not.
- ``MMID_CPU_LEVEL=host`` opts out: every library at the machine's own best, faster on AVX-512
  machines, and bytes that only this kind of machine reproduces (the stage logs a warning).

The level is defined for x86-64 only; elsewhere nothing is pinned, and the stage logs that its
bytes may depend on the machine. This module imports only the standard library, so that it can
run before the libraries it pins.
"""

from __future__ import annotations

import logging
import os
import platform
import sys
from collections.abc import MutableMapping
from pathlib import Path

from mmid.errors import CpuLevelUnmet

log = logging.getLogger(__name__)

LEVEL = "x86-64-v3"
OPT_OUT_VAR = "MMID_CPU_LEVEL"
OPT_OUT = "host"

# The CPU flags (/proc/cpuinfo's names) x86-64-v3 requires.
V3_FLAGS = frozenset({"avx", "avx2", "bmi1", "bmi2", "f16c", "fma", "abm", "movbe", "xsave"})

# Each library's own switch. numpy: its dispatch targets above x86-64-v3 off. numba: code for
# Haswell's features alone (an empty feature list keeps the CPU name's own). OpenBLAS: the
# Haswell kernels. PyTorch: ATen's AVX2 kernels, oneDNN at AVX2, MKL's AVX2 code path. Arrow:
# its AVX2 kernels.
_X86_ENV = {
    "NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512_ICL AVX512_SPR",
    "NUMBA_CPU_NAME": "haswell",
    "NUMBA_CPU_FEATURES": "",
    "OPENBLAS_CORETYPE": "Haswell",
    "ATEN_CPU_CAPABILITY": "avx2",
    "ONEDNN_MAX_CPU_ISA": "AVX2",
    "MKL_CBWR": "AVX2",
    "ARROW_USER_SIMD_LEVEL": "AVX2",
}
OPENCV_VAR = "OPENCV_CPU_DISABLE"
# OpenCV's AVX-512 dispatch groups and the CPU flags each needs: only those the machine has are
# named, since OpenCV warns on every import about a group it could not have used anyway.
_OPENCV_GROUPS = {
    "AVX512-COMMON": {"avx512f", "avx512cd"},
    "AVX512-SKX": {"avx512f", "avx512cd", "avx512bw", "avx512dq", "avx512vl"},
    "AVX512-CLX": {"avx512f", "avx512cd", "avx512bw", "avx512dq", "avx512vl", "avx512_vnni"},
    "AVX512-ICL": {"avx512f", "avx512cd", "avx512bw", "avx512dq", "avx512vl", "avx512_vnni",
                   "avx512ifma", "avx512vbmi", "avx512_vbmi2", "avx512_bitalg",
                   "avx512_vpopcntdq"},
}
# OpenCV's identifiers of those groups (cv::checkHardwareSupport)
_OPENCV_GROUP_IDS = {"AVX512-COMMON": 257, "AVX512-SKX": 256, "AVX512-CLX": 261,
                     "AVX512-ICL": 262}
_OPENCV_AVX2 = 11
_NUMPY_ABOVE = ("X86_V4", "AVX512_ICL", "AVX512_SPR")


def is_x86_64() -> bool:
    return platform.machine().lower() in ("x86_64", "amd64")


def opted_out(environ: MutableMapping[str, str] | None = None) -> bool:
    environ = os.environ if environ is None else environ
    return environ.get(OPT_OUT_VAR, "").strip().lower() == OPT_OUT


def cpu_flags(cpuinfo: str | Path = "/proc/cpuinfo") -> frozenset[str] | None:
    """The first CPU's flags, or None where the file cannot be read (not Linux)."""
    try:
        text = Path(cpuinfo).read_text(errors="replace")
    except OSError:
        return None
    for line in text.splitlines():
        key, _, value = line.partition(":")
        if key.strip() == "flags":
            return frozenset(value.split())
    return None


def pinned_environment(flags: frozenset[str] | None) -> dict[str, str]:
    """The variables that hold every library to the level, on a machine with ``flags``."""
    env = dict(_X86_ENV)
    groups = [g for g, need in _OPENCV_GROUPS.items() if flags is not None and need <= flags]
    env[OPENCV_VAR] = ",".join(groups)
    return env


def pin_environment(environ: MutableMapping[str, str] | None = None) -> dict[str, str]:
    """Set the level's variables in ``environ`` (the process's by default); returns what it set.

    Nothing is set where the machine is not x86-64 or ``MMID_CPU_LEVEL=host`` opts out. A value
    already there is replaced: a library held to another level makes other bytes. A machine
    below the level raises ``CpuLevelUnmet`` here, before numba would compile instructions it
    does not have.
    """
    environ = os.environ if environ is None else environ
    if opted_out(environ) or not is_x86_64():
        return {}
    flags = cpu_flags()
    _require_flags(flags)
    env = pinned_environment(flags)
    if not env[OPENCV_VAR]:
        del env[OPENCV_VAR]
    environ.update(env)
    return env


def _require_flags(flags: frozenset[str] | None) -> None:
    if flags is not None and not V3_FLAGS <= flags:
        missing = ", ".join(sorted(V3_FLAGS - flags))
        raise CpuLevelUnmet(f"this machine's CPU lacks {missing} of {LEVEL}, the level mmid's "
                            f"bytes are defined at; set {OPT_OUT_VAR}={OPT_OUT} to run anyway "
                            "(its bytes will differ from other machines')")


def _loaded_problems(flags: frozenset[str] | None) -> list[str]:
    """What the libraries already loaded in this process run at, where it is not the level."""
    problems = []
    want = pinned_environment(flags)
    for var, value in want.items():
        if var != OPENCV_VAR and os.environ.get(var) != value:
            problems.append(f"{var} is {os.environ.get(var)!r}, not {value!r}")
    if "numpy" in sys.modules:
        from numpy._core._multiarray_umath import __cpu_features__ as features

        on = [t for t in _NUMPY_ABOVE if features.get(t)]
        if on:
            problems.append(f"numpy dispatches to {', '.join(on)} (it was imported before "
                            "NPY_DISABLE_CPU_FEATURES was set)")
        if not features.get("X86_V3"):
            problems.append("numpy runs below X86_V3 (NPY_DISABLE_CPU_FEATURES named it when "
                            "numpy was imported)")
        from threadpoolctl import threadpool_info

        blas = sorted({str(i.get("architecture")) for i in threadpool_info()
                       if i.get("internal_api") == "openblas"} - {"Haswell"})
        if blas:
            problems.append(f"OpenBLAS runs its {', '.join(blas)} kernels (it was loaded "
                            "before OPENBLAS_CORETYPE was set)")
    if "numba" in sys.modules:
        from numba.core import config

        if (config.CPU_NAME, config.CPU_FEATURES) != ("haswell", ""):
            problems.append(f"numba compiles for {config.CPU_NAME or 'this machine'} (it was "
                            "imported before NUMBA_CPU_NAME was set)")
    if "cv2" in sys.modules:
        import cv2

        on = [g for g in want[OPENCV_VAR].split(",")
              if g and cv2.checkHardwareSupport(_OPENCV_GROUP_IDS[g])]
        if on:
            problems.append(f"OpenCV dispatches to {', '.join(on)} (it was imported before "
                            f"{OPENCV_VAR} was set)")
        if not cv2.checkHardwareSupport(_OPENCV_AVX2):
            problems.append(f"OpenCV runs below AVX2 ({OPENCV_VAR} named it when OpenCV was "
                            "imported)")
    if "torch" in sys.modules:
        import torch

        cap = torch.backends.cpu.get_cpu_capability()
        if cap != "AVX2":
            problems.append(f"PyTorch runs its {cap} kernels (it was imported before "
                            "ATEN_CPU_CAPABILITY was set)")
    return problems


def require_pinned(flags: frozenset[str] | None = None) -> str:
    """Check that this process makes the level's bytes; returns a line for the stage's log.

    Raises ``CpuLevelUnmet`` where the machine lacks a flag of x86-64-v3 (``flags``: its CPU
    flags, read from /proc/cpuinfo when not given), or a library this process has already
    loaded runs at another level. With ``MMID_CPU_LEVEL=host``, or on another architecture,
    nothing is held and the line says so (logged as a warning).
    """
    if opted_out():
        line = (f"CPU level not held ({OPT_OUT_VAR}={OPT_OUT}): every library at this "
                "machine's best; its bytes are reproduced only on machines like it")
        log.warning(line)
        return line
    if not is_x86_64():
        line = (f"CPU level: none defined for {platform.machine()}; the libraries run at this "
                "machine's best, and bytes may differ between machines of its kind")
        log.warning(line)
        return line
    flags = cpu_flags() if flags is None else flags
    _require_flags(flags)
    problems = _loaded_problems(flags)
    if problems:
        raise CpuLevelUnmet(f"this process does not run at {LEVEL}: " + "; ".join(problems)
                            + ". Start it through the workflow, the mmid command or a "
                            "script that calls mmid.cpu_level.pin_environment() before "
                            "importing numpy")
    line = f"CPU level {LEVEL}: numpy, numba, OpenCV, OpenBLAS, PyTorch and Arrow held to it"
    log.info(line)
    return line
