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
from pathlib import Path

import dm_env
import numpy as np
from dm_env import specs

from coop_manip.agents.sensing import Measurements, world_force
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


class _AgentEnv(dm_env.Environment):
    """What LeaderEnv and TeamEnv share: the scenario, the episode and its log, the step loop
    (the agents' action held for `action_repeat` physics steps), the reward, the discount
    and the episode's end. A subclass says what its agents see (`_observe`), what they
    command (`action_spec`) and how that reaches the motors (`_apply`)."""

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
        if scenario.leader.kind == "human":
            raise ValueError("leader.kind = 'human': the agent is the leader; use a robot leader")
        self._refuse(scenario)
        timestep = scenario.sim.timestep
        if action_repeat is None:
            action_repeat = max(1, round(AGENT_PERIOD / timestep))
        if isinstance(action_repeat, bool) or not isinstance(action_repeat, int | np.integer):
            raise ValueError(f"action_repeat must be a whole number >= 1, got {action_repeat!r}")
        action_repeat = int(action_repeat)  # numpy's integers too (np.int64(2))
        if action_repeat < 1:
            raise ValueError(f"action_repeat must be a whole number >= 1, got {action_repeat!r}")
        self.scenario = scenario
        self.action_repeat = action_repeat
        self.log_path = Path(log) if log is not None else None
        self.agent = str(agent)  # the log's summary names it (and this environment)
        self.episode = Episode(scenario)
        self.robot_count = n = self.episode.scene.robot_count
        self._command = np.zeros((n, 6))
        force, torque = scenario.robots.max_force, scenario.robots.max_torque
        self._low = np.array([-force, -force, -torque])
        self._high = -self._low
        self._log = None
        self._last: dm_env.TimeStep | None = None  # None: step() starts the first episode
        self._measured: Measurements | None = None  # the sensors at the episode's time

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
        action = np.clip(self._checked(np.asarray(action, dtype=float)), self._low, self._high)
        episode, command = self.episode, self._command
        measured = self._measured  # read at this time by the last step (or the reset)
        try:
            with episode.capturing_warnings():
                for _ in range(self.action_repeat):
                    self._apply(command, action, measured)
                    self._record()
                    episode.advance(command)
                    measured = episode.sense()
                    if episode.done:
                        break
        except Diverged as error:
            self._close_log("diverged", {"diverged_at": repr(error.t), "cause": error.cause})
            self._last = dm_env.termination(self._last_reward(), self._last.observation)
            return self._last
        self._measured = measured
        observation = self._observe(measured)
        # minus the centre's distance to the reference (at this time)
        t = float(episode.data.time)
        reference = np.array(episode.team.trajectory.reference_xy(t)[:2])
        offset = episode.state.object().position - reference
        reward = -math.hypot(offset[0], offset[1])
        if episode.done:
            self._record()
            self._close_log("completed")
            self._last = dm_env.truncation(reward, observation)
        else:
            self._last = dm_env.transition(reward, observation)
        return self._last

    def reward_spec(self) -> specs.Array:
        return specs.Array((), np.float64, name="reward")

    def discount_spec(self) -> specs.BoundedArray:
        return specs.BoundedArray((), np.float64, minimum=0.0, maximum=1.0, name="discount")

    def close(self) -> None:
        """Finish the log of an episode still running (its status says so)."""
        self._close_log("interrupted")

    # what a subclass says ------------------------------------------------------------------

    def _refuse(self, scenario: Scenario) -> None:
        """Raise ValueError for a scenario the agents cannot drive (none by default)."""

    def _checked(self, action: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def _apply(self, command: np.ndarray, action: np.ndarray, measured: Measurements) -> None:
        """Fill `command` (N, 6), this physics step's motor commands, from `action`."""
        raise NotImplementedError

    def _observe(self, measured: Measurements) -> dict[str, np.ndarray]:
        raise NotImplementedError

    # helpers -------------------------------------------------------------------------------

    def _reference(self) -> tuple[float, np.ndarray, np.ndarray]:
        """The time and the path's reference for the object's centre (position, velocity)."""
        t = float(self.episode.data.time)
        px, py, vx, vy = self.episode.team.trajectory.reference_xy(t)
        return t, np.array([px, py]), np.array([vx, vy])

    def _last_reward(self) -> float:
        reward = self._last.reward if self._last is not None else None
        return float(reward) if reward is not None else 0.0

    def _record(self) -> None:
        if self._log is not None:
            self._log.add(float(self.episode.data.time))

    def _close_log(self, status: str, summary: dict[str, str] | None = None) -> None:
        if self._log is not None:
            log, self._log = self._log, None
            led = {"agent_env": type(self).__name__, "agent": self.agent}
            log.finish(status, {**led, **(summary or {})})


class LeaderEnv(_AgentEnv):
    """The agent leads the team (see the module). `scenario` is a Scenario, or a built-in
    name or TOML path given with `overrides` (KEY=VALUE, as `--set`)."""

    def _refuse(self, scenario: Scenario) -> None:
        if LAWS[scenario.followers.law].radio:
            raise ValueError(
                f"followers.law = {scenario.followers.law!r} relays the scripted leader's force: "
                "use a local law"
            )

    def observation_spec(self) -> dict[str, specs.Array]:
        return {
            name: specs.Array((width,), np.float64, name=name)
            for name, width in _OBSERVATIONS.items()
        }

    def action_spec(self) -> specs.BoundedArray:
        return specs.BoundedArray(
            (3,), np.float64, minimum=self._low, maximum=self._high, name="force_torque"
        )

    def _checked(self, action: np.ndarray) -> np.ndarray:
        if action.shape != (3,) or not np.all(np.isfinite(action)):
            raise ValueError(f"action must be 3 finite numbers [fx, fy, torque], got {action!r}")
        return action

    def _apply(self, command: np.ndarray, action: np.ndarray, measured: Measurements) -> None:
        """The leader's row: the agent's command, not a velocity servo's; the followers' rows
        keep their laws' commands."""
        np.copyto(command, self.episode.control(measured))
        team = self.episode.team
        lead = team.leader_index
        command[lead, :3] = action
        command[lead, 3:] = 0.0
        team.force[lead] = action[:2]  # what the log records as its command
        team.torque[lead] = action[2]

    def _observe(self, measured: Measurements) -> dict[str, np.ndarray]:
        lead = self.episode.team.leader_index
        t, position, velocity = self._reference()
        force = world_force(measured.force_site[lead], measured.yaw[lead])
        return {
            "force": np.array(force, dtype=float),
            "torque": np.array([measured.torque[lead]]),
            "contact_velocity": np.array(measured.contact_velocity[lead], dtype=float),
            "angular_velocity": np.array([measured.angular_velocity[lead]]),
            "position": np.array(measured.position[lead], dtype=float),
            "heading": np.array([measured.yaw[lead]]),
            "reference_position": position,
            "reference_velocity": velocity,
            "time": np.array([t]),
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

    def observation_spec(self) -> dict[str, specs.Array]:
        n = self.robot_count
        robots = {
            name: specs.Array((n, width), np.float64, name=name)
            for name, width in _ROBOT_OBSERVATIONS.items()
        }
        return robots | {
            "leader_reference_position": specs.Array((2,), np.float64, name="reference"),
            "leader_reference_velocity": specs.Array((2,), np.float64, name="reference_v"),
            "time": specs.Array((1,), np.float64, name="time"),
        }

    def action_spec(self) -> specs.BoundedArray:
        n = self.robot_count
        return specs.BoundedArray(
            (n, 3),
            np.float64,
            minimum=np.broadcast_to(self._low, (n, 3)),
            maximum=np.broadcast_to(self._high, (n, 3)),
            name="force_torque",
        )

    def _checked(self, action: np.ndarray) -> np.ndarray:
        n = self.robot_count
        if action.shape != (n, 3) or not np.all(np.isfinite(action)):
            raise ValueError(
                f"action must be ({n}, 3) finite numbers, a row [fx, fy, torque] per robot, "
                f"got shape {action.shape}"
            )
        return action

    def _apply(self, command: np.ndarray, action: np.ndarray, measured: Measurements) -> None:
        """Every robot's motors: its agent's command, no velocity servo."""
        team = self.episode.team
        command[:, :3] = action
        command[:, 3:] = 0.0
        team.force[:] = action[:, :2]  # what the log records as the commands
        team.torque[:] = action[:, 2]

    def _observe(self, measured: Measurements) -> dict[str, np.ndarray]:
        t, position, velocity = self._reference()
        column = lambda a: np.array(a, dtype=float).reshape(-1, 1)  # noqa: E731
        return {
            "force": np.array(measured.force, dtype=float),
            "torque": column(measured.torque),
            "contact_velocity": np.array(measured.contact_velocity, dtype=float),
            "angular_velocity": column(measured.angular_velocity),
            "position": np.array(measured.position, dtype=float),
            "heading": column(measured.yaw),
            "attachment_velocity": np.array(measured.attachment_velocity, dtype=float),
            "attachment_omega": column(measured.attachment_omega),
            "leader_reference_position": position,
            "leader_reference_velocity": velocity,
            "time": np.array([t]),
        }
