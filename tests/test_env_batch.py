"""coop_manip.runner.env_batch: S agent environments on one batch. Each is its single
environment bit for bit (observations, rewards, discounts, step types and logs, through
resets at different times, events, blow-ups and truncations); each passes dm_env's
conformance tests alone; 64 step a whole episode together; the steps are the kernel's."""

from __future__ import annotations

import unittest

import dm_env
import numpy as np
import pytest
from dm_env import test_utils
from sessions import VARIANTS, mixed_scenarios

from coop_manip.config.scenario import load_scenario
from coop_manip.record.log import read_log
from coop_manip.runner import episode as episode_module
from coop_manip.runner.env import LeaderEnv, TeamEnv
from coop_manip.runner.env_batch import LeaderEnvBatch, TeamEnvBatch

SHORT = ["sim.duration=0.2", "log.foxglove=false"]


def staggered(count: int) -> list:
    """`count` mixed scenarios (every VARIANT in turn) whose episodes end at different
    times (0.3, 0.4 or 0.5 s: 15, 20 or 25 agent steps), so that they restart apart; one in
    four runs away (a termination) from 3 mm off its path."""
    return [
        scenario.with_overrides(
            {"sim.duration": (0.3, 0.4, 0.5)[k % 3]}
            | ({"sim.runaway_distance": 0.003} if k % 4 == 1 else {})
        )
        for k, scenario in enumerate(mixed_scenarios(count, 0.5))
    ]


def actions(k: int, i: int, shape: tuple[int, ...], most: np.ndarray) -> np.ndarray:
    """Environment k's action at agent step i: seeded, within and beyond its limits (the
    clipping), strong enough that some runs run away (a termination)."""
    return np.random.default_rng([k, i]).uniform(-1.5, 1.5, shape) * most


def same(a: dm_env.TimeStep, b: dm_env.TimeStep) -> bool:
    return (
        a.step_type == b.step_type
        and a.reward == b.reward
        and a.discount == b.discount
        and a.observation.keys() == b.observation.keys()
        and all(np.array_equal(a.observation[n], b.observation[n]) for n in a.observation)
    )


@pytest.mark.parametrize(
    ("single", "batched", "size", "nthread"),
    [
        (LeaderEnv, LeaderEnvBatch, 1, 1),
        (LeaderEnv, LeaderEnvBatch, 3, 1),
        (LeaderEnv, LeaderEnvBatch, 3, 2),
        (LeaderEnv, LeaderEnvBatch, 64, 1),
        (TeamEnv, TeamEnvBatch, len(VARIANTS), 1),
    ],
)
def test_each_environment_of_a_batch_is_its_environment_alone(
    single, batched, size: int, nthread: int, tmp_path
) -> None:
    """64 at once is a whole episode of each of them (and more: they restart apart); a
    batch stepped on two threads is the same."""
    scenarios = staggered(size)
    logged = range(0, size, max(size // 4, 1))  # a few logs: the MCAP bytes
    paths = [tmp_path / f"batch{k}.mcap" if k in logged else None for k in range(size)]
    batch = batched(scenarios, logs=paths, nthread=nthread)
    alone = [
        single(sc, log=tmp_path / f"alone{k}.mcap" if k in logged else None)
        for k, sc in enumerate(scenarios)
    ]
    shape = alone[0].action_spec().shape
    most = [np.asarray(env.action_spec().maximum) for env in alone]
    assert batch.observation_spec() == alone[0].observation_spec()
    first = batch.reset()
    assert all(same(a, env.reset()) for a, env in zip(first, alone, strict=True))
    kinds = set()
    for i in range(32):  # past every episode's end: each ends and starts again
        given = np.stack([actions(k, i, shape, most[k]) for k in range(size)])
        stepped = batch.step(given)
        for k, env in enumerate(alone):
            expected = env.step(given[k])
            assert same(stepped[k], expected), (k, i, scenarios[k].flat())
            kinds.add("termination" if expected.last() and expected.discount == 0 else "")
            kinds.add("truncation" if expected.last() and expected.discount == 1 else "")
            kinds.add("restart" if expected.first() else "")
    if size > 1:
        assert {"termination", "truncation", "restart"} <= kinds, kinds
    batch.close()
    for env in alone:
        env.close()
    for k in logged:
        assert paths[k].read_bytes() == (tmp_path / f"alone{k}.mcap").read_bytes(), k


def test_a_batch_of_one_scenario_steps_its_copies_alike() -> None:
    batch = LeaderEnvBatch("cb-ants", SHORT, count=4)
    batch.reset()
    push = np.tile([20.0, 0.0, 0.0], (4, 1))
    for _ in range(5):
        stepped = batch.step(push)
    assert all(same(t, stepped[0]) for t in stepped[1:])
    assert len({id(e.scene) for e in batch.episodes}) == 1  # one scene built for the copies


def test_the_kernel_takes_the_physics_steps(monkeypatch) -> None:
    """A plain environment's Python senses at its reset, its first update and its episode's
    end: the kernel takes the other checks, at each of the 10 physics steps of an agent step
    and at its end."""
    calls = []
    real = episode_module.Episode.sense
    monkeypatch.setattr(
        episode_module.Episode, "sense", lambda self: calls.append(id(self)) or real(self)
    )
    batch = LeaderEnvBatch("cb-ants", SHORT, count=3)
    batch.reset()
    for _ in range(10):  # the whole 0.2 s episode
        stepped = batch.step(np.zeros((3, 3)))
    assert all(t.last() for t in stepped)
    for episode in batch.episodes:
        assert calls.count(id(episode)) == 3, calls.count(id(episode))


def test_environment_k_alone_moves_only_k() -> None:
    batch = LeaderEnvBatch("cb-ants", SHORT, count=3)
    batch.reset()
    before = [e.data.time for e in batch.episodes]
    env = batch.envs[1]
    assert env.step(np.zeros(3)).mid()
    after = [e.data.time for e in batch.episodes]
    assert after[0] == before[0] and after[2] == before[2] and after[1] > before[1]
    assert env.episode is batch.episodes[1] and env.scenario is batch.scenarios[1]


class LeaderEnvBatchConformance(test_utils.EnvironmentTestMixin, unittest.TestCase):
    """dm_env's contract for environment 1 of a batch of 3, as LeaderEnv's."""

    def make_object_under_test(self):
        return LeaderEnvBatch("cb-ants", SHORT, count=3).envs[1]

    def make_action_sequence(self):
        for _ in range(25):  # past the episode's 10 steps: the end and the restart
            yield self.make_action()


class TeamEnvBatchConformance(test_utils.EnvironmentTestMixin, unittest.TestCase):
    """dm_env's contract for environment 2 of a batch of 3 TeamEnvs."""

    def make_object_under_test(self):
        return TeamEnvBatch("cb-ants", SHORT, count=3).envs[2]

    def make_action_sequence(self):
        for _ in range(25):
            yield self.make_action()


def test_bad_input_is_refused_by_name() -> None:
    batch = LeaderEnvBatch("cb-ants", SHORT, count=2)
    batch.reset()
    with pytest.raises(ValueError, match="one row per environment"):
        batch.step(np.zeros((3, 3)))
    with pytest.raises(ValueError, match="environment 1: action must be 3 finite"):
        batch.step(np.array([[0.0, 0.0, 0.0], [np.nan, 0.0, 0.0]]))
    assert all(t.first() for t in batch._last)  # a refused step takes no step of any
    with pytest.raises(ValueError, match=r"index is 0 \.\. 1"):
        batch.reset([2])
    with pytest.raises(ValueError, match="ids must be a list"):
        batch.reset(1)
    with pytest.raises(ValueError, match="count must be"):
        LeaderEnvBatch("cb-ants", SHORT, count=0)
    assert len(LeaderEnvBatch("cb-ants", SHORT, count=np.int64(2))) == 2
    with pytest.raises(ValueError, match="name a file twice"):
        LeaderEnvBatch("cb-ants", SHORT, count=2, logs=["same.mcap", "./same.mcap"])
    with pytest.raises(ValueError, match="logs must be 2 paths"):
        LeaderEnvBatch("cb-ants", SHORT, count=2, logs=["one.mcap"])
    with pytest.raises(ValueError, match="agent is the leader"):
        LeaderEnvBatch("cb-ants", ["leader.kind=human"])
    with pytest.raises(ValueError, match="relays"):
        LeaderEnvBatch("cb-ants", ["followers.law=comm"])
    four, eight = (load_scenario("cb-ants", [f"robots.count={n}"]) for n in (4, 8))
    with pytest.raises(ValueError, match="one model structure"):
        LeaderEnvBatch([four, eight])
    with pytest.raises(ValueError, match="action_repeat"):
        LeaderEnvBatch([four, four.with_overrides({"sim.timestep": 0.001})])
    with pytest.raises(ValueError, match="motor limits differ"):
        LeaderEnvBatch([four, four.with_overrides({"robots.max_force": 80.0})]).action_spec()


def run_alike(batch, alone: list, steps: int, tmp_path=None) -> None:
    """Step `batch` and its environments `alone` with the same seeded actions: the same
    timesteps at every step."""
    shape = alone[0].action_spec().shape
    most = [np.asarray(env.action_spec().maximum) for env in alone]
    assert all(same(a, env.reset()) for a, env in zip(batch.reset(), alone, strict=True))
    for i in range(steps):
        given = np.stack([actions(k, i, shape, most[k]) for k in range(len(alone))])
        stepped = batch.step(given)
        for k, env in enumerate(alone):
            assert same(stepped[k], env.step(given[k])), (k, i)


@pytest.mark.parametrize("overrides", [["object.mu_s=0.8"], []])
def test_scenarios_a_batch_cannot_hold_step_one_after_another(overrides) -> None:
    """Static friction and obstacles (the corridor) cannot be batched: the environments are
    then single environments stepped in turn, through the same calls."""
    name = "corridor" if not overrides else "cb-ants"
    scenarios = [load_scenario(name, [*overrides, "sim.duration=0.3", f"seed={k}"]) for k in (0, 1)]
    batch = LeaderEnvBatch(scenarios)
    assert batch.unbatched is not None and batch.engine is None
    run_alike(batch, [LeaderEnv(sc) for sc in scenarios], 20)


def test_some_environments_reset_in_any_order_while_the_others_go_on() -> None:
    scenarios = staggered(3)
    batch = LeaderEnvBatch(scenarios)
    alone = [LeaderEnv(sc) for sc in scenarios]
    run_alike(batch, alone, 4)
    again = batch.reset([2, 0])
    assert all(same(a, b) for a, b in zip(again, [alone[2].reset(), alone[0].reset()], strict=True))
    push = np.tile([5.0, 0.0, 0.0], (3, 1))
    stepped = batch.step(push)
    assert all(same(stepped[k], alone[k].step(push[k])) for k in range(3))
    assert not stepped[1].first()  # environment 1 went on with its episode


def test_a_blow_up_in_a_batch_is_logged_with_its_own_cause(tmp_path) -> None:
    """MuJoCo resets a blown-up state and warns; the warning names no simulation, and goes
    to the one whose time ran back: its log's cause is the one it has alone."""
    wild = ["sim.duration=0.5", "robots.max_force=1e6", "robots.max_torque=1e6",
            "sim.runaway_distance=0", "sim.runaway_angle=0", "object.mass=0.2"]  # fmt: skip
    blown, calm = load_scenario("cb-ants", wild), load_scenario("cb-ants", SHORT)
    batch = LeaderEnvBatch([calm, blown, calm], logs=[None, tmp_path / "batch.mcap", None])
    alone = LeaderEnv(blown, log=tmp_path / "alone.mcap")
    batch.reset(), alone.reset()
    for i in range(5):
        push = np.random.default_rng(i).uniform(-1, 1, 3) * 1e6
        quiet = np.zeros(3)
        stepped = batch.step(np.stack([quiet, push, quiet]))
        assert same(stepped[1], alone.step(push))
    assert stepped[1].last() and stepped[1].discount == 0.0
    batch.close(), alone.close()
    cause = read_log(tmp_path / "alone.mcap").metadata["summary"]["cause"]
    assert cause.startswith("MuJoCo: Nan, Inf or huge value in QACC")
    assert read_log(tmp_path / "batch.mcap").metadata["summary"]["cause"] == cause
