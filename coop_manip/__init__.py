"""coop-manip: cooperative mobile manipulation with implicit communication.

N robots carry an object; robot 1 (the leader) alone knows the path, the followers feel the
object through their own wrist force/torque sensor and the motion at their own attachment
point (Force-ANTS: CB-ANTS for dragged objects, P-ANTS for objects on a rolling platform).

    from coop_manip import load_scenario, simulate, read_log

The names below are the stages' public entry points, imported when first used (importing
the package alone loads neither numpy nor MuJoCo).
"""

from __future__ import annotations

import importlib
from typing import Any

__version__ = "0.1.0"

_PUBLIC = {
    "load_scenario": "coop_manip.config.scenario",
    "Scenario": "coop_manip.config.scenario",
    "build_scene": "coop_manip.world.scene",
    "Episode": "coop_manip.runner.episode",
    "EpisodeBatch": "coop_manip.runner.batch",
    "simulate": "coop_manip.runner.simulation",
    "simulate_batch": "coop_manip.runner.simulation",
    "read_log": "coop_manip.record.log",
    "LeaderEnv": "coop_manip.runner.env",
    "TeamEnv": "coop_manip.runner.env",
    "run_sweep": "coop_manip.runner.sweep",
}
__all__ = ["__version__", *_PUBLIC]


def __getattr__(name: str) -> Any:
    if name in _PUBLIC:
        return getattr(importlib.import_module(_PUBLIC[name]), name)
    raise AttributeError(f"module 'coop_manip' has no attribute {name!r}")
