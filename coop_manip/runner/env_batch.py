"""S agent environments stepped together on one batch: `LeaderEnvBatch` (LeaderEnv's task)
and `TeamEnvBatch` (TeamEnv's), batch-first.

    envs = LeaderEnvBatch("cb-ants", ["robots.count=4"], count=64)
    timesteps = envs.reset()                              # 64 dm_env.TimeSteps, FIRST
    while True:
        timesteps = envs.step(policy(timesteps))          # actions (64, 3): one call
    envs.envs[k]                                          # environment k, a dm_env.Environment

Each environment is its single environment's episode, bit for bit: the same observations,
rewards, discounts and step types as a `LeaderEnv` (`TeamEnv`) of its scenario given the
same actions, and the same log. A physics step of the batch is one compiled call for every
environment whose step is the laws' alone (`batch._batch_tick`: the followers' laws; the
leader's law runs and its command is replaced, as in LeaderEnv), one compiled call writing
the agents' actions over their robots' motors (`_overwritten`), and one `Batch.step`. An
environment's Python runs where it has work, as in `batch.EpisodeBatch.run`: its first
update, an event, a runaway check near its limit, a blow-up, its sensor noise, and at each
agent step's end its sensors, observation and reward.

- `step(actions)`: actions (S, ...) of the single environment's action shape, one row each.
  An environment whose last step was LAST (or that has not begun) starts anew and its
  action is ignored (dm_env's rule, per environment): the next-step autoreset. Every
  stepped environment's action is checked before any is taken (ValueError naming it).
- `reset(ids=None)`: the environments `ids` (None: all) anew; returns their timesteps.
- `envs[k]`: environment k alone, a `dm_env.Environment` (`reset` and `step` move k only),
  with its `episode`, `scenario` and specs as a LeaderEnv's.
- `count=S` copies of one scenario (built once), or a list of Scenarios of one model
  structure (masses, paths, laws and seeds may differ; `batch.structure_key`).
- `logs`: one MCAP path (or None) per environment, each episode written as its single
  environment writes it (a new episode overwrites its file).

Static friction (object.mu_s > mu_k) and obstacles cannot be batched (`batch.unbatchable`):
where a scenario has them, the environments are single environments on their own loops,
stepped one after another through the same calls (`unbatched` says why).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import ClassVar

import dm_env
import mujoco
import mujoco.batch
import numpy as np
from dm_env import specs

from coop_manip.agents.jit import compiled as _compiled
from coop_manip.agents.sensing import Measurements, measurements_from
from coop_manip.agents.trajectory import path_reference
from coop_manip.config.scenario import DEFAULT_SCENARIO, Scenario
from coop_manip.runner.batch import STEPPED_TOGETHER, EpisodeBatch, _Rows, unbatchable
from coop_manip.runner.env import (
    LeaderEnv,
    TeamEnv,
    _AgentEnv,
    agent_steps,
    env_scenario,
    last_reward,
    motor_bounds,
    rewards,
)
from coop_manip.runner.episode import Diverged, Episode
from coop_manip.world.physics import actuate
from coop_manip.world.scene import Scenes


class _AgentEnvBatch:
    """S environments of one task (`single`: LeaderEnv or TeamEnv) on one `EpisodeBatch`
    (see the module)."""

    single: ClassVar[type[_AgentEnv]]

    def __init__(
        self,
        scenario: Scenario | str | os.PathLike[str] | Sequence[Scenario] = DEFAULT_SCENARIO,
        overrides: Sequence[str] = (),
        *,
        count: int | None = None,
        action_repeat: int | None = None,
        logs: Sequence[str | Path | None] | None = None,
        agent: str = "",
        nthread: int = 1,
    ) -> None:
        scenarios = _scenarios(scenario, overrides, count)
        for each in scenarios:
            self.single.checked_scenario(each)
        repeats = {agent_steps(action_repeat, each.sim.timestep) for each in scenarios}
        if len(repeats) > 1:
            raise ValueError(
                "the scenarios' sim.timestep differ: give action_repeat (physics steps an "
                "action is held)"
            )
        s = len(scenarios)
        if logs is None:
            logs = [None] * s
        elif isinstance(logs, str | os.PathLike) or len(logs) != s:
            raise ValueError(f"logs must be {s} paths (or None), one per environment")
        named = [os.path.abspath(log) for log in logs if log is not None]
        if len(set(named)) != len(named):
            raise ValueError("logs name a file twice: each environment needs its own")
        self.scenarios = scenarios
        self.action_repeat = repeats.pop()
        self.log_paths = [Path(log) if log is not None else None for log in logs]
        self.agent = str(agent)
        shared = Scenes()
        scenes = [shared.build(scenario) for scenario in scenarios]
        self.unbatched = next(
            filter(None, (unbatchable(sc, sn) for sc, sn in zip(scenarios, scenes, strict=True))),
            None,
        )  # why the environments step one after another, or None
        self.alone: list[_AgentEnv] | None = None
        if self.unbatched is not None:  # each its single environment, on its own loop
            self.engine = None
            self.alone = [
                self.single(sc, action_repeat=self.action_repeat, log=path, agent=self.agent)
                for sc, path in zip(scenarios, self.log_paths, strict=True)
            ]
            self.episodes: list[Episode] = [env.episode for env in self.alone]
        else:
            self.engine = EpisodeBatch(scenarios, scenes, nthread=nthread)
            self.episodes = self.engine.episodes
        self.robot_count = n = self.episodes[0].scene.robot_count
        self._low, self._high = (
            np.stack(b) for b in zip(*map(motor_bounds, scenarios), strict=True)
        )
        self._shape = self.single.action_specs(n, self._low[0], self._high[0]).shape
        self._rows = (
            _Rows(self.engine, [None] * s, agents=not self.single.laws_run)
            if self.engine is not None
            else None
        )
        self._steps = np.array([episode.steps for episode in self.episodes], dtype=np.int64)
        self._agents = np.zeros((s, n), dtype=bool)  # the robots each one's agents command
        self._actions = np.zeros((s, n, 3))  # their actions, on those rows
        self._logs: list[object | None] = [None] * s
        self._last: list[dm_env.TimeStep | None] = [None] * s  # None: not begun
        self.envs = tuple(BatchedEnv(self, k) for k in range(s))

    def __len__(self) -> int:
        return len(self.episodes)

    # the batch's calls ----------------------------------------------------------------------

    def observation_spec(self) -> dict[str, specs.Array]:
        """Every environment's observation spec (one structure: the same for all)."""
        return self.single.observation_specs(self.robot_count)

    def action_spec(self) -> specs.BoundedArray:
        """Every environment's action spec; ValueError where their limits differ
        (`envs[k].action_spec()`)."""
        if not (self._low == self._low[0]).all():
            raise ValueError("the environments' motor limits differ: see envs[k].action_spec()")
        return self.single.action_specs(self.robot_count, self._low[0], self._high[0])

    def reset(self, ids: Sequence[int] | None = None) -> list[dm_env.TimeStep]:
        """The environments `ids` (None: all) anew, from their scenarios' initial state;
        returns their FIRST timesteps, in the order of `ids`."""
        if ids is None:
            ids = list(range(len(self)))
        elif isinstance(ids, int | np.integer | str | bytes) or not hasattr(ids, "__iter__"):
            raise ValueError(f"ids must be a list of environments' indices, got {ids!r}")
        else:  # each named once, in the order given
            ids = list(dict.fromkeys(self._checked_id(k) for k in ids))
        if not ids:
            return []
        if self.alone is not None:
            for k in ids:
                self._last[k] = self.alone[k].reset()
            return [self._last[k] for k in ids]
        for k in ids:
            self._close_log(k, "completed")
        self.engine.reset(ids)
        rows = self._rows
        for k in ids:
            episode, path = self.episodes[k], self.log_paths[k]
            if path is not None:
                from coop_manip.runner.simulation import RunLog

                self._logs[k] = RunLog(path, episode)
            rows.adopt(k, self._logs[k])
            rows.before_tick(k)
            measured = episode.sense()
            rows.after_tick(k)
            self._aim(k)
            self._last[k] = dm_env.restart(self.single.observation(episode, measured))
        return [self._last[k] for k in ids]

    def step(self, actions: np.ndarray) -> list[dm_env.TimeStep]:
        """One agent step of every environment: actions (S, ...) one each (see the module);
        an environment that has ended, or not begun, starts anew (its action ignored)."""
        actions = np.asarray(actions, dtype=float)
        if actions.ndim < 1 or actions.shape[0] != len(self):
            raise ValueError(f"actions must have one row per environment ({len(self)}), got "
                             f"shape {actions.shape}")  # fmt: skip
        anew = [k for k, last in enumerate(self._last) if last is None or last.last()]
        going = [k for k, last in enumerate(self._last) if not (last is None or last.last())]
        self._take(going, actions[going])
        self.reset(anew)
        return list(self._last)

    def close(self) -> None:
        """Finish the logs of episodes still running (their status says so)."""
        for k in range(len(self)):
            self._close_log(k, "interrupted")
            if self.alone is not None:
                self.alone[k].close()

    # one or more environments' steps --------------------------------------------------------

    def _take(self, ids: list[int], actions: np.ndarray) -> None:
        """One agent step of the environments `ids` (each begun and not ended), their
        `actions` (one each, in the order of `ids`) checked first: `action_repeat` physics
        steps of them together."""
        if not ids:
            return
        n, single = self.robot_count, self.single
        if actions.shape != (len(ids), *self._shape) or not np.all(np.isfinite(actions)):
            for k, action in zip(ids, actions, strict=True):
                try:
                    single.checked_action(action, n)
                except ValueError as error:
                    raise ValueError(f"environment {k}: {error}") from None
        if self.alone is not None:
            for k, action in zip(ids, actions, strict=True):
                self._last[k] = self.alone[k].step(action)
            return
        # one row per robot commanded (LeaderEnv: one, on every row; `_agents` picks)
        given = actions.reshape(len(ids), -1, 3)
        self._actions[ids] = np.clip(given, self._low[ids, None], self._high[ids, None])
        for i in range(0, len(ids), STEPPED_TOGETHER):  # the parts one after another
            self._advance(ids[i : i + STEPPED_TOGETHER])

    def _advance(self, ids: list[int]) -> None:
        """`action_repeat` physics steps of the environments `ids` together, their actions
        placed, and their timesteps at the end (`_take`)."""
        episodes, rows, engine = self.episodes, self._rows, self.engine
        active = np.zeros(len(self), dtype=bool)
        active[ids] = True
        failures: dict[int, Diverged] = {}
        logged = [k for k in ids if self._logs[k] is not None]
        laws_run = self.single.laws_run
        messages: list[str] = []  # MuJoCo's warnings of a step, for the causes (`warned`)
        previous = mujoco.get_mju_user_warning()
        mujoco.set_mju_user_warning(messages.append)  # MuJoCo's warnings: for the causes
        try:
            # an episode at its end takes no more steps: the steps at which some one ends
            left = self._steps - rows.taken
            ends = {int(left[k]) for k in ids if left[k] < self.action_repeat}
            stale = True  # `stepping` (the active ones) to find again
            for r in range(self.action_repeat):
                if r in ends:
                    active &= rows.taken < self._steps
                    stale = True
                slow, _ = rows.tick(active)
                for k in slow.tolist():
                    episode = episodes[k]
                    rows.before_tick(k)
                    try:
                        measured = episode.sense()
                        if laws_run:
                            actuate(episode.scene, episode.data, episode.control(measured))
                    except Diverged as error:
                        failures[k] = error
                        active[k] = False
                        stale = True
                        continue
                    rows.after_tick(k)
                    self._aim(k)  # an event may have handed the lead over
                if stale:
                    stepping = np.flatnonzero(active)
                    whole = len(stepping) == len(active)  # Batch.step of all: ids None
                    stale = False
                    if not len(stepping):
                        break
                _overwritten(stepping, self._agents, self._actions, rows.ctrl, rows.mades)
                for k in logged:
                    if active[k]:
                        episodes[k].step = int(rows.taken[k])
                        self._logs[k].add(float(rows.times[k]))
                try:
                    engine.batch.step(ids=None if whole else stepping)
                except mujoco.batch.SimulationError as error:
                    for k in sorted(set(np.asarray(error.ids).tolist()) & set(stepping.tolist())):
                        cause = engine.refusal(k, messages)
                        failures[k] = Diverged(int(rows.taken[k]) * episodes[k].timestep, cause)
                        active[k] = False
                        stale = True
                rows.warned(messages, stepping)
                if whole:
                    rows.taken += 1
                else:
                    rows.taken[stepping] += 1
            # each one's sensors at the agent step's end, as LeaderEnv's: the kernel's checks
            # where it can make them, the others' Episode.sense
            survivors = np.array([k for k in ids if k not in failures], dtype=np.int64)
            measured: dict[int, Measurements] = {}
            for k in rows.check(survivors).tolist():
                rows.before_tick(k)
                try:
                    measured[k] = episodes[k].sense()
                except Diverged as error:
                    failures[k] = error
                    continue
                rows.after_tick(k)
                self._aim(k)
            self._ended([k for k in survivors.tolist() if k not in failures], measured)
        finally:
            mujoco.set_mju_user_warning(previous)
        for k, error in failures.items():
            self._close_log(k, "diverged", {"diverged_at": repr(error.t), "cause": error.cause})
            last = self._last[k]
            self._last[k] = dm_env.termination(last_reward(last), last.observation)

    def _ended(self, ended: list[int], measured: dict[int, Measurements]) -> None:
        """The timesteps of the environments `ended` at the end of their agent step (a
        truncation at an episode's end): their observations and rewards at once, from the
        batch's rows (`measured`: the sensors of those that were sensed one by one)."""
        if not ended:
            return
        rows, episodes, single = self._rows, self.episodes, self.single
        ids = np.array(ended, dtype=np.int64)
        reference = np.empty((len(ids), 4))
        _references(ids, rows.times, rows.paths, rows.legs, reference)
        if rows.contiguous:  # every one's sensors from the batch's block
            lead = np.array([episodes[k].team.leader_index for k in ended])
            seen = single.observations(
                measurements_from(rows.blocks[ids]), lead, rows.times[ids], reference
            )
            observations = [{name: value[j] for name, value in seen.items()}
                            for j in range(len(ids))]  # fmt: skip
        else:
            observations = [single.observation(episodes[k], measured[k]) for k in ended]
        centres = rows.qpos[ids][:, rows.object_qpos[:2]]
        for k, observation, gain in zip(ended, observations, rewards(centres, reference),
                                        strict=True):  # fmt: skip
            episode = episodes[k]
            episode.step = int(rows.taken[k])
            if episode.done:
                if self._logs[k] is not None:
                    self._logs[k].add(float(rows.times[k]))
                self._close_log(k, "completed")
                self._last[k] = dm_env.truncation(gain, observation)
            else:
                self._last[k] = dm_env.transition(gain, observation)

    def _aim(self, k: int) -> None:
        """The robots environment k's agents command now (a hand-over moves the lead)."""
        self._agents[k] = False
        self._agents[k, self.single.agent_rows(self.episodes[k].team)] = True

    def _checked_id(self, k: int) -> int:
        if isinstance(k, bool) or not isinstance(k, int | np.integer) or not 0 <= k < len(self):
            raise ValueError(f"an environment's index is 0 .. {len(self) - 1}, got {k!r}")
        return int(k)

    def _close_log(self, k: int, status: str, summary: dict[str, str] | None = None) -> None:
        log = self._logs[k]
        if log is not None:
            self._logs[k] = None
            self._rows.sinks[k] = None
            led = {"agent_env": self.single.__name__, "agent": self.agent}
            log.finish(status, {**led, **(summary or {})})


class LeaderEnvBatch(_AgentEnvBatch):
    """S LeaderEnv environments on one batch (see the module): actions (S, 3)."""

    single = LeaderEnv


class TeamEnvBatch(_AgentEnvBatch):
    """S TeamEnv environments on one batch (see the module): actions (S, N, 3)."""

    single = TeamEnv


class BatchedEnv(dm_env.Environment):
    """Environment k of a batch, alone: a `dm_env.Environment` whose `reset` and `step` move
    k only (the others wait), with its single environment's specs."""

    def __init__(self, batch: _AgentEnvBatch, k: int) -> None:
        self.batch, self.k = batch, k

    @property
    def episode(self) -> Episode:
        return self.batch.episodes[self.k]

    @property
    def scenario(self) -> Scenario:
        return self.batch.scenarios[self.k]

    def reset(self) -> dm_env.TimeStep:
        return self.batch.reset([self.k])[0]

    def step(self, action: np.ndarray) -> dm_env.TimeStep:
        batch, k = self.batch, self.k
        last = batch._last[k]
        if last is None or last.last():
            return self.reset()
        batch._take([k], np.asarray(action, dtype=float)[None])
        return batch._last[k]

    def observation_spec(self) -> dict[str, specs.Array]:
        return self.batch.observation_spec()

    def close(self) -> None:
        """Finish this environment's log, if its episode is still running."""
        batch, k = self.batch, self.k
        batch._close_log(k, "interrupted")
        if batch.alone is not None:
            batch.alone[k].close()

    def action_spec(self) -> specs.BoundedArray:
        batch, k = self.batch, self.k
        return batch.single.action_specs(batch.robot_count, batch._low[k], batch._high[k])

    def reward_spec(self) -> specs.Array:
        return specs.Array((), np.float64, name="reward")

    def discount_spec(self) -> specs.BoundedArray:
        return specs.BoundedArray((), np.float64, minimum=0.0, maximum=1.0, name="discount")


def _scenarios(
    scenario: Scenario | str | os.PathLike[str] | Sequence[Scenario],
    overrides: Sequence[str],
    count: int | None,
) -> list[Scenario]:
    """The batch's scenarios: `count` copies of one (a Scenario, or a name or path with its
    overrides), or a list of Scenarios (`count` None or their number)."""
    if count is not None and (
        isinstance(count, bool) or not isinstance(count, int | np.integer) or count < 1
    ):
        raise ValueError(f"count must be a whole number >= 1, got {count!r}")
    count = None if count is None else int(count)
    if isinstance(scenario, Scenario | str | os.PathLike):
        return [env_scenario(scenario, overrides)] * (1 if count is None else count)
    scenarios = list(scenario)
    if not scenarios or not all(isinstance(each, Scenario) for each in scenarios):
        raise ValueError("give a scenario (a Scenario, a name or a path) or a list of Scenarios")
    if overrides:
        raise ValueError("overrides go with a scenario name or path, not Scenarios")
    if count is not None and count != len(scenarios):
        raise ValueError(f"count {count} for {len(scenarios)} scenarios")
    return scenarios


@_compiled
def _references(ids, times, paths, legs, out):  # pragma: no cover (compiled)
    """The path's reference (x, y, vx, vy) for the object's centre of each simulation of
    `ids` at its time (`trajectory.path_reference`, as `Trajectory.reference_xy`), in `out`'s
    rows in the order of `ids`."""
    for j in range(ids.shape[0]):
        k = ids[j]
        x, y, vx, vy = path_reference(paths[k], legs[k], times[k])
        out[j, 0], out[j, 1], out[j, 2], out[j, 3] = x, y, vx, vy


@_compiled
def _overwritten(ids, agents, actions, ctrl, mades):  # pragma: no cover (compiled)
    """The agents' actions on their robots' motors (`env.overwrite`, for the simulations
    `ids` at once): robot j of simulation k where agents[k, j], its force x, y and torque
    actions[k, j] in ctrl[k, 6 j : 6 j + 3], its velocity servos (the next 3) off, and the
    same as the team's force and torque (mades[k, j, 6:9], what the log records)."""
    for k in ids:
        row, made = ctrl[k], mades[k]
        for j in range(agents.shape[1]):
            if agents[k, j]:
                for c in range(3):
                    row[6 * j + c] = actions[k, j, c]
                    row[6 * j + 3 + c] = 0.0
                    made[j, 6 + c] = actions[k, j, c]
