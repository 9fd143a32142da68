"""A built wheel, installed outside the checkout, works: on the base install (numpy and pyarrow
alone) for reading and verifying a release, with the pipeline extra for the config."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy
import pyarrow
import pytest
from helpers import ROOT

pytestmark = pytest.mark.slow


def _run(args: list[str], cwd: Path, pythonpath: list[Path], isolated: bool,
         check: bool = True) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTHON")}
    env["PYTHONPATH"] = os.pathsep.join(map(str, pythonpath))
    # -S: no site-packages at all, so only what PYTHONPATH names can be imported
    cmd = [sys.executable, *(["-S"] if isolated else []), *args]
    r = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=300)
    if check and r.returncode != 0:
        raise AssertionError(f"{cmd} exited {r.returncode}:\n{r.stdout}\n{r.stderr}")
    return r


@pytest.fixture(scope="module")
def installed(tmp_path_factory) -> dict[str, Path]:
    """The wheel built from a copy of the sources, installed with ``pip --target``; and a
    directory holding only the base install's dependencies (numpy, pyarrow)."""
    tmp = tmp_path_factory.mktemp("install")
    src = tmp / "src-copy"  # building in the checkout would leave build/ and egg-info there
    src.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, src / name)
    shutil.copytree(ROOT / "src", src / "src",
                    ignore=shutil.ignore_patterns("*.egg-info", "__pycache__"))
    wheels = tmp / "wheels"
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps",
                    "--no-build-isolation", "-w", str(wheels), str(src)], check=True,
                   capture_output=True, timeout=300)
    (wheel,) = wheels.glob("mmid-*.whl")
    site = tmp / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", "--no-deps",
                    "--target", str(site), str(wheel)], check=True, capture_output=True,
                   timeout=300)
    base = tmp / "base-deps"
    base.mkdir()
    for module in (numpy, pyarrow):
        packages = Path(module.__file__).resolve().parents[1]
        for entry in packages.iterdir():
            if entry.name.split("-")[0].split(".")[0] == module.__name__:
                (base / entry.name).symlink_to(entry)
    work = tmp / "elsewhere"  # outside the checkout
    work.mkdir()
    return {"site": site, "base": base, "work": work}


def test_the_wheel_is_what_runs(installed):
    r = _run(["-c", "import mmid; print(mmid.__file__)"], installed["work"],
             [installed["site"], installed["base"]], isolated=True)
    assert Path(r.stdout.strip()).is_relative_to(installed["site"])


def test_help_on_the_base_install(installed):
    r = _run(["-m", "mmid.cli", "--help"], installed["work"],
             [installed["site"], installed["base"]], isolated=True)
    for command in ("config", "ingest", "sync", "render", "verify", "baseline"):
        assert command in r.stdout
    # nothing beyond the base install was needed to list them
    r = _run(["-c", "import sys; from mmid.cli import build_parser; build_parser(); "
              "print(sorted(m for m in ('cv2', 'scipy', 'numba', 'torch', 'yaml', 'rosbags') "
              "if m in sys.modules))"], installed["work"],
             [installed["site"], installed["base"]], isolated=True)
    assert r.stdout.strip() == "[]"


def test_a_stage_command_names_its_missing_extra(installed):
    r = _run(["-m", "mmid.cli", "config", "--config", str(ROOT / "config.yaml")],
             installed["work"], [installed["site"], installed["base"]], isolated=True,
             check=False)
    assert r.returncode == 1
    assert "'pipeline' extra" in r.stderr and "pip install 'mmid[pipeline]'" in r.stderr


def test_config_show_outside_the_checkout(installed):
    work = installed["work"]
    shutil.copy(ROOT / "config.yaml", work / "my-config.yaml")
    shutil.copy(ROOT / "sequences.tsv", work / "my-sheet.tsv")
    r = _run(["-m", "mmid.cli", "config", "--show", "--config", str(work / "my-config.yaml"),
              "--sequences", str(work / "my-sheet.tsv")], work, [installed["site"]],
             isolated=False)
    assert '"export"' in r.stdout and '"deflate_level"' in r.stdout  # defaults filled in


def test_verify_on_the_base_install(installed, small_release):
    release = small_release / "release"
    r = _run(["-m", "mmid.cli", "verify", str(release)], installed["work"],
             [installed["site"], installed["base"]], isolated=True)
    assert "OK" in r.stdout or r.stdout.strip() == "" or "verif" in r.stdout.lower()
    # and a damaged copy is refused, naming the file
    import shutil as _sh
    bad = installed["work"] / "damaged"
    _sh.copytree(release, bad, copy_function=_sh.copy)
    sample = sorted(bad.rglob("samples/*/*.npz"))[0]
    data = bytearray(sample.read_bytes())
    data[-40] ^= 0xFF
    sample.write_bytes(bytes(data))
    r = _run(["-m", "mmid.cli", "verify", str(bad)], installed["work"],
             [installed["site"], installed["base"]], isolated=True, check=False)
    assert r.returncode != 0 and sample.name in r.stdout + r.stderr
