"""Closed-loop cost per physics step against bare mj_step on the same compiled model.

    python tools/bench.py                      # N = 4, 16, 64: ratios, no log and with log
    python tools/bench.py --counts 4 --duration 20 --markdown

For each robot count it builds the CB-ANTS scene once, then in this one process times:
  bare      mj_step alone on that model, replaying the motor commands that the closed loop
            produced (recorded in an untimed run first), so that the physics does the same
            work as in the loop (the object slides, the same contacts); the replay's only
            extra is one `data.ctrl[:] = u` per step;
  loop      the full loop (sense -> control -> actuate -> mj_step), no log;
  loop+log  the same with the MCAP log at the scenario's log rate (50 Hz), Foxglove on.
It prints microseconds per step and the ratios to bare, plus the scene build time. Machines are
noisy: each figure is the best of --repeats runs. Not a test: nothing is asserted.
"""

from __future__ import annotations

import argparse
import os
import platform
import tempfile
import time
from pathlib import Path

import mujoco
import numpy as np

from coop_manip import simulation
from coop_manip.scenario import load_scenario
from coop_manip.scene import build_scene, piano_for
from coop_manip.simulation import simulate


def recorded_controls(scenario, scene) -> np.ndarray:
    """The loop's motor commands, one row per physics step (an untimed recording run)."""
    recorded = []
    original = simulation.actuate

    def recording(scene, data, force, torque):
        original(scene, data, force, torque)
        recorded.append(data.ctrl.copy())

    simulation.actuate = recording
    try:
        simulate(scenario, scene=scene, analyse=False)
    finally:
        simulation.actuate = original
    return np.array(recorded)


def bare_step_seconds(model: mujoco.MjModel, reset, controls: np.ndarray) -> float:
    data = mujoco.MjData(model)
    reset(data)
    start = time.perf_counter()
    for u in controls:
        data.ctrl[:] = u
        mujoco.mj_step(model, data)
    return (time.perf_counter() - start) / len(controls)


def loop_step_seconds(scenario, scene, steps: int, out: Path | None) -> float:
    result = simulate(scenario, scene=scene, out=out, analyse=False)
    return result.wall_time / steps


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--counts", default="4,16,64", help="robot counts, comma-separated")
    parser.add_argument("--duration", type=float, default=10.0, help="simulated seconds per run")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--scenario", default="cb-ants")
    parser.add_argument("--markdown", action="store_true", help="print a Markdown table")
    args = parser.parse_args()

    if args.markdown:
        print(
            f"Machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
            f"Python {platform.python_version()}, MuJoCo {mujoco.__version__}; "
            f"{args.scenario}, {args.duration:g} s simulated, 2 ms step, best of {args.repeats}."
        )
        print()
        print(
            "| N | build (s) | bare mj_step (us) | loop (us) | loop / bare | loop + log (us) "
            "| (loop + log) / bare | real time (loop + log) |"
        )
        print("|---|---|---|---|---|---|---|---|", flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        for count in (int(c) for c in args.counts.split(",")):
            overrides = [f"robots.count={count}", f"sim.duration={args.duration}"]
            if count > 16:  # a piano large enough for them (Wang & Schwager's piano)
                overrides += piano_for(count, 0.02)
            scenario = load_scenario(args.scenario, overrides)
            started = time.perf_counter()
            scene = build_scene(scenario)
            build = time.perf_counter() - started
            steps = round(scenario.sim.duration / scenario.sim.timestep)
            controls = recorded_controls(scenario, scene)
            bare = min(
                bare_step_seconds(scene.model, scene.reset, controls) for _ in range(args.repeats)
            )
            loop = min(loop_step_seconds(scenario, scene, steps, None) for _ in range(args.repeats))
            out = Path(tmp) / "bench.mcap"
            logged = min(
                loop_step_seconds(scenario, scene, steps, out) for _ in range(args.repeats)
            )
            real_time = scenario.sim.timestep / logged
            if args.markdown:
                print(
                    f"| {count} | {build:.3f} | {bare * 1e6:.1f} | {loop * 1e6:.1f} | "
                    f"{loop / bare:.2f}x | {logged * 1e6:.1f} | {logged / bare:.2f}x | "
                    f"{real_time:.2f}x |",
                    flush=True,
                )
            else:
                print(
                    f"N={count:5d}  build {build:6.3f} s  bare {bare * 1e6:8.1f} us  "
                    f"loop {loop * 1e6:8.1f} us ({loop / bare:5.2f}x)  "
                    f"loop+log {logged * 1e6:8.1f} us ({logged / bare:5.2f}x)  "
                    f"real-time {real_time:6.2f}x",
                    flush=True,
                )


if __name__ == "__main__":
    main()
