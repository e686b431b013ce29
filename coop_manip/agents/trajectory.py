"""The leader's desired trajectory for the object's centre (known to the leader alone).

    path = make_trajectory("circle", speed=0.2, heading=0.0, radius=1.0, waypoints=())
    position, velocity = path.reference(t)

Every trajectory starts at rest at the object's initial centre, the origin, at t = 0, speeds
up at `acceleration` to the desired speed |v_d| and keeps it along the path; `waypoints` slows
down at the same rate to stop at its last point.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

TRAJECTORIES = ("line", "circle", "waypoints")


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
        t = max(t, 0.0)
        if self.kind == "waypoints":
            leg, local = self._leg_at(t)
            if leg is None:
                x, y = self.points[-1]
                return float(x), float(y), 0.0, 0.0
            (x0, y0), (x1, y1), length, _ = leg
            s, v = trapezoid(local, length, self.speed, self.acceleration)
            ux, uy = (x1 - x0) / length, (y1 - y0) / length
            return x0 + s * ux, y0 + s * uy, v * ux, v * uy
        s, v = trapezoid(t, math.inf, self.speed, self.acceleration)
        ux, uy = math.cos(self.heading), math.sin(self.heading)
        if self.kind == "line":
            return s * ux, s * uy, v * ux, v * uy
        nx, ny = -uy, ux  # circle: centre on the left, counter-clockwise
        theta = s / self.radius
        sin, cos = math.sin(theta), math.cos(theta)
        along, across = self.radius * sin, self.radius * (1.0 - cos)
        return (
            along * ux + across * nx,
            along * uy + across * ny,
            v * (cos * ux + sin * nx),
            v * (cos * uy + sin * ny),
        )

    def heading_at(self, t: float) -> float:
        """Direction of the path (rad) at time t: the tangent of a line or circle, the
        current leg of waypoints (the last leg once they end)."""
        if self.kind == "line":
            return self.heading
        if self.kind == "circle":
            s, _ = trapezoid(max(t, 0.0), math.inf, self.speed, self.acceleration)
            return self.heading + s / self.radius
        if not self._legs:
            return self.heading
        leg, _ = self._leg_at(max(t, 0.0))
        (x0, y0), (x1, y1), _, _ = leg if leg is not None else self._legs[-1]
        return math.atan2(y1 - y0, x1 - x0)

    def directions(self) -> list[tuple[float, float]]:
        """The unit direction of each non-empty straight leg of `waypoints`, in order from
        the start (none for a line or a circle)."""
        return [((b[0] - a[0]) / length, (b[1] - a[1]) / length) for a, b, length, _ in self._legs]

    def _leg_at(self, t: float) -> tuple[tuple | None, float]:
        """The waypoint leg under way at time t and the time into it (None once they end)."""
        for leg in self._legs:
            if t < leg[3]:
                return leg, t
            t -= leg[3]
        return None, t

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


def trapezoid(t: float, length: float, speed: float, acceleration: float) -> tuple[float, float]:
    """Arc length and speed at time t of a rest-to-rest move over `length` (inf: no stop)
    that accelerates at `acceleration` up to at most `speed`."""
    peak = speed if math.isinf(length) else min(speed, math.sqrt(acceleration * length))
    ramp = peak / acceleration  # 0 when the acceleration is infinite
    if t < ramp:
        return 0.5 * acceleration * t * t, acceleration * t
    ramp_length = 0.5 * peak * ramp
    end_of_cruise = ramp + (length - 2.0 * ramp_length) / peak
    if t < end_of_cruise:
        return ramp_length + peak * (t - ramp), peak
    tau = min(t - end_of_cruise, ramp)
    return length - ramp_length + peak * tau - 0.5 * acceleration * tau * tau, peak - (
        acceleration * tau
    )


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
