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
  leader's logged command is the agent's action); a new episode overwrites the file.

Not offered: a human leader (`leader.kind = "human"`, which the agent replaces) and the radio
baseline (`followers.law = "comm"`, which relays the scripted leader's force).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import dm_env
import numpy as np
from dm_env import specs

from coop_manip.agents.sensing import Measurements, world_force
from coop_manip.config.scenario import Scenario, load_scenario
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


class LeaderEnv(dm_env.Environment):
    """The agent leads the team (see the module). `scenario` is a Scenario, or a built-in
    name or TOML path given with `overrides` (KEY=VALUE, as `--set`)."""

    def __init__(
        self,
        scenario: Scenario | str = "cb-ants",
        overrides: Sequence[str] = (),
        *,
        action_repeat: int | None = None,
        log: str | Path | None = None,
    ) -> None:
        if isinstance(scenario, str):
            scenario = load_scenario(scenario, list(overrides))
        elif overrides:
            raise ValueError("overrides go with a scenario name or path, not a Scenario")
        if scenario.leader.kind == "human":
            raise ValueError("leader.kind = 'human': the agent is the leader; use a robot leader")
        if scenario.followers.law == "comm":
            raise ValueError(
                "followers.law = 'comm' relays the scripted leader's force: use a local law"
            )
        timestep = scenario.sim.timestep
        if action_repeat is None:
            action_repeat = max(1, round(AGENT_PERIOD / timestep))
        if not (isinstance(action_repeat, int) and action_repeat >= 1):
            raise ValueError(f"action_repeat must be a whole number >= 1, got {action_repeat!r}")
        self.scenario = scenario
        self.action_repeat = action_repeat
        self.log_path = Path(log) if log is not None else None
        self.episode = Episode(scenario)
        n = self.episode.scene.robot_count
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
        """Hold `action` on the leader's motors for `action_repeat` physics steps."""
        if self._last is None or self._last.last():
            return self.reset()
        action = np.asarray(action, dtype=float)
        if action.shape != (3,) or not np.all(np.isfinite(action)):
            raise ValueError(f"action must be 3 finite numbers [fx, fy, torque], got {action!r}")
        action = np.clip(action, self._low, self._high)
        episode, team, command = self.episode, self.episode.team, self._command
        measured = self._measured  # read at this time by the last step (or the reset)
        try:
            with episode.capturing_warnings():
                for _ in range(self.action_repeat):
                    np.copyto(command, episode.control(measured))
                    lead = team.leader_index
                    command[lead, :3] = action
                    command[lead, 3:] = 0.0  # the agent's command, not a velocity servo's
                    team.force[lead] = action[:2]  # what the log records as its command
                    team.torque[lead] = action[2]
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
        # minus the centre's distance to the reference (the observation's, at this time)
        offset = episode.state.object().position - observation["reference_position"]
        reward = -math.hypot(offset[0], offset[1])
        if episode.done:
            self._record()
            self._close_log("completed")
            self._last = dm_env.truncation(reward, observation)
        else:
            self._last = dm_env.transition(reward, observation)
        return self._last

    def observation_spec(self) -> dict[str, specs.Array]:
        return {
            name: specs.Array((width,), np.float64, name=name)
            for name, width in _OBSERVATIONS.items()
        }

    def action_spec(self) -> specs.BoundedArray:
        return specs.BoundedArray(
            (3,), np.float64, minimum=self._low, maximum=self._high, name="force_torque"
        )

    def reward_spec(self) -> specs.Array:
        return specs.Array((), np.float64, name="reward")

    def discount_spec(self) -> specs.BoundedArray:
        return specs.BoundedArray((), np.float64, minimum=0.0, maximum=1.0, name="discount")

    def close(self) -> None:
        """Finish the log of an episode still running (its status says so)."""
        self._close_log("interrupted")

    # helpers -------------------------------------------------------------------------------

    def _observe(self, measured: Measurements) -> dict[str, np.ndarray]:
        lead = self.episode.team.leader_index
        t = float(self.episode.data.time)
        px, py, vx, vy = self.episode.team.trajectory.reference_xy(t)
        force = world_force(measured.force_site[lead], measured.yaw[lead])
        return {
            "force": np.array(force, dtype=float),
            "torque": np.array([measured.torque[lead]]),
            "contact_velocity": np.array(measured.contact_velocity[lead], dtype=float),
            "angular_velocity": np.array([measured.angular_velocity[lead]]),
            "position": np.array(measured.position[lead], dtype=float),
            "heading": np.array([measured.yaw[lead]]),
            "reference_position": np.array([px, py]),
            "reference_velocity": np.array([vx, vy]),
            "time": np.array([t]),
        }

    def _last_reward(self) -> float:
        reward = self._last.reward if self._last is not None else None
        return float(reward) if reward is not None else 0.0

    def _record(self) -> None:
        if self._log is not None:
            self._log.add(float(self.episode.data.time))

    def _close_log(self, status: str, summary: dict[str, str] | None = None) -> None:
        if self._log is not None:
            log, self._log = self._log, None
            log.finish(status, summary)
