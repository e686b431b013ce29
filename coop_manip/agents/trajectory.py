"""The leader's desired trajectory for the object's centre (known to the leader alone).

    path = make_trajectory("circle", speed=0.2, heading=0.0, radius=1.0, waypoints=())
    position, velocity = path.reference(t)

Every trajectory starts at rest at the object's initial centre, the origin, at t = 0, speeds
up at `acceleration` to the desired speed |v_d| and keeps it along the path; `waypoints` slows
down at the same rate to stop at its last point.

The arithmetic is compiled (numba: `path_reference`, `path_heading`, `leader_references`) on
the path packed as two float64 arrays (`Trajectory.path`, `Trajectory.legs`), so that the
leader's law and a batch of simulations (`coop_manip.runner.batch`) read it without Python;
the same operations in the same order as Python's floats, and the C library's sin, cos, sqrt
and atan2, as CPython's math module calls them.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from coop_manip.agents.jit import compiled as _compiled

TRAJECTORIES = ("line", "circle", "waypoints")
LINE, CIRCLE, WAYPOINTS = range(3)  # `path`'s kind codes, in TRAJECTORIES' order
# the packed path (`Trajectory.path`): its kind's code, speed, heading, radius, the speed
# ramps' acceleration and its number of legs (the rows of `Trajectory.legs`: x0, y0, x1, y1,
# length and duration of each non-empty straight leg of `waypoints`)
P_KIND, P_SPEED, P_HEADING, P_RADIUS, P_ACCELERATION, P_LEGS = range(6)
PATH_WIDTH, LEG_WIDTH = 6, 6


@dataclass(frozen=True)
class Trajectory:
    """A path with trapezoidal speed profiles: `reference(t)` gives the desired position and
    velocity. The speed ramps up from rest at `acceleration` and cruises at `speed`; along
    `waypoints` each straight leg ramps down to rest at its end point (a dragged object
    cannot turn a corner at speed), and the next leg starts from there."""

    kind: str
    speed: float
    heading: float  # rad, initial direction of motion
    radius: float
    points: np.ndarray  # (K, 2) polyline vertices, the origin first (waypoints)
    acceleration: float = math.inf  # m/s^2

    def reference(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Desired position (2,) and velocity (2,) of the object's centre at time t >= 0."""
        x, y, vx, vy = self.reference_xy(t)
        return np.array([x, y]), np.array([vx, vy])

    def duration(self) -> float:
        """Time at which the path ends (inf for `line` and `circle`)."""
        if self.kind != "waypoints":
            return math.inf
        return sum(leg[3] for leg in self._legs)

    def reference_xy(self, t: float) -> tuple[float, float, float, float]:
        """The same as plain floats (x, y, vx, vy): the leader calls this every step."""
        return path_reference(self.path, self.legs, t)

    def references(self, times: np.ndarray) -> np.ndarray:
        """`reference_xy` at each of `times` (K,), as a (K, 4) array (one compiled call)."""
        out = np.empty((len(times), 4))
        path_references(self.path, self.legs, np.ascontiguousarray(times, dtype=np.float64), out)
        return out

    def heading_at(self, t: float) -> float:
        """Direction of the path (rad) at time t: the tangent of a line or circle, the
        current leg of waypoints (the last leg once they end)."""
        return path_heading(self.path, self.legs, t)

    @property
    def path(self) -> np.ndarray:
        """The path packed for the compiled code (PATH_WIDTH floats: P_*)."""
        packed = self.__dict__.get("_path_cache")
        if packed is None:
            packed = np.zeros(PATH_WIDTH)
            packed[P_KIND] = TRAJECTORIES.index(self.kind)
            packed[P_SPEED], packed[P_HEADING] = self.speed, self.heading
            packed[P_RADIUS], packed[P_ACCELERATION] = self.radius, self.acceleration
            packed[P_LEGS] = len(self._legs)
            object.__setattr__(self, "_path_cache", packed)
        return packed

    @property
    def legs(self) -> np.ndarray:
        """The legs of `waypoints` packed for the compiled code, (legs, LEG_WIDTH) (at
        least one row, zeros for a path without legs)."""
        packed = self.__dict__.get("_legs_array")
        if packed is None:
            packed = np.zeros((max(len(self._legs), 1), LEG_WIDTH))
            for i, ((x0, y0), (x1, y1), length, duration) in enumerate(self._legs):
                packed[i] = x0, y0, x1, y1, length, duration
            object.__setattr__(self, "_legs_array", packed)
        return packed

    def directions(self) -> list[tuple[float, float]]:
        """The unit direction of each non-empty straight leg of `waypoints`, in order from
        the start (none for a line or a circle)."""
        return [((b[0] - a[0]) / length, (b[1] - a[1]) / length) for a, b, length, _ in self._legs]

    @property
    def _legs(self) -> list[tuple[tuple[float, float], tuple[float, float], float, float]]:
        """(start, end, length, duration) of each non-empty straight leg of `waypoints`."""
        legs = self.__dict__.get("_legs_cache")
        if legs is None:
            points = [tuple(map(float, p)) for p in self.points]
            legs = [
                (a, b, length, trapezoid_duration(length, self.speed, self.acceleration))
                for a, b in itertools.pairwise(points)
                if (length := math.dist(a, b)) > 0.0
            ]
            object.__setattr__(self, "_legs_cache", legs)
        return legs


@_compiled
def trapezoid(t: float, length: float, speed: float, acceleration: float) -> tuple[float, float]:
    """Arc length and speed at time t of a rest-to-rest move over `length` (inf: no stop)
    that accelerates at `acceleration` up to at most `speed`."""
    peak = speed
    if not math.isinf(length):
        top = math.sqrt(acceleration * length)
        peak = top if top < speed else speed  # Python's min(speed, top)
    ramp = peak / acceleration  # 0 when the acceleration is infinite
    if t < ramp:
        return 0.5 * acceleration * t * t, acceleration * t
    ramp_length = 0.5 * peak * ramp
    end_of_cruise = ramp + (length - 2.0 * ramp_length) / peak
    if t < end_of_cruise:
        return ramp_length + peak * (t - ramp), peak
    tau = t - end_of_cruise
    tau = ramp if ramp < tau else tau  # Python's min(t - end_of_cruise, ramp)
    return length - ramp_length + peak * tau - 0.5 * acceleration * tau * tau, peak - (
        acceleration * tau
    )


@_compiled
def _leg_at(path: np.ndarray, legs: np.ndarray, t: float) -> tuple[int, float]:
    """The waypoint leg under way at time t (-1 once they end) and the time into it."""
    for i in range(int(path[P_LEGS])):
        if t < legs[i, 5]:
            return i, t
        t -= legs[i, 5]
    return -1, t


@_compiled
def path_reference(
    path: np.ndarray, legs: np.ndarray, t: float
) -> tuple[float, float, float, float]:
    """The path's desired position and velocity (x, y, vx, vy) at time t (`Trajectory`)."""
    t = 0.0 if t < 0.0 else t  # Python's max(t, 0.0), -0.0 and NaN as it gives them
    speed, acceleration = path[P_SPEED], path[P_ACCELERATION]
    if path[P_KIND] == WAYPOINTS:
        leg, local = _leg_at(path, legs, t)
        if leg < 0:
            n = int(path[P_LEGS])
            if n == 0:
                return 0.0, 0.0, 0.0, 0.0
            return legs[n - 1, 2], legs[n - 1, 3], 0.0, 0.0
        x0, y0, x1, y1, length = (
            legs[leg, 0],
            legs[leg, 1],
            legs[leg, 2],
            legs[leg, 3],
            legs[leg, 4],
        )
        s, v = trapezoid(local, length, speed, acceleration)
        ux, uy = (x1 - x0) / length, (y1 - y0) / length
        return x0 + s * ux, y0 + s * uy, v * ux, v * uy
    s, v = trapezoid(t, math.inf, speed, acceleration)
    heading = path[P_HEADING]
    ux, uy = math.cos(heading), math.sin(heading)
    if path[P_KIND] == LINE:
        return s * ux, s * uy, v * ux, v * uy
    radius = path[P_RADIUS]
    nx, ny = -uy, ux  # circle: centre on the left, counter-clockwise
    theta = s / radius
    sin, cos = math.sin(theta), math.cos(theta)
    along, across = radius * sin, radius * (1.0 - cos)
    return (
        along * ux + across * nx,
        along * uy + across * ny,
        v * (cos * ux + sin * nx),
        v * (cos * uy + sin * ny),
    )


@_compiled
def path_references(path: np.ndarray, legs: np.ndarray, times: np.ndarray, out: np.ndarray) -> None:
    """`path_reference` at each of `times`, into the rows of `out` (K, 4)."""
    for j in range(times.shape[0]):
        x, y, vx, vy = path_reference(path, legs, times[j])
        out[j, 0], out[j, 1], out[j, 2], out[j, 3] = x, y, vx, vy


@_compiled
def path_heading(path: np.ndarray, legs: np.ndarray, t: float) -> float:
    """The path's direction (rad) at time t (`Trajectory.heading_at`)."""
    kind = path[P_KIND]
    if kind == LINE:
        return path[P_HEADING]
    t = 0.0 if t < 0.0 else t
    if kind == CIRCLE:
        s, _ = trapezoid(t, math.inf, path[P_SPEED], path[P_ACCELERATION])
        return path[P_HEADING] + s / path[P_RADIUS]
    n = int(path[P_LEGS])
    if n == 0:
        return path[P_HEADING]
    leg, _ = _leg_at(path, legs, t)
    if leg < 0:
        leg = n - 1
    return math.atan2(legs[leg, 3] - legs[leg, 1], legs[leg, 2] - legs[leg, 0])


@_compiled
def leader_references(
    path: np.ndarray,
    legs: np.ndarray,
    t: float,
    dt: float,
    feedforward: bool,
    path_yaw: bool,
    servo_damping: bool,
    yaw_reference: float,
    out: np.ndarray,
) -> None:
    """The path's values at t that the leader's law reads (`controllers.Leader.references`),
    into `out` (8): its position and velocity, its velocity at t + dt (with feedforward, else
    0), the heading to hold (the path's at t in `path` mode, else `yaw_reference`) and the
    path's heading at t + dt (`path` mode with the servo damping, else 0)."""
    px, py, pvx, pvy = path_reference(path, legs, t)
    out[0], out[1], out[2], out[3] = px, py, pvx, pvy
    out[4] = out[5] = 0.0
    if feedforward:
        _, _, qvx, qvy = path_reference(path, legs, t + dt)
        out[4], out[5] = qvx, qvy
    out[6] = path_heading(path, legs, t) if path_yaw else yaw_reference
    out[7] = path_heading(path, legs, t + dt) if path_yaw and servo_damping else 0.0


def trapezoid_duration(length: float, speed: float, acceleration: float) -> float:
    """Duration of `trapezoid` over a finite length."""
    peak = min(speed, math.sqrt(acceleration * length))
    return length / peak + peak / acceleration


def make_trajectory(
    kind: str,
    *,
    speed: float,
    heading: float,
    radius: float,
    waypoints: Sequence[Sequence[float]],
    acceleration: float = math.inf,
) -> Trajectory:
    """Build a trajectory; `heading` in radians, `acceleration` of the speed ramps."""
    if kind not in TRAJECTORIES:
        raise ValueError(f"unknown trajectory {kind!r} (known: {', '.join(TRAJECTORIES)})")
    points = np.vstack([np.zeros((1, 2)), np.asarray(waypoints, dtype=float).reshape(-1, 2)])
    if kind == "waypoints" and len(points) > 1 and np.linalg.norm(points[1] - points[0]) > 0:
        first = points[1] - points[0]
        heading = math.atan2(first[1], first[0])
    return Trajectory(
        kind=kind,
        speed=speed,
        heading=heading,
        radius=radius,
        points=points,
        acceleration=acceleration,
    )


def leader_trajectory(leader) -> Trajectory:
    """The path a scenario's `[leader]` section describes (`make_trajectory` on its keys)."""
    return make_trajectory(
        leader.trajectory,
        speed=leader.speed,
        heading=math.radians(leader.heading),
        radius=leader.radius,
        waypoints=leader.waypoints,
        acceleration=leader.acceleration,
    )
