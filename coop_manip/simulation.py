"""The simulation loop: scenario -> scene -> (sense -> control -> actuate -> log) -> result.

    scenario = load_scenario("cb-ants", ["robots.count=8"])
    result = simulate(scenario, out="runs/cb-ants.mcap")
    result.metrics["follower_force_error"]       # see coop_manip.analysis

Each physics step the loop (`episode.Episode`: the same steps as every other front end)
reads every robot's own sensors (`sensing`), computes the leader's command from its
measurements and the followers' commands from theirs (`team`, `controllers`), writes the
commands to the motors and steps MuJoCo; every 1/log.rate seconds `RunLog` records one
tick, and hands the recorded ticks to the MCAP log (`log.LogWriter`) a block at a time. The
log is always finished, also on an error or Ctrl-C, and the result's metrics are computed
from the log (`analysis`).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from coop_manip import analysis
from coop_manip.episode import (  # noqa: F401 - re-exported: the loop's public names
    EXPLODED_FORCE_FACTOR,
    Diverged,
    Episode,
    Interrupted,
    StopRequest,
    actuate,
    bound_warnings,
)
from coop_manip.log import LogWriter, SceneGeometry, read_log
from coop_manip.scenario import Scenario
from coop_manip.scene import Scene
from coop_manip.sensing import (
    SensorReader,
    StateReader,
    world_force,
)
from coop_manip.team import Team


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
    """The MCAP log of an Episode: `add(t)` every physics step records a tick every
    1/log.rate seconds; `finish` hands over the last ticks and writes the run's summary
    (status, steps, simulated time, obstacle contacts, and what `summary` adds)."""

    def __init__(self, out: str | Path, episode: Episode) -> None:
        scenario, scene = episode.scenario, episode.scene
        self.episode = episode
        self.every = max(round(1.0 / (scenario.log.rate * episode.timestep)), 1)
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
        # about a second of ticks, at most ~1 MB of them
        capacity = max(2, min(round(scenario.log.rate) + 1, 2**17 // (10 * scene.robot_count)))
        self.recorder = _LogRecorder(
            self.writer, episode.state, episode.sensors, episode.team, capacity
        )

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
) -> RunResult:
    """Run `scenario` and log it to `out` (MCAP); returns the run's figures.

    `progress(t, duration)` is called about once per simulated second. Without `out`
    nothing is written and the metrics are empty; `analyse=False` skips reading the log back
    for the metrics. A prebuilt `scene` (from `build_scene(scenario)`) saves the build.
    """
    episode = Episode(scenario, scene)
    data = episode.data
    progress_every = max(round(1.0 / episode.timestep), 1)
    if out is not None:
        Path(out).parent.mkdir(parents=True, exist_ok=True)  # as the command line does
    log = RunLog(out, episode) if out is not None else None
    started = time.perf_counter()
    status = "failed"
    summary: dict[str, str] = {}
    try:
        with episode.capturing_warnings():
            while True:  # the steps 0 .. episode.steps, the last one sensed and logged only
                t = data.time
                measured = episode.sense()
                command = episode.control(measured)
                if log is not None:
                    log.add(t)
                if progress is not None and episode.step % progress_every == 0:
                    progress(t, scenario.sim.duration)
                if stop is not None and stop.signal_number:
                    raise Interrupted(stop.signal_number)
                if episode.done:
                    break
                episode.advance(command)
        status = "completed"
    except KeyboardInterrupt:
        status = "interrupted"
        raise
    except Diverged as error:
        status = "diverged"
        summary = {"diverged_at": repr(error.t), "cause": error.cause}
        raise
    except Exception as error:
        status = f"failed: {type(error).__name__}: {error}"
        raise
    finally:
        if log is not None:
            log.finish(status, summary)
    result = RunResult(
        path=Path(out) if out is not None else None,
        steps=episode.step,
        sim_time=float(data.time),
        wall_time=time.perf_counter() - started,
    )
    if out is not None and analyse:
        log = read_log(out)
        result.metrics = analysis.metrics(log)
        result.notes = analysis.not_applicable(log)
        result.verdict = analysis.criterion(log, result.metrics)
    return result


class _LogRecorder:
    """The log's ticks, collected in arrays and handed to the writer a block at a time
    (`LogWriter.write_block`): at the ticks where the writer flushes, when the roles change,
    when full, and at the end; the same file as one `LogWriter.write` per tick, with less
    Python per tick. A tick is three copies: one gather of every MuJoCo value (the object's
    joints, the robots' poses and wrist readings, see `_joint_view`) and the two commands;
    what follows from them (the wrist forces in the world frame, the leader's reference) is
    computed a block at a time, after MuJoCo's step has left the caches. The measurements
    are the sensors' true readings (what the physics produced); noise, bias, delay and
    stuck sensors are what the controllers see."""

    def __init__(
        self,
        writer: LogWriter,
        state: StateReader,
        sensors: SensorReader,
        team: Team,
        capacity: int,
    ) -> None:
        n = len(team.roles)
        ix = sensors.scene.indices
        self.writer, self.team = writer, team
        self.roles = list(team.roles)
        self.count = 0
        sources = (state.qpos, state.qvel, state.xpos.reshape(-1), sensors.data.sensordata)
        self.source, (qpos, qvel, xpos, sensordata) = _joint_view(sources)
        # a row: object x, y, z, yaw, robot yaws | object velocities | robot base x, y |
        # wrist readings (site frame) x, y | contact velocities x, y | robot headings
        state_index = [
            qpos + np.concatenate([state.object_qpos, state.robot_yaw]),
            qvel + state.object_qvel,
            xpos + (3 * state.robot_body[:, None] + np.arange(2)).ravel(),
        ]
        sensor_index = [ix.force[:, :2].ravel(), ix.contact_velocity[:, :2].ravel(), ix.yaw]
        self.index = np.concatenate(state_index + [sensordata + i for i in sensor_index])
        self.rows = np.empty((capacity, 8 + 8 * n))
        self.t = np.empty(capacity)
        self.force_command = np.empty((capacity, n, 2))
        self.torque_command = np.empty((capacity, n))

    def add(self, t: float) -> None:
        """Record the tick at time t (the state and the sensors' readings before this step)."""
        team = self.team
        if team.roles != self.roles:
            self.hand_over()
            self.roles = list(team.roles)
        i = self.count
        self.t[i] = t
        self.source.take(self.index, out=self.rows[i], mode="clip")
        self.force_command[i] = team.force
        self.torque_command[i] = team.torque
        self.count = i + 1
        if self.count == len(self.t) or self.writer.flush_due(t):
            self.hand_over()

    def hand_over(self) -> None:
        """Give the recorded ticks to the writer."""
        k, self.count = self.count, 0
        if not k:
            return
        n = len(self.roles)
        t, rows = self.t[:k], self.rows[:k]
        reference = np.array([self.team.trajectory.reference_xy(x) for x in t.tolist()])
        q, v, xy, sensed = np.split(rows, [4 + n, 8 + n, 8 + 3 * n], axis=1)
        site, contact_velocity, heading = np.split(sensed, [2 * n, 4 * n], axis=1)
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
            force_measured=world_force(site.reshape(k, n, 2), heading),
            contact_velocity=contact_velocity.reshape(k, n, 2),
            torque_command=self.torque_command[:k],
            robot_position=xy.reshape(k, n, 2),
            robot_yaw=q[:, 4:],
        )


def _joint_view(arrays: Sequence[np.ndarray]) -> tuple[np.ndarray, list[int]]:
    """One float64 view from the lowest to the highest of the C-contiguous float64 `arrays`
    and the offset of each one's first element in it, so that one `take` gathers elements
    of all of them (MjData keeps its arrays in one allocation, a few kB apart for a small
    scene). Only the arrays' own elements are read through it."""
    starts = [a.__array_interface__["data"][0] for a in arrays]
    low, high = min(starts), max(start + a.nbytes for start, a in zip(starts, arrays, strict=True))
    if any((start - low) % 8 for start in starts):
        raise ValueError("the arrays are not 8-byte aligned with each other")
    lowest = arrays[starts.index(low)].reshape(-1)
    view = np.lib.stride_tricks.as_strided(lowest, ((high - low) // 8,), (8,), writeable=False)
    return view, [(start - low) // 8 for start in starts]
