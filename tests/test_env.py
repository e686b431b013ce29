"""coop_manip.runner.env: the dm_env environments, the leader as the agent, and every robot.

dm_env's own conformance tests (EnvironmentTestMixin) on a short episode; the physics under
an agent's push (the followers keep their local law); the refusals; the example episode."""

from __future__ import annotations

import dataclasses
import importlib.util
import math
import unittest
from pathlib import Path

import numpy as np
import pytest
from dm_env import test_utils
from sessions import robot_moved

from coop_manip.record.log import read_log
from coop_manip.runner.env import _ROBOT_OBSERVATIONS, LeaderEnv, TeamEnv

EXAMPLE = Path(__file__).resolve().parent.parent / "examples" / "scripted_leader.py"


class LeaderEnvConformance(test_utils.EnvironmentTestMixin, unittest.TestCase):
    """dm_env's contract: reset gives FIRST, steps conform to the specs, LAST comes after
    sim.duration (0.2 s: 10 agent steps of 20 ms) and a step after it starts anew."""

    def make_object_under_test(self):
        return LeaderEnv("cb-ants", ["sim.duration=0.2", "log.foxglove=false"])

    def make_action_sequence(self):
        for _ in range(25):  # past the episode's 10 steps: the end and the restart
            yield self.make_action()


def test_the_followers_keep_their_law_under_the_agents_push() -> None:
    # The agent pushes a constant 20 N along x. Once the slab moves, each follower's command
    # is exactly its boost mu_k*M*g/N along its motion (eq. 16), and the slab accelerates at
    # (F + (N-1) b - mu_k M g) / (M + m): the followers carry their own bases (wrist loops),
    # the agent's raw motor command does not carry the leader's base of mass m.
    # (the followers' yaw hold off: it adds forces while the slab turns, here by 1e-7)
    env = LeaderEnv("cb-ants", ["log.foxglove=false", "followers.rotation_hold=0"], action_repeat=1)
    sc = env.scenario
    friction = sc.object.mu_k * sc.object.mass * sc.sim.gravity
    boost, n = friction / sc.robots.count, sc.robots.count
    push = np.array([20.0, 0.0, 0.0])
    env.reset()
    velocities = []
    for _ in range(300):  # 0.6 s
        timestep = env.step(push)
        velocities.append(env.episode.state.object().velocity[0])
    followers = env.episode.team.force[1:]
    np.testing.assert_allclose(np.hypot(*followers.T), boost, rtol=1e-9)
    dt = sc.sim.timestep
    measured = (velocities[-1] - velocities[-101]) / (100 * dt)
    base = float(env.episode.model.body_subtreemass[env.episode.scene.indices.robot_body[0]])
    predicted = (push[0] + (n - 1) * boost - friction) / (sc.object.mass + base)
    assert measured == pytest.approx(predicted, rel=0.03), (measured, predicted)
    assert predicted > 3.0  # m/s^2; without the followers' boost it would be 1.7
    assert timestep.reward <= 0.0 and math.isfinite(timestep.reward)


def test_actions_beyond_the_limits_are_clipped_and_bad_ones_refused() -> None:
    env = LeaderEnv("cb-ants", ["sim.duration=0.1", "log.foxglove=false"], action_repeat=1)
    spec = env.action_spec()
    env.reset()
    env.step(np.array([1e9, -1e9, 1e9]))
    lead = env.episode.team.leader_index
    np.testing.assert_allclose(
        env.episode.data.ctrl.reshape(-1, 6)[lead, :3], spec.maximum * [1, -1, 1]
    )
    for bad in ([1.0, 2.0], [np.nan, 0.0, 0.0]):
        with pytest.raises(ValueError, match="3 finite numbers"):
            env.step(np.array(bad))


@pytest.mark.parametrize(
    ("overrides", "message"),
    [(["leader.kind=human"], "agent is the leader"), (["followers.law=comm"], "relays")],
)
def test_an_agent_cannot_replace_a_person_or_drive_the_radio_baseline(overrides, message):
    with pytest.raises(ValueError, match=message):
        LeaderEnv("cb-ants", overrides)


def test_the_example_episode_runs_and_logs_the_agents_command(tmp_path) -> None:
    spec = importlib.util.spec_from_file_location("scripted_leader", EXAMPLE)
    example = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(example)
    out = tmp_path / "episode.mcap"
    mean = example.main(["--out", str(out), "--set", "sim.duration=4"])
    assert mean < 0.01  # the scripted agent keeps the centre within 1 cm on average
    log = read_log(out)
    assert log.complete and log.metadata["summary"]["status"] == "completed"
    assert len(log.robots["t"]) == 201  # 4 s at 50 Hz, both ends
    leader = log.robots["force_command"][:, 0]
    assert np.all(np.isfinite(leader)) and np.abs(leader).max() > 0


# --------------------------------------------------------------------------------------------
# TeamEnv: every robot an agent


class TeamEnvConformance(test_utils.EnvironmentTestMixin, unittest.TestCase):
    """dm_env's contract for the multi-agent variant: (N, 3) actions, per-robot rows."""

    def make_object_under_test(self):
        return TeamEnv("cb-ants", ["sim.duration=0.2", "log.foxglove=false"])

    def make_action_sequence(self):
        for _ in range(25):
            yield self.make_action()


def test_each_robot_sees_only_its_own_sensors() -> None:
    """Row i of every observation is robot i's own reading: changing robot j's sensors
    changes row j and nothing else; the path's reference is a field of the leader's own."""
    env = TeamEnv("cb-ants", ["sim.duration=0.5", "log.foxglove=false"], action_repeat=1)
    env.reset()
    measured = env.episode.sense()
    base = env._observe(dataclasses.replace(measured))
    rows = len(measured.yaw)
    for j in range(rows):
        changed = robot_moved(measured, j)
        seen = env._observe(changed)
        for name in _ROBOT_OBSERVATIONS:
            others = [i for i in range(rows) if i != j]
            np.testing.assert_array_equal(seen[name][others], base[name][others])
            assert not np.array_equal(seen[name][j], base[name][j]), (name, j)
    assert set(env.observation_spec()) - set(_ROBOT_OBSERVATIONS) == {
        "leader_reference_position",
        "leader_reference_velocity",
        "time",
    }


def test_agents_that_push_the_cb_ants_law_drive_the_slab_as_the_theory_says() -> None:
    """Each follower agent pushes mu_k*M*g/N along its own attachment velocity (eq. 16, from
    its own row only) and the leader agent a constant 20 N: once the slab moves it
    accelerates at (F + (N-1) b - mu_k M g) / (M + sum m), every base now carried by the
    agents' raw commands (no wrist loops)."""
    env = TeamEnv("cb-ants", ["log.foxglove=false"], action_repeat=1)
    sc = env.scenario
    friction = sc.object.mu_k * sc.object.mass * sc.sim.gravity
    n = sc.robots.count
    boost = friction / n
    timestep = env.reset()
    velocities = []
    for _ in range(300):  # 0.6 s
        v = timestep.observation["attachment_velocity"]
        speed = np.hypot(*v.T)[:, None]
        action = np.zeros((n, 3))
        action[:, :2] = np.where(speed > 1e-3, boost * v / np.maximum(speed, 1e-12), 0.0)
        action[0] = [20.0, 0.0, 0.0]
        timestep = env.step(action)
        velocities.append(env.episode.state.object().velocity[0])
    dt = sc.sim.timestep
    measured = (velocities[-1] - velocities[-101]) / (100 * dt)
    ix = env.episode.scene.indices
    bases = float(env.episode.model.body_subtreemass[ix.robot_body].sum())
    predicted = (20.0 + (n - 1) * boost - friction) / (sc.object.mass + bases)
    assert measured == pytest.approx(predicted, rel=0.03), (measured, predicted)
    with pytest.raises(ValueError, match=r"\(4, 3\) finite numbers"):
        env.step(np.zeros(3))


def test_an_object_an_agent_pushes_off_the_path_ends_the_episode_as_diverged(tmp_path) -> None:
    """The runaway check (sim.runaway_distance) ends an agent's episode as any blow-up does:
    a termination (discount 0) with the last valid observation, the log's summary saying
    why. The agent pushes the 2 kg slab sideways at its force limit (the path runs along x):
    it leaves the path by 0.3 m well within the 2 s episode."""
    out = tmp_path / "away.mcap"
    env = LeaderEnv(
        "cb-ants", ["sim.duration=2", "sim.runaway_distance=0.3", "log.foxglove=false"], log=out
    )
    timestep = env.reset()
    push = np.array([0.0, env.action_spec().maximum[1], 0.0])
    steps = 0
    while not timestep.last():
        previous = timestep
        timestep = env.step(push)
        steps += 1
    assert steps < 100, "the episode ran to its end: the object never left the path"
    assert timestep.step_type.last() and timestep.discount == 0.0  # a termination
    np.testing.assert_array_equal(timestep.observation["time"], previous.observation["time"])
    env.close()
    summary = read_log(out).metadata["summary"]
    assert summary["status"] == "diverged"
    assert "ran away" in summary["cause"] and "sim.runaway_distance = 0.3 m" in summary["cause"]
