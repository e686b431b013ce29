"""Batch-first: S simulations of one model structure stepped together on `mujoco.batch`,
Python once per batch step.

    batch = EpisodeBatch(scenarios)          # S >= 1 Episodes on one mujoco.batch.Batch
    failures = batch.run(sinks)              # each to its end, one sink each

Each simulation is an `episode.Episode` on its rows of the batch, taking the same steps on the
same values, so a run gives the same bits in a batch of any size as on its Episode's own loop
(`Episode.run`, its own MjData: mujoco.batch is bit-identical to mj_step). `simulate` runs a
batch of one.

A step of the batch is one compiled call for every simulation whose step is the laws' alone
(`_batch_tick`: its path's references, its leader's law and every robot's,
`compiled.team_step`, its motor commands written to the batch's controls) and one
`Batch.step`. The Python of a simulation runs only on the steps where it has work: its first
update (which takes the headings), an event's time, a runaway check near its limit, a
blow-up, its last step, and its log's ticks; and at every step for what the kernels do not
hold (a person leading, the radio baseline and the oracle, a sensor pipeline with noise or
latency, a sink that is not a log). Those steps are `Episode.tick`'s own, as alone.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import mujoco
import mujoco.batch
import numpy as np

from coop_manip.agents import compiled
from coop_manip.agents.jit import compiled as _compiled
from coop_manip.agents.sensing import SENSOR_WIDTH
from coop_manip.agents.trajectory import (
    LEG_WIDTH,
    PATH_WIDTH,
    leader_references,
    path_reference,
)
from coop_manip.config.scenario import Scenario
from coop_manip.runner.episode import (
    BatchRows,
    Diverged,
    Episode,
    Interrupted,
    StepSink,
    StopRequest,
    ending,
)
from coop_manip.world.physics import Stiction, actuate
from coop_manip.world.scene import Scene, Scenes, obstacle_geoms


def unbatchable(scenario: Scenario, scene: Scene) -> str | None:
    """Why `scenario` cannot be one simulation of an `EpisodeBatch` (it then runs alone on
    its own MjData: the same loop), or None. The batch's rows hold the state, the controls,
    the sensors and the bodies' poses, not the contacts or a model of each simulation's own
    to change while it runs."""
    if Stiction.of(scenario, scene) is not None:
        return "static friction (object.mu_s > mu_k) switches the model's joint damping"
    if len(obstacle_geoms(scene.model)):
        return "obstacle contacts are counted from MjData.contact"
    return None


class EpisodeBatch:
    """S >= 1 Episodes of scenes of one model structure (`structure_key`), stepped together
    on one `mujoco.batch.Batch`, each on its own model where their parameters differ:

        batch = EpisodeBatch(scenarios)
        failures = batch.run(sinks)             # each to its end (module docstring)

    Raises ValueError when a scenario cannot be batched (`unbatchable`) or the structures
    differ."""

    def __init__(
        self,
        scenarios: Sequence[Scenario],
        scenes: Sequence[Scene | None] | None = None,
        *,
        nthread: int = 1,
    ) -> None:
        if not scenarios:
            raise ValueError("an EpisodeBatch needs at least one scenario")
        given = list(scenes) if scenes is not None else [None] * len(scenarios)
        shared = Scenes()
        built = [
            scene or shared.build(scenario)
            for scenario, scene in zip(scenarios, given, strict=True)
        ]
        for scenario, scene in zip(scenarios, built, strict=True):
            reason = unbatchable(scenario, scene)
            if reason is not None:
                raise ValueError(f"this scenario cannot be batched: {reason}")
        key = structure_key(built[0])
        if any(structure_key(scene) != key for scene in built[1:]):
            raise ValueError("the scenes of an EpisodeBatch must share one model structure")
        self.scenes = built
        first = built[0]
        self.batch = mujoco.batch.Batch(first.model, len(built), nthread=nthread)
        if not all(scene.same_model(first) for scene in built[1:]):
            self.batch.set_models([scene.model for scene in built])
        # outputs are refreshed in place by the calls after they are bound: bind them first
        names = ("sensordata", "xpos", "qpos", "qvel", "time", "ctrl", "eq_active")
        self._bound = {name: self.batch.bind(name) for name in names}
        if not np.shares_memory(self._bound["ctrl"], self.batch.state):
            raise AssertionError("the batch's ctrl must be a view of its state rows")
        self._reset_physics()
        self.episodes = [
            Episode(scenario, scene, rows=BatchRows(self._bound, k))
            for k, (scenario, scene) in enumerate(zip(scenarios, built, strict=True))
        ]

    def _reset_physics(self, ids: Sequence[int] | None = None) -> None:
        """The simulations `ids` (None: every one) at their scenes' initial state
        (`Scene.reset`, batched)."""
        ids = range(len(self.scenes)) if ids is None else sorted(set(ids))  # as Batch asks
        if not len(ids):
            return
        self.batch.reset(ids=list(ids), stage=mujoco.mjtStage.mjSTAGE_NONE)
        qpos = self._bound["qpos"]
        for k in ids:
            qpos[k] = self.scenes[k].initial_qpos
        self.batch.forward(ids=list(ids))

    def reset(self, ids: Sequence[int] | None = None) -> None:
        """The simulations `ids` (None: every one) back to their initial state, with fresh
        teams and sensors; the others are left as they are."""
        ids = range(len(self.episodes)) if ids is None else ids
        self._reset_physics(ids)
        for k in ids:
            self.episodes[k].reset()

    def run(
        self,
        sinks: Sequence[StepSink | None],
        *,
        progress: Callable[[float, float], None] | None = None,
        stop: StopRequest | None = None,
    ) -> list[Diverged | None]:
        """Every simulation to its end, each with its own sink (finished once, with its
        status), the same steps as `Episode.run`. A simulation that blows up, or that MuJoCo
        refuses mid-step (a Diverged naming MuJoCo's message), leaves the batch and the
        others go on: its entry is its Diverged, the others' None. Anything else ends them
        all (each sink says so) and is raised. `progress(t, duration)` about once per
        simulated second of the first simulation, and `stop` checked every step (raises
        Interrupted), as `Episode.run` does them. More than STEPPED_TOGETHER simulations are
        run that many at a time, each part to its end (the same bits), `progress` then
        counting through the parts (t of the whole, as if one run)."""
        episodes = self.episodes
        failures: list[Diverged | None] = [None] * len(episodes)
        ended: set[int] = set()
        rows = _Rows(self, sinks)

        def end(k: int, status: str, summary: dict[str, str] | None = None) -> None:
            episodes[k].step = int(rows.taken[k])
            if sinks[k] is not None and k not in ended:
                ended.add(k)
                sinks[k].finish(status, summary)

        messages: list[str] = []  # MuJoCo's warnings of a step, for the causes (`warned`)
        previous = mujoco.get_mju_user_warning()
        mujoco.set_mju_user_warning(messages.append)  # MuJoCo's warnings: for the causes
        count, most = len(episodes), STEPPED_TOGETHER
        parts = [np.arange(i, min(i + most, count)) for i in range(0, count, most)]
        try:
            for part, members in enumerate(parts):
                shown = None
                if progress is not None:  # the parts one after another: one progress

                    def shown(t: float, duration: float, part: int = part) -> None:
                        progress((part * duration + t) / len(parts), duration)

                self._run_part(
                    members if len(parts) > 1 else None, rows, sinks, failures, end, messages,
                    shown, stop,
                )  # fmt: skip
        except BaseException as error:
            for k in range(len(episodes)):
                if k not in ended:
                    end(k, *ending(error))
            raise
        finally:
            mujoco.set_mju_user_warning(previous)
        return failures

    def _run_part(
        self,
        members: np.ndarray | None,
        rows: _Rows,
        sinks: Sequence[StepSink | None],
        failures: list[Diverged | None],
        end: Callable[..., None],
        messages: list[str],
        progress: Callable[[float, float], None] | None,
        stop: StopRequest | None,
    ) -> None:
        """`run`'s loop for the simulations `members` (None: every one), each to its end."""
        episodes = self.episodes
        first = 0 if members is None else int(members[0])
        every = max(round(1.0 / episodes[first].timestep), 1)
        duration = episodes[first].scenario.sim.duration
        active = np.zeros(len(episodes), dtype=bool)  # the simulations still going
        active[slice(None) if members is None else members] = True
        ids: np.ndarray | None = members  # theirs, where not all (None: every one)
        step = 0  # every simulation of the part still going has taken this many steps
        while True:
            slow, logged = rows.tick(active)
            going, commands = [], []
            for k in slow.tolist():
                episode = episodes[k]
                rows.before_tick(k)
                try:
                    command = episode.tick(sinks[k])
                except Diverged as error:
                    failures[k] = error
                    end(k, *ending(error))
                    active[k] = False
                    ids = np.flatnonzero(active)
                    continue
                if episode.done:
                    end(k, "completed")
                    active[k] = False
                    ids = np.flatnonzero(active)
                    continue
                rows.after_tick(k)
                going.append(k)
                commands.append(command)
            rows.log(logged)
            if progress is not None and step % every == 0:
                progress(float(rows.times[first]), duration)
            if stop is not None and stop.signal_number:
                raise Interrupted(stop.signal_number)
            if ids is not None and not len(ids):
                break
            try:
                self.advance(going, commands, ids)
            except mujoco.batch.SimulationError as error:
                refused = set(np.asarray(error.ids).tolist()) & set(np.flatnonzero(active))
                for k in sorted(refused):
                    failures[k] = Diverged(int(rows.taken[k]) * episodes[k].timestep,
                                           self.refusal(k, messages))  # fmt: skip
                    end(k, *ending(failures[k]))
                    active[k] = False
                ids = np.flatnonzero(active)
            rows.warned(messages, ids)
            step += 1
            if ids is None:
                rows.taken += 1
            else:
                rows.taken[ids] += 1

    def refusal(self, k: int, messages: list[str]) -> str:
        """The cause of simulation k's `SimulationError`: MuJoCo's message for it, else the
        step's last warning."""
        message = self.batch.error(k).strip() or (messages[-1].strip() if messages else "")
        return f"MuJoCo: {message}" if message else "MuJoCo refused it"

    def advance(self, slow: list[int], commands: list[np.ndarray], ids: np.ndarray | None) -> None:
        """The motors of the `slow` simulations (the others' controls are written by the
        kernel), then one step of the simulations `ids` (None: every one); `Episode.stepped`
        for the slow ones (the others' count is the batch's)."""
        episodes = self.episodes
        for k, command in zip(slow, commands, strict=True):
            actuate(episodes[k].scene, episodes[k].data, command)
        refused: set[int] = set()
        try:
            self.batch.step(ids=ids)
        except mujoco.batch.SimulationError as error:
            refused = set(np.asarray(error.ids).tolist())
            raise
        finally:
            for k in slow:
                if k not in refused:
                    episodes[k].stepped()


def _same_view(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether two arrays view the same elements (the same start, shape and strides)."""
    return (
        a.__array_interface__["data"][0] == b.__array_interface__["data"][0]
        and a.shape == b.shape
        and a.strides == b.strides
        and a.dtype == b.dtype
    )


def structure_key(scene: Scene) -> tuple:
    """What must be equal for two scenes to share a batch: every size of the model (the
    layout of MjData) and the sensor, motor and joint addresses the loop reads
    (`Scene.structure`, worked out once a scene)."""
    return scene.structure


# Each simulation's scalars for `_batch_tick`, in three arrays by type (one argument each):
# floats: its reading's limit (`Episode`'s force limit, squared), its next event's time, the
# last tick's time, its control period, its physics step, the yaw its leader holds, its
# runaway limits (0: no check) and its object's initial yaw
(F_LIMIT, F_EVENT, F_PREVIOUS, F_PERIOD, F_TIMESTEP, F_YAW_REFERENCE, F_DISTANCE, F_ANGLE,
 F_INITIAL_YAW) = range(9)  # fmt: skip
# ints: its steps, the steps between runaway checks, between updates, between log ticks (0:
# no log), its law's code, its leader's row and that row if its role is `leader` (else -1)
I_STEPS, I_RUNAWAY, I_CONTROL, I_LOG, I_LAW, I_LEAD, I_LEADER_ROW = range(7)
# flags: its step may be the kernel's (`_Rows.after_tick`), the yaw hold, the wrist loop, its
# leader's command applies, its feedforward, its path's yaw, its servos' damping, and agents
# command every robot (`env_batch.TeamEnvBatch`: no law runs, the kernel writes no control)
(B_READY, B_HOLDING, B_LOOPING, B_LEADING, B_FEEDFORWARD, B_PATH_YAW, B_SERVO,
 B_AGENTS) = range(8)  # fmt: skip
# The most simulations a batch steps together: more are taken this many at a time, each part
# to its end, one after another (64 simulations' data no longer stay in the caches at N = 4:
# docs/performance.md); the runs are the same bits either way
STEPPED_TOGETHER = 32
# The batch's arrays a log tick gathers from (`_LogRecorder`'s sources, in its order)
LOG_SOURCES = ("qpos", "qvel", "xpos", "sensordata")
# A runaway check the kernel passes on is done by the tick (which words it) from this share
# of its limit on: the kernel's distance may differ from the tick's in its last bit
RUNAWAY_MARGIN = 0.999


class _Rows:
    """The batch's simulations as rows of arrays for `_batch_tick`: each team's state,
    outputs and constants (`Team.adopt`) and its leader's (`Leader.adopt`), its path, and
    what decides which simulations take a step in the kernel."""

    def __init__(
        self,
        batch: EpisodeBatch,
        sinks: Sequence[StepSink | None],
        *,
        agents: bool = False,
    ) -> None:
        episodes = batch.episodes
        s = len(episodes)
        n = len(episodes[0].team.roles)
        scene = batch.scenes[0]
        self.episodes, self.sinks, self.agents = episodes, list(sinks), agents
        bound = batch._bound
        self.times, self.ctrl, self.qpos = bound["time"], bound["ctrl"], bound["qpos"]
        start = int(scene.indices.sensors[0, 0])
        self.sensors = bound["sensordata"][:, start : start + n * SENSOR_WIDTH]  # all readings
        self.blocks = self.sensors.reshape(s, n, SENSOR_WIDTH)  # a view: each one's block
        self.contiguous = scene.indices.sensor_view(episodes[0].data) is not None
        self.object_qpos = np.asarray(scene.indices.object_qpos, dtype=np.int64)[[0, 1, 3]]
        self.states = np.zeros((s, n, compiled.STATE_WIDTH))
        self.mades = np.zeros((s, n, 9))
        self.constants = np.zeros((s, compiled.CONSTANTS_WIDTH))
        self.leader_states = np.zeros((s, compiled.LEADER_STATE_WIDTH))
        self.leader_constants = np.zeros((s, compiled.LEADER_CONSTANTS_WIDTH))
        self.leader_outs = np.zeros((s, compiled.LEADER_OUT_WIDTH))
        self.references = np.zeros((s, 8))
        self.paths = np.zeros((s, PATH_WIDTH))
        most = max(len(e.team.trajectory.legs) for e in episodes)
        self.legs = np.zeros((s, most, LEG_WIDTH))
        self.floats = np.zeros((s, 9))
        self.ints = np.zeros((s, 7), dtype=np.int64)
        self.flags = np.zeros((s, 8), dtype=bool)
        self.taken = np.zeros(s, dtype=np.int64)  # each simulation's physics steps taken
        self.slow = np.zeros(s, dtype=np.int64)  # `tick`'s outputs
        self.logged = np.zeros(s, dtype=np.int64)
        self.sink_ok = [True] * s
        self._leaders: list[object] = [None] * s
        self._recording(bound, [getattr(sink, "batch_recorder", None) for sink in self.sinks])
        for k in range(s):
            self.adopt(k, self.sinks[k])

    def _recording(self, bound: dict[str, np.ndarray], recorders: list) -> None:
        """The arrays the sinks' log recorders (`simulation._LogRecorder`) keep their ticks
        in, one row a simulation, so that `log` records the ticks of many in one compiled
        call: sized by the largest of `recorders` (None where a sink has none)."""
        s = len(recorders)
        found = [r for r in recorders if r is not None]
        first = found[0] if found else None
        capacity = max((len(r.t) for r in found), default=0)
        width = first.rows.shape[1] if first is not None else 0
        n = self.blocks.shape[1]
        self.log_rows = np.zeros((s, capacity, width))
        self.log_t = np.zeros((s, capacity))
        self.log_force = np.zeros((s, capacity, n, 2))
        self.log_torque = np.zeros((s, capacity, n))
        self.log_counts = np.zeros(s, dtype=np.int64)
        self.log_capacity = np.zeros(s, dtype=np.int64)
        self.log_flushes = np.zeros(s, dtype=bool)
        self.recorders: list = [None] * s  # those whose ticks `log` records
        self.log_held = np.zeros(s, dtype=bool)  # where `recorders` holds one
        # the batch's arrays the recorders gather from, one row a simulation (xpos flat)
        self.log_sources = tuple(bound[name].reshape(s, -1) for name in LOG_SOURCES)
        self.log_indices = first.indices if first is not None else ()
        # simulations ticked in Python since their last log tick: their sink's own `add`
        # records the next (it sees a change of roles)
        self.ticked = np.ones(s, dtype=bool)

    def _adopt_recorder(self, k: int, recorder) -> bool:
        """Simulation k's recorder on the batch's arrays, where they can hold its ticks and
        its gathers are the batch's (else its sink records its ticks itself)."""
        self.recorders[k], self.log_held[k] = None, False
        if recorder is None or len(recorder.t) > self.log_t.shape[1]:
            return False
        if recorder.rows.shape[1] != self.log_rows.shape[2] or len(recorder.indices) != len(
            self.log_indices
        ):
            return False
        for (source, _, _), index, mine, rows in zip(
            recorder.gathers, recorder.indices, self.log_indices, self.log_sources, strict=True
        ):
            if not (np.array_equal(index, mine) and _same_view(source, rows[k])):
                return False
        team = recorder.team
        made = self.mades[k]
        if not (_same_view(team.force, made[:, 6:8]) and _same_view(team.torque, made[:, 8])):
            return False
        recorder.adopt(self.log_rows[k], self.log_t[k], self.log_force[k], self.log_torque[k],
                       self.log_counts, k)  # fmt: skip
        self.log_capacity[k] = len(recorder.t)
        self.log_flushes[k] = recorder.flushes
        self.recorders[k], self.log_held[k] = recorder, True
        return True

    def log(self, logged: np.ndarray) -> None:
        """The log ticks of the simulations `logged` (`tick`'s): of those whose recorder the
        batch holds and that were not ticked in Python since their last log tick, in one
        compiled call (`_log_ticks`, the gathers `_LogRecorder.add` makes), then handed over
        where `add` would; the others' by their sinks' `add`."""
        if not len(logged):
            return
        fast = self.log_held[logged] & ~self.ticked[logged]
        for k in logged[~fast].tolist():
            self.episodes[k].step = int(self.taken[k])
            self.sinks[k].add(float(self.times[k]))
            self.ticked[k] = False
        ids = logged[fast]
        if not len(ids):
            return
        _log_ticks(ids, self.times, *self.log_sources, *self.log_indices, self.mades,
                   self.log_rows, self.log_t, self.log_force, self.log_torque,
                   self.log_counts)  # fmt: skip
        due = (self.log_counts[ids] == self.log_capacity[ids]) | self.log_flushes[ids]
        for k in ids[due].tolist():
            self.recorders[k].taken(float(self.times[k]))

    def adopt(self, k: int, sink: StepSink | None) -> None:
        """Simulation k's Episode (as it is now: new, or just reset) on its rows, with its
        sink: its team's arrays, its path and its scalars; its steps taken are its Episode's."""
        episode = self.episodes[k]
        team, sim = episode.team, episode.scenario.sim
        team.adopt(self.states[k], self.mades[k], self.constants[k])
        episode.command = None if episode.command is None else team.command
        path = team.trajectory
        if len(path.legs) > self.legs.shape[1]:
            raise ValueError("a simulation's path has more legs than the batch's rows hold")
        self.paths[k] = path.path
        self.legs[k] = 0.0
        self.legs[k, : len(path.legs)] = path.legs
        self.sinks[k] = sink
        self._adopt_recorder(k, getattr(sink, "batch_recorder", None))
        # a sink takes the kernel's steps if it records only the steps its `every` divides
        self.sink_ok[k] = sink is None or isinstance(getattr(sink, "every", None), int)
        self.taken[k] = episode.step
        self._leaders[k] = None
        f, i, b = self.floats[k], self.ints[k], self.flags[k]
        f[F_LIMIT], f[F_PERIOD] = episode._force_limit_squared, team.period
        f[F_DISTANCE] = sim.runaway_distance if team.leader is not None else 0.0
        f[F_ANGLE] = sim.runaway_angle if episode.scenario.leader.yaw_mode == "hold" else 0.0
        f[F_INITIAL_YAW] = episode._initial_yaw
        i[I_STEPS], i[I_RUNAWAY] = episode.steps, episode._runaway_every
        i[I_CONTROL], i[I_LAW] = episode.control_every, team._law_code
        i[I_LOG] = getattr(sink, "every", 0) or 0
        b[B_HOLDING], b[B_LOOPING], b[B_AGENTS] = (
            team.levers is not None,
            team.wrist_loop,
            self.agents,
        )
        self.after_tick(k)

    def before_tick(self, k: int) -> None:
        """Simulation k's Episode as the kernel left it: its step count and last time."""
        episode = self.episodes[k]
        episode.step = int(self.taken[k])
        episode._previous_t = float(self.floats[k, F_PREVIOUS])

    def after_tick(self, k: int) -> None:
        """What an `Episode.tick` of simulation k may have changed (its events, its first
        update, a hand-over's new leader), read back."""
        episode = self.episodes[k]
        team = episode.team
        self.ticked[k] = True  # its roles may have changed: its sink records its next tick
        f, i, b = self.floats[k], self.ints[k], self.flags[k]
        leader = team.leader
        if leader is not None and leader is not self._leaders[k]:
            leader.adopt(self.leader_states[k], self.leader_constants[k], self.leader_outs[k])
            self._leaders[k] = leader
            f[F_TIMESTEP], f[F_YAW_REFERENCE] = leader.timestep, leader.yaw_reference
            b[B_FEEDFORWARD], b[B_SERVO] = leader.feedforward, leader.servo_damping
            b[B_PATH_YAW] = leader.yaw_mode == "path"
        i[I_LEAD], b[B_LEADING], i[I_LEADER_ROW] = team.leading_rows()
        # the agents' commands alone (B_AGENTS): no law, so no first update or sensor pipeline
        laws_ready = b[B_AGENTS] or (team.compiled_step and not episode._filtering)
        b[B_READY] = laws_ready and self.contiguous and self.sink_ok[k]
        f[F_EVENT] = team.events[0][0] if team.events else math.inf
        f[F_PREVIOUS] = episode._previous_t

    def tick(self, active: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The kernel's work for every `active` (a mask) simulation whose step is the laws'
        alone (`_batch_tick`); returns the others (for their `Episode.tick`) and those whose
        log ticks now (for their sinks)."""
        n_slow, n_logged = _batch_tick(
            self.taken, active, self.floats, self.ints, self.flags, self.times, self.qpos,
            self.object_qpos, self.sensors, self.blocks, self.states, self.mades,
            self.constants, self.leader_states, self.leader_constants, self.leader_outs,
            self.paths, self.legs, self.references, self.ctrl, self.slow, self.logged,
        )  # fmt: skip
        return self.slow[:n_slow], self.logged[:n_logged]

    def warned(self, messages: list[str], stepped: np.ndarray | None) -> None:
        """MuJoCo's warnings during the last `Batch.step` of the simulations `stepped` (None:
        all), `messages` (then emptied), given to the Episodes they came from, for a
        blow-up's cause (`Episode.mujoco_warnings`, as alone): MuJoCo's warnings do not name
        a simulation, so they go to those whose time ran back (MuJoCo reset their state), or
        else to every one stepped (a batch of one: its own)."""
        if not messages:
            return
        ids = np.arange(len(self.times)) if stepped is None else np.asarray(stepped)
        back = ids[self.times[ids] < self.floats[ids, F_PREVIOUS]]
        for k in (back if len(back) else ids).tolist():
            self.episodes[k].mujoco_warnings.extend(messages)
        messages.clear()

    def check(self, ids: np.ndarray) -> np.ndarray:
        """`Episode.sense`'s checks for the simulations `ids` (an int64 array) where the
        kernel can make them (`_batch_check`); returns the others, for their `sense`."""
        n_slow = _batch_check(
            self.taken, ids, self.floats, self.ints, self.flags, self.times, self.qpos,
            self.object_qpos, self.sensors, self.paths, self.legs, self.slow,
        )  # fmt: skip
        return self.slow[:n_slow]


@_compiled
def _batch_tick(
    taken, active, floats, ints, flags, times, qpos, object_qpos, sensors, blocks, states,
    mades, constants, leader_states, leader_constants, leader_outs, paths, legs, references,
    ctrl, slow, logged,
):  # fmt: skip
    """One batch step's work before the physics for every `active` simulation k whose step
    is the laws' alone: where `Episode.tick` would neither apply an event, end the run, find
    a runaway nor raise Diverged (a reading's sum of squares past its limit, time running
    back), and its team is ready (`_Rows.after_tick`). For those, where an update is due:
    the path's references (`trajectory.leader_references`), the leader's law and every
    robot's (`compiled.team_step`, the arithmetic of `Team.control`) and the commands written
    to k's row of `ctrl` (robot i's six at 6 i, as `physics.actuate`). The others go to
    `slow` (their `Episode.tick`), those whose log ticks now to `logged`; returns how many of
    each. Each simulation's steps taken: `taken`; its scalars: `floats` (F_*), `ints` (I_*),
    `flags` (B_*)."""
    n_slow = n_logged = 0
    for k in range(active.shape[0]):
        if not active[k]:
            continue
        t, f, i, b, step = times[k], floats[k], ints[k], flags[k], taken[k]
        if not _clear(step, t, f, i, b, sensors[k], qpos[k], object_qpos, paths[k], legs[k]):
            slow[n_slow] = k
            n_slow += 1
            continue
        if step % i[I_CONTROL] == 0 and not b[B_AGENTS]:
            r = references[k]
            leader_references(
                paths[k], legs[k], t, f[F_TIMESTEP], b[B_FEEDFORWARD], b[B_PATH_YAW],
                b[B_SERVO], f[F_YAW_REFERENCE], r,
            )  # fmt: skip
            made = mades[k]
            compiled.team_step(
                blocks[k], states[k], made, constants[k], i[I_LAW], b[B_HOLDING],
                b[B_LOOPING], f[F_PERIOD], i[I_LEAD], b[B_LEADING], i[I_LEADER_ROW],
                leader_states[k], leader_constants[k], leader_outs[k], t, r[0], r[1], r[2],
                r[3], r[4], r[5], r[6], r[7],
            )  # fmt: skip
            row = ctrl[k]
            for j in range(made.shape[0]):
                for c in range(6):
                    row[6 * j + c] = made[j, c]
        f[F_PREVIOUS] = t
        if i[I_LOG] > 0 and step % i[I_LOG] == 0:
            logged[n_logged] = k
            n_logged += 1
    return n_slow, n_logged


@_compiled
def _log_ticks(ids, times, qpos, qvel, xpos, sensordata, index_qpos, index_qvel, index_xpos,
               index_sensors, mades, rows, ts, forces, torques, counts):  # fmt: skip
    """A log tick of each simulation k of `ids` (`_Rows.log`): its time, its row of the
    gathers from qpos, qvel, xpos (flat) and sensordata, one after the other (as
    `_LogRecorder.add` makes them), and its team's force and torque commands (`mades`'
    columns 6:9), at its count's place in its arrays; then its count one more."""
    for k in ids:
        i = counts[k]
        ts[k, i] = times[k]
        row = rows[k, i]
        c = _gather(row, 0, qpos[k], index_qpos)
        c = _gather(row, c, qvel[k], index_qvel)
        c = _gather(row, c, xpos[k], index_xpos)
        _gather(row, c, sensordata[k], index_sensors)
        made = mades[k]
        for r in range(made.shape[0]):
            forces[k, i, r, 0] = made[r, 6]
            forces[k, i, r, 1] = made[r, 7]
            torques[k, i, r] = made[r, 8]
        counts[k] = i + 1


@_compiled
def _gather(row, start, source, index):
    """`source[index]` into `row` from `start` on; returns where it ended."""
    for j in range(index.shape[0]):
        row[start + j] = source[index[j]]
    return start + index.shape[0]


@_compiled
def _batch_check(taken, ids, floats, ints, flags, times, qpos, object_qpos, sensors, paths,
                 legs, slow):  # fmt: skip
    """`Episode.sense`'s checks for the simulations `ids` where the kernel can make them
    (`_clear`), their last time then theirs now; the others (an event due, a check near its
    limit, a blow-up, the end, a team not ready) go to `slow`, for their `Episode.sense`.
    Returns how many went."""
    n_slow = 0
    for k in ids:
        t, f = times[k], floats[k]
        if _clear(taken[k], t, f, ints[k], flags[k], sensors[k], qpos[k], object_qpos, paths[k],
                  legs[k]):  # fmt: skip
            f[F_PREVIOUS] = t
        else:
            slow[n_slow] = k
            n_slow += 1
    return n_slow


@_compiled
def _clear(step, t, f, i, b, readings, qpos, object_qpos, path, legs):
    """Whether a simulation's step `step` at time t is the kernel's: its team ready, its run
    not at its end, no event due, time not run back, its readings' sum of squares within its
    limit and, on a runaway check's step, its object clearly within its limits (`_kept`)."""
    if not (b[B_READY] and step < i[I_STEPS] and f[F_EVENT] > t + 1e-12 and t >= f[F_PREVIOUS]):
        return False
    load = 0.0
    for j in range(readings.shape[0]):
        load += readings[j] * readings[j]
    if not load < f[F_LIMIT]:
        return False
    return step % i[I_RUNAWAY] != 0 or _kept(qpos, object_qpos, f, path, legs, t)


@_compiled
def _kept(qpos, object_qpos, f, path, legs, t):
    """Whether the object is clearly within its runaway limits (`Episode.runaway`) at t: its
    centre within RUNAWAY_MARGIN of sim.runaway_distance from the path and, with the yaw
    held, its turn within that share of sim.runaway_angle (NaN is not within)."""
    if f[F_DISTANCE] > 0.0:
        px, py, _, _ = path_reference(path, legs, t)
        off = math.hypot(qpos[object_qpos[0]] - px, qpos[object_qpos[1]] - py)
        if not off <= RUNAWAY_MARGIN * f[F_DISTANCE]:
            return False
    if f[F_ANGLE] > 0.0:
        turned = math.degrees(abs(qpos[object_qpos[2]] - f[F_INITIAL_YAW]))
        if not turned <= RUNAWAY_MARGIN * f[F_ANGLE]:
            return False
    return True
