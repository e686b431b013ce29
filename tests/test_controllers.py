"""Controllers: locality (the heart of the paper), zero velocity, and the laws' formulas."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
from laws_by_row import cb_ants_local, p_ants, rotation_hold

from coop_manip.agents import compiled
from coop_manip.agents.controllers import (
    MOMENT_BASE,
    Leader,
    SharedConstants,
    cb_ants_com,
    rotation_hold_gains,
    rotation_lever,
)
from coop_manip.agents.sensing import Measurements, world_force
from coop_manip.agents.team import Team
from coop_manip.agents.trajectory import make_trajectory
from coop_manip.config.laws import CB_ANTS, P_ANTS
from coop_manip.config.scenario import load_scenario
from coop_manip.world.scene import build_scene, piano_for

CONSTANTS = SharedConstants(mass=2.0, mu_k=0.59, mu_v=20.0, gravity=9.81, robot_count=6)
LOCAL_LAWS = ["cb-ants", "p-ants"]


def _law(name: str):
    """The local law `name` on an array of followers' velocities (F, 2) (into `out`)."""
    if name == "cb-ants":
        return lambda v, out=None: cb_ants_local(v, CONSTANTS, speed_epsilon=0.01, out=out)
    return lambda v, out=None: p_ants(v, gain=3.0, out=out)


@pytest.mark.parametrize("name", LOCAL_LAWS)
def test_changing_robot_j_never_changes_robot_i(name: str) -> None:
    """Perturb one follower's measurement at a time: only that follower's command moves."""
    rng = np.random.default_rng(0)
    law = _law(name)
    velocity = rng.normal(scale=0.3, size=(5, 2))
    baseline = law(velocity)
    for j in range(len(velocity)):
        for perturbation in (rng.normal(size=2), np.zeros(2) - velocity[j], [1e6, -1e6]):
            changed = velocity.copy()
            changed[j] = velocity[j] + perturbation
            command = law(changed)
            others = np.arange(len(velocity)) != j
            np.testing.assert_array_equal(command[others], baseline[others])


@pytest.mark.parametrize("name", LOCAL_LAWS)
def test_a_follower_alone_computes_the_same_command(name: str) -> None:
    """Row i of the vectorized law equals the law applied to follower i's row alone."""
    velocity = np.random.default_rng(1).normal(size=(7, 2))
    law = _law(name)
    together = law(velocity)
    for i in range(len(velocity)):
        np.testing.assert_array_equal(law(velocity[i : i + 1])[0], together[i])


@pytest.mark.parametrize("name", LOCAL_LAWS)
def test_the_laws_are_eq_16_and_k_v_to_the_bit(name: str) -> None:
    """The compiled laws give, row by row, eq. 16 with its ramp below the speed epsilon,
    F_i = b v_i / max(|v_i|, epsilon), and P-ANTS's K v_i, written here in numpy: the same
    bits, also for tiny and huge readings, a broken row (NaN, inf: no push, and P-ANTS's
    overflow) and when written into `out`."""
    rng = np.random.default_rng(3)
    scales = np.array([0.0, 1e-6, 1e-3, 5e-3, 0.02, 0.3, 3.0, 1e6, 1e200, 1e308])
    velocity = rng.normal(size=(64, 2)) * rng.choice(scales, size=(64, 1))
    velocity[[5, 21, 40], [0, 1, 0]] = [math.nan, math.inf, -math.inf]
    if name == "cb-ants":
        with np.errstate(all="ignore"):
            speed = np.hypot(velocity[:, 0], velocity[:, 1])
            want = velocity * (CONSTANTS.boost / np.maximum(speed, 0.01))[:, None]
    else:
        with np.errstate(all="ignore"):
            want = 3.0 * velocity
    broken = ~np.all(np.isfinite(want), axis=1)
    assert broken.sum() >= 3 + (name == "p-ants")  # the huge rows overflow K v
    want[broken] = 0.0
    law = _law(name)
    into = np.full((len(velocity) + 1, 2), np.nan)
    law(velocity, into[1:])
    for got in (law(velocity), into[1:], np.vstack([law(v) for v in velocity])):
        np.testing.assert_array_equal(got.view(np.uint64), want.view(np.uint64))


# The running team's locality (every reading of another robot over many updates, another
# robot's grip, another leader): tests/test_locality.py.


def test_cb_ants_local_is_eq_16() -> None:
    """F_i = (mu_k*M*g/N) v_i/|v_i| above the speed epsilon."""
    velocity = np.array([[0.3, 0.4], [-0.2, 0.0], [0.0, -1.0]])
    force = cb_ants_local(velocity, CONSTANTS, speed_epsilon=0.01)
    boost = 0.59 * 2.0 * 9.81 / 6
    np.testing.assert_allclose(np.linalg.norm(force, axis=1), boost)
    np.testing.assert_allclose(force / boost, velocity / np.linalg.norm(velocity, axis=1)[:, None])


def test_cb_ants_com_is_eq_9_for_every_follower() -> None:
    force = cb_ants_com(np.array([0.0, 0.5]), 4, CONSTANTS, speed_epsilon=0.01)
    np.testing.assert_allclose(force, np.tile([0.0, CONSTANTS.boost], (4, 1)))


def test_p_ants_is_gain_times_velocity() -> None:
    velocity = np.array([[0.1, -0.2], [0.0, 0.0]])
    np.testing.assert_allclose(p_ants(velocity, gain=4.0), 4.0 * velocity)


def test_boost_and_phi() -> None:
    assert CONSTANTS.boost == pytest.approx(0.59 * 2.0 * 9.81 / 6)
    assert CONSTANTS.phi == pytest.approx(5 * CONSTANTS.boost)


@pytest.mark.parametrize("name", LOCAL_LAWS)
def test_zero_velocity_gives_finite_zero_commands(name: str) -> None:
    """At v = 0 the direction is undefined: the command is zero and finite, never NaN."""
    command = _law(name)(np.zeros((3, 2)))
    assert np.all(np.isfinite(command))
    np.testing.assert_array_equal(command, 0.0)


def test_the_boost_ramps_continuously_through_zero() -> None:
    """Below the speed epsilon the boost ramps linearly: continuous, bounded, no jump."""
    speeds = np.linspace(0.0, 0.02, 41)
    velocity = np.column_stack([speeds, np.zeros_like(speeds)])
    force = cb_ants_local(velocity, CONSTANTS, speed_epsilon=0.01)[:, 0]
    np.testing.assert_allclose(force, CONSTANTS.boost * np.minimum(speeds / 0.01, 1.0))
    assert np.max(np.abs(np.diff(force))) <= CONSTANTS.boost * 0.0005 / 0.01 + 1e-12


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize("name", LOCAL_LAWS)
def test_a_broken_sensor_gives_a_finite_command(name: str, bad: float) -> None:
    velocity = np.array([[bad, 0.1], [0.1, 0.1]])
    command = _law(name)(velocity)
    assert np.all(np.isfinite(command))
    np.testing.assert_array_equal(command[0], 0.0)
    np.testing.assert_array_equal(command[1], _law(name)(velocity[1:])[0])


@pytest.mark.parametrize(
    "overrides",
    [
        ["robots.count=6"],
        ["robots.count=6", "followers.law=p-ants", "sensing.latency=0.01", "control.rate=100"],
        ["robots.count=6", "faults.events=[{t=0.0, robot=3, kind='detach'}]"],
        ["robots.count=6", "faults.events=[{t=0.0, robot=1, kind='sensor-stuck'}]"],
        ["robots.count=6", "faults.events=[{t=0.0, robot=2, kind='limp'}]"],
        ["robots.count=6", "leader.handover=[{t=0.0, to=4}]"],
        ["robots.count=6", "leader.kind=human"],
        ["robots.count=6", "followers.law=comm"],
        ["robots.count=6", "control.wrist_loop=false"],
        ["robots.count=6", "followers.motion=grip"],
        ["robots.count=40", "followers.law=p-ants", *piano_for(40, 0.02)],
    ],
)
def test_the_team_applies_each_robots_law_wrist_loop_and_limits(overrides: list[str]) -> None:
    """`Team.control` (the compiled kernel) against the laws' composition written here in
    numpy, row by row: each pushing follower's law (CB-ANTS or K v, on its estimate of the
    centre's motion or, followers.motion = grip, its grip's own: eq. 16) plus its yaw hold
    (`rotation_hold` on its own count of the turn), the leader's command with its servos and
    their bias, every robot's wrist loop (its correction moves toward motor - wrist by the
    loop's gain) and the limits |ctrl - servo v| <= max_force, |ctrl - c omega| <=
    max_torque; nothing for a detached or failed robot. Events, faults, a human leader and
    the radio baseline included."""
    scenario = load_scenario("cb-ants", overrides)
    scene = build_scene(scenario)
    rng = np.random.default_rng(5)
    n = scene.robot_count
    team = Team(scenario, scene)
    team.apply_events(0.0, mujoco.MjData(scene.model))
    roles = np.array(team.roles)
    pushing = np.isin(roles, ["follower", "stuck"])
    looped = np.isin(roles, ["leader", "follower", "stuck"]) & team.wrist_loop
    lead = team.leader_index
    correction = np.zeros((n, 3))
    turned, washed = np.zeros(n), np.zeros(n)  # the count of the turn, and blended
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
        if step == 0:
            start = measured.yaw.copy()
        else:
            turned += team.period * measured.attachment_omega
            decay = math.exp(-team.period / scenario.followers.heading_blend)
            washed = decay * (washed + team.period * measured.attachment_omega) + (1.0 - decay) * (
                measured.yaw - start
            )
        command = team.control(0.7 + 0.002 * step, measured).copy()
        # the laws' forces: each pushing follower's from its own readings: its grip's motion
        # less omega x r_i, its own grip turned by its own count (followers.motion = centre)
        velocity = measured.attachment_velocity[pushing].copy()
        if scenario.followers.motion == "centre":
            heading = (start + turned)[pushing]
            c, s = np.cos(heading), np.sin(heading)
            gx, gy = team.scene.contact_points[pushing].T
            spin = measured.attachment_omega[pushing]
            velocity[:, 0] += spin * (s * gx + c * gy)
            velocity[:, 1] -= spin * (c * gx - s * gy)
        if team.law is CB_ANTS:
            law = cb_ants_local(velocity, team.constants, speed_epsilon=team.speed_epsilon)
        elif team.law is P_ANTS:
            law = p_ants(velocity, gain=team.push_gain)
        else:  # the radio baseline: what its channel delivered (Python, not a kernel law)
            law = team.force[pushing]
        if team.levers is not None:
            law = law + rotation_hold(
                team.levers[pushing], start[pushing] + turned[pushing], washed[pushing],
                measured.attachment_omega[pushing], stiffness=team.hold_stiffness,
                damping=team.hold_damping,
            )  # fmt: skip
        force, torque = np.zeros((n, 2)), np.zeros(n)
        force[pushing] = law
        servo, damping, bias = np.zeros(n), np.where(pushing, team.follower_damping, 0.0), 0.0
        leading = team.roles[lead] in ("leader", "human")  # else it is stuck: it pushes
        if team.leader is not None and leading:
            out = team.leader.out
            force[lead] = out[[compiled.O_FX, compiled.O_FY]]
            torque[lead] = out[compiled.O_TORQUE]
            servo[lead], damping[lead] = out[compiled.O_SERVO], out[compiled.O_DAMPING]
            bias = np.zeros((n, 2))
            bias[lead] = out[[compiled.O_BIAS_X, compiled.O_BIAS_Y]]
        elif leading:
            pushed = team.human.command(0.7 + 0.002 * step)
            force[lead], torque[lead] = pushed.force, pushed.torque
        np.testing.assert_allclose(team.force, force, rtol=1e-14, atol=1e-14)
        np.testing.assert_allclose(team.torque, torque, rtol=1e-14, atol=1e-14)
        # the wrist loop on each robot's own readings, then the limits
        took = np.column_stack([measured.motor[:, :2] - world_force(measured.force_site,
                                measured.yaw), measured.motor[:, 2] - measured.torque])  # fmt: skip
        correction[looped] += team.wrist_gain * (took[looped] - correction[looped])
        np.testing.assert_allclose(team.correction, correction, rtol=1e-12, atol=1e-12)
        wanted = np.column_stack([force + bias, torque]) + correction
        held = servo[:, None] * measured.contact_velocity
        brake = damping * measured.angular_velocity
        wanted[:, :2] = np.clip(wanted[:, :2], held - team.max_force, held + team.max_force)
        wanted[:, 2] = np.clip(wanted[:, 2], brake - team.max_torque, brake + team.max_torque)
        np.testing.assert_allclose(command[:, :3], wanted, rtol=1e-12, atol=1e-9)
        np.testing.assert_array_equal(command[:, 3:], np.column_stack([servo, servo, damping]))


def test_rotation_hold_delivers_each_moment_share_as_a_force_at_its_grip() -> None:
    # Each follower's force at its own attachment r_i (turned by its heading) is its moment
    # share tau_i = -k turned - c omega times z x r_i / (2 J/M): its moment about the centroid
    # is tau_i |r_i|^2 / (2 J/M), nothing along r_i; the shares add up to the PD
    # lambda^2 J, 2 lambda J of rotation_hold_gains.
    rng = np.random.default_rng(5)
    grips = rng.normal(size=(7, 2))
    heading = rng.uniform(-np.pi, np.pi, 7)
    turned = rng.uniform(-0.2, 0.2, 7)
    omega = rng.normal(size=7)
    constants = SharedConstants(mass=2.0, mu_k=0.5, mu_v=1.0, gravity=9.81, robot_count=4,
                                inertia=3.0)  # fmt: skip
    levers = np.array([rotation_lever(grip, constants) for grip in grips])
    force = rotation_hold(levers, heading, turned, omega, stiffness=3.0, damping=0.5)
    c, s = np.cos(heading), np.sin(heading)
    r = np.column_stack([c * grips[:, 0] - s * grips[:, 1], s * grips[:, 0] + c * grips[:, 1]])
    moment = r[:, 0] * force[:, 1] - r[:, 1] * force[:, 0]
    rho_squared = 2.0 * 3.0 / 2.0
    reach = np.einsum("ij,ij->i", grips, grips) / rho_squared
    np.testing.assert_allclose(moment, (-3.0 * turned - 0.5 * omega) * reach, atol=1e-12)
    np.testing.assert_allclose(np.einsum("ij,ij->i", r, force), 0.0, atol=1e-12)
    stiffness, damping = rotation_hold_gains(constants, 4.0)
    assert (4 * stiffness, 4 * damping) == pytest.approx((16.0 * 3.0, 8.0 * 3.0))
    with pytest.raises(ValueError, match="no lever"):
        rotation_lever(np.array([0.0, 0.0]), constants)
    with pytest.raises(ValueError, match="inertia"):
        rotation_lever(np.array([1.0, 0.0]), SharedConstants(2.0, 0.5, 1.0, 9.81, 4))


def test_each_lever_is_its_own_grips_and_balanced_grips_leave_no_net_force() -> None:
    """A robot's lever depends on its own grip and the shared constants alone (the same
    grip gives the same lever whatever the other grips); where the followers' grips balance
    about the centre (Assumption 3: sum r_i = 0), the same moment share on each gives forces
    that sum to zero; lopsided grips leave the net force tau z x sum r_i / (2 J/M)."""
    constants = SharedConstants(mass=2.0, mu_k=0.5, mu_v=1.0, gravity=9.81, robot_count=9,
                                inertia=1.5)  # fmt: skip
    angle = np.linspace(0.0, 2.0 * np.pi, 8, endpoint=False) + 0.1
    balanced = np.column_stack([1.2 * np.cos(angle), 0.7 * np.sin(angle)])
    assert np.allclose(balanced.sum(axis=0), 0.0)
    levers = np.array([rotation_lever(grip, constants) for grip in balanced])
    np.testing.assert_allclose(levers.sum(axis=0), 0.0, atol=1e-12)
    lopsided = balanced.copy()
    lopsided[1:4] *= 1.3
    moved = np.array([rotation_lever(grip, constants) for grip in lopsided])
    np.testing.assert_array_equal(moved[4:], levers[4:])  # the others' grips: no effect
    net = lopsided.sum(axis=0)
    np.testing.assert_allclose(moved.sum(axis=0), np.array([-net[1], net[0]]) / 1.5, atol=1e-12)


def _platform_leader(base_inertia: float) -> Leader:
    """A P-ANTS platform's leader gripping at r_1 = (2, 0) m, left 100 N s/m of resistance,
    on a line at 0.2 m/s from t = 0 (no ramp): its feedforward is 20 N along x, at r_1 a
    moment of 0 about the centre; its yaw is on the reference."""
    path = make_trajectory("line", speed=0.2, heading=math.pi / 2, radius=1.0, waypoints=())
    return Leader(
        law="pi", gain=10.0, integral_gain=5.0, position_gain=0.0, yaw_gain=1.0,
        omega_gain=1.0, resistance=100.0, trajectory=path, attachment=np.array([2.0, 0.0]),
        yaw_reference=0.0, max_force=1e6, max_torque=1e6, timestep=0.002,
        base_inertia=base_inertia, feedforward=True,
    )  # fmt: skip


@pytest.mark.parametrize("base_inertia", [1e-2, 1e-5])
def test_the_leader_cancels_the_moment_of_its_feedforward_alone(base_inertia: float) -> None:
    """T_1 cancels the moment r_1 x F_f of its feedforward (the path along y: 100 N s/m *
    0.2 m/s = 20 N at r_1 = (2, 0), 40 N m), up to its limit MOMENT_BASE I / dt^2 (2.5 kN m,
    or 0.25 N m on a light base), and not its integral's: the feedback's moment inside a
    clamp made a relay (docs/control.md)."""
    limit = MOMENT_BASE * base_inertia / 0.002**2
    torques = []
    for lateral in (0.0, 1.0, -3.0):  # the integral: a force K_i * integral along y
        leader = _platform_leader(base_inertia)
        leader.integral = (0.0, lateral)
        command = leader.command(
            0.0, contact_velocity=(0.0, 0.2), position=(2.0, 0.0), yaw=0.0,
            angular_velocity=0.0,
        )  # fmt: skip
        assert command.force[1] == pytest.approx(20.0 + 5.0 * lateral, rel=1e-12)
        torques.append(command.torque)
    assert torques == pytest.approx([-min(40.0, limit)] * 3, rel=1e-12)


@pytest.mark.parametrize("blend", [0.0, 0.5, 2.0])
def test_a_gyro_bias_leaves_the_held_turn_bounded_by_the_blend(blend: float) -> None:
    """A follower whose attachment gyro reads a constant bias b on an object that does not
    turn (its heading encoder still): with the gyro alone the turn its hold's stiffness acts
    on grows as b t; blended with its encoder below 1/tau it settles at
    decay b dt / (1 - decay) ~ b tau (decay = exp(-dt/tau): the discrete complementary
    filter's steady state), and so does its hold's moment. The count that turns its hold's
    direction is the gyro's integral either way."""
    scenario = load_scenario(
        "p-ants", ["robots.count=4", f"followers.heading_blend={blend}", "control.rate=0"]
    )
    team = Team(scenario, build_scene(scenario))
    n, bias, updates = 4, 1e-3, 4000
    zeros2, zeros = np.zeros((n, 2)), np.zeros(n)
    measured = Measurements(
        force_site=zeros2, torque=zeros, contact_velocity=zeros2, angular_velocity=zeros,
        position=zeros2, yaw=zeros, motor=np.zeros((n, 3)), attachment_velocity=zeros2,
        attachment_omega=np.full(n, bias),
    )  # fmt: skip
    dt = team.period
    for step in range(updates):
        team.control(step * dt, measured)
    counted = bias * dt * (updates - 1)  # the count that turns its hold's direction
    np.testing.assert_allclose(team._state[1:, compiled.TURNED], counted, rtol=1e-9)
    held = team._state[1:, compiled.HELD]  # the turn its hold's stiffness acts on
    if blend == 0.0:
        np.testing.assert_array_equal(held, team._state[1:, compiled.TURNED])
    else:
        decay = np.exp(-dt / blend)
        settled = decay * bias * dt / (1.0 - decay)
        tail = decay ** (updates - 1)  # the transient from 0: below 2e-2 at tau = 2 s
        np.testing.assert_allclose(held, settled * (1.0 - tail), rtol=1e-6)
        assert settled == pytest.approx(bias * blend, rel=dt / blend)


@pytest.mark.parametrize("law", ["cb-ants", "p-ants"])
def test_followers_pushing_along_their_estimate_of_the_centre_agree_while_the_object_turns(
    law: str,
) -> None:
    """`followers.motion = centre`: each follower pushes along v_i - omega x r_i (eq. 7
    inverted with its own gyro and grip), so on an object that translates at v_c while it
    turns at omega every follower's law force is the law of v_c itself (b v_c/|v_c|, or
    K v_c); along its own grip's motion (`grip`, eq. 16) the forces differ by omega x r_i."""
    overrides = ["robots.count=6", f"followers.law={law}", "followers.rotation_hold=0"]
    forces = {}
    for motion in ("grip", "centre"):
        scenario = load_scenario("cb-ants", [*overrides, f"followers.motion={motion}"])
        scene = build_scene(scenario)
        team = Team(scenario, scene)
        n, omega, centre = 6, 0.4, np.array([0.12, -0.05])
        r = scene.contact_points  # the object at heading 0: the grips in the world frame
        grip_motion = centre + omega * np.column_stack([-r[:, 1], r[:, 0]])
        zeros2, zeros = np.zeros((n, 2)), np.zeros(n)
        measured = Measurements(
            force_site=zeros2, torque=zeros, contact_velocity=grip_motion,
            angular_velocity=np.full(n, omega), position=r, yaw=zeros, motor=np.zeros((n, 3)),
            attachment_velocity=grip_motion, attachment_omega=np.full(n, omega),
        )  # fmt: skip
        team.control(0.0, measured)
        forces[motion] = team.force[1:].copy()
        expected = (
            cb_ants_local(np.tile(centre, (n - 1, 1)), team.constants, speed_epsilon=0.01)
            if law == "cb-ants"
            else scenario.followers.gain * np.tile(centre, (n - 1, 1))
        )
    np.testing.assert_allclose(forces["centre"], expected, rtol=1e-12, atol=1e-15)
    spread = np.ptp(forces["grip"], axis=0)
    assert np.hypot(*spread) > 0.1 * np.hypot(*expected[0])  # eq. 16's pushes disagree
