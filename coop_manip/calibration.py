"""Calibration: measure the object's resistance in the physics, with the robots idle.

    resistance, normal = drive_object(load_scenario("cb-ants"), velocity=[0.2, 0.0])
    torque, normal = spin_object(load_scenario("cb-ants"), yaw_rate=0.5)

An external force (MuJoCo's xfrc_applied on the object) servos the object at a constant
velocity (or an external torque at a constant yaw rate); at steady state that force is exactly
the resistance: mu_k*M*g for the slab on the floor, mu_v*|v| for the platform. The contact
normal force is returned too (it must be M*g: the robots carry none of the weight).
tests/test_physics.py and tools/paper_table.py use it.
"""

from __future__ import annotations

import mujoco
import numpy as np

from coop_manip.scenario import Scenario
from coop_manip.scene import Scene, build_scene

SERVO_GAINS = (400.0, 4000.0)  # proportional N s/m, integral N/m: stiff enough for 50 kg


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
    scene = build_scene(scenario) if scene is None else scene
    model, data = scene.model, mujoco.MjData(scene.model)
    scene.reset(data)
    body, qvel = model.body("object").id, scene.indices.object_qvel[[0, 1, 3]]
    target = np.array([velocity[0], velocity[1], yaw_rate])
    scale = np.array([1.0, 1.0, scene.inertia / scene.mass])
    kp, ki = SERVO_GAINS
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
