"""The leader as a Gymnasium environment: `LeaderGymEnv` (one episode at a time) and
`LeaderVectorEnv` (`num_envs` of them on one batch, `coop_manip.runner.env_batch`), both
LeaderEnv's task (`coop_manip.runner.env`).

    import gymnasium
    import coop_manip.learning.gym_env  # registers coop_manip/Leader-v0

    env = gymnasium.make("coop_manip/Leader-v0", scenario="cb-ants", overrides=["robots.count=4"])
    observation, info = env.reset(seed=0)
    observation, reward, terminated, truncated, info = env.step(env.action_space.sample())
    envs = gymnasium.make_vec("coop_manip/Leader-v0", num_envs=4)   # a LeaderVectorEnv

Gymnasium 1.x has no plugin entry points: importing this module registers the id, or
`gymnasium.make("coop_manip.learning.gym_env:coop_manip/Leader-v0")` imports it itself.

The task is LeaderEnv's, in Gymnasium's terms:

- **Action**: Box [-1, 1]^3, float64: the leader's motor force x, y and torque as fractions
  of robots.max_force and robots.max_torque (Gymnasium's checker asks for a normalised
  action; `physical_action` gives LeaderEnv's action in N and N m).
- **Observation**: LeaderEnv's observation, its keys' arrays one after the other in
  `OBSERVATION_KEYS` order (14 float64: force 2, torque 1, contact_velocity 2,
  angular_velocity 1, position 2, heading 1, reference_position 2, reference_velocity 2,
  time 1), within the finite float64 range.
- **Reward**: LeaderEnv's, minus the object's centre's distance (m) to the reference.
- **Episode end**: `truncated` after sim.duration; `terminated` when the simulation blows up
  (`Diverged`, the runaway check included), with the last valid observation.
- **Seeding**: `reset(seed=s)` runs the scenario with its `seed` key set to s (the noise,
  the random layout); `reset()` repeats the last seed's episode (the scenario's own seed
  before any is given): the episodes are deterministic.
- **Rendering**: `render_mode="rgb_array"` returns the current state drawn by the project's
  renderer (`coop_manip.view.render.LogRenderer`, as `coop-manip render` draws a log;
  MUJOCO_GL=egl headless), `width` x `height` pixels, a few tenths of a second a frame.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any, ClassVar

import dm_env
import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from coop_manip.config.scenario import DEFAULT_SCENARIO, Scenario
from coop_manip.learning.support import (
    FINITE,
    checked_render_mode,
    episode_frame,
    flat_width,
    flatten,
    reseeded,
)
from coop_manip.runner.env import AGENT_PERIOD, LeaderEnv, env_scenario
from coop_manip.runner.env_batch import LeaderEnvBatch
from coop_manip.view.render import DEFAULT_SIZE

ENV_ID = "coop_manip/Leader-v0"
OBSERVATION_KEYS = (
    "force",
    "torque",
    "contact_velocity",
    "angular_velocity",
    "position",
    "heading",
    "reference_position",
    "reference_velocity",
    "time",
)


def leader_spaces() -> tuple[spaces.Box, spaces.Box]:
    """LeaderEnv's task in Gymnasium's spaces: the observation (its keys' arrays one after
    the other, `OBSERVATION_KEYS`) and the normalised action."""
    spec = LeaderEnv.observation_specs(1)  # the leader's own: the same whatever N
    if tuple(spec) != OBSERVATION_KEYS:
        raise AssertionError(f"LeaderEnv's observation keys changed: {tuple(spec)}")
    observation = spaces.Box(-FINITE, FINITE, (flat_width(spec),), np.float64)
    return observation, spaces.Box(-1.0, 1.0, (3,), np.float64)


class LeaderGymEnv(gymnasium.Env[np.ndarray, np.ndarray]):
    """The agent leads the team, as in LeaderEnv (see the module). `scenario` is a Scenario,
    or a built-in name or TOML path given with `overrides` (KEY=VALUE, as `--set`);
    `action_repeat`, `log` and `agent` are LeaderEnv's."""

    metadata: ClassVar[dict[str, Any]] = {
        "render_modes": ["rgb_array"],
        "render_fps": 1 / AGENT_PERIOD,
    }

    def __init__(
        self,
        scenario: Scenario | str = DEFAULT_SCENARIO,
        overrides: Sequence[str] = (),
        *,
        action_repeat: int | None = None,
        log: str | Path | None = None,
        agent: str = "",
        render_mode: str | None = None,
        width: int = DEFAULT_SIZE[0],
        height: int = DEFAULT_SIZE[1],
    ) -> None:
        checked_render_mode(render_mode, self.metadata["render_modes"])
        self._options = {"action_repeat": action_repeat, "log": log, "agent": agent}
        self.leader_env = LeaderEnv(env_scenario(scenario, overrides), **self._options)
        self.render_mode = render_mode
        self.width, self.height = width, height
        period = self.leader_env.action_repeat * self.leader_env.scenario.sim.timestep
        self.metadata = {**self.metadata, "render_fps": 1 / period}
        self.observation_space, self.action_space = leader_spaces()
        self._scale = np.asarray(self.leader_env.action_spec().maximum, dtype=np.float64)
        self._timestep: dm_env.TimeStep | None = None

    @property
    def scenario(self) -> Scenario:
        """The scenario of the current episode (its seed the last one given)."""
        return self.leader_env.scenario

    def physical_action(self, action: np.ndarray) -> np.ndarray:
        """LeaderEnv's action (N, N, N m) for a normalised one (clipped to [-1, 1])."""
        return np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0) * self._scale

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """A new episode from the scenario's initial state (under `seed`, when given)."""
        super().reset(seed=seed)
        if seed is not None and seed != self.leader_env.scenario.seed:
            self.leader_env.close()
            self.leader_env = LeaderEnv(reseeded(self.leader_env.scenario, seed), **self._options)
        self._timestep = self.leader_env.reset()
        return flatten(self._timestep.observation), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Hold `action` on the leader's motors for one agent period (`action_repeat`)."""
        if self._timestep is None or self._timestep.last():
            raise gymnasium.error.ResetNeeded("the episode has ended (or not begun): reset()")
        action = np.asarray(action, dtype=np.float64)
        if action.shape != (3,) or not np.all(np.isfinite(action)):
            raise ValueError(f"action must be 3 finite numbers in [-1, 1], got {action!r}")
        timestep = self._timestep = self.leader_env.step(self.physical_action(action))
        ended = timestep.last()
        terminated = ended and timestep.discount == 0.0
        truncated = ended and not terminated
        return flatten(timestep.observation), float(timestep.reward), terminated, truncated, {}

    def render(self) -> np.ndarray | None:
        """The current state as a (height, width, 3) uint8 image (`render_mode="rgb_array"`)."""
        if self.render_mode is None:
            gymnasium.logger.warn("render() without a render_mode: give render_mode='rgb_array'")
            return None
        return episode_frame(self.leader_env.episode, self.width, self.height)

    def close(self) -> None:
        """Finish the log of an episode still running (LeaderEnv.close)."""
        self.leader_env.close()
        super().close()


class LeaderVectorEnv(VectorEnv):
    """`num_envs` LeaderGymEnv episodes stepped in one call, as Gymnasium's `VectorEnv`
    expects: batched observations (num_envs, 14), rewards, terminations and truncations,
    and the next-step autoreset (an episode that ended is reset by the following step, whose
    action for it is ignored: reward 0, neither terminated nor truncated).

    The episodes are the environments of one `runner.env_batch.LeaderEnvBatch`, stepped
    together on one batch (a compiled step of every simulation's laws, one `Batch.step`),
    and each is LeaderGymEnv's, bit for bit. `reset(seed=s)` gives episode i the seed s + i
    (or `seed[i]` for a list); a seed changed rebuilds the batch on the new scenarios."""

    metadata: ClassVar[dict[str, Any]] = {"autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        num_envs: int = 1,
        scenario: Scenario | str = DEFAULT_SCENARIO,
        overrides: Sequence[str] = (),
        *,
        action_repeat: int | None = None,
    ) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f"num_envs must be a whole number >= 1, got {num_envs!r}")
        scenario = env_scenario(scenario, overrides)
        self._action_repeat = action_repeat
        self.batch = LeaderEnvBatch(scenario, count=num_envs, action_repeat=action_repeat)
        self.num_envs = num_envs
        self.single_observation_space, self.single_action_space = leader_spaces()
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.render_mode = None
        self._scale = np.asarray(self.batch.action_spec().maximum, dtype=np.float64)
        self._begun = False

    def reset(
        self, *, seed: int | Sequence[int] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Every episode anew (episode i under seed + i, or seed[i])."""
        super().reset(seed=seed if isinstance(seed, int | None) else None)
        if seed is not None:
            seeds = (
                [seed + i for i in range(self.num_envs)] if isinstance(seed, int) else list(seed)
            )
            if len(seeds) != self.num_envs:
                raise ValueError(f"{self.num_envs} seeds expected, got {len(seeds)}")
            scenarios = self.batch.scenarios
            given = [  # None: that episode's seed as it was
                sc if s is None else reseeded(sc, s) for sc, s in zip(scenarios, seeds, strict=True)
            ]
            if given != scenarios:
                self.batch.close()
                self.batch = LeaderEnvBatch(given, action_repeat=self._action_repeat)
        timesteps = self.batch.reset()
        self._begun = True
        return np.stack([flatten(t.observation) for t in timesteps]), {}

    def step(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """One agent period of every episode (autoreset: the ones that ended start anew)."""
        if not self._begun:
            raise gymnasium.error.ResetNeeded("reset() the environments before stepping them")
        actions = np.asarray(actions, dtype=np.float64)
        if actions.shape != (self.num_envs, 3):
            raise ValueError(f"actions must be ({self.num_envs}, 3), got shape {actions.shape}")
        physical = np.clip(actions, -1.0, 1.0) * self._scale
        timesteps = self.batch.step(physical)
        observations = np.stack([flatten(t.observation) for t in timesteps])
        rewards = np.array([0.0 if t.first() else float(t.reward) for t in timesteps])
        ended = np.array([t.last() for t in timesteps])
        terminations = ended & np.array([t.discount == 0.0 for t in timesteps])
        return observations, rewards, terminations, ended & ~terminations, {}

    def close_extras(self, **kwargs: Any) -> None:
        """Finish the episodes' logs (LeaderEnvBatch.close)."""
        self.batch.close()


def register() -> None:
    """Register `ENV_ID` with Gymnasium (once: a second call does nothing)."""
    if ENV_ID not in gymnasium.registry:
        gymnasium.register(
            id=ENV_ID,
            entry_point=f"{__name__}:LeaderGymEnv",
            vector_entry_point=f"{__name__}:LeaderVectorEnv",
        )


register()
