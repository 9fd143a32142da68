"""The `mmid` command line."""

import subprocess
import sys

from helpers import ROOT as PROJECT_ROOT

from mmid.cli import build_parser, main


def test_help_lists_stage_commands():
    text = build_parser().format_help()
    assert "config" in text


def test_config_command_validates(capsys, monkeypatch):
    monkeypatch.chdir(PROJECT_ROOT)
    assert main(["config"]) == 0
    assert "valid" in capsys.readouterr().out


def test_config_error_exits_nonzero(tmp_path, capsys):
    bad = tmp_path / "c.yaml"
    bad.write_text("bogus: 1\n")
    assert main(["config", "--config", str(bad)]) == 1
    assert "bogus" in capsys.readouterr().err


def test_console_script_runs():
    r = subprocess.run([sys.executable, "-m", "mmid.cli", "--version"],
                       capture_output=True, text=True)
    assert r.returncode == 0 and "mmid" in r.stdout
