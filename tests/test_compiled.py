"""The compiled laws' own arithmetic against independent references: the leader's lengths
are CPython's math.hypot and its angle wraps math.remainder, bit for bit; the kernels
compile and run where their cache folder cannot be written."""

from __future__ import annotations

import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np

from coop_manip.agents.compiled import _py_hypot, _remainder

ROOT = Path(__file__).resolve().parent.parent


def test_the_kernels_hypot_is_pythons() -> None:
    """The leader's kernel uses CPython's math.hypot (not the C library's), bit for bit."""
    rng = np.random.default_rng(3)
    values = np.concatenate([
        rng.normal(size=(20000, 2)),
        rng.normal(size=(5000, 2)) * np.exp(rng.uniform(-700, 700, size=(5000, 2))),
        [[0.0, 0.0], [-0.0, 5.0], [3.0, 4.0], [1e-310, 3e-310], [np.inf, np.nan], [np.nan, 1.0]],
    ])  # fmt: skip
    for a, b in values.tolist():
        want = math.hypot(a, b)
        assert _py_hypot(a, b) == want or (math.isnan(want) and math.isnan(_py_hypot(a, b)))


def test_the_kernels_remainder_is_pythons() -> None:
    """The yaw error's wrap is math.remainder(x, 2 pi), bit for bit (ties included)."""
    rng = np.random.default_rng(4)
    values = np.concatenate([
        rng.normal(size=5000), rng.normal(size=5000) * 1e3, rng.normal(size=100) * 1e300,
        np.arange(-8, 9) * math.pi, [0.0, -0.0, 5e-324],
    ])  # fmt: skip
    for x in values.tolist():
        want, got = math.remainder(x, 2.0 * math.pi), _remainder(x, 2.0 * math.pi)
        assert got == want and math.copysign(1.0, got) == math.copysign(1.0, want), x


def test_a_checkout_without_a_writable_cache_runs_quietly(tmp_path: Path) -> None:
    """Where numba can write no cache (here: a file where each `__pycache__` folder would be,
    and where the user's cache folder would be; what a read-only checkout and home give,
    even to root), the kernels compile in memory: `compiled`'s decorator falls back to no
    cache, and a short run succeeds with nothing on stderr."""
    copy = tmp_path / "checkout"
    for name in ("coop_manip", "models"):
        shutil.copytree(ROOT / name, copy / name, ignore=shutil.ignore_patterns("__pycache__"))
    for folder in [copy / "coop_manip", *(copy / "coop_manip").rglob("*")]:
        if folder.is_dir():
            (folder / "__pycache__").touch()
    (tmp_path / "no-cache").touch()
    env = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_")}
    env |= {"PYTHONPATH": str(copy), "XDG_CACHE_HOME": str(tmp_path / "no-cache")}
    check = "import coop_manip.agents.compiled as c; print(type(c.team_kernel._cache).__name__)"
    cache = subprocess.run(
        [sys.executable, "-c", check],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        check=True,
    )
    assert cache.stdout.strip() == "NullCache", cache.stdout
    done = subprocess.run(
        [sys.executable, "-W", "always", "-m", "coop_manip", "run", "cb-ants", "--set",
         "sim.duration=0.2", "--out", str(tmp_path / "run.mcap")],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert not done.stderr.strip(), done.stderr
