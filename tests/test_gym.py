"""coop_manip.learning.gym_env: the leader as a Gymnasium environment and a vector of them.

Gymnasium's own checker (`check_env`, every warning an error); whole episodes through the
Gymnasium interface against the same episodes through LeaderEnv (the same observations and
rewards, exactly, and the same end); the seed; the vector environment's batch and
autoreset; the registration; and that importing coop_manip loads neither Gymnasium nor
PettingZoo."""

from __future__ import annotations

import os
import subprocess
import sys

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from coop_manip.config.scenario import load_scenario
from coop_manip.learning.gym_env import ENV_ID, LeaderGymEnv, LeaderVectorEnv
from coop_manip.learning.support import flatten
from coop_manip.runner.env import LeaderEnv
from coop_manip.view import render

SHORT = ["sim.duration=1", "robots.count=3", "log.foxglove=false"]
NOISY = [*SHORT, "sensing.force_noise=0.3", "sensing.velocity_noise=0.01"]
AWAY = ["sim.duration=1", "sim.runaway_distance=0.3", "robots.count=3", "log.foxglove=false"]
BACKEND = os.environ.get("MUJOCO_GL", "").strip() or next(
    (b for b in render.BACKENDS if render._probe_backend(b)), None
)


pytestmark = pytest.mark.usefixtures("gl_environment_restored")


@pytest.mark.filterwarnings("error")
def test_gymnasiums_checker_passes_without_a_warning() -> None:
    rendering = BACKEND is not None
    env = gymnasium.make(
        ENV_ID,
        scenario="cb-ants",
        overrides=["sim.duration=0.2", "robots.count=3"],
        render_mode="rgb_array" if rendering else None,
        width=64,
        height=48,
    )
    check_env(env.unwrapped, skip_render_check=not rendering)
    assert isinstance(env.unwrapped, LeaderGymEnv)
    assert env.observation_space.shape == (14,) and env.action_space.shape == (3,)


@pytest.mark.skipif(BACKEND is None, reason=f"no offscreen OpenGL: {render.NO_BACKEND_MESSAGE}")
def test_a_frame_is_the_projects_renderers_image_of_the_state() -> None:
    env = LeaderGymEnv("cb-ants", SHORT, render_mode="rgb_array", width=64, height=48)
    env.reset(seed=0)
    for _ in range(5):
        env.step(np.array([1.0, 0.0, 0.0]))
    frame = env.render()
    assert frame.shape == (48, 64, 3) and frame.dtype == np.uint8
    assert frame.std() > 5  # the floor, the slab and the robots, not a blank image
    with pytest.warns(UserWarning, match="render_mode"):
        assert LeaderGymEnv("cb-ants", SHORT).render() is None  # no render_mode: no frame


def _leader_episode(env: LeaderEnv, actions: np.ndarray) -> tuple[list, list, float]:
    """LeaderEnv's observations (flat) and rewards for `actions` in N, until the end, and
    the last discount."""
    timestep = env.reset()
    observations, rewards = [flatten(timestep.observation)], []
    for action in actions:
        timestep = env.step(action)
        observations.append(flatten(timestep.observation))
        rewards.append(timestep.reward)
        if timestep.last():
            break
    return observations, rewards, timestep.discount


def _gym_episode(env: LeaderGymEnv, actions: np.ndarray, seed: int) -> tuple[list, list, tuple]:
    """The Gymnasium episode's observations and rewards, and its last (terminated, truncated)."""
    observation, _ = env.reset(seed=seed)
    observations, rewards = [observation], []
    for action in actions:
        observation, reward, terminated, truncated, _ = env.step(action)
        observations.append(observation)
        rewards.append(reward)
        if terminated or truncated:
            break
    return observations, rewards, (terminated, truncated)


@pytest.mark.parametrize(
    ("overrides", "push", "end"),
    [(NOISY, None, (False, True)), (AWAY, [0.0, 1.0, 0.0], (True, False))],
    ids=["truncated-at-the-duration", "terminated-when-the-object-runs-away"],
)
def test_an_episode_is_leader_envs_episode_exactly(overrides, push, end) -> None:
    """The same seed and actions (normalised here, in N and N m there): the same observations
    and rewards, bit for bit, and the same end (a truncation at sim.duration; a blow-up, the
    runaway check, as a termination)."""
    seed = 7
    env = LeaderGymEnv("cb-ants", overrides)
    rng = np.random.default_rng(0)
    steps = round(load_scenario("cb-ants", overrides).sim.duration / 0.02)
    actions = rng.uniform(-0.3, 0.3, (steps, 3)) if push is None else np.tile(push, (steps, 1))
    seen, rewards, ended = _gym_episode(env, actions, seed)
    assert ended == end
    reference = LeaderEnv(load_scenario("cb-ants", overrides, seed=seed))
    expected, expected_rewards, discount = _leader_episode(
        reference, [env.physical_action(a) for a in actions]
    )
    assert discount == (0.0 if end[0] else 1.0)
    assert len(seen) == len(expected) and (len(seen) < steps + 1) == end[0]
    for got, want in zip(seen, expected, strict=True):
        np.testing.assert_array_equal(got, want)
    assert rewards == expected_rewards
    with pytest.raises(gymnasium.error.ResetNeeded):
        env.step(actions[0])


def test_the_seed_is_the_scenarios_seed_and_repeats_its_episode() -> None:
    """reset(seed=s) runs the scenario under seed s (the followers' sensor noise here);
    reset() repeats the last seed's episode; another seed, another episode."""
    env = LeaderGymEnv("cb-ants", NOISY)
    action = np.array([0.5, 0.1, 0.0])

    def tenth_step(seed: int | None) -> np.ndarray:
        env.reset(seed=seed)
        for _ in range(10):
            observation = env.step(action)[0]
        return observation

    first = tenth_step(3)
    assert env.scenario.seed == 3
    np.testing.assert_array_equal(tenth_step(None), first)
    np.testing.assert_array_equal(tenth_step(3), first)
    assert not np.array_equal(tenth_step(4), first)
    with pytest.raises(ValueError, match="seed must be within"):
        env.reset(seed=2**63)  # the scenario's seed is at most 2**63 - 1


def test_the_vector_env_steps_every_episode_and_resets_the_ended_ones_next_step() -> None:
    """Three episodes in one call, each LeaderGymEnv's under seed + i: episode 0 pushed off
    the path (terminated early, again and again), the others left to the followers until
    sim.duration (truncated). The step after an end is its episode's reset: reward 0,
    neither flag, the first observation."""
    envs = gymnasium.make_vec(ENV_ID, num_envs=3, scenario="cb-ants", overrides=AWAY)
    assert isinstance(envs, LeaderVectorEnv)
    assert envs.observation_space.shape == (3, 14) and envs.action_space.shape == (3, 3)
    steps = 60  # past the end of every episode (50 steps)
    actions = np.zeros((steps, 3, 3))
    actions[:, 0] = [0.0, 1.0, 0.0]
    observations, _ = envs.reset(seed=10)
    singles = [LeaderGymEnv("cb-ants", AWAY) for _ in range(3)]
    expected = np.stack([single.reset(seed=10 + i)[0] for i, single in enumerate(singles)])
    np.testing.assert_array_equal(observations, expected)
    done = np.zeros(3, dtype=bool)
    ends: list[list[tuple[int, str]]] = [[], [], []]  # (step, how) of each episode's ends
    for t in range(steps):
        observations, rewards, terminations, truncations, _ = envs.step(actions[t])
        for i, single in enumerate(singles):
            if done[i]:
                want, want_reward, want_flags = single.reset()[0], 0.0, (False, False)
            else:
                want, want_reward, *flags, _ = single.step(actions[t, i])
                want_flags = tuple(flags)
            np.testing.assert_array_equal(observations[i], want)
            assert rewards[i] == want_reward
            assert (terminations[i], truncations[i]) == want_flags
            done[i] = terminations[i] or truncations[i]
            if done[i]:
                ends[i].append((t + 1, "terminated" if terminations[i] else "truncated"))
    assert terminations.dtype == bool and rewards.shape == (3,)
    assert len(ends[0]) >= 2 and {how for _, how in ends[0]} == {"terminated"}
    assert ends[1] == ends[2] == [(50, "truncated")]
    envs.close()


def test_the_module_registers_the_id_for_gymnasium_make() -> None:
    """`gymnasium.make("coop_manip.learning.gym_env:coop_manip/Leader-v0")` imports the
    module that registers the id (Gymnasium 1.x has no plugin entry points)."""
    code = (
        "import gymnasium\n"
        "env = gymnasium.make('coop_manip.learning.gym_env:coop_manip/Leader-v0',"
        " overrides=['sim.duration=0.1', 'robots.count=3'])\n"
        "print(type(env.unwrapped).__name__, env.reset(seed=1)[0].shape)\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["LeaderGymEnv", "(14,)"]


def test_importing_the_package_loads_neither_gymnasium_nor_pettingzoo() -> None:
    """They are optional (the gym extra): coop_manip, its learning package and the dm_env
    environments import neither."""
    code = (
        "import sys, coop_manip, coop_manip.learning, coop_manip.learning.support\n"
        "import coop_manip.runner.env\n"
        "print('gymnasium' in sys.modules, 'pettingzoo' in sys.modules)\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["False", "False"]
