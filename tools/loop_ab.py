"""PROTOTYPE (numba-proto): the closed loop's cost per physics step with the laws compiled
and in Python, alternated in one process (best of the rounds), beside the bare physics
(`mujoco.rollout` of the same controls, as tools/bench.py)."""

from __future__ import annotations

import sys

from coop_manip.agents import team as team_module
from coop_manip.config.scenario import load_scenario
from coop_manip.runner.simulation import simulate
from coop_manip.world.scene import build_scene, piano_for

sys.path.insert(0, __file__.rsplit("/", 1)[0])
from bench import recorded_controls, rollout_step_seconds  # noqa: E402

counts = [int(c) for c in (sys.argv[1] if len(sys.argv) > 1 else "4,16,64").split(",")]
duration = float(sys.argv[2]) if len(sys.argv) > 2 else 10.0
rounds = int(sys.argv[3]) if len(sys.argv) > 3 else 5
for count in counts:
    overrides = [f"robots.count={count}", f"sim.duration={duration}"]
    if count > 16:
        overrides += piano_for(count, 0.02)
    scenario = load_scenario("cb-ants", overrides)
    scene = build_scene(scenario)
    steps = round(scenario.sim.duration / scenario.sim.timestep)
    controls = recorded_controls(scenario, scene)
    best = {"rollout": 1e9, "python": 1e9, "compiled": 1e9}
    for _ in range(rounds):
        best["rollout"] = min(
            best["rollout"], rollout_step_seconds(scene.model, scene.reset, controls)
        )
        for name, flag in (("python", False), ("compiled", True)):
            team_module.COMPILED = flag
            result = simulate(scenario, scene=scene, out=None, analyse=False)
            best[name] = min(best[name], result.wall_time / steps)
    r = best["rollout"]
    print(
        f"N={count:5d} rollout {r * 1e6:7.1f} us  loop python {best['python'] * 1e6:7.1f} us "
        f"({best['python'] / r:.2f}x)  loop compiled {best['compiled'] * 1e6:7.1f} us "
        f"({best['compiled'] / r:.2f}x)",
        flush=True,
    )
