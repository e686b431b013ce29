"""The package installs: a wheel built from the sources, installed non-editable into a fresh
virtual environment, builds its scenes from the MJCF it ships (models/ as package data) and
runs a scenario from the command line, away from the checkout."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SOURCES = ("pyproject.toml", "README.md", "coop_manip", "models")


def test_the_wheel_installs_and_runs_a_scenario(tmp_path: Path) -> None:
    source = tmp_path / "source"  # a copy: the build leaves build/ and *.egg-info behind
    source.mkdir()
    for name in SOURCES:
        if (ROOT / name).is_dir():
            shutil.copytree(
                ROOT / name, source / name, ignore=shutil.ignore_patterns("__pycache__")
            )
        else:
            shutil.copy2(ROOT / name, source / name)
    wheels = tmp_path / "wheels"
    pip = [sys.executable, "-m", "pip", "--disable-pip-version-check", "-qq"]
    # No build isolation: the build backend comes from the test tools (no network needed).
    subprocess.run(
        [*pip, "wheel", "--no-deps", "--no-build-isolation", "-w", wheels, source],
        check=True,
        timeout=300,
    )
    (wheel,) = wheels.glob("coop_manip-*.whl")
    clean = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}  # only the install
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", venv], check=True, timeout=120)
    python = venv / "bin" / "python"
    site = Path(
        subprocess.run(
            [python, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
            check=True,
            capture_output=True,
            text=True,
        ).stdout.strip()
    )
    # The dependencies come from this environment's site-packages, appended after the new
    # environment's own (a path in a .pth file: this environment's editable hook stays out).
    ours = dict.fromkeys([sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]])
    (site / "dependencies.pth").write_text("\n".join(ours) + "\n")
    subprocess.run(
        [*pip, "--python", python, "install", "--no-deps", wheel], check=True, timeout=300
    )

    where = subprocess.run(
        [python, "-c", "import coop_manip.world.scene as s; print(s.__file__); print(s.MODELS)"],
        cwd=tmp_path,
        env=clean,
        check=True,
        capture_output=True,
        text=True,
    ).stdout.split()
    assert all(Path(p).is_relative_to(site) for p in where), where  # not the checkout's
    run = subprocess.run(
        [python, "-m", "coop_manip", "run", "p-ants", "--set", "sim.duration=0.5", "--out",
         "run.mcap"],
        cwd=tmp_path,
        env=clean,
        capture_output=True,
        text=True,
        timeout=300,
    )  # fmt: skip
    assert run.returncode == 0, run.stderr
    assert (tmp_path / "run.mcap").stat().st_size > 0
