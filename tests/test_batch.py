"""Batch-first stepping (`coop_manip.runner.batch`): a run in a batch of any size gives
exactly what it gives alone, with mixed parameters and events, and the batch's steps are
the compiled kernel's, not each simulation's Python."""

from __future__ import annotations

from pathlib import Path

import pytest
from sessions import VARIANTS, mixed_scenarios, same_metrics

from coop_manip.config.scenario import load_scenario
from coop_manip.runner import episode as episode_module
from coop_manip.runner.simulation import RunResult, simulate, simulate_batch

DURATION = 0.6


def scenarios(count: int) -> list:
    return mixed_scenarios(count, DURATION)


@pytest.mark.parametrize("size", [1, 3, 64])
def test_a_run_in_a_batch_of_any_size_is_the_run_alone(size: int) -> None:
    batch = scenarios(size)
    results = simulate_batch(batch)
    for scenario, result in zip(batch, results, strict=True):
        assert isinstance(result, RunResult), result
        alone = simulate(scenario)
        assert same_metrics(result.metrics, alone.metrics), scenario.flat()
        assert (result.steps, result.sim_time, result.verdict) == (
            alone.steps,
            alone.sim_time,
            alone.verdict,
        )


def test_mixed_runs_in_a_batch_write_the_bytes_they_write_alone(tmp_path: Path) -> None:
    batch = scenarios(len(VARIANTS))
    outs = [tmp_path / f"batch-{k}.mcap" for k in range(len(batch))]
    simulate_batch(batch, outs=outs)
    for k, scenario in enumerate(batch):
        simulate(scenario, out=tmp_path / "alone.mcap")
        assert outs[k].read_bytes() == (tmp_path / "alone.mcap").read_bytes(), VARIANTS[k]


def test_the_batch_steps_in_the_kernel_not_in_each_simulations_python(monkeypatch) -> None:
    """A plain run's Episode.tick runs at its first step (the first update takes the
    headings) and its last; every step between is the kernel's. A noisy run's sensor pipeline
    is Python: every one of its steps is its tick."""
    calls: dict[int, int] = {}
    tick = episode_module.Episode.tick

    def counted(self, sink=None):
        calls[id(self)] = calls.get(id(self), 0) + 1
        return tick(self, sink)

    monkeypatch.setattr(episode_module.Episode, "tick", counted)
    plain, noisy = scenarios(1)[0], scenarios(11)[10]
    assert noisy.sensing.force_noise > 0
    from coop_manip.runner.batch import EpisodeBatch

    batch = EpisodeBatch([plain, noisy])
    batch.run([None, None])
    steps = batch.episodes[0].steps
    assert calls[id(batch.episodes[0])] == 2
    assert calls[id(batch.episodes[1])] == steps + 1


def test_the_batch_records_the_log_ticks_of_plain_runs_in_the_kernel(monkeypatch) -> None:
    """A plain run's log ticks are the kernel's (`_Rows.log`): its recorder's own `add`
    takes only those at and after its Python ticks; a noisy run, ticked in
    Python every step, records every tick through its own `add`. Both logs hold every tick
    (the same ticks alone: test_a_batch_of_one_is_the_episodes_own_loop)."""
    from coop_manip.runner import simulation as simulation_module
    from coop_manip.runner.batch import EpisodeBatch

    calls: dict[int, int] = {}
    add = simulation_module._LogRecorder.add

    def counted(self, t):
        calls[id(self)] = calls.get(id(self), 0) + 1
        return add(self, t)

    monkeypatch.setattr(simulation_module._LogRecorder, "add", counted)
    plain, noisy = scenarios(1)[0], scenarios(11)[10]
    batch = EpisodeBatch([plain, noisy])
    logs = [simulation_module.RunLog(None, episode) for episode in batch.episodes]
    batch.run(logs)
    ticks = [len(log.writer.log().robots["t"]) for log in logs]
    every = logs[0].every
    assert ticks == [batch.episodes[0].steps // every + 1] * 2  # from step 0, and the end
    # step 0's (its first update, in Python), the next one (the first after a Python tick
    # goes through its sink, which sees a change of roles) and the end's (Python)
    assert calls[id(logs[0].recorder)] == 3
    assert calls[id(logs[1].recorder)] == ticks[1]


def test_a_sink_that_does_more_than_record_gets_every_tick() -> None:
    """Only a RunLog lets the batch record its ticks (`batch_recorder`): a sink that wraps
    one and does more with each tick (a live view, with a `recorder` of its own) is handed
    every tick through its own `add`, as alone."""
    from coop_manip.runner.batch import EpisodeBatch
    from coop_manip.runner.simulation import RunLog

    class Wrapping:
        def __init__(self, log: RunLog) -> None:
            self.log, self.recorder, self.every, self.seen = log, log.recorder, log.every, 0

        def add(self, t: float) -> None:
            self.seen += 1
            self.log.add(t)

        def finish(self, status: str, summary=None) -> None:
            self.log.finish(status, summary)

    scenario = scenarios(1)[0]
    batch = EpisodeBatch([scenario])
    sink = Wrapping(RunLog(None, batch.episodes[0]))
    batch.run([sink])
    ticks = len(sink.log.writer.log().robots["t"])
    assert ticks == batch.episodes[0].steps // sink.every + 1
    assert sink.seen == ticks


# Roles that change between two log ticks (steps 103 and 77 of 10-step ticks): the next
# tick's block has the new roles
BETWEEN_TICKS = [
    "leader.handover=[{t = 0.206, to = 3}]",
    'faults.events=[{t = 0.154, robot = 2, kind = "detach"}]',
]


@pytest.mark.parametrize(
    ("name", "overrides"),
    [(name, []) for name in ("cb-ants", "p-ants", "handover", "human-push", "noisy", "comm")]
    + [("cb-ants", [change]) for change in BETWEEN_TICKS],
)
def test_a_batch_of_one_is_the_episodes_own_loop(name: str, overrides, tmp_path: Path) -> None:
    """`simulate` runs a batch of one; the Episode's own loop on its own MjData (the one
    for static friction, obstacles and live runs) writes the same bytes, roles changed
    between log ticks included."""
    from coop_manip.runner.episode import Episode
    from coop_manip.runner.simulation import RunLog

    scenario = load_scenario(name, [f"sim.duration={DURATION}", *overrides])
    simulate(scenario, out=tmp_path / "batch.mcap")
    episode = Episode(scenario)
    episode.run(RunLog(tmp_path / "own.mcap", episode))
    assert (tmp_path / "batch.mcap").read_bytes() == (tmp_path / "own.mcap").read_bytes()


def test_a_batch_on_two_threads_gives_the_same_runs() -> None:
    """MuJoCo's batch steps its simulations on threads (`nthread`): each is the same run."""
    batch = scenarios(8)
    one = simulate_batch(batch, nthread=1)
    two = simulate_batch(batch, nthread=2)
    for a, b in zip(one, two, strict=True):
        assert same_metrics(a.metrics, b.metrics) and a.steps == b.steps


def test_lockstep_holds_at_most_a_batch_size_together() -> None:
    from coop_manip.runner.lockstep import BATCH_SIZE, run_lockstep

    batch = scenarios(BATCH_SIZE + 3)
    modes = [outcome.mode for outcome in run_lockstep(batch)]
    assert modes.count(f"lockstep:{BATCH_SIZE}") == BATCH_SIZE
    assert modes.count("lockstep:3") == 3


def test_more_than_stepped_together_run_in_parts_with_one_progress() -> None:
    """A batch larger than STEPPED_TOGETHER runs in parts, one after another: each run
    the same as alone (the 64 above), and one progress counting through the parts."""
    from coop_manip.runner.batch import STEPPED_TOGETHER, EpisodeBatch

    batch = EpisodeBatch(scenarios(STEPPED_TOGETHER + 3))
    seen: list[float] = []
    batch.run([None] * len(batch.episodes), progress=lambda t, d: seen.append(t / d))
    assert all(e.done for e in batch.episodes)
    # a 0.6 s run reports at its start (once a simulated second): each part's start, counted
    # through the two parts
    assert seen == [0.0, 0.5]
