"""A stage's process: a failure is written to the rule's own log, not only to the terminal;
its threads are the rule's."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest


def test_an_uncaught_error_lands_in_the_log_with_its_traceback(tmp_path: Path):
    log = tmp_path / "logs" / "stage.log"
    code = ("from mmid.runtime import setup_logging\n"
            f"setup_logging({str(log)!r})\n"
            "from mmid.errors import ConfigError\n"
            "raise ConfigError('sequences.tsv:3 (recording r): bad seed')\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 1
    text = log.read_text()
    assert "ConfigError: sequences.tsv:3 (recording r): bad seed" in text
    assert "Traceback" in text
    assert r.stderr.count("Traceback") == 1  # once on the terminal, not twice


@pytest.mark.parametrize("numba_first", [False, True])
def test_a_rules_threads_hold_opencv_the_blas_and_numba(numba_first: bool):
    code = ("import os, sys; os.environ['NUMBA_NUM_THREADS'] = '3'\n"
            + ("import numba\n" if numba_first else "")
            + "from mmid.runtime import limit_threads\n"
            "limit_threads(1)\n"
            "print('numba' in sys.modules)\n"
            "import cv2, numba\n"
            "from threadpoolctl import threadpool_info\n"
            "blas = {p['num_threads'] for p in threadpool_info() if p['user_api'] == 'blas'}\n"
            "print(cv2.getNumThreads(), numba.get_num_threads(), sorted(blas))\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    # a process that had not imported numba still has not: its threads wait for its import
    assert r.stdout.split() == [str(numba_first), "1", "1", "[1]"]


def test_a_stage_log_ends_with_the_kernels_cpu_and_peak_memory(tmp_path: Path):
    from mmid.runtime import parse_resources

    log = tmp_path / "stage.log"
    # 200 MB held at once, written and read back: the kernel sees them however short the process
    code = ("from mmid.runtime import setup_logging\n"
            f"setup_logging({str(log)!r})\n"
            "b = bytearray(200_000_000)\n"
            "for i in range(0, len(b), 4096): b[i] = 1\n"
            f"open({str(tmp_path / 'out.bin')!r}, 'wb').write(b)\n"
            f"open({str(tmp_path / 'out.bin')!r}, 'rb').read()\n")
    subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    figures = parse_resources(log.read_text())
    assert figures is not None
    assert 200 < figures["max_rss_mb"] < 650  # the buffer, and the read-back copy beside it
    assert figures["cpu_s"] > 0
    assert 200 <= figures["written_mb"] < 201 and 200 <= figures["read_mb"] < 230
    assert parse_resources("no such line") is None


def test_a_failed_stage_still_logs_its_resources(tmp_path: Path):
    from mmid.runtime import parse_resources

    log = tmp_path / "stage.log"
    code = ("from mmid.runtime import setup_logging\n"
            f"setup_logging({str(log)!r})\n"
            "raise RuntimeError('boom')\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 1
    text = log.read_text()
    assert text.index("RuntimeError: boom") < text.index("resources (kernel)")
    assert parse_resources(text) is not None


def test_a_jobs_peak_is_its_own_not_the_size_of_the_process_that_started_it(tmp_path: Path):
    """Linux carries ru_maxrss across execve; a job Snakemake forks and execs must not report
    Snakemake's size."""
    from mmid.runtime import parse_resources

    log = tmp_path / "stage.log"
    child = ("from mmid.runtime import setup_logging\n"
             f"setup_logging({str(log)!r})\n")
    parent = ("import os, subprocess, sys\n"
              "big = bytearray(600_000_000)\n"
              "for i in range(0, len(big), 4096): big[i] = 1\n"
              f"subprocess.run([sys.executable, '-c', {child!r}], check=True)\n")
    subprocess.run([sys.executable, "-c", parent], check=True)
    figures = parse_resources(log.read_text())
    assert figures is not None and figures["max_rss_mb"] < 300
