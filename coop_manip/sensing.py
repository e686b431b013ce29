"""Sensing: each robot's own measurements, read from its own sensors.

    measurements = sense(scene, data)
    measurements.force[i]             # force robot i+1 applies to the object, world frame, N
    measurements.contact_velocity[i]  # velocity of robot i+1's attachment point, m/s

Every array has one row per robot. Row i is built from robot i's sensors alone (its wrist
force/torque sensor, the velocity, position and angular velocity of its attachment site, its
heading encoder): nothing here mixes rows, which is what makes the followers' control local.
The object's true state is read separately (`object_state`) for logging, analysis and the
`cb-ants-com` oracle, never for the local laws.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from coop_manip.scene import Scene


@dataclass(frozen=True)
class Measurements:
    """Local measurements of all robots, one row per robot (robot 1 first)."""

    force: np.ndarray  # (N, 2) force the robot applies to the object, world frame
    torque: np.ndarray  # (N,) torque about z the robot applies to the object
    contact_velocity: np.ndarray  # (N, 2) velocity of the attachment point, world frame
    angular_velocity: np.ndarray  # (N,) about z
    position: np.ndarray  # (N, 2) attachment point, world frame
    yaw: np.ndarray  # (N,) heading of the robot's base

    def row(self, i: int) -> Measurements:
        """The measurements of robot i+1 alone, as a one-row Measurements."""
        return Measurements(*(getattr(self, f)[i : i + 1] for f in self.__dataclass_fields__))


@dataclass(frozen=True)
class ObjectState:
    """True planar state of the object's centre (ground truth, not a robot's measurement)."""

    position: np.ndarray  # (2,)
    yaw: float
    velocity: np.ndarray  # (2,)
    omega: float


def sense(scene: Scene, data: mujoco.MjData) -> Measurements:
    """Read every robot's own sensors.

    The wrist force/torque sensor measures, in the wrist site's frame, the wrench that the
    robot's base exerts on its wrist; the wrist is welded to the object, so (up to the wrist's
    own tiny inertia) that is the wrench the robot applies to the object. The site frame turns
    with the robot's heading, which the robot knows from its encoder; rotating by it gives the
    force in the world frame.
    """
    ix = scene.indices
    sensordata = data.sensordata
    yaw = sensordata[ix.yaw]
    force_site = sensordata[ix.force]
    c, s = np.cos(yaw), np.sin(yaw)
    force = np.column_stack(
        [c * force_site[:, 0] - s * force_site[:, 1], s * force_site[:, 0] + c * force_site[:, 1]]
    )
    return Measurements(
        force=force,
        torque=sensordata[ix.torque][:, 2].copy(),
        contact_velocity=sensordata[ix.contact_velocity][:, :2].copy(),
        angular_velocity=sensordata[ix.angular_velocity][:, 2].copy(),
        position=sensordata[ix.position][:, :2].copy(),
        yaw=yaw.copy(),
    )


def object_state(scene: Scene, data: mujoco.MjData) -> ObjectState:
    """The object's true state from its joints."""
    q, v = data.qpos[scene.indices.object_qpos], data.qvel[scene.indices.object_qvel]
    return ObjectState(
        position=q[:2].copy(), yaw=float(q[3]), velocity=v[:2].copy(), omega=float(v[3])
    )


def robot_pose(scene: Scene, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
    """Robot base centres (N, 2) and headings (N,) in the world frame, for logging."""
    base = np.asarray(data.xpos[scene.indices.robot_body, :2]).copy()
    yaw = data.qpos[scene.indices.robot_qpos[:, 2]].copy()
    return base, yaw
