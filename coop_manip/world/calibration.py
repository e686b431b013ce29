"""Calibration: measure the object's resistance in the physics, with the robots idle.

    resistance, normal = drive_object(load_scenario("cb-ants"), velocity=[0.2, 0.0])
    torque, normal = spin_object(load_scenario("cb-ants"), yaw_rate=0.5)
    along, across = drive_on_circle(load_scenario("p-ants"), speed=0.2, radius=1.0)
    force = break_away(load_scenario("cb-ants", ["object.mu_s=0.8"]), [1.0, 0.0], rate=2.0)

An external force (MuJoCo's xfrc_applied on the object) servos the object at a constant
velocity (or an external torque at a constant yaw rate); at steady state that force is exactly
the resistance: mu_k*M*g for the slab on the floor, mu_v*|v| for the platform. The contact
normal force is returned too (it must be M*g: the robots carry none of the weight).
`break_away` pulls the object from rest with a rising force and returns the force at which it
starts to slide (mu_s*M*g with static friction, `physics.Stiction`).
tests/test_physics.py and tools/paper_table.py use it.
"""

from __future__ import annotations

import mujoco
import numpy as np

from coop_manip.config.scenario import Scenario
from coop_manip.world.physics import STICK_SPEED, Stiction
from coop_manip.world.scene import PLATFORM_MASS, Scene, build_scene

# proportional N s/m, integral N/m: stiff enough for 50 kg, and scaled with a heavier mass
SERVO_GAINS = (400.0, 4000.0)


def drive_object(
    scenario: Scenario,
    velocity: np.ndarray,
    *,
    seconds: float = 4.0,
    scene: Scene | None = None,
) -> tuple[float, float]:
    """Mean magnitude of the force that drives the object at `velocity` (2,), and the mean
    total contact normal force, both over the last half of `seconds`. `scene`: the
    scenario's scene if already built (it is only read)."""
    wrench, normal = _servo(scenario, np.asarray(velocity, dtype=float), 0.0, seconds, scene)
    return float(np.linalg.norm(wrench[:2])), normal


def spin_object(
    scenario: Scenario, yaw_rate: float, *, seconds: float = 4.0, scene: Scene | None = None
) -> tuple[float, float]:
    """Mean magnitude of the torque that spins the object in place at `yaw_rate` (rad/s) about
    its centre of mass, and the mean total contact normal force, over the last half of
    `seconds`. On the floor it is mu_k*M*g times the mean distance of the contact from the
    centre of mass; on the platform, Proposition 1's (mu_v/M)*J*omega. `scene` as for
    `drive_object`."""
    wrench, normal = _servo(scenario, np.zeros(2), float(yaw_rate), seconds, scene)
    return float(abs(wrench[2])), normal


def drive_on_circle(
    scenario: Scenario,
    *,
    speed: float,
    radius: float,
    seconds: float = 12.0,
    scene: Scene | None = None,
) -> tuple[float, float]:
    """Mean force along the object's motion and across it (toward the centre) that drives
    the object (its yaw held) at `speed` around a circle of `radius`, over the last half of
    `seconds` (after a 2 s ramp): mu_v*v and M v^2/R for the platform. `scene` as for
    `drive_object`."""
    scene, data, body, qvel, (kp, ki) = _at_rest(scenario, scene)
    model = scene.model
    turn, ramp, dt = speed / radius, 2.0, model.opt.timestep
    integral, samples = np.zeros(2), []
    steps = int(seconds / dt)
    for k in range(steps):
        t = data.time
        angle = turn * t
        heading = np.array([np.cos(angle), np.sin(angle)])
        inward = np.array([-heading[1], heading[0]])
        share = min(t / ramp, 1.0)
        error = share * speed * heading - data.qvel[qvel[:2]]
        integral += error * dt
        force = kp * error + ki * integral + scene.mass * share * speed * turn * inward
        data.xfrc_applied[body, :2] = force
        data.xfrc_applied[body, 5] = -kp * scene.inertia / scene.mass * data.qvel[qvel[2]]
        mujoco.mj_step(model, data)
        if k > steps // 2:
            velocity = data.qvel[qvel[:2]]
            along = velocity / np.linalg.norm(velocity)
            samples.append((force @ along, force @ np.array([-along[1], along[0]])))
    along, across = np.mean(samples, axis=0)
    return float(along), float(across)


def break_away(
    scenario: Scenario,
    direction: np.ndarray,
    *,
    rate: float,
    most: float = np.inf,
    scene: Scene | None = None,
) -> float:
    """The external force (N) on the object's slides, along `direction` and rising from 0 at
    `rate` N/s, at which the object at rest breaks away: its fastest point passes
    STICK_SPEED (`physics.Stiction`'s line between sticking and sliding). With static friction
    that is mu_s*M*g plus what the force gains while the object gathers STICK_SPEED, at
    most sqrt(2 m STICK_SPEED rate) for the m it drags (the object and the idle robots).
    NaN if it has not broken away once the force reaches `most`."""
    scene = build_scene(scenario) if scene is None else scene
    model, data = scene.model, mujoco.MjData(scene.model)
    scene.reset(data)
    stiction = Stiction.of(scenario, scene)
    if stiction is not None:
        stiction.reset()
    qvel = scene.indices.object_qvel
    unit = np.asarray(direction, dtype=float) / np.linalg.norm(direction)
    timestep = float(model.opt.timestep)
    reach = float(np.max(np.linalg.norm(scene.outline, axis=1)))
    force, step = 0.0, 0
    while force <= most:
        vx, vy, _, omega = data.qvel[qvel]
        if np.hypot(vx, vy) + abs(omega) * reach >= STICK_SPEED:
            return force
        step += 1
        force = rate * step * timestep
        data.qfrc_applied[qvel[:2]] = force * unit  # the anchor has xfrc_applied
        if stiction is not None:
            stiction.update(data)
        mujoco.mj_step(model, data)
    return float("nan")


def _at_rest(
    scenario: Scenario, scene: Scene | None
) -> tuple[Scene, mujoco.MjData, int, np.ndarray, np.ndarray]:
    """The scene (built if not given), a fresh MjData at its initial state, the object's
    body id, its qvel indices (x, y, yaw) and the servo's gains for its mass."""
    scene = build_scene(scenario) if scene is None else scene
    data = mujoco.MjData(scene.model)
    scene.reset(data)
    body, qvel = scene.model.body("object").id, scene.indices.object_qvel[[0, 1, 3]]
    return scene, data, body, qvel, np.array(SERVO_GAINS) * max(1.0, scene.mass / PLATFORM_MASS)


def _servo(
    scenario: Scenario,
    velocity: np.ndarray,
    yaw_rate: float,
    seconds: float,
    scene: Scene | None,
) -> tuple[np.ndarray, float]:
    """Servo the object at (velocity, yaw_rate) with an external force and torque at its
    centre of mass; their mean (fx, fy, tz) and the mean total normal force over the last half
    of `seconds`. The torque's gains are the force's scaled by J/M: the same time constants."""
    scene, data, body, qvel, (kp, ki) = _at_rest(scenario, scene)
    model = scene.model
    target = np.array([velocity[0], velocity[1], yaw_rate])
    scale = np.array([1.0, 1.0, scene.inertia / scene.mass])
    integral, wrenches, normals, contact = np.zeros(3), [], [], np.zeros(6)
    steps = int(seconds / model.opt.timestep)
    for k in range(steps):
        error = target - data.qvel[qvel]
        integral += error * model.opt.timestep
        data.xfrc_applied[body, [0, 1, 5]] = scale * (kp * error + ki * integral)
        mujoco.mj_step(model, data)
        if k > steps // 2:
            wrenches.append(data.xfrc_applied[body, [0, 1, 5]].copy())
            total = 0.0
            for c in range(data.ncon):
                mujoco.mj_contactForce(model, data, c, contact)
                total += contact[0]
            normals.append(total)
    return np.mean(wrenches, axis=0), float(np.mean(normals))
