"""The simulation loop: scenario -> scene -> (sense -> control -> actuate -> log) -> result.

    scenario = load_scenario("cb-ants", ["robots.count=8"])
    result = simulate(scenario, out="runs/cb-ants.mcap")
    result.metrics["follower_force_error"]       # see coop_manip.evaluation.analysis

Each physics step the loop (`episode.Episode`: the same steps as every other front end)
reads every robot's own sensors (`sensing`), computes the leader's command from its
measurements and the followers' commands from theirs (`team`, `controllers`), writes the
commands to the motors and steps MuJoCo; every 1/log.rate seconds `RunLog` records one
tick, and hands the recorded ticks to the MCAP log (`log.LogWriter`) a block at a time. The
log is always finished, also on an error or Ctrl-C, and the result's metrics are computed
from the log (`analysis`), read back with only the arrays the analysis needs
(`ANALYSED_FIELDS`). A completed run stays completed: where its analysis runs out of
memory, its figures are n/a and `RunResult.no_figures` says why.
"""

from __future__ import annotations

import contextlib
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from coop_manip.agents.sensing import (
    SensorReader,
    StateReader,
    world_force,
)
from coop_manip.agents.team import Team
from coop_manip.config.scenario import Scenario
from coop_manip.evaluation import analysis
from coop_manip.record.log import LOG_FIELDS, Log, LogWriter, MemoryLog, SceneGeometry, read_log
from coop_manip.record.writer import Sink as LogSink
from coop_manip.runner.batch import EpisodeBatch, unbatchable
from coop_manip.runner.episode import (  # noqa: F401 - re-exported: the loop's public names
    EXPLODED_FORCE_FACTOR,
    Diverged,
    Episode,
    Interrupted,
    StepSink,
    StopRequest,
    bound_warnings,
)
from coop_manip.world.physics import actuate  # noqa: F401 - re-exported: the loop's step
from coop_manip.world.scene import Scene, build_scene


@dataclass
class RunResult:
    """What a run produced: where the log is, how long it took, and the measured figures."""

    path: Path | None
    steps: int
    sim_time: float
    wall_time: float
    metrics: dict[str, float] = field(default_factory=dict)
    # why a steady-state prediction does not apply (`analysis.not_applicable`), and the
    # run's own criterion (`analysis.criterion`)
    notes: dict[str, str] = field(default_factory=dict)
    verdict: tuple[str, bool | None] | None = None
    # why a completed run has no figures ("": it has them, or was not analysed): its
    # analysis ran out of memory; the run and its log are complete all the same
    no_figures: str = ""


# The arrays of a log the analysis reads (`analysis.metrics`, `not_applicable`, `criterion`
# and the envelope's figures), and those it reads of a run led by a person (the release
# criterion: the person's push): a run's log is read back with these only, so that the
# robots' poses and torques never take memory (tests/test_memory.py checks that the
# figures of every built-in scenario need no other).
ANALYSED_FIELDS = (
    "object.t",
    "object.position",
    "object.yaw",
    "object.velocity",
    "robots.t",
    "robots.id",
    "robots.role",
    "robots.force_measured",
    "robots.contact_velocity",
    "reference.t",
    "reference.position",
    "reference.velocity",
)
ANALYSED_HUMAN_FIELDS = (*ANALYSED_FIELDS, "robots.force_command")


def analysed_fields(scenario: Scenario) -> tuple[str, ...]:
    """The arrays of the scenario's log its analysis reads (`read_log`'s `fields`)."""
    return ANALYSED_HUMAN_FIELDS if scenario.leader.kind == "human" else ANALYSED_FIELDS


def scene_geometry(scene: Scene) -> SceneGeometry:
    """The static geometry the log needs for Foxglove's 3D panel."""
    return SceneGeometry(
        outline=scene.outline,
        thickness=scene.thickness,
        height=scene.height,
        contact_points=scene.contact_points,
        robot_radius=scene.robot_radius,
        robot_ids=tuple(range(1, scene.robot_count + 1)),
    )


class RunLog:
    """The log of an Episode, an MCAP file at `out` or (None) a `MemoryLog`: `add(t)` every
    physics step records a tick every 1/log.rate seconds; `finish` hands over the last ticks
    and writes the run's summary (status, steps, simulated time, obstacle contacts, and what
    `summary` adds). Both sinks receive the same ticks."""

    def __init__(self, out: str | Path | None, episode: Episode) -> None:
        scenario, scene = episode.scenario, episode.scene
        self.episode = episode
        self.every = max(round(1.0 / (scenario.log.rate * episode.timestep)), 1)
        self.writer: LogWriter | MemoryLog
        if out is None:
            self.writer = MemoryLog(
                scenario=scenario.flat(),
                model_xml=scene.xml_or_writer(),  # written only if the log's model.xml is read
                robots=scene.robot_count,
                foxglove=scenario.log.foxglove,
            )
        else:
            self.writer = LogWriter(
                out,
                scenario=scenario.flat(),
                model_xml=scene.xml,
                geometry=scene_geometry(scene),
                foxglove=scenario.log.foxglove,
                foxglove_every=(
                    max(round(scenario.log.rate / scenario.log.foxglove_rate), 1)
                    if scenario.log.foxglove_rate > 0
                    else 1
                ),
            )
        # the team as resolved, every `auto` decided (the analysis reads it back)
        self.writer.add_metadata("setup", episode.setup.flat())
        # what the command line warns of before the run, kept with the run (inspect shows it)
        warned = [*scene.notes, *bound_warnings(scenario)]
        if warned:
            self.writer.add_metadata(
                "warnings", {f"{i}": text for i, text in enumerate(warned, start=1)}
            )
        # about a second of ticks, at most ~1 MB of them
        capacity = max(2, min(round(scenario.log.rate) + 1, 2**17 // (10 * scene.robot_count)))
        self.recorder = _LogRecorder(
            self.writer, episode.state, episode.sensors, episode.team, capacity
        )

    @property
    def batch_recorder(self) -> _LogRecorder:
        """The recorder a batch may record this log's ticks with (`batch._Rows.log`): the
        ticks `add` would record, and nothing else this log does is skipped."""
        return self.recorder

    def add(self, t: float) -> None:
        """Record the tick at time t when the episode's step is a log tick."""
        if self.episode.step % self.every == 0:
            self.recorder.add(t)

    def finish(self, status: str, summary: dict[str, str] | None = None) -> None:
        """Hand over the last ticks (nothing recorded is lost) and close the log, with the
        episode's steps taken so far."""
        episode = self.episode
        try:
            self.recorder.hand_over()
        finally:
            dt, step = episode.timestep, episode.step
            record = {"status": status, "steps": str(step), "sim_time": repr(step * dt)}
            record |= summary or {}
            if len(episode.obstacles):
                record |= {
                    "obstacle_collisions": str(episode.collisions),
                    "obstacle_contact_time": repr(episode.contact_steps * dt),
                }
            self.writer.add_metadata("summary", record)
            self.writer.close()


def simulate(
    scenario: Scenario,
    *,
    out: str | Path | None = None,
    progress: Callable[[float, float], None] | None = None,
    scene: Scene | None = None,
    analyse: bool = True,
    stop: StopRequest | None = None,
    live: Callable[[Episode, StepSink | None], StepSink] | None = None,
) -> RunResult:
    """Run `scenario` and log it to `out` (MCAP); returns the run's figures.

    `progress(t, duration)` is called about once per simulated second. Without `out` the
    log is kept in memory (`MemoryLog`) for the metrics; `analyse=False` skips the metrics
    (and, without `out`, the log). A prebuilt `scene` (from `build_scene(scenario)`) saves
    the build. `live(episode, log)` makes the sink that takes the log's place and hands it
    every tick (`coop_manip.runner.live.LiveServer.sink`: the run served while it runs).

    The run is a batch of one (`runner.batch.EpisodeBatch`: the loop every batch of runs
    takes), or, where a batch cannot hold it (static friction, obstacles) or it is served
    live, its Episode's own loop on its own MjData (`Episode.run`): the same steps and bits.
    """
    scene = scene or build_scene(scenario)
    batch = EpisodeBatch([scenario], [scene]) if own_loop(scenario, scene, live) is None else None
    episode = Episode(scenario, scene) if batch is None else batch.episodes[0]
    if out is not None:
        Path(out).parent.mkdir(parents=True, exist_ok=True)  # as the command line does
    log = RunLog(out, episode) if out is not None or analyse else None
    sink = log if live is None else live(episode, log)
    started = time.perf_counter()
    if batch is None:
        episode.run(sink, progress=progress, stop=stop)
    else:
        (failure,) = batch.run([sink], progress=progress, stop=stop)
        if failure is not None:
            raise failure
    result = RunResult(
        path=Path(out) if out is not None else None,
        steps=episode.step,
        sim_time=float(episode.data.time),
        wall_time=time.perf_counter() - started,
    )
    if analyse and log is not None:
        _analysed(result, out, log.writer, analysed_fields(scenario))
    return result


def own_loop(scenario: Scenario, scene: Scene, live: object = None) -> str | None:
    """Why `simulate` runs `scenario` on its Episode's own loop rather than as a batch of
    one (`batch.unbatchable`, or served live), or None."""
    if live is not None:
        return "served live: the live sink paces each step"
    return unbatchable(scenario, scene)


def _analysed(
    result: RunResult,
    out: str | Path | None,
    writer: LogWriter | MemoryLog | None,
    fields: Sequence[str] = ANALYSED_HUMAN_FIELDS,
) -> None:
    """`_analyse` the finished run from its log at `out` (read with `fields` only) or in
    memory (`writer`, a MemoryLog). Out of memory, the run is still the completed run it
    is: no figures, and `no_figures` says why."""
    try:
        if out is None:
            assert isinstance(writer, MemoryLog)
            _analyse(result, writer.log())
            return
        try:
            _analyse(result, read_log(out, fields=fields))
        except KeyError as error:  # an array the analysis reads that is not in the list
            if not any(error.args == (name,) for names in LOG_FIELDS.values() for name in names):
                raise
            _analyse(result, read_log(out))
    except MemoryError as error:
        result.metrics, result.notes, result.verdict = {}, {}, None
        size = ""
        if out is not None:
            with contextlib.suppress(OSError):
                count = os.path.getsize(out)
                size = f" of {count / 1e6:.0f} MB" if count >= 1e6 else f" of {count / 1e3:.0f} kB"
        detail = f": {error}" if str(error) else ""
        result.no_figures = (
            f"not enough memory to analyse the log{size} (MemoryError{detail}); the run "
            "completed and its log is complete"
        )


def _analyse(result: RunResult, log: Log) -> None:
    """The run's figures from its log: metrics, what does not apply, its own criterion."""
    result.metrics = analysis.metrics(log)
    result.notes = analysis.not_applicable(log)
    result.verdict = analysis.criterion(log, result.metrics)


def simulate_batch(
    scenarios: Sequence[Scenario],
    *,
    outs: Sequence[str | Path | None] | None = None,
    scenes: Sequence[Scene | None] | None = None,
    nthread: int = 1,
    analyse: bool = True,
) -> list[RunResult | Diverged]:
    """Run `scenarios` together on one `EpisodeBatch` (their scenes must share a model
    structure, `episode.structure_key`): each is what `simulate` gives for it, bit for bit.

    `outs[k]` is run k's MCAP log (None: in memory, for the metrics). A run that blows up
    is dropped from the batch and its entry is the `Diverged` (its log finished as
    "diverged"); the others go on. A run that MuJoCo refuses mid-step becomes a Diverged
    naming MuJoCo's message. `wall_time` is each run's share of the batch's time."""
    batch = EpisodeBatch(scenarios, scenes, nthread=nthread)
    episodes = batch.episodes
    paths = list(outs) if outs is not None else [None] * len(episodes)
    for path in paths:
        if path is not None:
            Path(path).parent.mkdir(parents=True, exist_ok=True)
    logs = [
        RunLog(path, episode) if path is not None or analyse else None
        for path, episode in zip(paths, episodes, strict=True)
    ]
    started = time.perf_counter()
    failures = batch.run(logs)
    share = (time.perf_counter() - started) / len(episodes)
    results: list[RunResult | Diverged] = []
    for k, (episode, failure) in enumerate(zip(episodes, failures, strict=True)):
        if failure is not None:
            results.append(failure)
            continue
        result = RunResult(
            path=Path(paths[k]) if paths[k] is not None else None,
            steps=episode.step,
            sim_time=episode.data.time,
            wall_time=share,
        )
        if analyse:
            _analysed(result, paths[k], logs[k].writer, analysed_fields(scenarios[k]))
        results.append(result)
    return results


class _LogRecorder:
    """The log's ticks, collected in arrays and handed to the writer a block at a time
    (`LogWriter.write_block`): at the ticks where the writer flushes, when the roles change,
    when full, and at the end; the same file as one `LogWriter.write` per tick, with less
    Python per tick. A tick is a gather from each of qpos, qvel, xpos and sensordata (the
    object's joints, the robots' poses and wrist readings) and the two commands;
    what follows from them (the wrist forces in the world frame, the leader's reference) is
    computed a block at a time, after MuJoCo's step has left the caches. The measurements
    are the sensors' true readings (what the physics produced); noise, bias, delay and
    stuck sensors are what the controllers see."""

    def __init__(
        self,
        writer: LogSink,
        state: StateReader,
        sensors: SensorReader,
        team: Team,
        capacity: int,
    ) -> None:
        n = len(team.roles)
        ix = sensors.scene.indices
        self.writer, self.team = writer, team
        self.roles = list(team.roles)
        # a row: what a tick gathers, by name: (source array, its indices); one gather per
        # source array, its columns of the row the names' columns one after the other
        qpos, qvel = np.asarray(state.object_qpos), np.asarray(state.object_qvel)
        parts = [
            (state.qpos, {"object": qpos, "robot_yaw": np.asarray(state.robot_yaw)}),
            (state.qvel, {"object_velocity": qvel}),
            (
                state.xpos.reshape(-1),
                {"robot_xy": (3 * state.robot_body[:, None] + np.arange(2)).ravel()},
            ),
            (
                sensors.data.sensordata,
                {
                    "wrist": ix.force[:, :2].ravel(),  # the site frame's x, y
                    "contact_velocity": ix.contact_velocity[:, :2].ravel(),
                    "heading": np.asarray(ix.yaw),
                },
            ),
        ]
        self.gathers, self.columns, start = [], {}, 0
        for source, named in parts:
            index = np.concatenate(list(named.values()))
            self.gathers.append((source, index, slice(start, start + len(index))))
            for name, part in named.items():
                self.columns[name] = slice(start, start + len(part))
                start += len(part)
        # the gathers' indices, each into its source (qpos, qvel, xpos flat, sensordata)
        self.indices = tuple(np.asarray(index, dtype=np.int64) for _, index, _ in self.gathers)
        self.rows = np.empty((capacity, start))
        self.t = np.empty(capacity)
        self.force_command = np.empty((capacity, n, 2))
        self.torque_command = np.empty((capacity, n))
        self.counts, self.slot = np.zeros(1, dtype=np.int64), 0  # the ticks held: counts[slot]
        # whether the writer ever takes the ticks before they fill the arrays (a file)
        self.flushes = not isinstance(writer, MemoryLog)

    @property
    def count(self) -> int:
        """The ticks recorded and not yet handed over."""
        return int(self.counts[self.slot])

    def adopt(
        self,
        rows: np.ndarray,
        t: np.ndarray,
        force_command: np.ndarray,
        torque_command: np.ndarray,
        counts: np.ndarray,
        slot: int,
    ) -> None:
        """Keep the ticks in the given arrays (a batch's, `runner.batch`, which records the
        ticks of many runs at once), the ticks held so far copied there, and their count at
        `counts[slot]`."""
        k = self.count
        for mine, theirs in ((self.rows, rows), (self.t, t), (self.force_command, force_command),
                             (self.torque_command, torque_command)):  # fmt: skip
            if theirs.shape[1:] != mine.shape[1:] or len(theirs) < len(mine):
                raise ValueError("a recorder's arrays must hold its ticks' rows")
            theirs[:k] = mine[:k]
        capacity = len(self.t)
        self.rows, self.t = rows[:capacity], t[:capacity]
        self.force_command, self.torque_command = (
            force_command[:capacity],
            torque_command[:capacity],
        )
        counts[slot] = k
        self.counts, self.slot = counts, slot

    def add(self, t: float) -> None:
        """Record the tick at time t (the state and the sensors' readings before this step)."""
        team = self.team
        if team.roles != self.roles:
            self.hand_over()
            self.roles = list(team.roles)
        i = self.count
        self.t[i] = t
        row = self.rows[i]
        for source, index, columns in self.gathers:
            row[columns] = source[index]
        self.force_command[i] = team.force
        self.torque_command[i] = team.torque
        self.counts[self.slot] = i + 1
        if i + 1 == len(self.t) or self.writer.flush_due(t):
            self.hand_over()

    def taken(self, t: float) -> None:
        """After a tick at time t recorded by a batch into the adopted arrays (its roles
        those of the ticks held): hand them over where `add` would."""
        if self.count == len(self.t) or (self.flushes and self.writer.flush_due(t)):
            self.hand_over()

    def hand_over(self) -> None:
        """Give the recorded ticks to the writer."""
        k = self.count
        self.counts[self.slot] = 0
        if not k:
            return
        n = len(self.roles)
        t, rows = self.t[:k], self.rows[:k]
        reference = self.team.trajectory.references(t)
        c = {name: rows[:, columns] for name, columns in self.columns.items()}
        q, v = c["object"], c["object_velocity"]  # x, y, z, yaw | vx, vy, vz, omega
        self.writer.write_block(
            t,
            self.roles,
            object_position=q[:, :2],
            object_yaw=q[:, 3],
            object_velocity=v[:, :2],
            object_omega=v[:, 3],
            reference_position=reference[:, :2],
            reference_velocity=reference[:, 2:],
            force_command=self.force_command[:k],
            force_measured=world_force(c["wrist"].reshape(k, n, 2), c["heading"]),
            contact_velocity=c["contact_velocity"].reshape(k, n, 2),
            torque_command=self.torque_command[:k],
            robot_position=c["robot_xy"].reshape(k, n, 2),
            robot_yaw=c["robot_yaw"],
        )
