"""Lockstep: many runs stepped together with `mujoco.batch`, bit for bit equal to `simulate`.

    outcomes = run_lockstep(scenarios)            # one Outcome per scenario, same order
    outcomes[0].status                            # "ok", "diverged: ...", "error: ..."
    outcomes[0].metrics                           # == simulate(scenarios[0], out=...).metrics

Runs whose compiled models have the same structure (the same sizes of everything MjData holds
and the same sensor/motor layout) share one `mujoco.batch.Batch`, each simulation on its own
model (`Batch.set_models`) when the runs' parameters (object mass, friction, caster damping,
robot mass, ...) differ. Every physics step the loop reads all simulations' sensors with one
gather, calls each simulation's own `Team.control` (the laws, the leader, the wrist loops
and the servo dampings), writes all motor commands and steps the batch. The samples that
`simulate` would log (every 1/log.rate s) are kept in memory and turned into a
`coop_manip.log.Log` for `analysis.metrics`, so no MCAP is written unless asked for.

Exactness: the same floating-point operations run on the same values as in `simulate`
(`mujoco.batch` is bit-identical to a serial loop; the per-tick samples are plain copies of
the batch's values, the measured forces computed per simulation with `sensing.sense` exactly
as `simulate` does, and the commands come from the same `Team.control`). A run that
diverges, or that MuJoCo refuses mid-batch, is dropped from the batch and rerun alone with
`simulate`, so its error message is exactly the one `simulate` raises.

The loop mirrors `simulation.simulate` for what it covers; everything else (a human leader,
hand-overs, faults, sensor noise, obstacles, any key it does not know at a non-default value:
see `unsupported`) runs alone through `simulate` itself. tests/test_sweep.py compares the
two bit for bit, so a change of `simulate` that the loop does not follow fails there.
"""

from __future__ import annotations

import dataclasses
import functools
import os
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import mujoco.batch
import numpy as np

from coop_manip import __version__, analysis
from coop_manip.console import describe as _describe
from coop_manip.console import one_line as _one_line
from coop_manip.log import (
    FORMAT_VERSION,
    STATE_TOPICS,
    TOPIC_SCENE,
    TOPIC_TF,
    Log,
    LogSample,
    LogWriter,
)
from coop_manip.scenario import SCHEMA, Scenario, load_scenario
from coop_manip.scene import Scene, build_scene
from coop_manip.sensing import (
    CONTACT_VELOCITY,
    FORCE_SITE,
    HEADING,
    SENSOR_WIDTH,
    com_velocity,
    measurements_from,
    object_state,
    world_force,
)
from coop_manip.simulation import EXPLODED_FORCE_FACTOR, Diverged, scene_geometry, simulate
from coop_manip.team import Team, control_steps
from coop_manip.trajectory import Trajectory

__all__ = ["Outcome", "run_lockstep", "run_one", "structure_key", "unsupported"]


# Keys the lockstep loop handles with any value. Every other scenario key must keep its
# default (hand-overs, faults, sensor noise/bias/latency, a human leader, the comm baseline,
# and any key added later): such runs go to `simulate` alone, which does everything.
_ANY_VALUE = frozenset(
    {
        "description",
        "seed",
        # what the scene builder makes of them is per simulation (each has its own model)
        "robots.count",
        "robots.placement",
        "robots.points",
        "robots.mass",
        "robots.radius",
        "robots.max_force",
        "robots.max_torque",
        "object.shape",
        "object.skid_spacing",
        "object.size",
        "object.sides",
        "object.vertices",
        "object.com_offset",
        "object.thickness",
        "object.mass",
        "object.mu_k",
        "object.mu_v",
        "object.support",
        "object.yaw",
        "sim.duration",
        "sim.timestep",
        "sim.gravity",
        "log.rate",
        "log.foxglove",
        # the tracking leader's and the local laws' parameters, the control rate
        "leader.trajectory",
        "leader.speed",
        "leader.heading",
        "leader.radius",
        "leader.waypoints",
        "leader.law",
        "leader.tuning",
        "leader.gain",
        "leader.integral_gain",
        "leader.position_gain",
        "leader.yaw_gain",
        "leader.omega_gain",
        "leader.acceleration",
        "leader.arrival_tolerance",
        "followers.gain",
        "followers.speed_epsilon",
        "followers.omega_gain",
        "control.wrist_loop",
        "control.rate",
    }
)
_LAWS = ("cb-ants", "p-ants", "cb-ants-com")


@dataclass
class Outcome:
    """What one run produced: its status, figures and cost.

    `status` is "ok", "diverged: <message>" or "error: <message>" (one line); `wall_time`
    is the run's share of its batch's wall time (build included) in lockstep, its own time
    alone."""

    status: str
    metrics: dict[str, float] = field(default_factory=dict)
    steps: int = 0
    sim_time: float = 0.0
    wall_time: float = 0.0
    mode: str = "single"  # "lockstep:<group size>" or "single"

    @property
    def ok(self) -> bool:
        return self.status == "ok"


def build(scenario: Scenario) -> Scene | Outcome:
    """The scenario's scene, or an error Outcome when `build_scene` refuses it."""
    try:
        return build_scene(scenario)
    except ValueError as error:
        return Outcome(status=f"error: scenario cannot be built: {_one_line(error)}")
    except Exception as error:
        return Outcome(status=f"error: scenario cannot be built: {_describe(error)}")


def run_one(
    scenario: Scenario, *, scene: Scene | None = None, mcap: str | os.PathLike[str] | None = None
) -> Outcome:
    """Run one scenario with `simulate` (the reference loop) and measure it.

    The metrics come from the MCAP log (`mcap`, else a temporary file that is removed). A
    divergence or any other exception becomes the Outcome's status."""
    started = time.perf_counter()
    if scene is None:
        built = build(scenario)
        if isinstance(built, Outcome):
            built.wall_time = time.perf_counter() - started
            return built
        scene = built
    temporary = None
    if mcap is None:
        handle, temporary = tempfile.mkstemp(prefix="coop-manip-run-", suffix=".mcap")
        os.close(handle)
    path = mcap if mcap is not None else temporary
    try:
        result = simulate(scenario, out=path, scene=scene)
        outcome = Outcome(
            status="ok", metrics=result.metrics, steps=result.steps, sim_time=result.sim_time
        )
    except Diverged as error:
        outcome = Outcome(status=f"diverged: {_one_line(error)}")
    except KeyboardInterrupt:
        raise
    except Exception as error:
        outcome = Outcome(status=f"error: {_describe(error)}")
    finally:
        if temporary is not None:
            Path(temporary).unlink(missing_ok=True)
    outcome.wall_time = time.perf_counter() - started
    return outcome


def unsupported(scenario: Scenario) -> str | None:
    """Why the lockstep loop cannot run `scenario` (then `simulate` runs it), or None."""
    if scenario.leader.kind != "robot":
        return f"leader.kind = {scenario.leader.kind!r}"
    if scenario.followers.law not in _LAWS:
        return f"followers.law = {scenario.followers.law!r}"
    defaults = _defaults()
    if defaults is None:
        return "the scenario defaults cannot be resolved"
    flat = scenario.flat()
    for key, default in defaults.items():
        if flat.get(key) != default:
            return f"{key} is not its default"
    return None


@functools.lru_cache(maxsize=1)
def _defaults() -> dict[str, str] | None:
    """The resolved default of every key the loop does not handle (as `Scenario.flat`)."""
    keys = [k for k in SCHEMA if k not in _ANY_VALUE and k not in ("leader.kind", "followers.law")]
    try:
        plain = load_scenario("cb-ants").with_overrides({k: SCHEMA[k].default for k in keys})
    except Exception:
        return None
    flat = plain.flat()
    return {k: flat[k] for k in keys}


def structure_key(scene: Scene) -> tuple:
    """What must be equal for two scenes to share a batch: every size of the model (the
    layout of MjData) and the sensor, motor and joint addresses the loop reads."""
    model = scene.model
    sizes = tuple(
        (name, getattr(model, name))
        for name in sorted(dir(model))
        if name.startswith("n") and isinstance(getattr(model, name, None), int)
    )
    ix = scene.indices
    layout = tuple(
        np.ascontiguousarray(a).tobytes()
        for a in (
            ix.sensors,
            ix.actuator,
            ix.object_qpos,
            ix.object_qvel,
            ix.robot_qpos,
            ix.robot_body,
        )
    )
    return (sizes, layout)


def run_lockstep(
    scenarios: Sequence[Scenario],
    *,
    scenes: Sequence[Scene | Outcome | None] | None = None,
    nthread: int = 1,
    mcap_paths: Sequence[str | os.PathLike[str] | None] | None = None,
) -> list[Outcome]:
    """Run `scenarios` (any mix), in lockstep wherever their models share a structure.

    `scenes` may give prebuilt scenes (or error Outcomes, or None to build). `nthread` is the
    batch's thread count. `mcap_paths[i]`, when given, also writes run i's MCAP log, the same
    as `simulate(out=...)` writes.
    Exceptions in a run become its Outcome; only KeyboardInterrupt propagates.
    """
    count = len(scenarios)
    paths = list(mcap_paths) if mcap_paths is not None else [None] * count
    outcomes: list[Outcome | None] = [None] * count
    started = time.perf_counter()
    built: list[Scene | Outcome] = []
    for i, scenario in enumerate(scenarios):
        given = scenes[i] if scenes is not None else None
        built.append(given if given is not None else build(scenario))
    groups: dict[tuple, list[int]] = {}
    alone: list[int] = []
    for i, scene in enumerate(built):
        if isinstance(scene, Outcome):
            scene.wall_time = time.perf_counter() - started
            outcomes[i] = scene
        elif unsupported(scenarios[i]) is not None:
            alone.append(i)
        else:
            groups.setdefault(structure_key(scene), []).append(i)
    build_share = (time.perf_counter() - started) / max(count, 1)
    for i in alone:
        outcomes[i] = run_one(scenarios[i], scene=built[i], mcap=paths[i])
    for members in groups.values():
        group = _Group(
            [scenarios[i] for i in members],
            [built[i] for i in members],
            [paths[i] for i in members],
            nthread=nthread,
        )
        for k, outcome in enumerate(group.run()):
            outcome.wall_time += build_share
            outcomes[members[k]] = outcome
    return [o for o in outcomes if o is not None]


# --------------------------------------------------------------------------------------------
# Followers' laws on stacked rows


class _DataView:
    """The parts of one simulation's MjData that `sensing` reads, as views of the batch."""

    __slots__ = ("qpos", "qvel", "sensordata", "xpos")

    def __init__(self, qpos, qvel, xpos, sensordata) -> None:
        self.qpos, self.qvel, self.xpos, self.sensordata = qpos, qvel, xpos, sensordata


class _Samples:
    """The log samples of every simulation of a batch: (nsim, ticks, ...) arrays."""

    def __init__(self, count: int, ticks: int, robots: int) -> None:
        self.count = np.zeros(count, dtype=np.int64)
        self.t = np.zeros((count, ticks))
        self.object_position = np.zeros((count, ticks, 2))
        self.object_yaw = np.zeros((count, ticks))
        self.object_velocity = np.zeros((count, ticks, 2))
        self.object_omega = np.zeros((count, ticks))
        self.force_command = np.zeros((count, ticks, robots, 2))
        self.force_site = np.zeros((count, ticks, robots, 2))  # wrist frame
        self.heading = np.zeros((count, ticks, robots))  # what the wrist reading is turned by
        self.contact_velocity = np.zeros((count, ticks, robots, 2))
        self.torque_command = np.zeros((count, ticks, robots))
        self.robot_position = np.zeros((count, ticks, robots, 2))
        self.robot_yaw = np.zeros((count, ticks, robots))

    def add(self, ids, t, q, v, command, site, heading, contact, position, yaw) -> None:
        """One tick of the simulations `ids`: what `simulate` logs, gathered for all of them
        (plain copies of the batch's values; what follows from them is computed once a run,
        in `recording`, as `simulate`'s recorder does once a block)."""
        j = self.count[ids]
        self.t[ids, j] = t
        self.object_position[ids, j] = q[:, :2]
        self.object_yaw[ids, j] = q[:, 3]
        self.object_velocity[ids, j] = v[:, :2]
        self.object_omega[ids, j] = v[:, 3]
        self.force_command[ids, j] = command[:, :, :2]
        self.force_site[ids, j] = site
        self.heading[ids, j] = heading
        self.contact_velocity[ids, j] = contact
        self.torque_command[ids, j] = command[:, :, 2]
        self.robot_position[ids, j] = position
        self.robot_yaw[ids, j] = yaw
        self.count[ids] = j + 1

    def recording(self, k: int, trajectory: Trajectory) -> _Recording:
        """Simulation k's samples; the wrist forces turned into the world frame and the
        leader's reference at each tick."""
        recording = _Recording()
        count = recording.count = int(self.count[k])
        derived = ("force_measured", "reference_position", "reference_velocity")
        for name in _Recording._FLOATS:
            if name not in derived:
                setattr(recording, name, getattr(self, name)[k, :count].copy())
        recording.force_measured = world_force(self.force_site[k, :count], self.heading[k, :count])
        reference = np.array([trajectory.reference_xy(x) for x in recording.t.tolist()])
        reference = reference.reshape(count, 4)
        recording.reference_position = reference[:, :2]
        recording.reference_velocity = reference[:, 2:]
        return recording


class _Recording:
    """One simulation's log samples, as the arrays `read_log` would return (copies cut to the
    samples taken, so contiguous; format 2 keeps non-finite values as they are)."""

    # every LogSample field but the roles, in its order
    _FLOATS = tuple(f.name for f in dataclasses.fields(LogSample) if f.name != "roles")

    def log(self, scenario: Scenario, scene: Scene, roles: list[str], summary) -> Log:
        n = scene.robot_count
        foxglove = scenario.log.foxglove
        topics = [*STATE_TOPICS, TOPIC_TF, TOPIC_SCENE] if foxglove else list(STATE_TOPICS)
        flat = dict(sorted(scenario.flat().items()))
        return Log(
            scenario=flat,
            versions={
                "format_version": FORMAT_VERSION,
                "coop_manip": __version__,
                "mujoco": mujoco.__version__,
                "numpy": np.__version__,
            },
            metadata={"scenario": flat, "summary": summary},
            model_xml=scene.xml,
            object={
                "t": self.t,
                "position": self.object_position,
                "yaw": self.object_yaw,
                "velocity": self.object_velocity,
                "omega": self.object_omega,
            },
            robots={
                "t": self.t,
                "id": np.arange(1, n + 1, dtype=np.int64),
                "role": np.array([roles] * self.count, dtype=str).reshape(self.count, n),
                "force_command": self.force_command,
                "force_measured": self.force_measured,
                "contact_velocity": self.contact_velocity,
                "torque_command": self.torque_command,
                "position": self.robot_position,
                "yaw": self.robot_yaw,
            },
            reference={
                "t": self.t,
                "position": self.reference_position,
                "velocity": self.reference_velocity,
            },
            complete=True,
            message_counts={topic: self.count for topic in topics},
        )

    def write_to(self, writer: LogWriter, roles: list[str]) -> None:
        """Write the samples to an MCAP log (as `simulate` would have)."""
        values = {name: getattr(self, name) for name in self._FLOATS if name != "t"}
        writer.write_block(self.t, roles, **values)


class _Group:
    """Simulations of one model structure, stepped together."""

    def __init__(self, scenarios, scenes, paths, *, nthread: int) -> None:
        self.scenarios = list(scenarios)
        self.scenes = list(scenes)
        self.paths = list(paths)
        self.nthread = nthread

    def run(self) -> list[Outcome]:
        started = time.perf_counter()
        messages: list[str] = []
        previous = mujoco.get_mju_user_warning()
        mujoco.set_mju_user_warning(messages.append)  # MuJoCo's warnings: not printed
        try:
            outcomes = self._loop()
        finally:
            mujoco.set_mju_user_warning(previous)
        share = (time.perf_counter() - started) / len(self.scenarios)
        mode = f"lockstep:{len(self.scenarios)}"
        for k, outcome in enumerate(outcomes):
            if outcome is None:  # dropped from the batch: rerun alone for the exact message
                outcomes[k] = run_one(self.scenarios[k], scene=self.scenes[k], mcap=self.paths[k])
            else:
                outcome.wall_time = share
                outcome.mode = mode
        return outcomes

    def _loop(self) -> list[Outcome | None]:
        scenarios, scenes = self.scenarios, self.scenes
        n = len(scenes)
        first = scenes[0]
        robots = first.robot_count
        batch = mujoco.batch.Batch(first.model, n, nthread=self.nthread)
        if any(s.xml != first.xml for s in scenes[1:]):
            batch.set_models([s.model for s in scenes])
        # Outputs are refreshed by the calls after they are bound: bind before the first.
        sensordata, xpos = batch.bind("sensordata"), batch.bind("xpos")
        qpos, qvel, clock = batch.bind("qpos"), batch.bind("qvel"), batch.bind("time")
        ctrl = batch.bind("ctrl").reshape(n, robots, 6)
        if not np.shares_memory(ctrl, batch.state):
            raise AssertionError("the batch's ctrl must be a view of its state rows")
        batch.reset(stage=mujoco.mjtStage.mjSTAGE_NONE)  # as Scene.reset: defaults, qpos, forward
        qpos[:] = np.stack([s.initial_qpos for s in scenes])
        batch.forward()
        gather = first.indices.sensors.ravel()

        teams = [Team(sc, scene) for sc, scene in zip(scenarios, scenes, strict=True)]
        dts = [scene.model.opt.timestep for scene in scenes]
        steps = np.array(
            [round(sc.sim.duration / dt) for sc, dt in zip(scenarios, dts, strict=True)]
        )
        log_every = [
            max(round(1.0 / (sc.log.rate * dt)), 1) for sc, dt in zip(scenarios, dts, strict=True)
        ]
        control_every = np.array([control_steps(sc) for sc in scenarios])
        limit = np.array(
            [
                (EXPLODED_FORCE_FACTOR * (sc.robots.max_force + sc.object.mass * sc.sim.gravity))
                ** 2
                for sc in scenarios
            ]
        )
        ticks = max(int(steps[k]) // log_every[k] + 1 for k in range(n))
        samples = _Samples(n, ticks, robots)
        ix = first.indices
        # (1, N, 2) and (1, N) sensordata addresses: wrist readings, contact velocities, headings
        site_rows, contact_rows = (
            ix.sensors[:, FORCE_SITE][None],
            ix.sensors[:, CONTACT_VELOCITY][None],
        )
        heading_rows = ix.sensors[:, HEADING][None]
        views = [_DataView(qpos[k], qvel[k], xpos[k], sensordata[k]) for k in range(n)]
        previous_t = np.zeros(n)

        uniform_log = len(set(log_every)) == 1
        every_step = bool((control_every == 1).all())
        outcomes: list[Outcome | None] = [None] * n
        active = np.arange(n)
        command = np.zeros((n, robots, 6))  # the motors' commands (Team.control)
        logged = np.zeros((n, robots, 3))  # the laws' wrist force and torque, as simulate logs
        step = 0
        while len(active):
            everyone = len(active) == n
            if everyone:
                block = sensordata[:, gather].reshape(n, robots, SENSOR_WIDTH)
                t = clock.copy()
            else:
                block = sensordata[np.ix_(active, gather)]
                block = block.reshape(len(active), robots, SENSOR_WIDTH)
                t = clock[active]
            # Blow-up checks, as in `simulate`: exploding or NaN wrist forces, a MuJoCo reset.
            # (`Measurements.load`: the sum of squares of every reading)
            bad = ~(np.einsum("sij,sij->s", block, block) < limit[active])
            bad |= t < previous_t[active]
            if bad.any():  # dropped here, rerun alone later for simulate's own message
                active, block, t = active[~bad], block[~bad], t[~bad]
                everyone = False
                if not len(active):
                    break
            previous_t[active] = t
            # The simulations whose controllers update at this step (zero-order hold between).
            if every_step:
                due, due_block, due_t = active, block, t
            else:
                on = step % control_every[active] == 0
                due, due_block, due_t = active[on], block[on], t[on]
            if len(due):
                self._control(due, due_block, due_t, command, logged, teams, views)
            ids = active.tolist()
            # The samples `simulate` would log, computed per simulation the same way.
            if uniform_log:
                logging = ids if step % log_every[0] == 0 else ()
            else:
                logging = [k for k in ids if step % log_every[k] == 0]
            if len(logging):
                who = np.array(logging)
                t_log = clock[who]
                samples.add(
                    who,
                    t_log,
                    qpos[np.ix_(who, ix.object_qpos)],
                    qvel[np.ix_(who, ix.object_qvel)],
                    logged[who],
                    sensordata[who[:, None, None], site_rows],
                    sensordata[who[:, None], heading_rows],
                    sensordata[who[:, None, None], contact_rows],
                    xpos[np.ix_(who, ix.robot_body)][:, :, :2],
                    qpos[np.ix_(who, ix.robot_qpos[:, 2])],
                )
            # Runs at their last step are done; the others take one more step.
            finished = steps[active] == step
            if finished.any():
                for k in active[finished].tolist():
                    roles = list(teams[k].role_list())
                    outcomes[k] = self._finish(
                        k, step, float(clock[k]), samples.recording(k, teams[k].trajectory), roles
                    )
                active = active[~finished]
                everyone = False
                if not len(active):
                    break
            if everyone:
                ctrl[:] = command
                ids_arg = None
            else:
                ctrl[active] = command[active]
                ids_arg = active
            try:
                batch.step(ids=ids_arg)
            except mujoco.batch.SimulationError as error:
                active = active[~np.isin(active, error.ids)]  # the others ran to completion
            step += 1
        return outcomes

    def _control(self, due, block, t, command, logged, teams, views) -> None:
        """Commands of the simulations `due` into `command` (S, N, 6), each from its own
        `Team.control` (the one place of the laws), and the laws' wrist force and torque
        into `logged` (S, N, 3)."""
        for j, (k, t_k) in enumerate(zip(due.tolist(), t.tolist(), strict=True)):
            team = teams[k]
            measured = measurements_from(block[j].copy())
            velocity = None
            if team.oracle:
                truth = object_state(team.scene, views[k])
                velocity = com_velocity(truth, team.scenario.object.com_offset)
            command[k] = team.control(t_k, measured, velocity)
            logged[k, :, :2] = team.force
            logged[k, :, 2] = team.torque

    def _finish(self, k: int, step: int, t: float, recording: _Recording, roles) -> Outcome:
        scenario, scene = self.scenarios[k], self.scenes[k]
        dt = scene.model.opt.timestep
        summary = {"status": "completed", "steps": str(step), "sim_time": repr(step * dt)}
        try:
            metrics = analysis.metrics(recording.log(scenario, scene, roles, summary))
            path = self.paths[k]
            if path is not None:
                with LogWriter(
                    path,
                    scenario=scenario.flat(),
                    model_xml=scene.xml,
                    geometry=scene_geometry(scene),
                    foxglove=scenario.log.foxglove,
                ) as writer:
                    recording.write_to(writer, roles)
                    writer.add_metadata("summary", summary)
        except KeyboardInterrupt:
            raise
        except Exception as error:
            return Outcome(status=f"error: {_describe(error)}", steps=step, sim_time=t)
        return Outcome(status="ok", metrics=metrics, steps=step, sim_time=t)
