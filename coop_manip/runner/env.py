"""A `dm_env.Environment` in which the agent is the leader and the followers keep their laws.

    env = LeaderEnv("cb-ants", ["robots.count=8"])        # a scenario and --set overrides
    timestep = env.reset()
    while not timestep.last():
        timestep = env.step(policy(timestep.observation))  # [fx, fy, torque] in N, N m

- **Action**: the leader's motor force x, y (world frame, N) and torque (N m), a
  `BoundedArray` within robots.max_force and robots.max_torque (values beyond are clipped).
  It goes straight to the leader's motors, held for `action_repeat` physics steps (default:
  20 ms of them); the leader's velocity servos are off. The followers run their local laws
  from their own sensors every control period, as in `simulate`: a learned leader meets
  the same team.
- **Observation**: the leader's own sensors, as the scripted leader reads them (its wrist
  force in the world frame and torque, its attachment point's velocity, angular velocity
  and position, its heading), plus the path's reference for the object's centre (position
  and velocity) and the time. Readings are the sensors' own, before the scenario's sensor
  noise and latency.
- **Reward**: minus the distance (m) from the object's centre to the reference after the
  step (ground truth: a training signal, not an observation).
- **Discount and episode end**: the discount is 1. The episode ends after sim.duration,
  as a truncation (discount 1: the task goes on). A blow-up (`Diverged`) ends it as a
  termination (discount 0) with the last valid observation and reward.
- **Log**: with `log=path`, each episode is written to MCAP as `simulate` writes a run (the
  leader's logged command is the agent's action); a new episode overwrites the file. Its
  summary record names the environment (`agent_env`: "LeaderEnv") and the agent (`agent`,
  the `agent=` label given, "" by default), and `coop-manip inspect` shows the log as
  agent-led ("led by an agent: ..."): the scenario's leader.law did not run.

Not offered: a human leader (`leader.kind = "human"`, which the agent replaces) and the radio
baseline (the `comm` law, which relays the scripted leader's force).

`TeamEnv` is the multi-agent variant: every robot is an agent, and robot i's observation is
only its own sensors (row i of each array; the leader's row of the reference alone is
robot 1's, who alone knows the path). Its action is (N, 3): each robot's motor force and
torque, replacing every law. The reward, discount, episode end and log are LeaderEnv's.

    env = TeamEnv("cb-ants")
    timestep = env.reset()
    while not timestep.last():
        timestep = env.step(policies(timestep.observation))   # (N, 3)
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import fields
from pathlib import Path

import dm_env
import numpy as np
from dm_env import specs

from coop_manip.agents.sensing import COLUMNS, Measurements, world_force
from coop_manip.agents.team import Team
from coop_manip.config.laws import LAWS
from coop_manip.config.scenario import DEFAULT_SCENARIO, Scenario, load_scenario
from coop_manip.runner.episode import Diverged, Episode

AGENT_PERIOD = 0.02  # s, the agent's default step: 50 Hz, a typical learned-policy rate
_OBSERVATIONS = {  # name: width
    "force": 2,
    "torque": 1,
    "contact_velocity": 2,
    "angular_velocity": 1,
    "position": 2,
    "heading": 1,
    "reference_position": 2,
    "reference_velocity": 2,
    "time": 1,
}


def env_scenario(
    scenario: Scenario | str | os.PathLike[str], overrides: Sequence[str] = ()
) -> Scenario:
    """The Scenario an environment runs: a Scenario as given, or a built-in name or TOML path
    with its overrides (KEY=VALUE strings, a list of them or one). Raises TypeError for
    overrides that are not strings, ValueError for overrides given with a Scenario."""
    if isinstance(overrides, str):
        overrides = [overrides]  # one override, not its characters
    elif (
        isinstance(overrides, bytes)
        or not hasattr(overrides, "__iter__")
        or not all(isinstance(o, str) for o in overrides)
    ):
        raise TypeError(
            f"overrides must be KEY=VALUE strings (a list of them, or one), got {overrides!r}"
        )
    if isinstance(scenario, str | os.PathLike):
        return load_scenario(os.fspath(scenario), list(overrides))
    if overrides:
        raise ValueError("overrides go with a scenario name or path, not a Scenario")
    return scenario


def agent_steps(action_repeat: int | None, timestep: float) -> int:
    """The physics steps an agent's action is held for: `action_repeat`, or None for
    AGENT_PERIOD's worth of `timestep`. Raises ValueError unless a whole number >= 1."""
    if action_repeat is None:
        return max(1, round(AGENT_PERIOD / timestep))
    if isinstance(action_repeat, bool) or not isinstance(action_repeat, int | np.integer):
        raise ValueError(f"action_repeat must be a whole number >= 1, got {action_repeat!r}")
    if action_repeat < 1:
        raise ValueError(f"action_repeat must be a whole number >= 1, got {action_repeat!r}")
    return int(action_repeat)  # numpy's integers too (np.int64(2))


def motor_bounds(scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """An agent's action bounds [fx, fy, torque]: robots.max_force and robots.max_torque."""
    force, torque = scenario.robots.max_force, scenario.robots.max_torque
    low = np.array([-force, -force, -torque])
    return low, -low


def rewards(centre: np.ndarray, reference: np.ndarray) -> list[float]:
    """Minus the distance (m) from each object's centre, `centre` (m, 2), to its path's
    reference, `reference` (m, >= 2: x, y first)."""
    offsets = centre - reference[:, :2]
    return [-math.hypot(x, y) for x, y in offsets.tolist()]


def reference(episode: Episode) -> np.ndarray:
    """The path's reference for the object's centre now: (1, 4) x, y, vx, vy."""
    return np.array([episode.team.trajectory.reference_xy(float(episode.data.time))])


def last_reward(timestep: dm_env.TimeStep | None) -> float:
    """The reward a termination repeats: `timestep`'s (0 at a restart, or before any)."""
    reward = timestep.reward if timestep is not None else None
    return float(reward) if reward is not None else 0.0


def one(measured: Measurements) -> Measurements:
    """`measured` as the measurements of one simulation of several (a leading axis of 1)."""
    return Measurements(
        **{f.name: getattr(measured, f.name)[None] for f in fields(measured) if f.name in COLUMNS}
    )


class _AgentEnv(dm_env.Environment):
    """What LeaderEnv and TeamEnv share: the scenario, the episode and its log, the step loop
    (the agents' action held for `action_repeat` physics steps), the reward, the discount
    and the episode's end. A subclass says what its agents see (`observation`), which robots
    they command (`agent_rows`) and in what shape (`action_rows`), and whether the laws run
    for the others (`laws_run`); `env_batch` steps S of them on one batch with the same
    functions."""

    laws_run: bool = True  # the laws run for the robots the agents do not command

    def __init__(
        self,
        scenario: Scenario | str = DEFAULT_SCENARIO,
        overrides: Sequence[str] = (),
        *,
        action_repeat: int | None = None,
        log: str | Path | None = None,
        agent: str = "",
    ) -> None:
        scenario = env_scenario(scenario, overrides)
        self.checked_scenario(scenario)
        self.scenario = scenario
        self.action_repeat = agent_steps(action_repeat, scenario.sim.timestep)
        self.log_path = Path(log) if log is not None else None
        self.agent = str(agent)  # the log's summary names it (and this environment)
        self.episode = Episode(scenario)
        self.robot_count = self.episode.scene.robot_count
        self._command = np.zeros((self.robot_count, 6))
        self._low, self._high = motor_bounds(scenario)
        self._log = None
        self._last: dm_env.TimeStep | None = None  # None: step() starts the first episode
        self._measured: Measurements | None = None  # the sensors at the episode's time

    @classmethod
    def checked_scenario(cls, scenario: Scenario) -> None:
        """Raise ValueError for a scenario the agents cannot drive: a person leading (the
        agent is the leader) and the subclass's own refusals (`_refuse`)."""
        if scenario.leader.kind == "human":
            raise ValueError("leader.kind = 'human': the agent is the leader; use a robot leader")
        cls._refuse(scenario)

    # dm_env.Environment -------------------------------------------------------------------

    def reset(self) -> dm_env.TimeStep:
        """A new episode from the scenario's initial state."""
        self._close_log("completed")
        episode = self.episode
        episode.reset()
        if self.log_path is not None:
            from coop_manip.runner.simulation import RunLog

            self._log = RunLog(self.log_path, episode)
        self._measured = episode.sense()
        self._last = dm_env.restart(self._observe(self._measured))
        return self._last

    def step(self, action: np.ndarray) -> dm_env.TimeStep:
        """Hold `action` on the agents' motors for `action_repeat` physics steps."""
        if self._last is None or self._last.last():
            return self.reset()
        n = self.robot_count
        action = self.action_rows(self.checked_action(np.asarray(action, dtype=float), n))
        action = np.clip(action, self._low, self._high)
        episode, command = self.episode, self._command
        measured = self._measured  # read at this time by the last step (or the reset)
        try:
            with episode.capturing_warnings():
                for _ in range(self.action_repeat):
                    if self.laws_run:
                        np.copyto(command, episode.control(measured))
                    overwrite(episode.team, command, self.agent_rows(episode.team), action)
                    self._record()
                    episode.advance(command)
                    measured = episode.sense()
                    if episode.done:
                        break
        except Diverged as error:
            self._close_log("diverged", {"diverged_at": repr(error.t), "cause": error.cause})
            self._last = dm_env.termination(last_reward(self._last), self._last.observation)
            return self._last
        self._measured = measured
        at = reference(episode)  # one reference for the observation and the reward
        observation = self.observation(episode, measured, at)
        gain = rewards(episode.state.object().position[None], at)[0]
        if episode.done:
            self._record()
            self._close_log("completed")
            self._last = dm_env.truncation(gain, observation)
        else:
            self._last = dm_env.transition(gain, observation)
        return self._last

    def reward_spec(self) -> specs.Array:
        return specs.Array((), np.float64, name="reward")

    def discount_spec(self) -> specs.BoundedArray:
        return specs.BoundedArray((), np.float64, minimum=0.0, maximum=1.0, name="discount")

    def close(self) -> None:
        """Finish the log of an episode still running (its status says so)."""
        self._close_log("interrupted")

    def observation_spec(self) -> dict[str, specs.Array]:
        return self.observation_specs(self.robot_count)

    def action_spec(self) -> specs.BoundedArray:
        return self.action_specs(self.robot_count, self._low, self._high)

    # what a subclass says ------------------------------------------------------------------

    @classmethod
    def _refuse(cls, scenario: Scenario) -> None:
        """Raise ValueError for a scenario the agents cannot drive (none by default)."""

    @staticmethod
    def observation_specs(robot_count: int) -> dict[str, specs.Array]:
        raise NotImplementedError

    @staticmethod
    def action_specs(robot_count: int, low: np.ndarray, high: np.ndarray) -> specs.BoundedArray:
        raise NotImplementedError

    @staticmethod
    def checked_action(action: np.ndarray, robot_count: int) -> np.ndarray:
        """`action` as given, or ValueError for a wrong shape or a number that is not finite."""
        raise NotImplementedError

    @staticmethod
    def action_rows(action: np.ndarray) -> np.ndarray:
        """`action` as one row [fx, fy, torque] per robot of `agent_rows`."""
        raise NotImplementedError

    @staticmethod
    def agent_rows(team: Team) -> np.ndarray:
        """The rows of the robots the agents command."""
        raise NotImplementedError

    @classmethod
    def observation(
        cls, episode: Episode, measured: Measurements, at: np.ndarray | None = None
    ) -> dict[str, np.ndarray]:
        """What the agents see of `episode` now, its sensors `measured` (`observations` of
        one; `at` the path's reference now, `reference(episode)` when not given)."""
        seen = cls.observations(
            one(measured),
            np.array([episode.team.leader_index]),
            np.array([float(episode.data.time)]),
            reference(episode) if at is None else at,
        )
        return {name: value[0] for name, value in seen.items()}

    @staticmethod
    def observations(
        measured: Measurements, lead: np.ndarray, t: np.ndarray, reference: np.ndarray
    ) -> dict[str, np.ndarray]:
        """What the agents of m simulations see: `measured` their robots' sensors (arrays
        with a leading axis of m), `lead` (m,) their leaders' rows, `t` (m,) their times and
        `reference` (m, 4) their paths' references for the object's centre (x, y, vx, vy)
        at t; each array with a leading axis of m, copies."""
        raise NotImplementedError

    # helpers -------------------------------------------------------------------------------

    def _observe(self, measured: Measurements) -> dict[str, np.ndarray]:
        return self.observation(self.episode, measured)

    def _record(self) -> None:
        if self._log is not None:
            self._log.add(float(self.episode.data.time))

    def _close_log(self, status: str, summary: dict[str, str] | None = None) -> None:
        if self._log is not None:
            log, self._log = self._log, None
            led = {"agent_env": type(self).__name__, "agent": self.agent}
            log.finish(status, {**led, **(summary or {})})


def overwrite(team: Team, command: np.ndarray, rows: np.ndarray, actions: np.ndarray) -> None:
    """The agents' `actions` (one [fx, fy, torque] each) on the motors of robots `rows` of
    `command` (N, 6), their velocity servos off, and as the team's force and torque (what
    the log records as their commands). `env_batch` does the same for S at once."""
    command[rows, :3] = actions
    command[rows, 3:] = 0.0
    team.force[rows] = actions[:, :2]
    team.torque[rows] = actions[:, 2]


class LeaderEnv(_AgentEnv):
    """The agent leads the team (see the module). `scenario` is a Scenario, or a built-in
    name or TOML path given with `overrides` (KEY=VALUE, as `--set`)."""

    @classmethod
    def _refuse(cls, scenario: Scenario) -> None:
        if LAWS[scenario.followers.law].radio:
            raise ValueError(
                f"followers.law = {scenario.followers.law!r} relays the scripted leader's force: "
                "use a local law"
            )

    @staticmethod
    def observation_specs(robot_count: int) -> dict[str, specs.Array]:
        return {
            name: specs.Array((width,), np.float64, name=name)
            for name, width in _OBSERVATIONS.items()
        }

    @staticmethod
    def action_specs(robot_count: int, low: np.ndarray, high: np.ndarray) -> specs.BoundedArray:
        return specs.BoundedArray((3,), np.float64, minimum=low, maximum=high, name="force_torque")

    @staticmethod
    def checked_action(action: np.ndarray, robot_count: int) -> np.ndarray:
        if action.shape != (3,) or not np.all(np.isfinite(action)):
            raise ValueError(f"action must be 3 finite numbers [fx, fy, torque], got {action!r}")
        return action

    @staticmethod
    def action_rows(action: np.ndarray) -> np.ndarray:
        return action.reshape(1, 3)

    @staticmethod
    def agent_rows(team: Team) -> np.ndarray:
        """The leader's row: the agent's command, not a velocity servo's; the followers' rows
        keep their laws' commands."""
        return np.array([team.leader_index])

    @staticmethod
    def observations(
        measured: Measurements, lead: np.ndarray, t: np.ndarray, reference: np.ndarray
    ) -> dict[str, np.ndarray]:
        each = np.arange(len(lead))
        leader = (each, lead)  # each simulation's leader's row (fancy indexing: copies)
        return {
            "force": world_force(measured.force_site[leader], measured.yaw[leader]),
            "torque": measured.torque[leader][:, None],
            "contact_velocity": measured.contact_velocity[leader],
            "angular_velocity": measured.angular_velocity[leader][:, None],
            "position": measured.position[leader],
            "heading": measured.yaw[leader][:, None],
            "reference_position": reference[:, :2].copy(),
            "reference_velocity": reference[:, 2:].copy(),
            "time": t[:, None].copy(),
        }


# TeamEnv: every robot's own sensors, one row each: name -> width per robot
_ROBOT_OBSERVATIONS = {
    "force": 2,  # its wrist force on the object, world frame (N)
    "torque": 1,
    "contact_velocity": 2,  # its attachment point's velocity (m/s)
    "angular_velocity": 1,
    "position": 2,
    "heading": 1,
    "attachment_velocity": 2,  # the object's velocity where it holds it (the laws' input)
    "attachment_omega": 1,
}


class TeamEnv(_AgentEnv):
    """Every robot is an agent (see the module): observation row i is robot i's own sensors,
    and the path's reference (`leader_reference_position`, `_velocity`) is the leader's
    alone; the action's row i is robot i's motor force x, y and torque. The agents replace
    every law, the leader's included (their commands are not computed)."""

    laws_run = False

    @staticmethod
    def observation_specs(robot_count: int) -> dict[str, specs.Array]:
        n = robot_count
        robots = {
            name: specs.Array((n, width), np.float64, name=name)
            for name, width in _ROBOT_OBSERVATIONS.items()
        }
        return robots | {
            "leader_reference_position": specs.Array((2,), np.float64, name="reference"),
            "leader_reference_velocity": specs.Array((2,), np.float64, name="reference_v"),
            "time": specs.Array((1,), np.float64, name="time"),
        }

    @staticmethod
    def action_specs(robot_count: int, low: np.ndarray, high: np.ndarray) -> specs.BoundedArray:
        n = robot_count
        return specs.BoundedArray(
            (n, 3),
            np.float64,
            minimum=np.broadcast_to(low, (n, 3)),
            maximum=np.broadcast_to(high, (n, 3)),
            name="force_torque",
        )

    @staticmethod
    def checked_action(action: np.ndarray, robot_count: int) -> np.ndarray:
        n = robot_count
        if action.shape != (n, 3) or not np.all(np.isfinite(action)):
            raise ValueError(
                f"action must be ({n}, 3) finite numbers, a row [fx, fy, torque] per robot, "
                f"got shape {action.shape}"
            )
        return action

    @staticmethod
    def action_rows(action: np.ndarray) -> np.ndarray:
        return action

    @staticmethod
    def agent_rows(team: Team) -> np.ndarray:
        """Every robot's motors: its agent's command, no velocity servo."""
        return np.arange(len(team.roles))

    @staticmethod
    def observations(
        measured: Measurements, lead: np.ndarray, t: np.ndarray, reference: np.ndarray
    ) -> dict[str, np.ndarray]:
        return {
            "force": world_force(measured.force_site, measured.yaw),
            "torque": measured.torque[..., None].copy(),
            "contact_velocity": measured.contact_velocity.copy(),
            "angular_velocity": measured.angular_velocity[..., None].copy(),
            "position": measured.position.copy(),
            "heading": measured.yaw[..., None].copy(),
            "attachment_velocity": measured.attachment_velocity.copy(),
            "attachment_omega": measured.attachment_omega[..., None].copy(),
            "leader_reference_position": reference[:, :2].copy(),
            "leader_reference_velocity": reference[:, 2:].copy(),
            "time": t[:, None].copy(),
        }
