"""coop_manip.learning.parallel_env: the team as a PettingZoo ParallelEnv.

PettingZoo's own tests (`parallel_api_test` with robots that detach and go limp,
`parallel_seed_test`; every warning an error); a whole episode against TeamEnv's with the
same actions (the same observations and rewards, exactly); each agent sees only its own
robot's sensors; the robots that leave leave `agents`."""

from __future__ import annotations

import dataclasses
import os

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test, parallel_seed_test
from sessions import robot_moved

from coop_manip.config.scenario import load_scenario
from coop_manip.learning.parallel_env import LEADER_KEYS, ROBOT_KEYS, TeamParallelEnv
from coop_manip.runner.env import TeamEnv
from coop_manip.view import render

SHORT = ["sim.duration=1", "robots.count=4", "log.foxglove=false"]
# robot 3 lets go at 0.5 s, robot 2 goes limp at 0.7 s
FAULTS = [
    *SHORT,
    'faults.events=[{t=0.5, robot=3, kind="detach"}, {t=0.7, robot=2, kind="limp"}]',
]
NOISY = [*SHORT, "sensing.force_noise=0.3", "sensing.velocity_noise=0.01"]


@pytest.mark.filterwarnings("error")
@pytest.mark.parametrize("overrides", [SHORT, FAULTS], ids=["whole-team", "robots-leave"])
def test_pettingzoos_parallel_api_test_passes_without_a_warning(overrides) -> None:
    parallel_api_test(TeamParallelEnv("cb-ants", overrides), num_cycles=200)


@pytest.mark.filterwarnings("error")
def test_pettingzoos_seed_test_passes() -> None:
    parallel_seed_test(lambda: TeamParallelEnv("cb-ants", NOISY), num_cycles=100)


def test_an_episode_is_team_envs_episode_exactly() -> None:
    """The same seed and actions (each agent's normalised row here, (N, 3) in N and N m
    there, the rows of robots gone 0): each agent's observation is its robot's rows of
    TeamEnv's, bit for bit, and every agent's reward is TeamEnv's."""
    seed = 5
    env = TeamParallelEnv("cb-ants", FAULTS)
    reference = TeamEnv(load_scenario("cb-ants", FAULTS, seed=seed))
    observations, _ = env.reset(seed=seed)
    timestep = reference.reset()
    rng = np.random.default_rng(1)
    steps = 0
    while env.agents:
        rows = {row: f"robot_{row + 1}" for row in range(4)}
        live = list(env.agents)
        for row, name in rows.items():
            if name in live:
                own = [np.ravel(timestep.observation[key][row]) for key in ROBOT_KEYS]
                own.append(timestep.observation["time"])
                if row == 0:
                    own += [timestep.observation[key] for key in LEADER_KEYS]
                np.testing.assert_array_equal(observations[name], np.concatenate(own))
        actions = {name: rng.uniform(-0.3, 0.3, 3) for name in live}
        team = np.zeros((4, 3))
        for row, name in rows.items():
            if name in live:
                team[row] = actions[name] * reference.action_spec().maximum[row]
        observations, rewards, terminations, truncations, _ = env.step(actions)
        timestep = reference.step(team)
        steps += 1
        assert set(rewards) == set(live)
        assert all(reward == timestep.reward for reward in rewards.values())
        assert all(observations[n] in env.observation_space(n) for n in live)
        assert all(truncations[n] == (timestep.last() and not terminations[n]) for n in live)
    assert steps == 50 and timestep.last() and timestep.discount == 1.0


def test_each_agent_sees_only_its_own_robots_sensors() -> None:
    """TeamEnv's locality, kept: changing robot j's sensors changes agent j's observation
    and no other agent's; the path's reference is the leader's (robot_1) alone."""
    env = TeamParallelEnv("cb-ants", SHORT)
    env.reset(seed=0)
    team_env = env.team_env
    measured = team_env.episode.sense()
    base = env.agent_observations(team_env._observe(dataclasses.replace(measured)))
    rows = len(measured.yaw)
    for j in range(rows):
        changed = robot_moved(measured, j)
        seen = env.agent_observations(team_env._observe(changed))
        for i, name in enumerate(env.possible_agents):
            if i == j:
                assert not np.array_equal(seen[name], base[name]), name
            else:
                np.testing.assert_array_equal(seen[name], base[name])
    shapes = [env.observation_space(name).shape for name in env.possible_agents]
    assert shapes == [(17,), (13,), (13,), (13,)]


def test_robots_that_detach_or_go_limp_leave_the_agents() -> None:
    """Robot 3 detaches at 0.5 s (step 25), robot 2 goes limp at 0.7 s (step 35): each is
    terminated in the step its fault happens in and leaves `agents`; the rest are truncated
    at sim.duration (step 50) and `agents` is then empty."""
    env = TeamParallelEnv("cb-ants", FAULTS)
    env.reset(seed=0)
    left: dict[str, tuple[int, str]] = {}
    step = 0
    while env.agents:
        before = list(env.agents)
        _, _, terminations, truncations, _ = env.step(dict.fromkeys(before, np.zeros(3)))
        step += 1
        for name in before:
            if terminations[name] or truncations[name]:
                left[name] = (step, "terminated" if terminations[name] else "truncated")
                assert name not in env.agents
    assert left == {
        "robot_3": (25, "terminated"),
        "robot_2": (35, "terminated"),
        "robot_1": (50, "truncated"),
        "robot_4": (50, "truncated"),
    }
    assert list(env.team_env.episode.team.roles[1:3]) == ["failed", "detached"]
    with pytest.raises(RuntimeError, match="reset"):
        env.step({})


def test_a_frame_is_the_projects_renderers_image_of_the_team(monkeypatch) -> None:
    for name in ("MUJOCO_GL", "PYOPENGL_PLATFORM"):  # rendering sets them: undone after
        if name in os.environ:
            monkeypatch.setenv(name, os.environ[name])
        else:
            monkeypatch.delenv(name, raising=False)
    if not (os.environ.get("MUJOCO_GL") or any(map(render._probe_backend, render.BACKENDS))):
        pytest.skip(f"no offscreen OpenGL: {render.NO_BACKEND_MESSAGE}")
    env = TeamParallelEnv("cb-ants", SHORT, render_mode="rgb_array", width=64, height=48)
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (48, 64, 3) and frame.dtype == np.uint8 and frame.std() > 5
    assert TeamParallelEnv("cb-ants", SHORT).render() is None  # no render_mode: no frame
