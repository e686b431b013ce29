"""The one stepping loop: events -> sense -> blow-up check -> control -> actuate -> step.

    episode = Episode(load_scenario("cb-ants"))
    while not episode.done:
        measured = episode.sense()              # every robot's own sensors (raises Diverged)
        command = episode.control(measured)     # the team's laws, held between updates
        episode.advance(command)                # motors, then one MuJoCo step

    episode.run(sink)                           # the same, to the end, ticks into a sink
    batch.EpisodeBatch(scenarios).run(sinks)    # S of them together, one sink each

Every front end runs its steps through an Episode: `simulation.simulate` (which adds the log,
the progress and the stop requests) and `coop_manip.runner.env` (a dm_env environment whose agent
replaces the leader's command). `batch.EpisodeBatch` steps S of them together on `mujoco.batch`
(`simulation.simulate_batch`, the sweep's engine): each simulation is an Episode on its rows of
the batch, taking the same steps on the same values, so S = 1 and S = k give the same runs bit
for bit (mujoco.batch is bit-identical to mj_step). The team's laws live in
`coop_manip.agents.team.Team`; the sensor pipeline (noise, bias, latency, stuck sensors) in
`coop_manip.agents.sensing`.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Protocol

import mujoco
import mujoco.batch
import numpy as np

from coop_manip.agents.resolve import resolve
from coop_manip.agents.sensing import (
    Measurements,
    SensorPipeline,
    SensorReader,
    StateReader,
    com_velocity,
)
from coop_manip.agents.team import Team
from coop_manip.agents.trajectory import leader_trajectory
from coop_manip.config import theory
from coop_manip.config.automatic import static_friction
from coop_manip.config.laws import LAWS, SHARE
from coop_manip.config.scenario import Scenario
from coop_manip.geometry import shapes
from coop_manip.world.physics import Stiction, actuate
from coop_manip.world.scene import Scene, build_scene, obstacle_geoms

# A weld force this many times the largest force the physics should carry (motors plus the
# object's weight) means the simulation has blown up.
EXPLODED_FORCE_FACTOR = 1000.0


class Interrupted(KeyboardInterrupt):
    """The run was asked to stop (a signal); it stopped between two steps, log finished."""

    def __init__(self, signal_number: int) -> None:
        super().__init__(signal_number)
        self.signal_number = signal_number


class StopRequest:
    """Set by a signal handler, checked by the loop once per step: the run then stops at a
    step boundary, never in the middle of writing the log."""

    def __init__(self) -> None:
        self.signal_number = 0

    def __call__(self, signal_number: int, frame: object = None) -> None:
        self.signal_number = signal_number


class Diverged(RuntimeError):
    """The simulation blew up: non-finite state, a MuJoCo reset, or exploding weld forces."""

    def __init__(self, t: float, cause: str) -> None:
        super().__init__(f"simulation diverged at t={t:.4f} s: {cause}")
        self.t = t
        self.cause = cause


# A CB-ANTS team's internal force while its path slows, over mu_k*M*g, above which the run
# is warned (the envelope's target for the internal force, evaluation.envelope.TARGETS).
BRAKING_INTERNAL_FORCE = 0.05


def bound_warnings(scenario: Scenario) -> list[str]:
    """Stated bounds the configuration breaks, one sentence each (empty when none).

    - Theorem 1 holds for a time step 0 < dt < N*|v|/(mu_k*g) (CB-ANTS on the floor).
    - P-ANTS is stable only while the followers' gain stays below the resistance,
      (N-1)*K < mu_v; at or above it their push outgrows the platform's resistance.
    - On the floor the robot leader alone breaks the object away: its motors must reach
      mu_s*M*g along the path (robots.max_force along an axis, sqrt(2) times it diagonally).
    - A CB-ANTS follower's share mu_k*M*g/N must be within robots.max_force.
    - On the floor, a robot leader that turns the object with the path (leader.yaw_mode =
      path) turns it alone at each corner of `waypoints`, where the object is at rest: its
      yaw motor (robots.max_torque) must reach static friction's moment mu_s*M*g*r, r the
      footprint's mean distance from its centre (`shapes.mean_distance`). Below it MuJoCo's
      soft friction lets the object creep round: the 20 kg slab's 90 degree corner, 29
      degrees in 6 s at 20 N m (36.1 N m needed), 76 at 60 N m.
    - CB-ANTS on `waypoints`: where the path slows faster than friction's share mu_k*g/N,
      the leader brakes against its followers; warned where that internal force,
      2 (a/(mu_k g) - 1/N) of mu_k*M*g while it slows, exceeds BRAKING_INTERNAL_FORCE.
    """
    warnings = []
    count, dt = scenario.robots.count, scenario.sim.timestep
    law, obj, gravity = LAWS[scenario.followers.law], scenario.object, scenario.sim.gravity
    shared = law.prediction == SHARE  # its followers push a share of the friction
    if shared and obj.mu_k > 0:
        bound = theory.timestep_bound(count, scenario.leader.speed, obj.mu_k, gravity)
        if dt >= bound:
            warnings.append(
                f"sim.timestep {dt:g} s breaks Theorem 1's bound N*|v|/(mu_k*g) = {bound:.4g} s"
            )
    on_floor = obj.support == "floor"
    limit = scenario.robots.max_force  # N, each motor axis
    if on_floor and scenario.leader.kind == "robot":
        # From rest the leader alone must break the object away (the followers push nothing
        # until it moves) along the path: its two motor axes give limit/max(|cos|, |sin|)
        # along a direction (sqrt(2) limits diagonally, one along an axis).
        breakaway = theory.friction(static_friction(scenario), obj.mass, gravity)
        reach = limit * _pull_factor(scenario.leader)
        if reach < breakaway:
            needed = breakaway / _pull_factor(scenario.leader)
            warnings.append(
                f"robots.max_force {limit:g} N cannot break the object away: the leader alone "
                f"must pull mu_s*M*g = {breakaway:.4g} N from rest along the path (the "
                f"followers push nothing until it moves), and its motors give {reach:.4g} N "
                f"along it; robots.max_force={_up(needed)} works"
            )
    lead = scenario.leader
    if on_floor and lead.kind == "robot" and lead.yaw_mode == "path" and _turns_at_rest(lead):
        outline = shapes.shape_outline(
            obj.shape, tuple(obj.size), sides=obj.sides, vertices=np.array(obj.vertices)
        )
        static = theory.friction(static_friction(scenario), obj.mass, gravity)
        moment = static * shapes.mean_distance(outline)
        most = scenario.robots.max_torque
        if most < moment:
            warnings.append(
                f"robots.max_torque {most:g} N m cannot turn the object in place at the path's "
                f"corners: with leader.yaw_mode = path the leader alone turns it there, from "
                f"rest (the followers push nothing), against static friction's moment "
                f"mu_s*M*g*r = {moment:.4g} N m (r the footprint's mean distance from its "
                f"centre), and below it the object only creeps round behind the path's "
                f"heading; robots.max_torque={_up(moment)} works"
            )
    if on_floor and shared and obj.mu_k > 0:
        share = theory.boost(obj.mu_k, obj.mass, gravity, count)
        if share > limit:
            warnings.append(
                f"each follower's share mu_k*M*g/N = {share:.4g} N exceeds robots.max_force "
                f"{limit:g} N; robots.max_force={_up(share)} or robots.count="
                f"{math.ceil(share * count / limit)} works"
            )
    if (
        on_floor
        and shared
        and obj.mu_k > 0
        and lead.kind == "robot"
        and lead.trajectory == "waypoints"
    ):
        # Each follower pushes its boost along the motion whatever the path does: where the
        # path slows faster than friction's share, the leader brakes against them
        # (`theory.braking_internal_force`), 2 (a/(mu_k g) - 1/N) of mu_k*M*g while it slows.
        internal = theory.braking_internal_force(-lead.acceleration, obj.mu_k, gravity, count)
        if internal > BRAKING_INTERNAL_FORCE:
            gentle = theory.braking_deceleration(BRAKING_INTERNAL_FORCE, obj.mu_k, gravity, count)
            warnings.append(
                f"leader.acceleration {lead.acceleration:g} m/s^2 slows the object at each "
                f"waypoint faster than friction's share mu_k*g/N = "
                f"{obj.mu_k * gravity / count:.4g} "
                f"m/s^2: the leader brakes against its followers (each pushes its boost "
                f"along the motion), an internal force of {100 * internal:.3g} % of "
                f"mu_k*M*g while it slows; leader.acceleration={_down(gentle)} keeps it "
                f"within {100 * BRAKING_INTERNAL_FORCE:g} %"
            )
    gain = scenario.followers.gain
    if law.gain and not theory.p_ants_stable(obj.mu_v, gain, count):
        warnings.append(
            f"P-ANTS is unstable: (N-1)*K = {theory.p_ants_push(gain, count):g} N s/m "
            f">= mu_v = {obj.mu_v:g} N s/m (the followers' push outgrows the resistance)"
        )
    return warnings


def _pull_factor(leader) -> float:
    """The leader's pull along its path's starts from rest, over its motors' per-axis limit:
    the least of 1/max(|x|, |y|) over the directions (x, y) it sets off in (the `line`'s
    heading, each leg of `waypoints`; any direction on a `circle`, which turns through
    them all: 1)."""
    if leader.trajectory == "line":
        heading = math.radians(leader.heading)
        directions = [(math.cos(heading), math.sin(heading))]
    elif leader.trajectory == "waypoints":
        directions = leader_trajectory(leader).directions()
    else:
        return 1.0
    return min((1.0 / max(abs(x), abs(y)) for x, y in directions), default=1.0)


def _turns_at_rest(leader) -> bool:
    """Whether the path turns where the object is at rest: `waypoints`, whose legs each go
    from rest to rest, with two consecutive legs in different directions."""
    if leader.trajectory != "waypoints":
        return False
    return any(
        ux * vy - uy * vx != 0.0 or ux * vx + uy * vy < 0.0
        for (ux, uy), (vx, vy) in itertools.pairwise(leader_trajectory(leader).directions())
    )


def _up(value: float) -> str:
    """`value` rounded up to 3 significant figures, as a key's value that suffices."""
    return _rounded(value, math.ceil)


def _down(value: float) -> str:
    """`value` rounded down to 3 significant figures, as a key's value that suffices."""
    return _rounded(value, math.floor)


def _rounded(value: float, direction) -> str:
    if value <= 0.0:
        return "0"
    scale = 10.0 ** (2 - math.floor(math.log10(value)))
    return f"{direction(value * scale) / scale:.6g}"


def _divergence_cause(scenario: Scenario, data: mujoco.MjData, messages: list[str]) -> str:
    """The likely cause of a blow-up, for the log and the error message."""
    reasons = [f"MuJoCo: {message.strip().rstrip('.')}" for message in messages[:1]]
    counts = data.warning  # empty for a batch's rows
    for warning in ("mjWARN_BADQACC", "mjWARN_BADQPOS", "mjWARN_BADQVEL") if len(counts) else ():
        if not reasons and counts[int(getattr(mujoco.mjtWarning, warning))].number > 0:
            reasons.append(f"MuJoCo {warning[7:].lower()} warning (the state was reset)")
    if not reasons:
        reasons.append("non-finite or exploding wrist forces")
    reasons += bound_warnings(scenario)
    return "; ".join(reasons)


class StepSink(Protocol):
    """Where a run's ticks go (`simulation.RunLog`: an MCAP file or memory): `add(t)` every
    physics step before it is taken, `finish(status, summary)` once at the end."""

    def add(self, t: float) -> None: ...

    def finish(self, status: str, summary: dict[str, str] | None = None) -> None: ...


def ending(error: BaseException) -> tuple[str, dict[str, str]]:
    """The status (and the summary's extra records) of a run that `error` ended."""
    if isinstance(error, KeyboardInterrupt):
        return "interrupted", {}
    if isinstance(error, Diverged):
        return "diverged", {"diverged_at": repr(error.t), "cause": error.cause}
    return f"failed: {type(error).__name__}: {error}", {}


class Episode:
    """One simulation of `scenario`, a physics step at a time (see the module).

    `team`, `data`, `sensors` (the robots' sensors) and `state` (the true object state, for
    logging and analysis) are rebuilt by `reset`. `steps` is the run's length in physics
    steps (sim.duration / sim.timestep); `step` counts the steps taken. `data` is the
    episode's own MjData, or (`rows`, from `EpisodeBatch`) its rows of a batch, which the
    batch resets and steps.
    """

    def __init__(
        self, scenario: Scenario, scene: Scene | None = None, *, rows: BatchRows | None = None
    ) -> None:
        self.scenario = scenario
        self.scene = scene or build_scene(scenario)
        self.model = self.scene.model
        self.data = mujoco.MjData(self.model) if rows is None else rows
        self._own_data = rows is None
        self.timestep = float(self.model.opt.timestep)
        self.steps = round(scenario.sim.duration / self.timestep)
        self.setup = resolve(scenario, self.scene)  # every `auto` decided, once
        self.control_every = self.setup.robots.control_steps
        force_limit = EXPLODED_FORCE_FACTOR * (
            scenario.robots.max_force + scenario.object.mass * scenario.sim.gravity
        )
        self._force_limit_squared = force_limit**2
        self.obstacles = obstacle_geoms(self.model)
        self.mujoco_warnings: list[str] = []  # MuJoCo's own warnings, kept for the cause
        self.stiction = Stiction.of(scenario, self.scene)  # static friction, where mu_s > mu_k
        self.reset()

    def reset(self) -> None:
        """Back to the scenario's initial state, with a fresh team and sensor pipeline."""
        scenario, data = self.scenario, self.data
        if self._own_data:
            self.scene.reset(data)  # a batch's rows: the batch resets them (EpisodeBatch)
        if self.stiction is not None:
            self.stiction.reset()
        self.team = Team(scenario, self.scene, self.setup)
        sensing = scenario.sensing
        self.pipeline = SensorPipeline(
            force_noise=sensing.force_noise,
            velocity_noise=sensing.velocity_noise,
            bias=sensing.bias,
            latency=sensing.latency,
            # the pipeline is read once a controller update: its delay counts updates
            timestep=scenario.sim.timestep * self.control_every,
            seed=scenario.seed,
            gyro_noise=sensing.gyro_noise,
            gyro_bias=sensing.gyro_bias,
            gyro_bias_spread=sensing.gyro_bias_spread,
            heading_noise=sensing.heading_noise,
            torque_noise=sensing.torque_noise,
            motor_noise=(sensing.motor_force_noise, sensing.motor_torque_noise),
        )
        self.sensors = SensorReader(self.scene, data)
        self.state = StateReader(self.scene, data)
        self._filtering = self.pipeline.active  # False: the pipeline hands readings through
        self.step = 0
        self._previous_t = 0.0
        # the runaway check (`runaway`), every 0.1 s of physics
        self._runaway_every = max(round(0.1 / scenario.sim.timestep), 1)
        self._initial_yaw = float(self.state.object().yaw)
        self.command: np.ndarray | None = None
        self.contact_steps = self.collisions = 0
        self._touching = False
        self.mujoco_warnings.clear()

    @property
    def done(self) -> bool:
        """The run has taken its `steps`."""
        return self.step >= self.steps

    @contextmanager
    def capturing_warnings(self) -> Iterator[None]:
        """MuJoCo's warnings go to `mujoco_warnings` (the cause of a blow-up) while inside."""
        previous = mujoco.get_mju_user_warning()
        mujoco.set_mju_user_warning(self.mujoco_warnings.append)
        try:
            yield
        finally:
            mujoco.set_mju_user_warning(previous)

    def sense(self) -> Measurements:
        """Apply the events now due, then read every robot's own sensors (views, valid until
        the next `advance`). Raises Diverged on a blow-up: MuJoCo resets the state (time
        back to 0) on a bad acceleration; NaN or exploding weld forces show in the sensors'
        sum of squares."""
        data, team = self.data, self.team
        t = data.time
        if team.events and team.events[0][0] <= t + 1e-12:
            team.apply_events(t, data)
            for row in team.stuck_rows:
                self.pipeline.freeze(row)
            self._filtering = self.pipeline.active
        measured = self.sensors.read()
        if not measured.load < self._force_limit_squared or t < self._previous_t:
            raise Diverged(
                self.step * self.timestep,
                _divergence_cause(self.scenario, data, self.mujoco_warnings),
            )
        self._previous_t = t
        if self.step % self._runaway_every == 0:
            runaway = self.runaway(t)
            if runaway:
                raise Diverged(self.step * self.timestep, runaway)
        return measured

    def runaway(self, t: float) -> str:
        """Why the object has run away at time t ('' while it has not): its centre farther
        from a robot leader's path than sim.runaway_distance, or, with the yaw held, turned
        farther than sim.runaway_angle from its initial yaw."""
        sim, team = self.scenario.sim, self.team
        state = self.state.object()
        if sim.runaway_distance > 0 and team.leader is not None:
            px, py, _, _ = team.trajectory.reference_xy(t)
            off = math.hypot(state.position[0] - px, state.position[1] - py)
            if not off <= sim.runaway_distance:
                return (
                    f"the object ran away: its centre is {off:.3g} m from the path "
                    f"(sim.runaway_distance = {sim.runaway_distance:g} m)"
                )
        if sim.runaway_angle > 0 and self.scenario.leader.yaw_mode == "hold":
            turned = math.degrees(abs(state.yaw - self._initial_yaw))
            if not turned <= sim.runaway_angle:
                return (
                    f"the object ran away: it has turned {turned:.4g} degrees with its yaw held "
                    f"(sim.runaway_angle = {sim.runaway_angle:g} degrees)"
                )
        return ""

    def control(self, measured: Measurements) -> np.ndarray:
        """The team's motor commands (N, 6) from what the controllers see (the sensor
        pipeline's view of `measured`), updated every control period and held between."""
        if self.step % self.control_every == 0 or self.command is None:
            team = self.team
            self.command = team.control(
                self.data.time,
                self.pipeline(measured) if self._filtering else measured,
                com_velocity(self.state.object(), self.scenario.object.com_offset)
                if team.oracle
                else None,
            )
        return self.command

    def advance(self, command: np.ndarray) -> None:
        """Write `command` (N, 6) to the motors and take one physics step (counting the
        steps that touch an obstacle, and the collisions: touches that begin)."""
        data = self.data
        actuate(self.scene, data, command)
        if self.stiction is not None:
            self.stiction.update(data)
        mujoco.mj_step(self.model, data)
        self.stepped()

    def tick(self, sink: StepSink | None = None) -> np.ndarray:
        """One step's work before the physics, the same in every driver: the events due,
        the sensors (raises Diverged), the team's commands (returned) and the sink's tick."""
        t = self.data.time
        command = self.control(self.sense())
        if sink is not None:
            sink.add(t)
        return command

    def run(
        self,
        sink: StepSink | None = None,
        *,
        progress: Callable[[float, float], None] | None = None,
        stop: StopRequest | None = None,
    ) -> None:
        """The whole run on its own MjData: the steps 0 .. `steps`, the last one sensed and
        logged only. `progress(t, duration)` about once per simulated second; `stop` is
        checked every step (Interrupted). The sink is finished with the run's status
        whatever ends it (`ending`), and what ended it is raised."""
        every = max(round(1.0 / self.timestep), 1)
        duration = self.scenario.sim.duration
        status, summary = "failed", {}
        try:
            with self.capturing_warnings():
                while True:
                    t = self.data.time
                    command = self.tick(sink)
                    if progress is not None and self.step % every == 0:
                        progress(t, duration)
                    if stop is not None and stop.signal_number:
                        raise Interrupted(stop.signal_number)
                    if self.done:
                        break
                    self.advance(command)
            status = "completed"
        except BaseException as error:
            status, summary = ending(error)
            raise
        finally:
            if sink is not None:
                sink.finish(status, summary)

    def stepped(self) -> None:
        """Count the physics step just taken (and its obstacle contacts): `advance` after
        mj_step, `batch.EpisodeBatch.advance` after the batch's step."""
        data = self.data
        self.step += 1
        if len(self.obstacles) and data.ncon:
            hit = bool(np.isin(data.contact.geom[: data.ncon], self.obstacles).any())
            self.contact_steps += hit
            self.collisions += hit and not self._touching
            self._touching = hit
        elif self._touching:
            self._touching = False


class BatchRows:
    """One simulation's rows of a `mujoco.batch.Batch`: the MjData fields an Episode reads
    and writes (views of the batch's bound arrays, refreshed by its every call)."""

    __slots__ = ("_clock", "_k", "ctrl", "eq_active", "qpos", "qvel", "sensordata", "xpos")
    ncon = 0  # no obstacles in a batch (`unbatchable`)
    warning = ()  # the batch keeps no warning counters per simulation

    def __init__(self, bound: dict[str, np.ndarray], k: int) -> None:
        self._clock, self._k = bound["time"], k
        for name in ("ctrl", "eq_active", "qpos", "qvel", "sensordata", "xpos"):
            setattr(self, name, bound[name][k])

    @property
    def time(self) -> float:
        return float(self._clock[self._k])
