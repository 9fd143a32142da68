"""The CPU level every writing process holds its libraries to (mmid.cpu_level)."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import pytest

from mmid.cpu_level import (
    OPENCV_VAR,
    V3_FLAGS,
    cpu_flags,
    is_x86_64,
    pin_environment,
    pinned_environment,
    require_pinned,
)
from mmid.errors import CpuLevelUnmet

HOST = cpu_flags()
AVX512 = V3_FLAGS | {"avx512f", "avx512cd", "avx512bw", "avx512dq", "avx512vl"}
x86_v3 = pytest.mark.skipif(not is_x86_64() or HOST is None or not V3_FLAGS <= HOST,
                            reason="needs an x86-64-v3 Linux machine")


def _run(code: str, **env: str) -> subprocess.CompletedProcess:
    environ = {k: v for k, v in os.environ.items() if k != "MMID_CPU_LEVEL"}
    for var in pinned_environment(HOST):  # a fresh process, as a user starts one
        environ.pop(var, None)
    environ.update(env)
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], env=environ,
                          capture_output=True, text=True, timeout=300)


def test_opencv_is_told_only_of_the_avx512_groups_the_machine_has():
    assert pinned_environment(frozenset(V3_FLAGS))[OPENCV_VAR] == ""
    assert pinned_environment(None)[OPENCV_VAR] == ""
    groups = pinned_environment(frozenset(AVX512))[OPENCV_VAR].split(",")
    assert groups == ["AVX512-COMMON", "AVX512-SKX"]


def test_the_opt_out_sets_nothing_and_says_so(monkeypatch, caplog):
    env = {"MMID_CPU_LEVEL": "host"}
    assert pin_environment(env) == {} and env == {"MMID_CPU_LEVEL": "host"}
    monkeypatch.setenv("MMID_CPU_LEVEL", "host")
    assert "not held" in require_pinned(frozenset())


@pytest.mark.skipif(not is_x86_64(), reason="the level is defined for x86-64")
def test_a_machine_below_the_level_is_refused_with_the_flags_it_lacks(monkeypatch, tmp_path):
    monkeypatch.delenv("MMID_CPU_LEVEL", raising=False)
    with pytest.raises(CpuLevelUnmet, match="avx2, fma"):
        require_pinned(V3_FLAGS - {"avx2", "fma"})
    # and before anything is set, so that numba never compiles AVX2 for it
    cpuinfo = tmp_path / "cpuinfo"
    cpuinfo.write_text("processor\t: 0\nflags\t\t: " + " ".join(sorted(V3_FLAGS - {"avx2"}))
                       + "\n")
    monkeypatch.setattr("mmid.cpu_level.cpu_flags", lambda: cpu_flags(cpuinfo))
    env: dict[str, str] = {}
    with pytest.raises(CpuLevelUnmet, match="avx2"):
        pin_environment(env)
    assert env == {}


@x86_v3
def test_a_library_held_elsewhere_is_named(monkeypatch):
    monkeypatch.delenv("MMID_CPU_LEVEL", raising=False)
    pin_environment()
    monkeypatch.setenv("OPENBLAS_CORETYPE", "SkylakeX")
    with pytest.raises(CpuLevelUnmet, match="OPENBLAS_CORETYPE"):
        require_pinned()


@x86_v3
def test_a_fresh_process_holds_every_library_to_the_level():
    out = _run("""
        from mmid.cpu_level import pin_environment, require_pinned
        pin_environment()
        import cv2, numba, numpy, threadpoolctl, torch
        from numba.core import config
        from numpy._core._multiarray_umath import __cpu_features__ as f
        require_pinned()
        blas = {i["architecture"] for i in threadpoolctl.threadpool_info()
                if i["internal_api"] == "openblas"}
        print(f["X86_V3"], f["X86_V4"], config.CPU_NAME, cv2.checkHardwareSupport(256),
              torch.backends.cpu.get_cpu_capability(), sorted(blas))
    """)
    assert out.returncode == 0, out.stderr
    v3, v4, numba_cpu, skx, torch_cap, blas = out.stdout.split(maxsplit=5)
    assert (v3, v4, numba_cpu, skx, torch_cap) == ("True", "False", "haswell", "False", "AVX2")
    assert blas.strip() == "['Haswell']"


@x86_v3
@pytest.mark.skipif(HOST is None or "avx512f" not in HOST, reason="needs an AVX-512 machine")
def test_numpy_imported_before_the_level_is_held_is_refused():
    out = _run("""
        import numpy
        from mmid.cpu_level import pin_environment, require_pinned
        pin_environment()
        require_pinned()
    """)
    assert out.returncode != 0
    assert "CpuLevelUnmet" in out.stderr and "numpy dispatches to X86_V4" in out.stderr
    assert "OpenBLAS runs its" in out.stderr


@x86_v3
def test_the_command_and_the_stage_scripts_log_the_level():
    out = _run("""
        import sys
        from mmid.cli import main
        sys.exit(main(["config", "--config", "config.yaml"]))
    """)
    assert out.returncode == 0, out.stderr
    assert "CPU level x86-64-v3" in out.stderr
    out = _run("""
        from mmid.runtime import setup_logging
        setup_logging(None)
        import numpy
        from numpy._core._multiarray_umath import __cpu_features__ as f
        print(f["X86_V4"])
    """)
    assert out.returncode == 0 and out.stdout.strip() == "False", out.stderr
    assert "CPU level x86-64-v3" in out.stderr


@pytest.mark.skipif(not is_x86_64(), reason="the level is defined for x86-64")
def test_the_command_tells_a_machine_below_the_level_and_still_helps(monkeypatch, capsys):
    from mmid.cli import main

    monkeypatch.delenv("MMID_CPU_LEVEL", raising=False)
    monkeypatch.setattr("mmid.cpu_level.cpu_flags", lambda: frozenset(V3_FLAGS - {"fma"}))
    with pytest.raises(SystemExit) as help_exit:
        main(["--help"])
    assert help_exit.value.code == 0
    assert main(["config", "--config", "config.yaml"]) == 1
    assert "lacks fma of x86-64-v3" in capsys.readouterr().err
