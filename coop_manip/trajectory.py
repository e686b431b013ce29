"""The leader's desired trajectory for the object's centre (known to the leader alone).

    path = make_trajectory("circle", speed=0.2, heading=0.0, radius=1.0, waypoints=())
    position, velocity = path.reference(t)

Every trajectory starts at the object's initial centre, the origin, at t = 0 and moves at the
desired speed |v_d| along the path; `waypoints` stops at its last point.
"""

from __future__ import annotations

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
        s = self.speed * max(t, 0.0)  # arc length travelled
        u = np.array([math.cos(self.heading), math.sin(self.heading)])
        if self.kind == "line":
            return s * u, self.speed * u
        if self.kind == "circle":
            n = np.array([-u[1], u[0]])  # centre on the left: counter-clockwise
            theta = s / self.radius
            position = self.radius * (math.sin(theta) * u + (1.0 - math.cos(theta)) * n)
            velocity = self.speed * (math.cos(theta) * u + math.sin(theta) * n)
            return position, velocity
        segments = np.diff(self.points, axis=0)
        lengths = np.linalg.norm(segments, axis=1)
        for start, segment, length in zip(self.points[:-1], segments, lengths, strict=True):
            if length == 0.0:
                continue
            if s <= length:
                direction = segment / length
                return start + s * direction, self.speed * direction
            s -= length
        return self.points[-1].copy(), np.zeros(2)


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
