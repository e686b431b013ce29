"""Closed-loop cost per physics step against `mujoco.rollout` on the same compiled model.

    python tools/bench.py                      # N = 4, 16, 64
    python tools/bench.py --counts 4,1000 --duration 4 --markdown    # docs/performance.md's table
    python tools/bench.py --counts 1000 --set object.skid_spacing=1.0  # any scenario override
    python tools/bench.py --batch 1,16,64 --counts 4,64                # S simulations at once
    python tools/bench.py --env 1,16,64 --counts 4 --duration 4        # S agent environments

For each robot count it builds the CB-ANTS scene once (a piano large enough for the team
beyond 16 robots), records the closed loop's motor commands in an untimed run, then in this
one process times:
  rollout   bare physics: `mujoco.rollout` from the same initial state with those per-step
            controls, MuJoCo stepping with no Python, so that the physics does the same work
            as in the loop (the object slides, the same contacts); the ratios are to it;
  mj_step   the same replay as a Python loop of `data.ctrl[:] = u; mj_step`;
  loop      the full loop (sense -> control -> actuate -> mj_step), no log;
  log 50    the same with the MCAP log at the default rate (50 Hz), Foxglove channels on;
  log 100   the same at 100 Hz.
It prints microseconds per step, the ratios to rollout, what the 100 Hz log adds to the loop,
the real-time factor (simulated time / wall time, 2 ms step) and the scene build time.
Machines are noisy: the five are timed in turn, --repeats rounds, and each figure is the best
of its rounds. Not a test: nothing is asserted.

With --batch S,...: for each robot count and each S, S simulations that differ in a
parameter (the object's mass, 1 % apart: each its own compiled model), timed in turn:
  rollout   `mujoco.rollout` of the S simulations (their models, their own recorded
            controls): MuJoCo stepping with no Python;
  batch     `runner.batch.EpisodeBatch.run`: the closed loop of all S, no log, one
            compiled call of the laws and one `Batch.step` a physics step;
  alone     the same S runs one after another (`simulate`, no log);
per simulation step, best of --repeats rounds, with the ratios to rollout taken round by
round (the three timed side by side in each), their median.

With --env S,...: the same S simulations as agent environments (LeaderEnv's task: the agent
leads, the followers keep their laws), the agent a velocity servo on its observation
(`agent_actions`), each action held 10 physics steps, for the whole episode, timed in turn:
  rollout   `mujoco.rollout` of the S simulations with the controls the environments gave
            (recorded in an untimed run): MuJoCo stepping with no Python;
  batch     `runner.env_batch.LeaderEnvBatch.step`, all S in one call an agent step;
  alone     S `LeaderEnv`s stepped one after another;
per simulation step (the policy's own arithmetic not timed), with the ratios to rollout."""

from __future__ import annotations

import argparse
import os
import platform
import tempfile
import time
from pathlib import Path

import mujoco
import numpy as np

from coop_manip.config.scenario import load_scenario
from coop_manip.runner.episode import Episode
from coop_manip.runner.simulation import simulate
from coop_manip.world.scene import build_scene, piano_for


def recorded_controls(scenario, scene) -> np.ndarray:
    """The loop's motor commands, one row per physics step (an untimed run of its Episode)."""
    episode = Episode(scenario, scene)
    recorded = []
    with episode.capturing_warnings():
        while not episode.done:
            episode.advance(episode.control(episode.sense()))
            recorded.append(episode.data.ctrl.copy())
    return np.array(recorded)


def bare_step_seconds(model: mujoco.MjModel, reset, controls: np.ndarray) -> float:
    data = mujoco.MjData(model)
    reset(data)
    start = time.perf_counter()
    for u in controls:
        data.ctrl[:] = u
        mujoco.mj_step(model, data)
    return (time.perf_counter() - start) / len(controls)


def rollout_step_seconds(scenes: list, controls: np.ndarray) -> float:
    """MuJoCo stepping with no Python, per simulation step: `mujoco.rollout` of the S
    simulations of `scenes` (each on its own model, from its initial state) with their own
    per-step controls, `controls` (S, T, nu)."""
    import mujoco.rollout

    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    models = [scene.model for scene in scenes]
    data = mujoco.MjData(models[0])
    states = np.empty((len(scenes), mujoco.mj_stateSize(models[0], spec)))
    for k, scene in enumerate(scenes):
        scene.reset(data)
        mujoco.mj_getState(models[k], data, states[k], spec)
    start = time.perf_counter()
    mujoco.rollout.rollout(models, data, states, controls)
    return (time.perf_counter() - start) / (controls.shape[0] * controls.shape[1])


def loop_step_seconds(scenario, scene, steps: int, out: Path | None) -> float:
    result = simulate(scenario, scene=scene, out=out, analyse=False)
    return result.wall_time / steps


def table_heading(args: argparse.Namespace, simulated: str) -> None:
    """The machine, the setup and the head of a --batch or --env table."""
    print(
        f"Machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"Python {platform.python_version()}, MuJoCo {mujoco.__version__}; {args.scenario}, "
        f"{args.duration:g} s {simulated}, 2 ms step, {args.repeats} rounds; us per "
        "simulation step, the best round's; ratios: the median of the rounds' own."
    )
    print()
    print("| N | S | rollout (us) | batch (us) | batch / rollout | alone / rollout |")
    print("|---|---|---|---|---|---|", flush=True)


def mass_apart(args: argparse.Namespace, sizes: str, extra: tuple[str, ...] = ()):
    """(N, S, S scenarios) for each robot count and each of `sizes`: the scenario with its
    objects' masses 1 % apart (each its own compiled model)."""
    for count in (int(c) for c in args.counts.split(",")):
        overrides = [f"robots.count={count}", f"sim.duration={args.duration}"]
        if count > 16:
            overrides += piano_for(count, 0.02)
        base = load_scenario(args.scenario, [*overrides, *extra, *args.set])
        for size in (int(s) for s in sizes.split(",")):
            yield (
                count,
                size,
                [
                    base.with_overrides({"object.mass": base.object.mass * (1.0 + 0.01 * k)})
                    for k in range(size)
                ],
            )


def table_row(count: int, size: int, rounds: list[dict[str, float]]) -> None:
    """A row of the --batch or --env table from the rounds' times per simulation step: the
    best of each, and the ratios to rollout taken round by round (each round times the three
    side by side, so a machine that drifts between rounds moves them alike), their median."""
    best = {key: min(r[key] for r in rounds) for key in rounds[0]}
    batch, alone = (
        float(np.median([r[key] / r["rollout"] for r in rounds])) for key in ("batch", "alone")
    )
    print(
        f"| {count} | {size} | {best['rollout'] * 1e6:.2f} | {best['batch'] * 1e6:.2f} | "
        f"{batch:.2f}x | {alone:.2f}x |",
        flush=True,
    )


def batch_rows(args: argparse.Namespace) -> None:
    """The --batch table: per simulation step, the batch and the runs alone against rollout."""
    from coop_manip.runner.batch import EpisodeBatch

    table_heading(args, "simulated")
    for count, size, scenarios in mass_apart(args, args.batch):
        scenes = [build_scene(scenario) for scenario in scenarios]
        pairs = list(zip(scenarios, scenes, strict=True))
        controls = np.stack([recorded_controls(s, c) for s, c in pairs])
        steps = controls.shape[1]
        rounds = []
        for _ in range(args.repeats):
            rollout = rollout_step_seconds(scenes, controls) * size * steps
            batch = EpisodeBatch(scenarios, scenes)
            started = time.perf_counter()
            batch.run([None] * size)
            looped = time.perf_counter() - started
            alone = (
                sum(loop_step_seconds(s, c, steps, None) * steps for s, c in pairs[:4])
                * size
                / min(size, 4)
            )
            timings = {"rollout": rollout, "batch": looped, "alone": alone}
            rounds.append({k: v / (size * steps) for k, v in timings.items()})
        table_row(count, size, rounds)


def agent_actions(timesteps: list) -> np.ndarray:
    """A plain agent for the --env rows: each leader's push matches its attachment point's
    velocity to the path's reference velocity (60 N per m/s), (S, 3)."""
    return np.stack(
        [
            np.r_[
                60.0 * (t.observation["reference_velocity"] - t.observation["contact_velocity"]),
                0.0,
            ]
            for t in timesteps
        ]
    )


def env_seconds(envs, alone: bool) -> float:
    """The wall time of stepping `envs` (a LeaderEnvBatch, or a list of LeaderEnvs stepped
    in turn) through one whole episode with `agent_actions`, the policy not timed."""
    timesteps = [env.reset() for env in envs] if alone else envs.reset()
    spent = 0.0
    while not all(t.last() for t in timesteps):
        actions = agent_actions(timesteps)
        started = time.perf_counter()
        if alone:
            timesteps = [env.step(a) for env, a in zip(envs, actions, strict=True)]
        else:
            timesteps = envs.step(actions)
        spent += time.perf_counter() - started
    return spent


def env_controls(batch) -> np.ndarray:
    """The controls the environments of `batch` (a LeaderEnvBatch) give their physics over
    one episode, (S, T, nu): recorded at each `Batch.step` (of all, or of a part of them) in
    an untimed run."""
    engine = batch.engine
    physics, ctrl = engine.batch, engine._bound["ctrl"]
    recorded: list[list[np.ndarray]] = [[] for _ in range(len(ctrl))]

    class Recording:
        def step(self, ids=None):
            for k in range(len(ctrl)) if ids is None else ids:
                recorded[k].append(ctrl[k].copy())
            physics.step(ids=ids)

        def __getattr__(self, name):
            return getattr(physics, name)

    engine.batch = Recording()
    try:
        env_seconds(batch, alone=False)
    finally:
        engine.batch = physics
    if len({len(steps) for steps in recorded}) != 1:
        raise AssertionError("an environment ended early: the replay needs them all")
    return np.array(recorded)


def env_rows(args: argparse.Namespace) -> None:
    """The --env table: per simulation step, the batched environments and the environments
    alone against rollout."""
    from coop_manip.runner.env import LeaderEnv
    from coop_manip.runner.env_batch import LeaderEnvBatch

    table_heading(args, "episodes")
    for count, size, scenarios in mass_apart(args, args.env, ("log.foxglove=false",)):
        batch = LeaderEnvBatch(scenarios)
        controls = env_controls(batch)
        steps = controls.shape[1]
        rounds = []
        for _ in range(args.repeats):
            rollout = rollout_step_seconds(batch.engine.scenes, controls) * size * steps
            batched = env_seconds(batch, alone=False)
            some = [LeaderEnv(scenario) for scenario in scenarios[:4]]
            alone = env_seconds(some, alone=True) * size / len(some)
            timings = {"rollout": rollout, "batch": batched, "alone": alone}
            rounds.append({k: v / (size * steps) for k, v in timings.items()})
        table_row(count, size, rounds)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--counts", default="4,16,64", help="robot counts, comma-separated")
    parser.add_argument("--duration", type=float, default=10.0, help="simulated seconds per run")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--scenario", default="cb-ants")
    parser.add_argument("--markdown", action="store_true", help="print a Markdown table")
    parser.add_argument("--batch", default="", help="batch sizes S, comma-separated")
    parser.add_argument("--env", default="", help="batched environments' sizes S, comma-separated")
    parser.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE", help="a scenario override"
    )
    args = parser.parse_args()
    if args.batch:
        batch_rows(args)
        return
    if args.env:
        env_rows(args)
        return

    if args.markdown:
        print(
            f"Machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
            f"Python {platform.python_version()}, MuJoCo {mujoco.__version__}; "
            f"{args.scenario}, {args.duration:g} s simulated, 2 ms step, best of {args.repeats}."
        )
        print()
        print(
            "| N | build (s) | rollout (us) | Python mj_step loop (us) | loop (us) | "
            "loop / rollout | loop + log 50 Hz / rollout | loop + log 100 Hz / rollout | "
            "100 Hz log adds | real time, rollout | real time, loop + log 50 Hz |"
        )
        print("|---|---|---|---|---|---|---|---|---|---|---|", flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "bench.mcap"
        for count in (int(c) for c in args.counts.split(",")):
            overrides = [f"robots.count={count}", f"sim.duration={args.duration}"]
            if count > 16:  # a piano large enough for them (Wang & Schwager's piano)
                overrides += piano_for(count, 0.02)
            scenario = load_scenario(args.scenario, overrides + args.set)
            fast_log = scenario.with_overrides({"log.rate": 100.0})
            started = time.perf_counter()
            scene = build_scene(scenario)
            build = time.perf_counter() - started
            steps = round(scenario.sim.duration / scenario.sim.timestep)
            controls = recorded_controls(scenario, scene)
            best = dict.fromkeys(("rollout", "bare", "loop", "log50", "log100"), float("inf"))
            for _ in range(args.repeats):
                timings = {
                    "rollout": rollout_step_seconds([scene], controls[None]),
                    "bare": bare_step_seconds(scene.model, scene.reset, controls),
                    "loop": loop_step_seconds(scenario, scene, steps, None),
                    "log50": loop_step_seconds(scenario, scene, steps, out),
                    "log100": loop_step_seconds(fast_log, scene, steps, out),
                }
                best = {key: min(best[key], value) for key, value in timings.items()}
            base, loop = best["rollout"], best["loop"]
            adds = best["log100"] / loop - 1.0
            dt = scenario.sim.timestep
            if args.markdown:
                print(
                    f"| {count} | {build:.3f} | {base * 1e6:.1f} | {best['bare'] * 1e6:.1f} | "
                    f"{loop * 1e6:.1f} | {loop / base:.2f}x | {best['log50'] / base:.2f}x | "
                    f"{best['log100'] / base:.2f}x | {adds:+.0%} | {dt / base:.2f}x | "
                    f"{dt / best['log50']:.2f}x |",
                    flush=True,
                )
            else:
                print(
                    f"N={count:5d}  build {build:6.3f} s  rollout {base * 1e6:8.1f} us  "
                    f"python mj_step {best['bare'] / base:5.2f}x  loop {loop / base:5.2f}x  "
                    f"log50 {best['log50'] / base:5.2f}x  log100 {best['log100'] / base:5.2f}x "
                    f"(adds {adds:+.1%})  real time {dt / base:5.2f}x rollout, "
                    f"{dt / best['log50']:5.2f}x log50",
                    flush=True,
                )


if __name__ == "__main__":
    main()
