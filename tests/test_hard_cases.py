"""The paper's harder claims, each a built-in scenario checked from its log: a human leader,
leader hand-over, robots failing and leaving, imperfect sensing, and the explicit-
communication baseline."""

from __future__ import annotations

from dataclasses import fields

import numpy as np
import pytest

from coop_manip.agents.sensing import Measurements, SensorPipeline
from coop_manip.config.scenario import builtin_scenarios, load_scenario
from coop_manip.evaluation import analysis
from coop_manip.record.log import read_log
from coop_manip.runner.simulation import simulate


def _run(tmp_path_factory, name: str, overrides=()):
    path = tmp_path_factory.mktemp(name) / f"{name}.mcap"
    result = simulate(load_scenario(name, list(overrides)), out=path)
    return read_log(path), result.metrics


@pytest.fixture(scope="module")
def human_push(tmp_path_factory):
    return _run(tmp_path_factory, "human-push")


def test_every_hard_case_is_a_built_in() -> None:
    names = builtin_scenarios()
    for name in ("human-push", "human-stop", "handover", "detach", "noisy", "comm", "corridor",
                 "piano", "l-shape"):  # fmt: skip
        assert name in names


def test_the_humans_push_is_amplified_by_the_followers(human_push) -> None:
    """A person pushes the P-ANTS platform with 2 N: at steady speed the team applies
    mu_v/(mu_v-(N-1)K) = 2.5 times that (5 %), and the person is logged with role human."""
    log, figures = human_push
    assert set(log.robots["role"][:, 0]) == {"human"}
    t = log.robots["t"]
    late = t >= t[-1] - 10.0
    force = log.robots["force_measured"][late]
    human = np.linalg.norm(force[:, 0], axis=1).mean()
    total = np.linalg.norm(force.sum(axis=1), axis=1).mean()
    assert human == pytest.approx(2.0, rel=0.02)
    assert total / human == pytest.approx(2.5, rel=0.05)
    assert figures["amplification"] == pytest.approx(2.5, rel=0.05)


def test_followers_stop_when_the_human_lets_go(tmp_path_factory) -> None:
    """The person lets go at t = 10 s: without being told, the followers' push (less than
    the friction) lets the slab stop, and their boost ramps out to nothing."""
    log, _ = _run(tmp_path_factory, "human-stop")
    t = log.robots["t"]
    speed = np.linalg.norm(log.object["velocity"], axis=1)
    assert speed[(t > 3.0) & (t < 10.0)].min() > 0.1  # moving while pushed
    assert speed[t > 16.0].max() < 1e-3  # at rest after letting go
    followers = np.linalg.norm(log.robots["force_command"][t > 16.0, 1:], axis=2)
    assert followers.max() < 0.1 * analysis.predictions(log.scenario)["boost"]


def test_after_a_hand_over_the_object_follows_the_new_leader(tmp_path_factory) -> None:
    log, figures = _run(tmp_path_factory, "handover")
    t, roles = log.robots["t"], log.robots["role"]
    before, after = t < 10.0, t >= 10.0 + 1e-9
    assert set(roles[before, 0]) == {"leader"} and set(roles[before, 2]) == {"follower"}
    assert set(roles[after, 0]) == {"follower"} and set(roles[after, 2]) == {"leader"}
    late = t >= 18.0
    error = np.linalg.norm(log.object["position"][late] - log.reference["position"][late], axis=1)
    assert error.max() < 0.05  # on the 1 m circle within 5 cm
    speed = np.linalg.norm(log.object["velocity"][late], axis=1)
    assert speed.mean() == pytest.approx(0.2, rel=0.05)
    assert figures["follower_force_error"] < 0.03  # robot 1 now follows at mu_k*M*g/N


def test_a_detached_follower_leaves_its_share_to_the_leader(tmp_path_factory) -> None:
    """Robot 3 detaches at t = 8 s. The others were told N = 4 and cannot know: each keeps
    mu_k*M*g/N (3 %), the leader makes up the missing share (2 x mu_k*M*g/N), the speed
    holds."""
    log, figures = _run(tmp_path_factory, "detach")
    boost = analysis.predictions(log.scenario)["boost"]
    t = log.robots["t"]
    late = t >= 14.0
    assert set(log.robots["role"][late, 2]) == {"detached"}
    force = np.linalg.norm(log.robots["force_measured"][late], axis=2).mean(axis=0)
    assert force[2] < 1e-6
    np.testing.assert_allclose(force[[1, 3]], boost, rtol=0.03)
    assert force[0] == pytest.approx(2 * boost, rel=0.03)
    assert figures["speed"] == pytest.approx(0.2, rel=0.03)


@pytest.mark.parametrize("kind", ["limp", "sensor-stuck"])
def test_a_failed_follower(tmp_path_factory, kind: str) -> None:
    """`limp`: still welded, it pushes nothing (role failed). `sensor-stuck`: its readings
    freeze, so its command freezes too (role stuck); the team carries on at speed. (With the
    yaw hold on, or pushing along its estimate of the centre's motion, a stuck robot keeps
    integrating its frozen gyro reading into its count of the turn, so its command drifts:
    the hold is off and the law pushes along the grip's motion here, where it keeps no
    state.)"""
    events = f'faults.events=[{{t = 6.0, robot = 2, kind = "{kind}"}}]'
    overrides = [events, "sim.duration=16", "followers.rotation_hold=0", "followers.motion=grip"]
    log, figures = _run(tmp_path_factory, "cb-ants", overrides)
    t = log.robots["t"]
    late = t >= 8.0
    command = log.robots["force_command"][late, 1]
    if kind == "limp":
        assert set(log.robots["role"][late, 1]) == {"failed"}
        np.testing.assert_array_equal(command, 0.0)
    else:
        assert set(log.robots["role"][late, 1]) == {"stuck"}
        np.testing.assert_array_equal(command, np.broadcast_to(command[0], command.shape))
    assert figures["speed"] == pytest.approx(0.2, rel=0.05)


def test_noisy_late_held_sensing_still_reaches_consensus(tmp_path_factory) -> None:
    """Noise (1 cm/s, 0.2 N), 20 ms latency, 50 Hz zero-order hold and 20 N motors: the
    followers' mean force is still mu_k*M*g/N (3 %) and the speed is held (3 %)."""
    log, figures = _run(tmp_path_factory, "noisy")
    assert figures["follower_force_error"] < 0.03
    assert abs(figures["speed_error"]) < 0.03
    command = log.robots["force_command"]
    assert np.abs(command).max() <= 20.0 + 1e-9
    t = log.robots["t"]
    # Logged at 50 Hz with a 50 Hz controller: every logged command is a fresh update, but
    # a 10 Hz controller holds each command over five log ticks.
    slow_log, _ = _run(tmp_path_factory, "noisy", ["control.rate=10", "sim.duration=4"])
    slow = slow_log.robots["force_command"][:, 1, 0]
    changes = np.flatnonzero(np.diff(slow) != 0) + 1
    assert len(changes) > 5
    assert np.all(np.round(slow_log.robots["t"][changes] * 10, 6) % 1 == 0)
    assert len(t) > 0


def test_the_comm_baseline_degrades_with_latency_while_cb_ants_does_not(
    tmp_path_factory,
) -> None:
    """Followers told the leader's force over a radio track the circle worse as the radio's
    latency grows; CB-ANTS, which needs no radio, gives the same run whatever it is."""
    rmse = {}
    for latency in (0.0, 0.3):
        _, figures = _run(
            tmp_path_factory,
            "comm",
            # to the end of the run: at 0.3 s the radio team's object turns past the
            # runaway angle (the degradation this measures)
            [f"comm.latency={latency}", "comm.loss=0", "sim.duration=20", "sim.runaway_angle=0"],
        )
        rmse[latency] = figures["tracking_rmse"]
    assert rmse[0.3] > 1.2 * rmse[0.0]
    implicit = [
        _run(
            tmp_path_factory,
            "cb-ants",
            [f"comm.latency={latency}", "leader.trajectory=circle", "sim.duration=20"],
        )[1]["tracking_rmse"]
        for latency in (0.0, 0.3)
    ]
    assert implicit[0] == implicit[1]


def test_the_leader_turns_the_object_through_the_corridor(tmp_path_factory) -> None:
    """With leader.yaw_mode = path the leader's torque turns the object 90 degrees and the
    team passes the 1.2 m gap without touching a wall; holding the yaw, it jams at the
    entrance and the collisions are counted."""
    log, figures = _run(tmp_path_factory, "corridor")
    assert figures["obstacle_collisions"] == 0 and figures["obstacle_contact_time"] == 0
    assert abs(log.object["yaw"][-1] - np.pi / 2) < 0.02
    assert log.object["position"][-1][1] > 4.4  # out of the far end (the walls end at 4.5)
    _, held = _run(tmp_path_factory, "corridor", ["leader.yaw_mode=hold"])
    assert held["obstacle_collisions"] >= 1 and held["obstacle_contact_time"] > 1.0
    assert held["tracking_final_error"] > 1.0


def test_a_piano_on_twelve_robots_is_amplified(tmp_path_factory) -> None:
    """The piano outline (not centrosymmetric) with 12 robots around its rim: P-ANTS still
    amplifies the leader by mu_v/(mu_v-(N-1)K) = 3.75 (5 %) and the leader holds the yaw."""
    log, figures = _run(tmp_path_factory, "piano")
    assert figures["amplification"] == pytest.approx(3.75, rel=0.05)
    assert np.abs(log.object["yaw"]).max() < 0.05


def test_an_l_shape_gripped_at_random_points(tmp_path_factory) -> None:
    """Offset centre of mass and a seeded random grip: the followers still each push
    mu_k*M*g/N (3 %) along the motion, and the leader's torque keeps the yaw within a few
    degrees."""
    log, figures = _run(tmp_path_factory, "l-shape")
    assert figures["follower_force_error"] < 0.03 and figures["alignment_error_deg"] < 3.0
    # The uneven grip's torque is held by T_1's proportional yaw gain: a small steady error.
    yaw = np.abs(log.object["yaw"])
    assert yaw.max() < 0.1 and yaw[log.object["t"] > 15.0].max() < 0.03


def test_a_robot_that_detaches_can_attach_again(tmp_path_factory) -> None:
    events = 'faults.events=[{t=4.0, robot=2, kind="detach"}, {t=8.0, robot=2, kind="attach"}]'
    log, _ = _run(tmp_path_factory, "cb-ants", [events, "sim.duration=16"])
    t, roles = log.robots["t"], log.robots["role"]
    assert set(roles[(t > 4.1) & (t < 7.9), 1]) == {"detached"}
    assert set(roles[t > 8.1, 1]) == {"follower"}
    boost = analysis.predictions(log.scenario)["boost"]
    late = np.linalg.norm(log.robots["force_measured"][t > 12.0, 1], axis=1)
    assert late.mean() == pytest.approx(boost, rel=0.03)


def test_the_sensor_pipeline_leaves_the_true_readings_to_the_log() -> None:
    """Bias, noise, a stuck row and delay change what the controllers see, never the readings
    the pipeline was given (which the log records as the sensors' true readings)."""
    rng = np.random.default_rng(3)
    pipeline = SensorPipeline(
        force_noise=0.2, velocity_noise=0.01, bias=(0.01, 0.0), latency=0.004, timestep=0.002,
        seed=0,
    )  # fmt: skip
    pipeline.freeze(1)
    for _ in range(5):
        n = 4
        measured = Measurements(
            force_site=rng.normal(size=(n, 2)),
            torque=rng.normal(size=n),
            contact_velocity=rng.normal(size=(n, 2)),
            angular_velocity=rng.normal(size=n),
            position=rng.normal(size=(n, 2)),
            yaw=rng.normal(size=n),
            motor=rng.normal(size=(n, 3)),
            attachment_velocity=rng.normal(scale=0.2, size=(n, 2)),
            attachment_omega=rng.normal(scale=0.1, size=n),
        )
        truth = {f.name: np.copy(getattr(measured, f.name)) for f in fields(Measurements)}
        seen = pipeline(measured)
        for name, value in truth.items():
            np.testing.assert_array_equal(getattr(measured, name), value)
        assert not np.array_equal(seen.force_site, measured.force_site)
        assert not np.array_equal(seen.contact_velocity, measured.contact_velocity)
