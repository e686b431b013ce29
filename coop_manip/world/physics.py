"""What acts on the physics every step besides MuJoCo's own step: the robots' motor commands
written to their actuators (`actuate`) and the floor's static friction (`Stiction`).

    stiction = Stiction.of(scenario, scene)    # None where object.mu_s <= mu_k
    stiction.reset()                           # at rest: sticking
    ...                                        # every physics step:
    actuate(scene, data, command)              # the team's motor commands (N, 6)
    stiction.update(data)                      # brake or release for the coming step
    mujoco.mj_step(scene.model, data)

`runner.episode.Episode` calls them each step, `world.calibration.break_away` the static
friction; `world.scene` builds the model they act on.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from coop_manip.config.automatic import static_friction, sticks
from coop_manip.config.scenario import Scenario
from coop_manip.world.scene import Scene, skid_geoms


def actuate(scene: Scene, data: mujoco.MjData, command: np.ndarray) -> None:
    """Write the motor commands (N, 6) to the robots' actuators (MuJoCo clamps them to
    their ranges)."""
    scene.indices.ctrl_view(data)[:] = command


# Static friction (object.mu_s, `Stiction`): the object sticks once its fastest point moves
# slower than STICK_SPEED, and a brake then holds it: dampers on its own joints of
# STICK_DAMPING times its mass (and inertia) per second, integrated implicitly by MuJoCo,
# until they and the skids' own friction would need more than the static friction.
STICK_SPEED = 1e-3  # m/s
STICK_DAMPING = 1e6  # 1/s


class Stiction:
    """Static friction above kinetic, which MuJoCo's contacts lack (they creep under any
    pull: 0.15 mm/s per newton on the default slab). Before each physics step: while the
    object sticks, a brake (STICK_DAMPING on its x, y and yaw joints) holds it still; once
    holding it (the brake and the skids' own friction) takes more than static friction,
    (F/F_s)^2 + (T/T_s)^2 > 1 with F_s = mu_s*M*g and T_s = F_s times the skids' mean
    distance from the centre of mass (a uniform contact's limit surface, taken as an
    ellipse), the brake lets go and the skids' mu_k*M*g is the friction. It sticks again
    once it has slid and its fastest point (|v| + |omega| rho_max) has slowed below
    STICK_SPEED. Measured: tests/test_physics.py (break-away within 0.05 % of mu_s*M*g).
    Only scenes whose mu_s exceeds mu_k carry one (`Stiction.of`); it costs a few floats a
    step, and a sum over the contacts while sticking (MuJoCo's noslip solver, which makes
    the contacts themselves stick, took 27x the step at N = 100 and 250x at N = 1000)."""

    def __init__(self, scenario: Scenario, scene: Scene) -> None:
        model = scene.model
        skids = skid_geoms(model)
        com = np.asarray(scenario.object.com_offset, dtype=float)
        distance = np.linalg.norm(model.geom_pos[skids, :2] - com, axis=1)
        weight = scenario.object.mass * scenario.sim.gravity
        self.force_limit = static_friction(scenario) * weight  # F_s
        self.torque_limit = self.force_limit * float(np.mean(distance))  # T_s
        self.reach = float(np.max(np.linalg.norm(model.geom_pos[skids, :2], axis=1)))
        self.is_skid = np.zeros(model.ngeom, dtype=bool)
        self.is_skid[skids] = True
        self.model, self.qvel = model, scene.indices.object_qvel
        self.qpos = scene.indices.object_qpos
        self.dofs = self.qvel[[0, 1, 3]]
        self.free = model.dof_damping[self.dofs].copy()
        mass, inertia = scenario.object.mass, scene.inertia
        self.brake = np.array([mass, mass, inertia]) * STICK_DAMPING + self.free
        self.com = (float(com[0]), float(com[1]))
        self.sticking = False
        self.slid = False  # since breaking away, faster than STICK_SPEED

    @classmethod
    def of(cls, scenario: Scenario, scene: Scene) -> Stiction | None:
        """The scene's static friction, or None where mu_s = mu_k (nothing to add)."""
        if not sticks(scenario):
            return None
        return cls(scenario, scene)

    def reset(self) -> None:
        """At rest: sticking."""
        self._stick(True)

    def update(self, data: mujoco.MjData) -> None:
        """Brake or release for the coming step, from the object's motion now."""
        vx, vy, _, omega = data.qvel[self.qvel].tolist()
        if self.sticking:  # what held it in the last step, about the centre of mass
            brake_x, brake_y, brake_yaw = self.brake.tolist()
            fx, fy = -brake_x * vx, -brake_y * vy
            x, y, _, yaw = data.qpos[self.qpos].tolist()
            c, s = math.cos(yaw), math.sin(yaw)
            cx = x + c * self.com[0] - s * self.com[1]  # the centre of mass, world frame
            cy = y + s * self.com[0] + c * self.com[1]
            torque = -brake_yaw * omega - ((cx - x) * fy - (cy - y) * fx)
            friction = self._friction(data, cx, cy)  # the skids' share
            fx, fy, torque = fx + friction[0], fy + friction[1], torque + friction[2]
            load = (fx * fx + fy * fy) / self.force_limit**2 + (torque / self.torque_limit) ** 2
            if load > 1.0:  # more than static friction holds: it slides (mu_k, the skids')
                self._stick(False)
            return
        slow = math.hypot(vx, vy) + abs(omega) * self.reach < STICK_SPEED
        self.slid = self.slid or not slow
        if slow and self.slid:
            self._stick(True)

    def _friction(self, data: mujoco.MjData, cx: float, cy: float) -> tuple[float, float, float]:
        """The floor's friction on the skids in the last step (force x, y and its moment
        about (cx, cy)), from the contacts' constraint forces (elliptic cones: the rows after
        each contact's normal are its two tangents)."""
        count = data.ncon
        if not count:
            return 0.0, 0.0, 0.0
        contact = data.contact
        geom1, geom2 = contact.geom1[:count], contact.geom2[:count]
        sign = np.where(self.is_skid[geom2], 1.0, np.where(self.is_skid[geom1], -1.0, 0.0))
        address, frame = contact.efc_address[:count], contact.frame[:count]
        force = data.efc_force
        tangential = (force[address + 1] * sign)[:, None] * frame[:, 3:5]
        tangential += (force[address + 2] * sign)[:, None] * frame[:, 6:8]
        at = contact.pos[:count, :2] - (cx, cy)
        fx, fy = tangential.sum(axis=0).tolist()
        moment = float(np.sum(at[:, 0] * tangential[:, 1] - at[:, 1] * tangential[:, 0]))
        return fx, fy, moment

    def _stick(self, sticking: bool) -> None:
        self.sticking, self.slid = sticking, False
        self.model.dof_damping[self.dofs] = self.brake if sticking else self.free
