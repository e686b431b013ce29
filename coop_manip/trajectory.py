"""The leader's desired trajectory for the object's centre (known to the leader alone).

    path = make_trajectory("circle", speed=0.2, heading=0.0, radius=1.0, waypoints=())
    position, velocity = path.reference(t)

Every trajectory starts at the object's initial centre, the origin, at t = 0 and moves at the
desired speed |v_d| along the path; `waypoints` stops at its last point.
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
    """A path at constant speed: `reference(t)` gives the desired position and velocity."""

    kind: str
    speed: float
    heading: float  # rad, initial direction of motion
    radius: float
    points: np.ndarray  # (K, 2) polyline vertices, the origin first (waypoints)

    def reference(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Desired position (2,) and velocity (2,) of the object's centre at time t >= 0."""
        x, y, vx, vy = self.reference_xy(t)
        return np.array([x, y]), np.array([vx, vy])

    def reference_xy(self, t: float) -> tuple[float, float, float, float]:
        """The same as plain floats (x, y, vx, vy): the leader calls this every step."""
        s = self.speed * max(t, 0.0)  # arc length travelled
        ux, uy = math.cos(self.heading), math.sin(self.heading)
        if self.kind == "line":
            return s * ux, s * uy, self.speed * ux, self.speed * uy
        if self.kind == "circle":
            nx, ny = -uy, ux  # centre on the left: counter-clockwise
            theta = s / self.radius
            sin, cos = math.sin(theta), math.cos(theta)
            along, across = self.radius * sin, self.radius * (1.0 - cos)
            return (
                along * ux + across * nx,
                along * uy + across * ny,
                self.speed * (cos * ux + sin * nx),
                self.speed * (cos * uy + sin * ny),
            )
        for (x0, y0), (x1, y1), length in self._segments:
            if s <= length:
                f = s / length
                return (
                    x0 + f * (x1 - x0),
                    y0 + f * (y1 - y0),
                    self.speed * (x1 - x0) / length,
                    self.speed * (y1 - y0) / length,
                )
            s -= length
        x, y = self.points[-1]
        return float(x), float(y), 0.0, 0.0

    @property
    def _segments(self) -> list[tuple[tuple[float, float], tuple[float, float], float]]:
        segments = self.__dict__.get("_segment_cache")
        if segments is None:
            points = [tuple(map(float, p)) for p in self.points]
            segments = [(a, b, math.dist(a, b)) for a, b in itertools.pairwise(points)]
            segments = [segment for segment in segments if segment[2] > 0.0]
            object.__setattr__(self, "_segment_cache", segments)
        return segments


def make_trajectory(
    kind: str,
    *,
    speed: float,
    heading: float,
    radius: float,
    waypoints: Sequence[Sequence[float]],
) -> Trajectory:
    """Build a trajectory; `heading` in radians."""
    if kind not in TRAJECTORIES:
        raise ValueError(f"unknown trajectory {kind!r} (known: {', '.join(TRAJECTORIES)})")
    points = np.vstack([np.zeros((1, 2)), np.asarray(waypoints, dtype=float).reshape(-1, 2)])
    if kind == "waypoints" and len(points) > 1 and np.linalg.norm(points[1] - points[0]) > 0:
        first = points[1] - points[0]
        heading = math.atan2(first[1], first[0])
    return Trajectory(kind=kind, speed=speed, heading=heading, radius=radius, points=points)
