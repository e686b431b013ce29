"""Lockstep: many runs stepped together, each what `simulate` gives for it, bit for bit.

    outcomes = run_lockstep(scenarios)            # one Outcome per scenario, same order
    outcomes[0].status                            # "ok", "diverged: ...", "error: ..."
    outcomes[0].metrics                           # == simulate(scenarios[0]).metrics

The runs whose compiled models share a structure (`batch.structure_key`: the sizes of
everything MjData holds and the sensor/motor layout) go to one `simulation.simulate_batch`,
each simulation on its own model where their parameters differ. That is the same loop as
`simulate`'s (`episode.Episode` per simulation, on its rows of a `mujoco.batch.Batch`), so
nothing here restates a step. The metrics come from each run's in-memory log (no MCAP unless
asked for). A run that cannot be batched (`unsupported`: static friction, obstacles) runs
alone with `simulate`, and so does one that diverges in a batch, so that its error message is
exactly the one `simulate` raises (MuJoCo's warnings are per process, not per simulation).
"""

from __future__ import annotations

import os
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

from coop_manip.common import describe as _describe
from coop_manip.common import one_line as _one_line
from coop_manip.config.scenario import Scenario
from coop_manip.runner.batch import structure_key, unbatchable
from coop_manip.runner.simulation import Diverged, RunResult, simulate, simulate_batch
from coop_manip.world.scene import Scene, Scenes, build_scene

__all__ = ["Outcome", "run_lockstep", "run_one", "structure_key", "unsupported"]

# At most this many simulations in one batch: at N = 4 a batch of 16 or 32 steps at 1.15x
# `mujoco.rollout` per simulation step, one of 64 at 1.27x, its simulations' data no longer
# in the caches (docs/performance.md, tools/bench.py --batch)
BATCH_SIZE = 32


@dataclass
class Outcome:
    """What one run produced: its status, figures and cost.

    `status` is "ok", "diverged: <message>" or "error: <message>" (one line); `wall_time`
    is the run's share of its batch's wall time (build included) in lockstep, its own time
    alone."""

    status: str
    metrics: dict[str, float] = field(default_factory=dict)
    steps: int = 0
    sim_time: float = 0.0
    wall_time: float = 0.0
    # "lockstep:<group size>", or "single" with why it ran alone ("single: obstacles ...")
    mode: str = "single"
    # the run's own criterion, (text, passed), as `simulate`'s RunResult.verdict
    verdict: tuple[str, bool | None] | None = None

    @property
    def ok(self) -> bool:
        return self.status == "ok"


def build(scenario: Scenario, scenes: Scenes | None = None) -> Scene | Outcome:
    """The scenario's scene (from `scenes`, what runs share built once), or an error Outcome
    when `build_scene` refuses it."""
    try:
        return scenes.build(scenario) if scenes is not None else build_scene(scenario)
    except ValueError as error:
        return Outcome(status=f"error: scenario cannot be built: {_one_line(error)}")
    except Exception as error:
        return Outcome(status=f"error: scenario cannot be built: {_describe(error)}")


def _ok(result: RunResult) -> Outcome:
    return Outcome(
        status="ok",
        metrics=result.metrics,
        steps=result.steps,
        sim_time=result.sim_time,
        verdict=result.verdict,
    )


def run_one(
    scenario: Scenario, *, scene: Scene | None = None, mcap: str | os.PathLike[str] | None = None
) -> Outcome:
    """Run one scenario with `simulate` and measure it (its log in memory, and at `mcap`
    when given). A divergence or any other exception becomes the Outcome's status."""
    started = time.perf_counter()
    if scene is None:
        built = build(scenario)
        if isinstance(built, Outcome):
            built.wall_time = time.perf_counter() - started
            return built
        scene = built
    try:
        outcome = _ok(simulate(scenario, out=mcap, scene=scene))
    except Diverged as error:
        outcome = Outcome(status=f"diverged: {_one_line(error)}")
    except KeyboardInterrupt:
        raise
    except Exception as error:
        outcome = Outcome(status=f"error: {_describe(error)}")
    outcome.wall_time = time.perf_counter() - started
    return outcome


def unsupported(scenario: Scenario, scene: Scene | None = None) -> str | None:
    """Why `scenario` cannot run in lockstep (then `simulate` runs it alone), or None."""
    return unbatchable(scenario, scene if scene is not None else build_scene(scenario))


def run_lockstep(
    scenarios: Sequence[Scenario],
    *,
    scenes: Sequence[Scene | Outcome | None] | None = None,
    nthread: int = 1,
    mcap_paths: Sequence[str | os.PathLike[str] | None] | None = None,
) -> list[Outcome]:
    """Run `scenarios` (any mix), in lockstep wherever their models share a structure.

    `scenes` may give prebuilt scenes (or error Outcomes, or None to build). `nthread` is the
    batch's thread count. `mcap_paths[i]`, when given, also writes run i's MCAP log, the same
    as `simulate(out=...)` writes.
    Exceptions in a run become its Outcome; only KeyboardInterrupt propagates.
    """
    count = len(scenarios)
    paths = list(mcap_paths) if mcap_paths is not None else [None] * count
    outcomes: list[Outcome | None] = [None] * count
    started = time.perf_counter()
    built: list[Scene | Outcome] = []
    shared = Scenes()
    for i, scenario in enumerate(scenarios):
        given = scenes[i] if scenes is not None else None
        built.append(given if given is not None else build(scenario, shared))
    groups: dict[tuple, list[int]] = {}
    alone: dict[int, str] = {}  # run -> why it cannot be batched
    for i, scene in enumerate(built):
        if isinstance(scene, Outcome):
            scene.wall_time = time.perf_counter() - started
            outcomes[i] = scene
        elif (reason := unbatchable(scenarios[i], scene)) is not None:
            alone[i] = reason
        else:
            groups.setdefault(structure_key(scene), []).append(i)
    build_share = (time.perf_counter() - started) / max(count, 1)
    for i, reason in alone.items():
        outcomes[i] = run_one(scenarios[i], scene=built[i], mcap=paths[i])
        outcomes[i].mode = f"single: {reason}"
    chunks = [m[i : i + BATCH_SIZE] for m in groups.values() for i in range(0, len(m), BATCH_SIZE)]
    for members in chunks:
        try:
            results = simulate_batch(
                [scenarios[i] for i in members],
                scenes=[built[i] for i in members],
                outs=[paths[i] for i in members],
                nthread=nthread,
            )
        except KeyboardInterrupt:
            raise
        except Exception as error:  # the batch as a whole failed: each run alone says why
            results = [error] * len(members)
        mode = f"lockstep:{len(members)}"
        for i, result in zip(members, results, strict=True):
            if isinstance(result, RunResult):
                outcome = _ok(result)
                outcome.wall_time, outcome.mode = result.wall_time + build_share, mode
            else:  # rerun alone, for simulate's own message
                outcome = run_one(scenarios[i], scene=built[i], mcap=paths[i])
                outcome.wall_time += build_share
                outcome.mode = "single: failed in a batch, rerun alone for its own message"
            outcomes[i] = outcome
    return [o for o in outcomes if o is not None]
