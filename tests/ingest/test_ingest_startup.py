"""The ``mmid ingest`` process's start-up: what a small recording's whole run mostly costs
(benchmarks/bench_ingest.py --sections process measures it). Each check runs in a fresh
interpreter, since what a process has imported is the point."""

from __future__ import annotations

import subprocess
import sys
import textwrap

from helpers.ingest_bags import rig_bag


def _run(code: str) -> str:
    res = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], check=True,
                         capture_output=True, text=True)
    return res.stdout.strip().splitlines()[-1]


def test_ingest_of_raw_layouts_imports_neither_scipy_linalg_nor_opencv(tmp_path):
    bag, _ = rig_bag(tmp_path / "rig.bag", "ros1")  # rgb8, 16UC1, mono8: no decoder needed
    out = _run(f"""
        import sys
        from mmid.cli import main
        assert main(["ingest", {str(bag)!r}, {str(tmp_path / "out")!r}]) == 0
        print(sorted(m for m in ("scipy.linalg", "cv2", "matplotlib") if m in sys.modules))
    """)
    assert out == "[]"
    assert (tmp_path / "out" / "report.json").is_file()


def test_numba_imported_so_still_compiles_blas_kernels_and_scipy_imports():
    out = _run("""
        import sys
        import numpy as np
        from mmid.runtime import import_numba
        import_numba()
        assert "scipy.linalg" not in sys.modules and "scipy.linalg.cython_blas" not in sys.modules
        import numba
        dot = numba.njit(lambda a, b: np.dot(a, b))
        import scipy.linalg
        a = np.arange(4.0).reshape(2, 2)
        print(bool(np.allclose(dot(a, a), a @ a)), scipy.linalg.det(a))
    """)
    assert out == "True -2.0"
