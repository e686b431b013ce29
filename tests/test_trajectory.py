"""The leader's trajectories, and the team following them in closed loop."""

from __future__ import annotations

import math

import numpy as np
import pytest

from coop_manip.agents.trajectory import make_trajectory, trapezoid, trapezoid_duration
from coop_manip.config.scenario import load_scenario
from coop_manip.record.log import read_log
from coop_manip.runner.simulation import simulate


def _path(kind: str, **kw):
    args = {"speed": 0.2, "heading": 0.0, "radius": 1.0, "waypoints": [[1, 0], [1, 1]]}
    args |= kw
    return make_trajectory(kind, **args)


@pytest.mark.parametrize("kind", ["line", "circle", "waypoints"])
def test_reference_starts_at_the_origin_and_moves_at_the_speed(kind: str) -> None:
    path = _path(kind)
    position, velocity = path.reference(0.0)
    np.testing.assert_allclose(position, 0.0, atol=1e-12)
    assert np.linalg.norm(velocity) == pytest.approx(0.2)
    times = np.linspace(0.0, 9.0, 901)
    positions = np.array([path.reference(t)[0] for t in times])
    steps = np.linalg.norm(np.diff(positions, axis=0), axis=1)
    np.testing.assert_allclose(steps[:400], 0.2 * 0.01, rtol=1e-3)  # constant speed
    assert steps.max() <= 0.2 * 0.01 * (1 + 1e-3)  # continuous, never faster


@pytest.mark.parametrize("length", [math.inf, 2.0])
def test_speed_profile_is_trapezoidal(length: float) -> None:
    """From rest at the ramp's acceleration, cruise at the speed, and (a finite leg) down to
    rest exactly at its end; the arc length is the integral of the speed."""
    times = np.linspace(0.0, 16.0, 16001)
    s, v = np.array([trapezoid(t, length, 0.2, 0.1) for t in times]).T
    assert v[0] == 0.0
    assert np.max(np.abs(np.diff(v))) <= 0.1 * 0.001 + 1e-12  # never faster than the ramp
    assert v.max() == pytest.approx(0.2)
    np.testing.assert_allclose(np.diff(s), 0.5 * (v[1:] + v[:-1]) * 0.001, atol=1e-9)
    if math.isfinite(length):
        assert trapezoid_duration(length, 0.2, 0.1) == pytest.approx(2.0 / 0.2 + 0.2 / 0.1)
        assert s[-1] == pytest.approx(2.0) and v[-1] == 0.0


def test_waypoints_stop_at_every_corner() -> None:
    path = _path("waypoints", acceleration=0.1, waypoints=[[1, 0], [1, 1]])
    assert path.duration() == pytest.approx(2 * (1.0 / 0.2 + 0.2 / 0.1))
    corner, velocity = path.reference(path.duration() / 2)
    np.testing.assert_allclose(corner, [1.0, 0.0])
    np.testing.assert_allclose(velocity, 0.0, atol=1e-12)


def test_a_short_leg_never_reaches_the_cruise_speed() -> None:
    peak = max(trapezoid(t, 0.1, 0.2, 0.1)[1] for t in np.linspace(0, 3, 3001))
    assert peak == pytest.approx(0.1, rel=1e-3)  # sqrt(a * L)
    assert trapezoid(trapezoid_duration(0.1, 0.2, 0.1), 0.1, 0.2, 0.1)[0] == pytest.approx(0.1)


def test_circle_stays_on_its_circle() -> None:
    path = _path("circle", radius=0.8, heading=math.radians(30))
    centre = 0.8 * np.array([-math.sin(math.radians(30)), math.cos(math.radians(30))])
    for t in np.linspace(0, 40, 17):
        position, velocity = path.reference(t)
        assert np.linalg.norm(position - centre) == pytest.approx(0.8)
        assert abs(np.dot(position - centre, velocity)) < 1e-12


def test_waypoints_stop_at_the_last_point() -> None:
    path = _path("waypoints", waypoints=[[1, 0], [1, 1], [1, 1]])
    position, velocity = path.reference(100.0)
    np.testing.assert_allclose(position, [1.0, 1.0])
    np.testing.assert_array_equal(velocity, 0.0)
    first_leg = 1.0 / 0.2  # no ramps (infinite acceleration): 5 s per leg
    position, velocity = path.reference(first_leg + 2.5)  # halfway up the second leg
    np.testing.assert_allclose(position, [1.0, 0.5])
    np.testing.assert_allclose(velocity, [0.0, 0.2])


def test_unknown_trajectory_is_refused() -> None:
    with pytest.raises(ValueError, match="unknown trajectory"):
        _path("spiral")


def _run(tmp_path, overrides):
    path = tmp_path / "run.mcap"
    simulate(load_scenario("cb-ants", overrides), out=path, analyse=False)
    return read_log(path)


def test_team_follows_a_circle(tmp_path) -> None:
    """Along a 1 m circle the object keeps the desired speed (3 %) and stays on the path."""
    log = _run(tmp_path, ["leader.trajectory=circle", "leader.radius=1.0", "sim.duration=16"])
    t = log.object["t"]
    late = t >= 8.0
    speed = np.linalg.norm(log.object["velocity"][late], axis=1)
    assert speed.mean() == pytest.approx(0.2, rel=0.03)
    error = np.linalg.norm(log.object["position"][late] - log.reference["position"][late], axis=1)
    assert error.max() < 0.05


def test_team_reaches_the_last_waypoint(tmp_path) -> None:
    """The object gets to the last waypoint (within leader.arrival_tolerance of it) and comes
    to rest near it.

    It overshoots the stop by several centimetres, and the way back is a stick-slip creep at
    about 1 mm/s (README, Known limits): 16 s ends it 1-5 cm from the waypoint, depending on
    how the corner's yaw swing left it."""
    overrides = [
        "leader.trajectory=waypoints",
        "leader.waypoints=[[0.6, 0.0], [0.6, 0.4]]",
        "sim.duration=16",
    ]
    log = _run(tmp_path, overrides)
    distance = np.linalg.norm(log.object["position"] - [0.6, 0.4], axis=1)
    assert distance.min() < load_scenario("cb-ants", overrides).leader.arrival_tolerance
    assert distance[-1] < 0.05
    assert np.linalg.norm(log.object["velocity"][-50:], axis=1).max() < 0.005
