"""Sweep throughput: the local backend (lockstep, K worker processes) against `simulate`.

    python tools/sweep_bench.py                          # 256 runs, N = 4, 10 s each, 2 workers
    python tools/sweep_bench.py --runs 32 --duration 4   # quicker
    python tools/sweep_bench.py --breakdown --profile    # where the time goes

The sweep: one base scenario (cb-ants, N robots, `--duration` s, Foxglove channels off) and
`--runs` random samples of object.mass in [1, 3] kg and object.mu_k in [0.3, 0.8], so that
every run has its own model parameters (the batch runs each simulation on its own model).

It times, in this order:
  sweep      `coop_manip.runner.sweep` end to end (worker start-up, scene builds, lockstep, the
             per-run JSON files and results.csv), `--workers` processes;
  simulate   the same runs one after another in this process with
             `simulate(scenario, analyse=False)`: the bare closed loop, without a log, so
             without metrics;
  simulate+metrics  `simulate(scenario)`: the loop plus the in-memory log its metrics are
             computed from, i.e. what it takes to get the sweep's table from `simulate`.
The serial baselines run on the first `--serial-runs` runs (default: all) and are given in
runs/s; CPU s/run (this process and its workers) is the work per run, which other jobs on the
machine do not change. `--repeats` keeps the best of several rounds. It checks that the
sweep's metrics equal simulate's for those runs, to the last digit.
`--breakdown` splits one process's lockstep time into physics (`Batch.step`) and Python per
simulation step; `--profile` prints cProfile's top functions of a lockstep chunk. Machines are
noisy (other jobs): the load average is printed with the results. Not a test.
"""

from __future__ import annotations

import argparse
import cProfile
import csv
import os
import platform
import pstats
import resource
import shutil
import tempfile
import time
from pathlib import Path

import mujoco
import mujoco.batch
import numpy as np

from coop_manip.runner import sweep as sw
from coop_manip.runner.lockstep import run_lockstep
from coop_manip.runner.simulation import simulate
from coop_manip.world.scene import build_scene


def spec_for(runs: int, duration: float, robots: int) -> sw.SweepSpec:
    return sw.load_spec(
        {
            "base": "cb-ants",
            "set": [f"sim.duration={duration}", f"robots.count={robots}", "log.foxglove=false"],
            "random": {
                "n": runs,
                "spec_seed": 0,
                "object.mass": [1.0, 3.0],
                "object.mu_k": [0.3, 0.8],
            },
        }
    )


def cpu_seconds() -> float:
    """User + system CPU time of this process and of its finished children."""
    own, children = (
        resource.getrusage(resource.RUSAGE_SELF),
        resource.getrusage(resource.RUSAGE_CHILDREN),
    )
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def time_sweep(spec: sw.SweepSpec, workers: int, out: Path) -> tuple[float, float]:
    """(wall, CPU) seconds of the whole sweep into a fresh directory."""
    shutil.rmtree(out, ignore_errors=True)
    wall, cpu = time.perf_counter(), cpu_seconds()
    summary = sw.sweep(spec, workers=workers, out_dir=out)
    wall, cpu = time.perf_counter() - wall, cpu_seconds() - cpu
    if summary.failed:
        raise SystemExit(f"{summary.failed} runs failed: see {out}/results.csv")
    return wall, cpu


def time_serial(runs: list[sw.RunSpec], with_metrics: bool):
    metrics = {}
    wall, cpu = time.perf_counter(), cpu_seconds()
    for run in runs:
        if with_metrics:
            metrics[run.run_id] = simulate(run.scenario).metrics
        else:
            simulate(run.scenario, analyse=False)
    return time.perf_counter() - wall, cpu_seconds() - cpu, metrics


def rollout_seconds(runs: list[sw.RunSpec]) -> float:
    """Bare physics per run: `mujoco.rollout` of each run's own closed-loop controls on its
    own model (recorded in an untimed run), the mean over `runs`."""
    from bench import recorded_controls, rollout_step_seconds

    total = 0.0
    for run in runs:
        scene = build_scene(run.scenario)
        controls = recorded_controls(run.scenario, scene)
        total += rollout_step_seconds([scene], controls[None]) * len(controls)
    return total / len(runs)


def breakdown(runs: list[sw.RunSpec]) -> None:
    """Physics vs Python per simulation step, lockstep in one process (1 thread) and serial."""
    scenarios = [run.scenario for run in runs]
    scenes = [build_scene(s) for s in scenarios]
    physics = [0.0]
    original = mujoco.batch.Batch.step

    def timed(self, *args, **kwargs):
        started = time.perf_counter()
        original(self, *args, **kwargs)
        physics[0] += time.perf_counter() - started

    mujoco.batch.Batch.step = timed
    try:
        started = time.perf_counter()
        run_lockstep(scenarios, scenes=scenes)
        total = time.perf_counter() - started
    finally:
        mujoco.batch.Batch.step = original
    steps = sum(round(s.sim.duration / s.sim.timestep) for s in scenarios)
    started = time.perf_counter()
    for scenario, scene in zip(scenarios[:4], scenes[:4], strict=False):
        simulate(scenario, scene=scene, analyse=False)
    serial = (time.perf_counter() - started) / sum(
        round(s.sim.duration / s.sim.timestep) for s in scenarios[:4]
    )
    build = []
    for scenario in scenarios[:4]:
        started = time.perf_counter()
        build_scene(scenario)
        build.append(time.perf_counter() - started)
    us = 1e6
    print(
        f"breakdown ({len(runs)} runs, one batch, 1 thread): physics {physics[0] / steps * us:.1f}"
        f" us + Python {(total - physics[0]) / steps * us:.1f} us per simulation step; "
        f"serial simulate {serial * us:.1f} us per step; build_scene {min(build) * 1e3:.0f} ms"
    )


def profile(runs: list[sw.RunSpec]) -> None:
    profiler = cProfile.Profile()
    profiler.enable()
    run_lockstep([run.scenario for run in runs])
    profiler.disable()
    pstats.Stats(profiler).sort_stats("tottime").print_stats(15)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=256)
    parser.add_argument("--duration", type=float, default=10.0, help="simulated s per run")
    parser.add_argument("--robots", type=int, default=4)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--serial-runs", type=int, help="serial baselines on this many runs")
    parser.add_argument("--repeats", type=int, default=1, help="best of this many rounds")
    parser.add_argument("--breakdown", action="store_true", help="physics vs Python per step")
    parser.add_argument("--profile", action="store_true", help="cProfile a lockstep chunk")
    parser.add_argument(
        "--rollout",
        action="store_true",
        help="the sweep per run, less its start-up (a sweep of one 1-step run), against "
        "mujoco.rollout of each run's own controls",
    )
    args = parser.parse_args()

    spec = spec_for(args.runs, args.duration, args.robots)
    runs = list(spec.runs)
    serial_runs = runs[: args.serial_runs or len(runs)]
    print(
        f"Machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"Python {platform.python_version()}, MuJoCo {mujoco.__version__}; {len(runs)} runs, "
        f"N = {args.robots}, {args.duration:g} s each, {args.workers} workers; serial baselines "
        f"on {len(serial_runs)} runs; best of {args.repeats}"
    )
    best: dict[str, tuple[float, float]] = {}
    loads = []
    same = 0

    def keep(label: str, wall: float, cpu: float, count: int) -> None:
        per_run = (wall / count, cpu / count)
        if label not in best or per_run[0] < best[label][0]:
            best[label] = per_run

    sweep_label = f"sweep (local, lockstep, {args.workers} workers)"
    with tempfile.TemporaryDirectory() as scratch:
        scratch = Path(scratch)
        startup = 0.0
        if args.rollout:  # a one-run, one-step sweep: what the command costs before its runs
            startup = min(
                time_sweep(spec_for(1, 0.002, args.robots), args.workers, scratch / f"one{i}")[0]
                for i in range(max(args.repeats, 3))
            )
        ratios = []  # the sweep's per run less its start-up over rollout's, round by round
        for _ in range(args.repeats):
            wall, cpu = time_sweep(spec, args.workers, scratch / "sweep")
            keep(sweep_label, wall, cpu, len(runs))
            if args.rollout:
                bare = rollout_seconds(serial_runs)
                ratios.append(((wall - startup) / len(runs), bare))
            loads.append(os.getloadavg()[0])
            with open(scratch / "sweep" / sw.RESULTS_CSV, newline="") as f:
                table = {row["run_id"]: row for row in csv.DictReader(f)}
            wall, cpu, _ = time_serial(serial_runs, False)
            keep("simulate, one after another (no log, no metrics)", wall, cpu, len(serial_runs))
            wall, cpu, metrics = time_serial(serial_runs, True)
            keep("simulate + metrics, one after another", wall, cpu, len(serial_runs))
            loads.append(os.getloadavg()[0])
            same = sum(
                all(table[rid][name] == repr(value) for name, value in figures.items())
                for rid, figures in metrics.items()
            )
    sweep_wall, sweep_cpu = best[sweep_label]
    print(f"  {'':52} {'runs/s':>7} {'s/run':>7} {'CPU s/run':>9}  sweep is")
    for label, (wall, cpu) in best.items():
        print(
            f"  {label:52} {1 / wall:7.2f} {wall:7.3f} {cpu:9.3f}  x{wall / sweep_wall:.2f} "
            f"(CPU x{cpu / sweep_cpu:.2f})"
        )
    print(
        f"  metrics identical to simulate's: {same}/{len(metrics)} runs; load average after each "
        f"phase: {', '.join(f'{x:.2f}' for x in loads)} (the sweep itself adds ~{args.workers})"
    )
    if args.rollout:  # each round's sweep against the rollout timed right after it
        per_run = min(r for r, _ in ratios)
        bare = min(b for _, b in ratios)
        ratio = float(np.median([r / b for r, b in ratios]))
        print(
            f"  the sweep less its start-up ({startup:.3f} s): {per_run * 1e3:.1f} ms a run; "
            f"mujoco.rollout of a run's own controls {bare * 1e3:.1f} ms (best rounds); "
            f"round by round x{ratio:.2f}, median (x{ratio * args.workers:.2f} per worker)"
        )
    if args.breakdown:
        breakdown(runs[: sw.CHUNK])
    if args.profile:
        profile(runs[: sw.CHUNK])


if __name__ == "__main__":
    main()
