"""Calibration: measure the object's resistance in the physics, with the robots idle.

    resistance, normal = drive_object(load_scenario("cb-ants"), velocity=[0.2, 0.0])

An external force (MuJoCo's xfrc_applied on the object) servos the object at a constant
velocity; at steady state that force is exactly the resistance: mu_k*M*g for the slab on the
floor, mu_v*|v| for the platform. The contact normal force is returned too (it must be M*g:
the robots carry none of the weight). tests/test_physics.py and tools/paper_table.py use it.
"""

from __future__ import annotations

import mujoco
import numpy as np

from coop_manip.scenario import Scenario
from coop_manip.scene import build_scene

SERVO_GAINS = (400.0, 4000.0)  # proportional N s/m, integral N/m: stiff enough for 50 kg


def drive_object(
    scenario: Scenario, velocity: np.ndarray, *, seconds: float = 4.0
) -> tuple[float, float]:
    """Mean magnitude of the force that drives the object at `velocity` (2,), and the mean
    total contact normal force, both over the last half of `seconds`."""
    scene = build_scene(scenario)
    model, data = scene.model, mujoco.MjData(scene.model)
    scene.reset(data)
    body, qvel = model.body("object").id, scene.indices.object_qvel
    velocity = np.asarray(velocity, dtype=float)
    integral, forces, normals, wrench = np.zeros(2), [], [], np.zeros(6)
    steps = int(seconds / model.opt.timestep)
    kp, ki = SERVO_GAINS
    for k in range(steps):
        error = velocity - data.qvel[qvel[:2]]
        integral += error * model.opt.timestep
        data.xfrc_applied[body, :2] = kp * error + ki * integral
        mujoco.mj_step(model, data)
        if k > steps // 2:
            forces.append(data.xfrc_applied[body, :2].copy())
            total = 0.0
            for c in range(data.ncon):
                mujoco.mj_contactForce(model, data, c, wrench)
                total += wrench[0]
            normals.append(total)
    return float(np.linalg.norm(np.mean(forces, axis=0))), float(np.mean(normals))
