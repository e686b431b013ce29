"""Sensing: each robot's own measurements, read from its own sensors.

    measurements = sense(scene, data)
    measurements.force[i]             # force robot i+1 applies to the object, world frame, N
    measurements.contact_velocity[i]  # velocity of robot i+1's attachment point, m/s

Every array has one row per robot. Row i is built from robot i's sensors alone (its wrist
force/torque sensor, the velocity, position and angular velocity of its attachment site, its
heading encoder, its motors' output, the object's motion where it holds it): nothing here
mixes rows, which is what makes the followers' control local.
The object's true state is read separately (`object_state`) for logging, analysis and the
`cb-ants-com` oracle, never for the local laws.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, fields, replace
from typing import NamedTuple

import mujoco
import numpy as np

from coop_manip.world.scene import Scene


@dataclass(slots=True)
class Measurements:
    """Local measurements of all robots, one row per robot (robot 1 first).

    `load` is the sum of squares of every reading (the loop's one-number blow-up check)."""

    force_site: np.ndarray  # (N, 2) force on the object in the robot's wrist frame
    torque: np.ndarray  # (N,) torque about z the robot applies to the object
    contact_velocity: np.ndarray  # (N, 2) velocity of the attachment point, world frame
    angular_velocity: np.ndarray  # (N,) about z
    position: np.ndarray  # (N, 2) attachment point, world frame
    yaw: np.ndarray  # (N,) heading of the robot's base
    motor: np.ndarray  # (N, 3) what the base's own motors applied: force x, y (world), torque z
    # the object's motion where the robot holds it (the object's side of the mount): the
    # followers' laws read these (models/robot/holonomic_robot.xml says why)
    attachment_velocity: np.ndarray  # (N, 2) world frame
    attachment_omega: np.ndarray  # (N,) about z
    load: float = 0.0
    # the (N, SENSOR_WIDTH) sensor block the arrays above are views of, where they are
    block: np.ndarray | None = None

    def as_block(self) -> np.ndarray:
        """The (N, SENSOR_WIDTH) sensor block: `block` where the arrays are its views, else
        one built from them (the columns no reading uses left at zero)."""
        if self.block is not None:
            return self.block
        block = np.zeros((len(self.yaw), SENSOR_WIDTH))
        for name, columns in COLUMNS.items():
            block[:, columns] = getattr(self, name)
        return block

    @property
    def force(self) -> np.ndarray:
        """(N, 2) force each robot applies to the object, in the world frame (`world_force`;
        computed on use: the laws do not need it)."""
        return world_force(self.force_site, self.yaw)


def world_force(force_site: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """Wrist readings (..., N, 2) turned by their robots' headings (..., N) into the world
    frame: what each robot knows from its own sensor and encoder (any number of ticks)."""
    c, s = np.cos(yaw), np.sin(yaw)
    fx, fy = force_site[..., 0], force_site[..., 1]
    return np.stack([c * fx - s * fy, s * fx + c * fy], axis=-1)


class ObjectState(NamedTuple):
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
    with the robot's heading, which the robot knows from its encoder; `Measurements.force`
    rotates by it into the world frame.
    """
    return measurements_from(data.sensordata[scene.indices.sensors])  # one gather


# Columns of a robot's row of the (N, SENSOR_WIDTH) sensor block (`SceneIndices.sensors`) that the
# measurements use: force x, y (wrist frame), torque z, contact velocity x, y, angular
# velocity z, position x, y, heading, motor force x, y and torque z, the attachment's velocity
# x, y and angular velocity z.
FORCE_SITE, TORQUE, CONTACT_VELOCITY = slice(0, 2), 5, slice(6, 8)
ANGULAR_VELOCITY, POSITION, HEADING = 11, slice(12, 14), 15
MOTOR, ATTACHMENT_VELOCITY, ATTACHMENT_OMEGA = slice(16, 19), slice(19, 21), 24
SENSOR_WIDTH = 25
COLUMNS = {
    "force_site": FORCE_SITE,
    "torque": TORQUE,
    "contact_velocity": CONTACT_VELOCITY,
    "angular_velocity": ANGULAR_VELOCITY,
    "position": POSITION,
    "yaw": HEADING,
    "motor": MOTOR,
    "attachment_velocity": ATTACHMENT_VELOCITY,
    "attachment_omega": ATTACHMENT_OMEGA,
}


def measurements_from(block: np.ndarray) -> Measurements:
    """Measurements from a fresh (..., N, SENSOR_WIDTH) sensor block (see
    `SceneIndices.sensors`; the leading axes: several simulations' blocks at once)."""
    views = {name: block[..., columns] for name, columns in COLUMNS.items()}
    return Measurements(**views, load=sensor_load(block.ravel()), block=block)


class SensorReader:
    """`sense` for the loop: the same measurements, read every physics step from one `data`.

    Where the robots' sensors are one contiguous block of data.sensordata, `read()` hands out
    one `Measurements` of views into it (no copy; valid until the next mj_step, so the loop
    must not keep it; a `SensorPipeline` keeps copies of its own); any other layout gives
    `sense`'s own copy.
    """

    def __init__(self, scene: Scene, data: mujoco.MjData) -> None:
        self.scene = scene
        self.data = data
        block = scene.indices.sensor_view(data)
        self.live = None if block is None else measurements_from(block)
        self.flat = None if block is None else block.reshape(-1)  # a view: the load's input

    def read(self) -> Measurements:
        """This step's measurements (see the class)."""
        live = self.live
        if live is None:
            return sense(self.scene, self.data)
        flat = self.flat
        live.load = sensor_load(flat)
        return live


SMALL_BLOCK = 1024  # sensor values (64 robots) up to which `sensor_load` uses the BLAS dot


def sensor_load(flat: np.ndarray) -> float:
    """The sum of squares of every reading (`Measurements.load`, the blow-up check).

    A few robots: ndarray.dot (BLAS, the least call overhead). More: einsum, which never
    starts threads (OpenBLAS runs its dot on threads above 10^4 values, which on a busy
    machine stalls each physics step for milliseconds and competes with MuJoCo for the cores).
    """
    if flat.size <= SMALL_BLOCK:
        return float(flat.dot(flat))
    return float(np.einsum("i,i->", flat, flat))


class StateReader:
    """The object's true state and the robots' poses, read from one `data` (for logging, the
    analysis and the `cb-ants-com` oracle; never for the local laws). It keeps views of
    data.qpos, qvel and xpos: an MjData attribute makes a new array on every access, which
    costs more than the read itself every log tick."""

    def __init__(self, scene: Scene, data: mujoco.MjData) -> None:
        ix = scene.indices
        self.qpos, self.qvel, self.xpos = data.qpos, data.qvel, data.xpos
        self.object_qpos, self.object_qvel = ix.object_qpos, ix.object_qvel
        self.robot_body, self.robot_yaw = ix.robot_body, ix.robot_qpos[:, 2]

    def object(self) -> ObjectState:
        """Position and velocity of the outline's centroid (the body's origin; see
        `com_velocity` for the centre of mass), from the object's joints."""
        q, v = self.qpos[self.object_qpos], self.qvel[self.object_qvel]  # copies
        return ObjectState(position=q[:2], yaw=float(q[3]), velocity=v[:2], omega=float(v[3]))


def object_state(scene: Scene, data: mujoco.MjData) -> ObjectState:
    """The object's true state (`StateReader.object`)."""
    return StateReader(scene, data).object()


_ROW_FIELDS = tuple(f for f in fields(Measurements) if f.name not in ("load", "block"))


# the pipeline's streams: `SensorPipeline.rng` is SeedSequence([seed, 1]) itself (the velocity
# and force noise, as before); each later stage draws from a child of it of its own, so that
# turning one stage on changes no other stage's draws
GYRO_BIAS_STREAM, GYRO_STREAM, HEADING_STREAM, TORQUE_STREAM, MOTOR_STREAM = range(5)


class SensorPipeline:
    """What the robots' sensors get wrong, stage by stage (each robot's row on its own):

    sensor -> bias (velocity offset; each robot's gyro bias) -> noise (Gaussian, seeded) ->
    stuck rows (frozen at their value when they stuck) -> delay (`latency`, whole physics steps).

    Bias: `bias` (m/s, x and y) on both velocity readings of every robot; on both gyro
    readings (`angular_velocity`, `attachment_omega`) robot i's own constant bias,
    `gyro_bias` + N(0, `gyro_bias_spread`^2) drawn once per robot from its own stream.
    Noise, a fresh draw per reading handed out (one per call, i.e. per controller update):
    `velocity_noise` one error per robot on both velocity readings, `force_noise` on the
    wrist force (x, y), `gyro_noise` one error per robot on both gyro readings (one gyro per
    robot: the two readings are the same rigid mount's rate, and their difference, the
    weld's twist rate, stays exact, as the velocities'), `heading_noise` on the heading
    encoder (`yaw`, which also turns the wrist force into the world frame), `torque_noise` on
    the wrist torque, `motor_noise` (force, torque) on the motor readings (x, y; torque).
    Every draw is independent of the readings and of the other rows.

    With every stage off it hands the measurements through untouched and draws nothing.
    """

    def __init__(
        self,
        *,
        force_noise: float,
        velocity_noise: float,
        bias: tuple[float, float],
        latency: float,
        timestep: float,
        seed: int,
        gyro_noise: float = 0.0,
        gyro_bias: float = 0.0,
        gyro_bias_spread: float = 0.0,
        heading_noise: float = 0.0,
        torque_noise: float = 0.0,
        motor_noise: tuple[float, float] = (0.0, 0.0),
    ) -> None:
        self.force_noise = force_noise
        self.velocity_noise = velocity_noise
        self.bias = np.asarray(bias, dtype=float)
        self.gyro_noise = gyro_noise
        self.gyro_bias = gyro_bias
        self.gyro_bias_spread = gyro_bias_spread
        self.heading_noise = heading_noise
        self.torque_noise = torque_noise
        force, torque = motor_noise
        self.motor_noise = np.array([force, force, torque], dtype=float)  # x, y, torque
        self.delay = round(latency / timestep)
        self.seed = np.random.SeedSequence([seed, 1])
        self.rng = np.random.default_rng(self.seed)  # its own stream, independent of others
        self.streams: dict[int, np.random.Generator] = {}
        self.gyro_offsets: np.ndarray | None = None  # each robot's gyro bias, once drawn
        self.frozen: dict[int, tuple[np.ndarray, ...]] = {}
        self.history: deque[Measurements] = deque(maxlen=self.delay + 1)
        self.first_stages = force_noise > 0 or velocity_noise > 0 or bool(np.any(self.bias))
        self.gyro = gyro_noise > 0 or gyro_bias != 0 or gyro_bias_spread > 0
        self.noisy = (
            self.first_stages
            or self.gyro
            or heading_noise > 0
            or torque_noise > 0
            or bool(np.any(self.motor_noise))
        )

    @property
    def active(self) -> bool:
        return self.noisy or self.delay > 0 or bool(self.frozen)

    def stream(self, stage: int) -> np.random.Generator:
        """The stage's own stream (`*_STREAM`), a child of the pipeline's seed."""
        rng = self.streams.get(stage)
        if rng is None:
            child = np.random.SeedSequence(self.seed.entropy, spawn_key=(stage,))
            rng = self.streams[stage] = np.random.default_rng(child)
        return rng

    def gyro_biases(self, n: int) -> np.ndarray:
        """(n,) each robot's constant gyro bias, rad/s (drawn on first use, then kept)."""
        if self.gyro_offsets is None:
            offsets = np.full(n, float(self.gyro_bias))
            if self.gyro_bias_spread > 0:
                offsets += self.stream(GYRO_BIAS_STREAM).normal(0.0, self.gyro_bias_spread, n)
            self.gyro_offsets = offsets
        return self.gyro_offsets

    def freeze(self, row: int) -> None:
        """Robot row+1's sensors stick at the value they give next."""
        self.frozen.setdefault(row, ())

    def __call__(self, measured: Measurements) -> Measurements:
        """What the controllers see this step. `measured` (the sensors' true readings, which
        the log keeps; possibly views valid for this step only) is left as it is: every stage
        writes into arrays of its own, and what the delay keeps is copied."""
        if not self.active:
            return measured
        seen = replace(measured, block=None)  # its arrays are no longer views of one block
        if self.noisy:
            n = len(measured.yaw)
            # one velocity error per robot, on both of its velocity readings (added, as
            # before, whenever a first stage is on: + 0.0 turns -0.0 into 0.0)
            if self.first_stages:
                error = np.broadcast_to(self.bias, (n, 2))
                if self.velocity_noise > 0:
                    error = error + self.rng.normal(0.0, self.velocity_noise, (n, 2))
                seen.contact_velocity = measured.contact_velocity + error
                seen.attachment_velocity = measured.attachment_velocity + error
            if self.force_noise > 0:
                seen.force_site = measured.force_site + self.rng.normal(
                    0.0, self.force_noise, (n, 2)
                )
            if self.gyro:  # one gyro error per robot, on both of its gyro readings
                spin = self.gyro_biases(n)
                if self.gyro_noise > 0:
                    spin = spin + self.stream(GYRO_STREAM).normal(0.0, self.gyro_noise, n)
                seen.angular_velocity = measured.angular_velocity + spin
                seen.attachment_omega = measured.attachment_omega + spin
            if self.heading_noise > 0:
                seen.yaw = measured.yaw + self.stream(HEADING_STREAM).normal(
                    0.0, self.heading_noise, n
                )
            if self.torque_noise > 0:
                seen.torque = measured.torque + self.stream(TORQUE_STREAM).normal(
                    0.0, self.torque_noise, n
                )
            if np.any(self.motor_noise):
                seen.motor = measured.motor + self.motor_noise * self.stream(
                    MOTOR_STREAM
                ).standard_normal((n, 3))
        if self.frozen or self.delay:
            for f in _ROW_FIELDS:
                if getattr(seen, f.name) is getattr(measured, f.name):
                    setattr(seen, f.name, getattr(measured, f.name).copy())
        for row, values in self.frozen.items():
            if not values:  # first reading after sticking: remember it
                self.frozen[row] = values = tuple(
                    np.array(getattr(seen, f.name)[row]) for f in _ROW_FIELDS
                )
            for f, value in zip(_ROW_FIELDS, values, strict=True):
                getattr(seen, f.name)[row] = value  # rows of this step's own copy
        if self.delay == 0:
            return seen
        self.history.append(seen)
        return self.history[0]


def com_velocity(state: ObjectState, com_offset: tuple[float, float]) -> np.ndarray:
    """Velocity of the centre of mass, `com_offset` from the centroid in the object frame:
    v + omega x R(yaw) d (what eq. 9's oracle is given)."""
    dx, dy = com_offset
    if not (dx or dy):
        return state.velocity
    c, s = np.cos(state.yaw), np.sin(state.yaw)
    rx, ry = c * dx - s * dy, s * dx + c * dy
    return state.velocity + state.omega * np.array([-ry, rx])
