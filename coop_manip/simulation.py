"""The simulation loop: scenario -> scene -> (sense -> control -> actuate -> log) -> result.

    scenario = load_scenario("cb-ants", ["robots.count=8"])
    result = simulate(scenario, out="runs/cb-ants.mcap")
    result.metrics["follower_force_error"]       # see coop_manip.analysis

Each physics step the loop reads every robot's own sensors (`sensing.sense`), computes the
leader's command from its measurements and the followers' commands from theirs
(`controllers`), writes the commands to the motors and steps MuJoCo; every 1/log.rate seconds
it writes one sample to the MCAP log (`log.LogWriter`). The log is always finished, also on an
error or Ctrl-C, and the result's metrics are computed from the log (`analysis`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from coop_manip import analysis
from coop_manip.controllers import Leader, SharedConstants, cb_ants_com, follower_law
from coop_manip.log import LogSample, LogWriter, SceneGeometry, read_log
from coop_manip.scenario import Scenario
from coop_manip.scene import WELD_SOLREF, Scene, build_scene
from coop_manip.sensing import Measurements, object_state, robot_pose, sense
from coop_manip.trajectory import make_trajectory

LEADER = 0  # row of the leader (robot 1) in every per-robot array
# A weld force this many times the largest force the physics should carry (motors plus the
# object's weight) means the simulation has blown up.
EXPLODED_FORCE_FACTOR = 1000.0


class Diverged(RuntimeError):
    """The simulation blew up: non-finite state, a MuJoCo reset, or exploding weld forces."""

    def __init__(self, t: float, cause: str) -> None:
        super().__init__(f"simulation diverged at t={t:.4f} s: {cause}")
        self.t = t
        self.cause = cause


def bound_warnings(scenario: Scenario) -> list[str]:
    """Stated bounds the configuration breaks, one sentence each (empty when none).

    - Theorem 1 holds for a time step 0 < dt < N*|v|/(mu_k*g) (CB-ANTS on the floor).
    - P-ANTS is stable only while the followers' gain stays below the resistance,
      (N-1)*K < mu_v; at or above it their push outgrows the platform's resistance.
    """
    warnings = []
    count, dt = scenario.robots.count, scenario.sim.timestep
    law, obj = scenario.followers.law, scenario.object
    if law.startswith("cb-ants") and obj.mu_k > 0:
        bound = count * scenario.leader.speed / (obj.mu_k * scenario.sim.gravity)
        if dt >= bound:
            warnings.append(
                f"sim.timestep {dt:g} s breaks Theorem 1's bound N*|v|/(mu_k*g) = {bound:.4g} s"
            )
    if law == "p-ants" and (count - 1) * scenario.followers.gain >= obj.mu_v:
        warnings.append(
            f"P-ANTS is unstable: (N-1)*K = {(count - 1) * scenario.followers.gain:g} N s/m "
            f">= mu_v = {obj.mu_v:g} N s/m (the followers' push outgrows the resistance)"
        )
    return warnings


def _divergence_cause(scenario: Scenario, data: mujoco.MjData, messages: list[str]) -> str:
    """The likely cause of a blow-up, for the log and the error message."""
    reasons = [f"MuJoCo: {message.strip().rstrip('.')}" for message in messages[:1]]
    for warning in ("mjWARN_BADQACC", "mjWARN_BADQPOS", "mjWARN_BADQVEL"):
        if not reasons and data.warning[int(getattr(mujoco.mjtWarning, warning))].number > 0:
            reasons.append(f"MuJoCo {warning[7:].lower()} warning (the state was reset)")
    if not reasons:
        reasons.append("non-finite or exploding wrist forces")
    reasons += bound_warnings(scenario)
    if scenario.sim.timestep > WELD_SOLREF[0] / 2.0:
        reasons.append(
            f"sim.timestep {scenario.sim.timestep:g} s is more than half the welds' time "
            f"constant ({WELD_SOLREF[0]:g} s): the step is too large for welds this stiff"
        )
    return "; ".join(reasons)


@dataclass
class RunResult:
    """What a run produced: where the log is, how long it took, and the measured figures."""

    path: Path | None
    steps: int
    sim_time: float
    wall_time: float
    metrics: dict[str, float] = field(default_factory=dict)


def shared_constants(scenario: Scenario) -> SharedConstants:
    """The constants of Assumption 1 for this scenario."""
    return SharedConstants(
        mass=scenario.object.mass,
        mu_k=scenario.object.mu_k,
        mu_v=scenario.object.mu_v,
        gravity=scenario.sim.gravity,
        robot_count=scenario.robots.count,
    )


class Controllers:
    """The team's controllers: the leader's and one local law shared by every follower."""

    def __init__(self, scenario: Scenario, scene: Scene) -> None:
        lead, followers = scenario.leader, scenario.followers
        self.constants = shared_constants(scenario)
        self.leader = Leader(
            law=lead.law,
            gain=lead.gain,
            integral_gain=lead.integral_gain,
            position_gain=lead.position_gain,
            yaw_gain=lead.yaw_gain,
            omega_gain=lead.omega_gain,
            arrival_tolerance=lead.arrival_tolerance,
            share=shared_constants(scenario).boost if scenario.object.support == "floor" else 0.0,
            speed_epsilon=followers.speed_epsilon,
            trajectory=make_trajectory(
                lead.trajectory,
                speed=lead.speed,
                heading=math.radians(lead.heading),
                radius=lead.radius,
                waypoints=lead.waypoints,
                acceleration=lead.acceleration,
            ),
            attachment=scene.contact_points[LEADER],
            yaw_reference=math.radians(scenario.object.yaw),
            max_force=scenario.robots.max_force,
            max_torque=scenario.robots.max_torque,
            timestep=scenario.sim.timestep,
        )
        self.oracle = followers.law == "cb-ants-com"
        self.speed_epsilon = followers.speed_epsilon
        self.follower_law = (
            None
            if self.oracle
            else follower_law(
                followers.law,
                self.constants,
                gain=followers.gain,
                speed_epsilon=followers.speed_epsilon,
            )
        )
        count = scene.robot_count
        self.force = np.zeros((count, 2))
        self.torque = np.zeros(count)
        self.roles = ["leader"] + ["follower"] * (count - 1)

    def control(
        self, t: float, measured: Measurements, object_velocity: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Commands (N, 2) forces and (N,) torques from the measurements at time t.

        `object_velocity` (ground truth) is used only by the `cb-ants-com` oracle."""
        vx, vy = measured.contact_velocity[LEADER].tolist()
        px, py = measured.position[LEADER].tolist()
        command = self.leader.command(
            t,
            contact_velocity=(vx, vy),
            position=(px, py),
            yaw=measured.yaw[LEADER].item(),
            angular_velocity=measured.angular_velocity[LEADER].item(),
        )
        self.force[LEADER] = command.force
        self.torque[LEADER] = command.torque
        if self.oracle:
            self.force[1:] = cb_ants_com(
                object_velocity,
                len(self.force) - 1,
                self.constants,
                speed_epsilon=self.speed_epsilon,
            )
        else:
            # Each follower sees its own row of measurements, nothing else.
            self.force[1:] = self.follower_law(measured.contact_velocity[1:])
        return self.force, self.torque


def actuate(scene: Scene, data: mujoco.MjData, force: np.ndarray, torque: np.ndarray) -> None:
    """Write the force and torque commands to the robots' motors (clamped to their range)."""
    ctrl = scene.indices.ctrl_view(data)
    ctrl[:, :2] = force
    ctrl[:, 2] = torque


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


def simulate(
    scenario: Scenario,
    *,
    out: str | Path | None = None,
    progress: Callable[[float, float], None] | None = None,
    scene: Scene | None = None,
    analyse: bool = True,
) -> RunResult:
    """Run `scenario` and log it to `out` (MCAP); returns the run's figures.

    `progress(t, duration)` is called about once per simulated second. Without `out`
    nothing is written and the metrics are empty; `analyse=False` skips reading the log back
    for the metrics. A prebuilt `scene` (from `build_scene(scenario)`) saves the build.
    """
    scene = scene or build_scene(scenario)
    model = scene.model
    data = mujoco.MjData(model)
    scene.reset(data)
    controllers = Controllers(scenario, scene)
    dt = model.opt.timestep
    steps = round(scenario.sim.duration / dt)
    log_every = max(round(1.0 / (scenario.log.rate * dt)), 1)
    progress_every = max(round(1.0 / dt), 1)
    writer = (
        LogWriter(
            out,
            scenario=scenario.flat(),
            model_xml=scene.xml,
            geometry=scene_geometry(scene),
            foxglove=scenario.log.foxglove,
        )
        if out is not None
        else None
    )
    force_limit = EXPLODED_FORCE_FACTOR * (
        scenario.robots.max_force + scenario.object.mass * scenario.sim.gravity
    )
    force_limit_squared = force_limit**2
    started = time.perf_counter()
    step = 0
    status = "failed"
    summary: dict[str, str] = {}
    previous_t = 0.0
    mujoco_warnings: list[str] = []  # MuJoCo's own warnings, kept for the cause, not printed
    previous_handler = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(mujoco_warnings.append)
    try:
        for step in range(steps + 1):
            t = data.time
            measured = sense(scene, data)
            # Blow-up checks, every step: MuJoCo resets the state (time back to 0) on a bad
            # acceleration; NaN or exploding weld forces show in the wrist sensors.
            load = float(np.sum(measured.force_site * measured.force_site))
            if not load < force_limit_squared or t < previous_t:
                raise Diverged(step * dt, _divergence_cause(scenario, data, mujoco_warnings))
            previous_t = t
            logging = writer is not None and step % log_every == 0
            truth = object_state(scene, data) if logging or controllers.oracle else None
            force, torque = controllers.control(
                t, measured, truth.velocity if controllers.oracle else None
            )
            if logging:
                writer.write(_sample(scene, data, controllers, measured, truth, t))
            if progress is not None and step % progress_every == 0:
                progress(t, scenario.sim.duration)
            if step == steps:
                break
            actuate(scene, data, force, torque)
            mujoco.mj_step(model, data)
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
        mujoco.set_mju_user_warning(previous_handler)
        if writer is not None:
            summary = {"status": status, "steps": str(step), "sim_time": repr(step * dt)} | summary
            writer.add_metadata("summary", summary)
            writer.close()
    result = RunResult(
        path=Path(out) if out is not None else None,
        steps=step,
        sim_time=float(data.time),
        wall_time=time.perf_counter() - started,
    )
    if out is not None and analyse:
        result.metrics = analysis.metrics(read_log(out))
    return result


def _sample(scene, data, controllers, measured, truth, t: float) -> LogSample:
    reference_position, reference_velocity = controllers.leader.trajectory.reference(t)
    base, yaw = robot_pose(scene, data)
    return LogSample(
        t=t,
        object_position=truth.position,
        object_yaw=truth.yaw,
        object_velocity=truth.velocity,
        object_omega=truth.omega,
        reference_position=reference_position,
        reference_velocity=reference_velocity,
        roles=controllers.roles,
        force_command=controllers.force.copy(),
        force_measured=measured.force,
        contact_velocity=measured.contact_velocity,
        torque_command=controllers.torque.copy(),
        robot_position=base,
        robot_yaw=yaw,
    )
