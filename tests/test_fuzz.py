"""Property tests: odd inputs end in a clear error or a valid result, never a traceback."""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from laws_by_row import cb_ants_local, p_ants

from coop_manip.agents.controllers import Leader, SharedConstants
from coop_manip.agents.trajectory import make_trajectory
from coop_manip.cli.main import main
from coop_manip.config.scenario import SCHEMA, ScenarioError, load_scenario
from coop_manip.geometry import shapes

# The number of examples comes from the profile (tests/conftest.py): 150 in CI, 2000 in
# `make fuzz`.
FAST = settings(deadline=None, suppress_health_check=[HealthCheck.too_slow])

toml_values = st.one_of(
    st.integers(-(10**12), 10**12),
    st.floats(allow_nan=True, allow_infinity=True),
    st.booleans(),
    st.text(max_size=12),
    st.lists(st.floats(-1e3, 1e3), max_size=4),
    st.lists(st.lists(st.integers(-5, 5), max_size=3), max_size=3),
)
keys = st.one_of(st.sampled_from(sorted(SCHEMA)), st.text(min_size=1, max_size=20))


def _toml_literal(value: object) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, list):
        return "[" + ", ".join(_toml_literal(v) for v in value) + "]"
    return str(value)


@FAST
@given(key=keys, value=toml_values)
def test_any_set_override_is_a_scenario_or_a_one_line_error(key: str, value: object) -> None:
    try:
        scenario = load_scenario("cb-ants", [f"{key}={_toml_literal(value)}"])
    except ScenarioError as error:
        assert "\n" not in str(error) and str(error)
    else:
        assert scenario.robots.count >= 2


@FAST
@given(text=st.text(max_size=200))
def test_any_toml_file_is_a_scenario_or_a_one_line_error(tmp_path_factory, text: str) -> None:
    path = tmp_path_factory.mktemp("toml") / "fuzz.toml"
    path.write_text(text, encoding="utf-8", errors="surrogatepass")
    try:
        load_scenario(str(path))
    except ScenarioError as error:
        assert "\n" not in str(error)


@FAST
@given(
    points=st.lists(
        st.tuples(st.floats(-10, 10, allow_nan=False), st.floats(-10, 10, allow_nan=False)),
        min_size=0,
        max_size=9,
    )
)
# A draw that once failed: two vertices 1e-103 and 1e-61 from the origin, so the outline
# touches itself there; it was accepted and given a negative inertia.
@example(
    points=[
        (-2.0, 0.0),
        (0.0, 6.818868123173807e-103),
        (0.0, -1.0),
        (-1.0, -1.0),
        (1.8924432732182327e-61, 0.0),
        (0.0, 1.0),
    ]
)
# and a triangle of 1.7e-41 m^2, accepted by the outline check and refused by the centroid
@example(points=[(0.0, 0.0), (0.0, 5.780021242931086e-21), (5.780021242931086e-21, 0.0)])
def test_random_polygons_give_valid_inertia_or_a_clear_refusal(points) -> None:
    try:
        outline = shapes.check_outline(np.array(points, dtype=float).reshape(-1, 2))
    except ValueError as error:
        assert "\n" not in str(error)
        return
    props = shapes.mass_properties(outline, mass=2.0)
    assert props.area > 0 and props.inertia > 0 and np.all(np.isfinite(props.centroid))
    triangles = shapes.triangulate(outline)
    assert len(triangles) == len(outline) - 2


def test_a_bow_tie_is_refused() -> None:
    with pytest.raises(ValueError, match="intersects itself"):
        shapes.check_outline(np.array([[0, 0], [1, 1], [1, 0], [0, 1]], dtype=float))


measurement = st.floats(allow_nan=True, allow_infinity=True, width=64)
CONSTANTS = SharedConstants(mass=2.0, mu_k=0.59, mu_v=20.0, gravity=9.81, robot_count=5)


@FAST
@given(rows=st.lists(st.tuples(measurement, measurement), min_size=1, max_size=6))
def test_follower_laws_give_finite_commands(rows) -> None:
    velocity = np.array(rows, dtype=float)
    boosted = cb_ants_local(velocity, CONSTANTS, speed_epsilon=0.01)
    assert np.all(np.isfinite(boosted))
    assert np.all(np.linalg.norm(boosted, axis=1) <= CONSTANTS.boost * (1 + 1e-12))
    pushed = p_ants(velocity, gain=4.0)
    with np.errstate(over="ignore"):  # a huge reading's K v overflows: no push expected
        finite_rows = np.all(np.isfinite(velocity * 4.0), axis=1)
    assert np.all(np.isfinite(pushed[finite_rows]))
    assert np.all(pushed[~finite_rows] == 0.0)


@FAST
@given(
    values=st.tuples(*[measurement] * 6),
    t=st.floats(0, 1e6),
    law=st.sampled_from(["paper", "pi"]),
)
@example(values=(0.0, 0.0, 5.992310449541053e306, 0.0, 0.0, 0.0), t=0.0, law="paper")
def test_leader_gives_finite_bounded_commands(values, t: float, law: str) -> None:
    leader = Leader(
        law=law,
        gain=30.0,
        integral_gain=20.0,
        position_gain=1.0,
        yaw_gain=20.0,
        omega_gain=5.0,
        trajectory=make_trajectory(
            "waypoints", speed=0.2, heading=0.0, radius=1.0, waypoints=[[1, 0], [1, 1]]
        ),
        attachment=np.array([0.5, 0.0]),
        yaw_reference=0.0,
        max_force=100.0,
        max_torque=20.0,
        timestep=0.002,
    )
    vx, vy, px, py, yaw, omega = values
    for _ in range(3):
        command = leader.command(
            t, contact_velocity=(vx, vy), position=(px, py), yaw=yaw, angular_velocity=omega
        )
        assert all(math.isfinite(f) and abs(f) <= 100.0 for f in command.force)
        assert math.isfinite(command.torque) and abs(command.torque) <= 20.0


@pytest.fixture(scope="module")
def small_log(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("log") / "small.mcap"
    assert main(["run", "--set", "sim.duration=2", "--out", str(path), "-q"]) == 0
    return path


@settings(max_examples=60, deadline=None, suppress_health_check=list(HealthCheck))
@given(data=st.data())
def test_inspect_survives_random_and_cut_files(tmp_path_factory, small_log, capsys, data) -> None:
    small_log = small_log.read_bytes()
    kind = data.draw(st.sampled_from(["random", "cut", "flipped"]))
    if kind == "random":
        blob = data.draw(st.binary(max_size=2048))
    elif kind == "cut":
        blob = small_log[: data.draw(st.integers(0, len(small_log)))]
    else:
        position = data.draw(st.integers(0, len(small_log) - 1))
        blob = bytearray(small_log)
        blob[position] ^= 0xFF
        blob = bytes(blob)
    path = tmp_path_factory.mktemp("fuzz") / "f.mcap"
    path.write_bytes(blob)
    os.environ.pop("COOP_MANIP_DEBUG", None)
    status = main(["inspect", str(path), "--json"])
    captured = capsys.readouterr()
    assert "Traceback" not in captured.err
    assert status in (0, 2)
    if status == 2:
        assert len(captured.err.strip().splitlines()) == 1
