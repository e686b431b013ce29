"""The team as a PettingZoo `ParallelEnv`: `TeamParallelEnv`, over
`coop_manip.runner.env.TeamEnv`, one agent per robot ("robot_1" .. "robot_N").

    from coop_manip.learning.parallel_env import TeamParallelEnv

    env = TeamParallelEnv("cb-ants", ["robots.count=4"])
    observations, infos = env.reset(seed=0)
    while env.agents:
        actions = {agent: env.action_space(agent).sample() for agent in env.agents}
        observations, rewards, terminations, truncations, infos = env.step(actions)

- **Observation** of an agent: its own robot's row of TeamEnv's observation and nothing of
  the others', as one float64 vector in `ROBOT_KEYS` order (force 2, torque 1,
  contact_velocity 2, angular_velocity 1, position 2, heading 1, attachment_velocity 2,
  attachment_omega 1), then the time (1); the leader (robot 1) alone adds the path's
  reference for the object's centre (`leader_reference_position` 2,
  `leader_reference_velocity` 2): 13 numbers, the leader 17.
  The leader is the robot that leads when the episode starts (`Team.leader_index`); after a
  hand-over (a `handover` event) the reference stays with it.
- **Action** of an agent: Box [-1, 1]^3, its motor force x, y and torque as fractions of
  robots.max_force and robots.max_torque (TeamEnv's row, every law replaced).
- **Reward**: TeamEnv's, the same for every agent (minus the centre's distance to the
  reference).
- **Agents that leave**: a robot that detaches or goes limp (a scenario's fault event,
  `faults.events`) is terminated at the step it happens in, its last observation and reward
  given, and leaves `agents`; its motors get no command from then on (0), and it does not come
  back (an `attach` event re-welds the robot, not the agent). At the end of sim.duration every
  agent left is truncated; a blow-up (`Diverged`) terminates them all.
- **Seeding**: `reset(seed=s)` runs the scenario with its `seed` key set to s; `reset()`
  repeats the last seed's episode: the episodes are deterministic.
- **Rendering**: `render_mode="rgb_array"`, as `coop_manip.learning.gym_env`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, ClassVar

import dm_env
import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from coop_manip.config.scenario import DEFAULT_SCENARIO, Scenario
from coop_manip.learning.support import FINITE, checked_render_mode, episode_frame, reseeded
from coop_manip.runner.env import TeamEnv, env_scenario
from coop_manip.view.render import DEFAULT_SIZE

ROBOT_KEYS = (
    "force",
    "torque",
    "contact_velocity",
    "angular_velocity",
    "position",
    "heading",
    "attachment_velocity",
    "attachment_omega",
)
LEADER_KEYS = ("leader_reference_position", "leader_reference_velocity")
GONE = ("detached", "failed")  # the roles whose robot leaves the agents


def agent_name(row: int) -> str:
    """The agent of robot row `row` (0-based): "robot_1" for row 0."""
    return f"robot_{row + 1}"


class TeamParallelEnv(ParallelEnv[str, np.ndarray, np.ndarray]):
    """Every robot an agent observing only its own sensors (see the module). `scenario` is a
    Scenario, or a built-in name or TOML path given with `overrides`; `action_repeat`,
    `log` and `agent` are TeamEnv's."""

    metadata: ClassVar[dict[str, Any]] = {
        "name": "coop_manip_team_v0",
        "render_modes": ["rgb_array"],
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
        scenario = env_scenario(scenario, overrides)
        self._options = {"action_repeat": action_repeat, "log": log, "agent": agent}
        self.team_env = TeamEnv(scenario, **self._options)
        self.render_mode = render_mode
        self.width, self.height = width, height
        count = self.team_env.robot_count
        self.possible_agents = [agent_name(row) for row in range(count)]
        self.agents: list[str] = []
        self.leader_row = self.team_env.episode.team.leader_index
        spec = self.team_env.observation_spec()
        if set(spec) != {*ROBOT_KEYS, *LEADER_KEYS, "time"}:
            raise AssertionError(f"TeamEnv's observation keys changed: {tuple(spec)}")
        own = sum(spec[key].shape[1] for key in ROBOT_KEYS) + 1
        extra = sum(spec[key].shape[0] for key in LEADER_KEYS)  # the leader's reference
        self.observation_spaces = {
            name: spaces.Box(-FINITE, FINITE, (own + extra * (row == self.leader_row),), np.float64)
            for row, name in enumerate(self.possible_agents)
        }
        self.action_spaces = {
            name: spaces.Box(-1.0, 1.0, (3,), np.float64) for name in self.possible_agents
        }
        self._scale = np.asarray(self.team_env.action_spec().maximum[0], dtype=np.float64)
        self._timestep: dm_env.TimeStep | None = None

    def observation_space(self, agent: str) -> spaces.Box:
        """The agent's observation space (the same object at every call)."""
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Box:
        """The agent's action space (the same object at every call)."""
        return self.action_spaces[agent]

    def agent_observations(self, observation: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        """TeamEnv's observation split into each possible agent's own: its robot's rows, the
        time, and for the leader the path's reference."""
        time = np.ravel(observation["time"])
        split = {}
        for row, name in enumerate(self.possible_agents):
            parts = [np.ravel(observation[key][row]) for key in ROBOT_KEYS] + [time]
            if row == self.leader_row:
                parts += [np.ravel(observation[key]) for key in LEADER_KEYS]
            split[name] = np.concatenate(parts).astype(np.float64)
        return split

    def team_action(self, actions: Mapping[str, np.ndarray]) -> np.ndarray:
        """TeamEnv's (N, 3) action (N, N, N m) for the agents' normalised ones (clipped to
        [-1, 1]); the rows of robots no longer agents are 0."""
        team = np.zeros((len(self.possible_agents), 3))
        for row, name in enumerate(self.possible_agents):
            if name in self.agents:
                action = np.asarray(actions[name], dtype=np.float64)
                if action.shape != (3,) or not np.all(np.isfinite(action)):
                    raise ValueError(f"{name}'s action must be 3 finite numbers, got {action!r}")
                team[row] = np.clip(action, -1.0, 1.0) * self._scale
        return team

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        """A new episode from the scenario's initial state (under `seed`, when given): every
        robot an agent again."""
        if seed is not None and seed != self.team_env.scenario.seed:
            self.team_env.close()
            self.team_env = TeamEnv(reseeded(self.team_env.scenario, seed), **self._options)
        self._timestep = self.team_env.reset()
        roles = self.team_env.episode.team.roles
        self.agents = [n for row, n in enumerate(self.possible_agents) if roles[row] not in GONE]
        observations = self.agent_observations(self._timestep.observation)
        return observations, {name: {} for name in self.agents}

    def step(self, actions: Mapping[str, np.ndarray]) -> tuple[
        dict[str, np.ndarray],
        dict[str, float],
        dict[str, bool],
        dict[str, bool],
        dict[str, dict[str, Any]],
    ]:  # fmt: skip
        """One agent period for the team; the dicts hold the agents alive before the step."""
        if self._timestep is None or not self.agents:
            raise RuntimeError("the episode has ended (or not begun): reset()")
        missing = [name for name in self.agents if name not in actions]
        if missing:
            raise ValueError(f"no action for {', '.join(missing)}")
        timestep = self._timestep = self.team_env.step(self.team_action(actions))
        split = self.agent_observations(timestep.observation)
        roles = self.team_env.episode.team.roles
        ended = timestep.last()
        diverged = ended and timestep.discount == 0.0
        live = self.agents
        reward = float(timestep.reward)
        observations = {name: split[name] for name in live}
        rewards = dict.fromkeys(live, reward)
        terminations = {
            name: diverged or roles[self.possible_agents.index(name)] in GONE for name in live
        }
        truncations = {name: ended and not terminations[name] for name in live}
        infos: dict[str, dict[str, Any]] = {name: {} for name in live}
        self.agents = [n for n in live if not (terminations[n] or truncations[n])]
        return observations, rewards, terminations, truncations, infos

    def render(self) -> np.ndarray | None:
        """The current state as a (height, width, 3) uint8 image (`render_mode="rgb_array"`)."""
        if self.render_mode is None:
            return None
        return episode_frame(self.team_env.episode, self.width, self.height)

    def state(self) -> np.ndarray:
        """The whole team's observation, every key's array flattened one after the other."""
        if self._timestep is None:
            raise RuntimeError("reset() first")
        return np.concatenate(
            [np.ravel(value) for value in self._timestep.observation.values()]
        ).astype(np.float64)

    def close(self) -> None:
        """Finish the log of an episode still running (TeamEnv.close)."""
        self.team_env.close()
