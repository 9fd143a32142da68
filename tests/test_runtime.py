"""A stage's process: a failure is written to the rule's own log, not only to the terminal."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path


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
