"""PROTOTYPE (numba-proto): the compiled team kernel gives the float path's and the numpy
path's commands, laws' forces and wrist-loop state, to rounding."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

pytest.importorskip("numba")

from coop_manip.agents.sensing import Measurements
from coop_manip.agents.team import Team
from coop_manip.config.scenario import load_scenario
from coop_manip.world.scene import build_scene, piano_for

CASES = [
    ["robots.count=6"],
    ["robots.count=6", "followers.law=p-ants", "sensing.latency=0.01", "control.rate=100"],
    ["robots.count=6", "faults.events=[{t=0.0, robot=3, kind='detach'}]"],
    ["robots.count=6", "faults.events=[{t=0.0, robot=1, kind='sensor-stuck'}]"],
    ["robots.count=6", "faults.events=[{t=0.0, robot=2, kind='limp'}]"],
    ["robots.count=6", "leader.handover=[{t=0.0, to=4}]"],
    ["robots.count=6", "leader.kind=human"],
    ["robots.count=6", "followers.law=comm"],
    ["robots.count=6", "followers.law=cb-ants-com"],
    ["robots.count=6", "control.wrist_loop=false"],
    ["robots.count=40", *piano_for(40, 0.02)],
    ["robots.count=40", "followers.law=p-ants", *piano_for(40, 0.02)],
]


def _paths(scenario, scene, n):
    float_path, numpy_path, kernel = (Team(scenario, scene) for _ in range(3))
    float_path._compiled = numpy_path._compiled = False
    numpy_path._few = False
    assert kernel._compiled
    return {"floats": float_path if n <= 16 else None, "numpy": numpy_path, "compiled": kernel}


@pytest.mark.parametrize("overrides", CASES)
def test_the_compiled_kernel_gives_the_same_commands(overrides: list[str]) -> None:
    scenario = load_scenario("cb-ants", overrides)
    scene = build_scene(scenario)
    rng = np.random.default_rng(5)
    n = scene.robot_count
    teams = {k: v for k, v in _paths(scenario, scene, n).items() if v is not None}
    data = mujoco.MjData(scene.model)
    for team in teams.values():
        team.apply_events(0.0, data)
    for step in range(4):
        measured = Measurements(
            force_site=rng.normal(scale=50.0, size=(n, 2)),
            torque=rng.normal(scale=30.0, size=n),
            contact_velocity=rng.normal(scale=0.3, size=(n, 2)),
            angular_velocity=rng.normal(scale=2.0, size=n),
            position=rng.normal(size=(n, 2)),
            yaw=rng.normal(size=n),
            motor=rng.normal(scale=80.0, size=(n, 3)),
            attachment_velocity=rng.normal(scale=0.2, size=(n, 2)),
            attachment_omega=rng.normal(scale=0.1, size=n),
        )
        if step == 2:  # a broken sensor on a follower
            measured.attachment_velocity[2, 0] = np.nan
        t = 0.7 + 0.002 * step
        velocity = rng.normal(size=2)
        out = {}
        for k, team in teams.items():
            command = team.control(t, measured, velocity).copy()
            out[k] = (command, team.force.copy(), team.torque.copy(), team.correction.copy())
        want = out["compiled"]
        for name, got in out.items():
            for a, b in zip(got, want, strict=True):
                np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-9, err_msg=name)


def test_the_kernels_hypot_is_pythons() -> None:
    """The leader's kernel uses CPython's math.hypot (not the C library's), bit for bit."""
    import math

    from coop_manip.agents.compiled import _py_hypot

    rng = np.random.default_rng(3)
    values = np.concatenate([
        rng.normal(size=(20000, 2)),
        rng.normal(size=(5000, 2)) * np.exp(rng.uniform(-700, 700, size=(5000, 2))),
        [[0.0, 0.0], [-0.0, 5.0], [3.0, 4.0], [1e-310, 3e-310], [np.inf, np.nan], [np.nan, 1.0]],
    ])  # fmt: skip
    for a, b in values.tolist():
        want = math.hypot(a, b)
        assert _py_hypot(a, b) == want or (math.isnan(want) and math.isnan(_py_hypot(a, b)))
