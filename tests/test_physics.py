"""The physics matches the paper's model, and the closed loop reaches the paper's predictions.

Tolerances are the issue's acceptance bounds (2 % for the emergent kinetic friction, 5 % for the
platform's viscous resistance, 3 % / 3 degrees for CB-ANTS consensus, 5 % for P-ANTS
amplification); every figure is read back from the MCAP log the run wrote.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from coop_manip.config.scenario import load_scenario
from coop_manip.evaluation import analysis
from coop_manip.geometry import shapes
from coop_manip.record.log import read_log
from coop_manip.runner.simulation import simulate
from coop_manip.world.calibration import break_away, drive_object, drive_on_circle, spin_object
from coop_manip.world.physics import STICK_SPEED, Stiction
from coop_manip.world.scene import MODELS, PLATFORM_MASS, build_scene, piano_for


@pytest.mark.parametrize("heading", [0.0, 90.0, 225.0])
def test_floor_friction_is_mu_k_M_g(heading: float) -> None:
    """Kinetic friction of the dragged slab equals mu_k*M*g within 2 %, in every direction,
    and the floor carries exactly the slab's weight (the robots carry none of it)."""
    scenario = load_scenario("cb-ants")
    mass, mu_k, g = scenario.object.mass, scenario.object.mu_k, scenario.sim.gravity
    direction = np.array([math.cos(math.radians(heading)), math.sin(math.radians(heading))])
    friction, normal = drive_object(scenario, 0.2 * direction)
    assert friction == pytest.approx(mu_k * mass * g, rel=0.02)
    assert normal == pytest.approx(mass * g, rel=0.01)


def test_floor_friction_is_independent_of_speed() -> None:
    """Coulomb friction: the same force at 0.05 and 0.5 m/s (within 2 %)."""
    scenario = load_scenario("cb-ants", ["object.mu_k=0.3"])
    expected = 0.3 * scenario.object.mass * scenario.sim.gravity
    for speed in (0.05, 0.5):
        friction, _ = drive_object(scenario, np.array([speed, 0.0]))
        assert friction == pytest.approx(expected, rel=0.02)


@pytest.mark.parametrize("spacing", [0.25, 1.0])
def test_floor_friction_does_not_depend_on_the_skid_spacing(spacing: float) -> None:
    """object.skid_spacing changes how many skids carry a 3 m x 2 m slab (128 or 8: the power
    of two nearest area/spacing^2), not its Coulomb friction mu_k*M*g (2 %) or its weight on the
    floor (1 %)."""
    scenario = load_scenario(
        "cb-ants",
        ["object.size=[3.0, 2.0]", "robots.radius=0.05", f"object.skid_spacing={spacing}"],
    )
    model = build_scene(scenario).model
    skids = sum(model.geom(i).name.startswith("skid") for i in range(model.ngeom))
    assert skids == {0.25: 128, 1.0: 8}[spacing]
    mass, mu_k, g = scenario.object.mass, scenario.object.mu_k, scenario.sim.gravity
    friction, normal = drive_object(scenario, np.array([0.2, 0.0]))
    assert friction == pytest.approx(mu_k * mass * g, rel=0.02)
    assert normal == pytest.approx(mass * g, rel=0.01)


@pytest.mark.parametrize(
    ("shape", "size", "spacing"),
    [("rectangle", (1.0, 0.6), 0.25), ("rectangle", (3.0, 2.0), 1.0), ("piano", (15.3, 14.3), 1.0)],
)
def test_skids_stand_for_a_uniform_contact(shape: str, size: tuple, spacing: float) -> None:
    """The skids' mean is the slab's centroid (a slide makes no torque) and their mean distance
    from it is the uniform contact's (a spin meets mu_k*M*g*mean|r|): the closed form for a
    rectangle, 10^6 random points for the piano, within 0.2 %."""
    outline = shapes.shape_outline(shape, size)
    points = shapes.support_points(outline, spacing)
    extent = float(np.max(np.ptp(outline, axis=0)))
    assert np.abs(points.mean(axis=0)).max() < 1e-9 * extent
    if shape == "rectangle":
        expected = shapes.rectangle_mean_distance(*size)
    else:
        rng = np.random.default_rng(0)
        lo, hi = outline.min(axis=0), outline.max(axis=0)
        samples = rng.uniform(lo, hi, size=(1_000_000, 2))
        inside = np.concatenate(
            [shapes.point_in_polygon(chunk, outline) for chunk in np.array_split(samples, 50)]
        )
        expected = float(np.linalg.norm(samples[inside], axis=1).mean())
    assert np.linalg.norm(points, axis=1).mean() == pytest.approx(expected, rel=0.002)


def test_spin_friction_is_the_uniform_contacts() -> None:
    """Spinning in place at 0.05 rad/s, the slab's friction torque is mu_k*M*g times the mean
    distance of a uniform contact from its centre, within 5 %.

    The bound is not the sliding friction's 2 %: MuJoCo's soft contacts load the faster-sliding
    outer skids more (3.05 N against 1.85 N on the inner ones at 0.2 rad/s, with the same
    penetration), which adds about 3 % at 0.05 rad/s and 12 % at 1 rad/s (README, Known
    limits). The torque still falls short of a layout that only rounds it up: the skids of a
    grid reaching to the edges gave +35 %."""
    scenario = load_scenario("cb-ants")
    mass, mu_k, g = scenario.object.mass, scenario.object.mu_k, scenario.sim.gravity
    torque, normal = spin_object(scenario, 0.05, seconds=6.0)
    expected = mu_k * mass * g * shapes.rectangle_mean_distance(*scenario.object.size)
    assert torque == pytest.approx(expected, rel=0.05)
    assert normal == pytest.approx(mass * g, rel=0.01)


def test_platform_resistance_is_viscous_mu_v() -> None:
    """The rolling platform resists with mu_v*v within 5 %, at two speeds (viscous, not
    Coulomb), from the casters' bearing damping alone."""
    scenario = load_scenario("p-ants")
    mu_v = scenario.object.mu_v
    for speed in (0.1, 0.3):
        resistance, normal = drive_object(scenario, np.array([speed, 0.0]), seconds=6.0)
        assert resistance == pytest.approx(mu_v * speed, rel=0.05)
    assert normal == pytest.approx(scenario.object.mass * scenario.sim.gravity, rel=0.02)


@pytest.mark.parametrize("mass", [50.0, 24500.0])
def test_platform_resistance_holds_on_a_circle_whatever_the_load(mass: float) -> None:
    """Driven around a 1 m circle at 0.2 m/s with its yaw held, the platform resists along
    its motion with mu_v*v and takes m v^2/R across it, within 5 %, at the default 50 kg and
    at the 24.5 t of the envelope's largest (60 kN on each caster; mu_v at 0.4 N s/m a kg):
    the casters roll, and neither creep nor steer. m is all that moves: the object, its
    casters and the idle robots welded to it."""
    scenario = load_scenario("p-ants", [f"object.mass={mass}", f"object.mu_v={0.4 * mass}"])
    scene = build_scene(scenario)
    along, across = drive_on_circle(scenario, speed=0.2, radius=1.0, scene=scene)
    assert along == pytest.approx(scenario.object.mu_v * 0.2, rel=0.05)
    assert across == pytest.approx(scene.model.body_mass.sum() * 0.2**2 / 1.0, rel=0.05)


def _weld_stiffness(leader_mass: float) -> float:
    """The leader's weld's stiffness in the plane, N/m: its wrist force over the stretch
    between its wrist and its contact on a 5 t platform, 0.3 s into a pull of 20 N per kg
    of its base by its x motor alone (so that both bases stretch their welds alike, and
    MuJoCo's impedance, which varies with the stretch, is the same)."""
    scenario = load_scenario(
        "p-ants", ["object.mass=5000", "object.mu_v=2000", f"leader.mass={leader_mass}"]
    )
    scene = build_scene(scenario)
    model, data = scene.model, mujoco.MjData(scene.model)
    scene.reset(data)
    data.actuator("robot1/x").ctrl = 20.0 * leader_mass
    while data.time < 0.3:
        mujoco.mj_step(model, data)
    stretch = data.site("robot1/attachment").xpos - data.site("contact1").xpos
    return float(np.linalg.norm(data.sensor("robot1/force").data) / np.hypot(*stretch[:2]))


def test_the_leaders_weld_is_as_stiff_as_its_base() -> None:
    """MuJoCo softens a weld by its diagonal approximation of the constraint's inverse mass,
    so a weld's stiffness is proportional to the lighter body's mass: ten times the base,
    ten times the stiffness (within 10 %: the 5 t platform's own inverse mass adds 0.1 %).
    The approximation averages x, y and z: with the followers' 0.1 kg carriage on its
    slide z, the leader's weld was 2.2 times stiffer for ten times the base (1.8e5 and
    4.1e5 N/m), and a 16 t platform rang on it (docs/control.md)."""
    assert _weld_stiffness(30.0) / _weld_stiffness(3.0) == pytest.approx(10.0, rel=0.1)


def test_the_default_platform_mass_is_the_model_files() -> None:
    """The casters' mass follows the load by the default slab's (scene.PLATFORM_MASS)."""
    spec = mujoco.MjSpec.from_file(str(MODELS / "p_ants" / "platform.xml"))
    assert spec.body("object").mass == PLATFORM_MASS


def test_platform_yaw_resistance_is_proposition_1() -> None:
    """Spinning in place, the platform resists with Proposition 1's torque (mu_v/M)*J*omega
    within 5 % (the platform's bound), from the casters placed at mean |p|^2 = J/M."""
    scenario = load_scenario("p-ants")
    scene = build_scene(scenario)
    for rate in (0.1, 0.3):
        torque, _ = spin_object(scenario, rate, seconds=6.0, scene=scene)
        expected = scenario.object.mu_v / scene.mass * scene.inertia * rate
        assert torque == pytest.approx(expected, rel=0.05)


@pytest.fixture(scope="module")
def cb_ants_log(tmp_path_factory):
    path = tmp_path_factory.mktemp("cb") / "cb-ants.mcap"
    simulate(load_scenario("cb-ants"), out=path)
    return read_log(path)


@pytest.fixture(scope="module")
def p_ants_log(tmp_path_factory):
    path = tmp_path_factory.mktemp("p") / "p-ants.mcap"
    simulate(load_scenario("p-ants"), out=path)
    return read_log(path)


def _steady(log, key: str) -> np.ndarray:
    t = log.robots["t"]
    return log.robots[key][t >= t[-1] / 2]


def test_cb_ants_followers_reach_the_boost_consensus(cb_ants_log) -> None:
    """Theorem 1: each follower's measured force -> mu_k*M*g/N and their sum -> phi (3 %)."""
    predicted = analysis.predictions(cb_ants_log.scenario)
    force = _steady(cb_ants_log, "force_measured")  # (T, N, 2)
    per_follower = np.linalg.norm(force[:, 1:, :], axis=2).mean(axis=0)
    np.testing.assert_allclose(per_follower, predicted["boost"], rtol=0.03)
    summed = np.linalg.norm(force[:, 1:, :].sum(axis=1), axis=1).mean()
    assert summed == pytest.approx(predicted["phi"], rel=0.03)


def test_cb_ants_followers_align_with_the_motion(cb_ants_log) -> None:
    """Every follower pushes along the object's motion within 3 degrees."""
    force = _steady(cb_ants_log, "force_measured")[:, 1:, :]
    t = cb_ants_log.object["t"]
    motion = cb_ants_log.object["velocity"][t >= t[-1] / 2]
    angle = np.degrees(
        np.abs(
            np.arctan2(
                force[..., 0] * motion[:, None, 1] - force[..., 1] * motion[:, None, 0],
                force[..., 0] * motion[:, None, 0] + force[..., 1] * motion[:, None, 1],
            )
        )
    )
    assert angle.max() < 3.0


def test_cb_ants_object_reaches_the_desired_speed(cb_ants_log) -> None:
    t = cb_ants_log.object["t"]
    speed = np.linalg.norm(cb_ants_log.object["velocity"][t >= t[-1] / 2], axis=1)
    desired = float(cb_ants_log.scenario["leader.speed"])
    assert speed.mean() == pytest.approx(desired, rel=0.03)
    assert np.abs(speed / desired - 1.0).max() < 0.03


def test_cb_ants_metrics_agree_with_the_raw_log(cb_ants_log) -> None:
    figures = analysis.metrics(cb_ants_log)
    assert abs(figures["follower_force_error"]) < 0.03
    assert abs(figures["phi_error"]) < 0.03
    assert abs(figures["speed_error"]) < 0.03
    assert figures["alignment_error_deg"] < 3.0


def test_p_ants_amplification(p_ants_log) -> None:
    """P-ANTS: the team applies mu_v/(mu_v-(N-1)K) times the leader's force (5 %)."""
    scenario = p_ants_log.scenario
    mu_v, gain = float(scenario["object.mu_v"]), float(scenario["followers.gain"])
    count = int(scenario["robots.count"])
    force = _steady(p_ants_log, "force_measured")
    total = np.linalg.norm(force.sum(axis=1), axis=1).mean()
    leader = np.linalg.norm(force[:, 0, :], axis=1).mean()
    assert total / leader == pytest.approx(mu_v / (mu_v - (count - 1) * gain), rel=0.05)


def test_p_ants_followers_push_in_proportion_to_their_velocity(p_ants_log) -> None:
    gain = float(p_ants_log.scenario["followers.gain"])
    force = _steady(p_ants_log, "force_measured")[:, 1:, :]
    velocity = _steady(p_ants_log, "contact_velocity")[:, 1:, :]
    expected = gain * velocity.mean(axis=0)
    np.testing.assert_allclose(force.mean(axis=0), expected, atol=0.03 * np.abs(expected).max())


def test_wrist_sensor_reads_the_applied_force_in_the_world_frame(tmp_path) -> None:
    """With the whole team turned by 30 degrees and moving along 60 degrees, each wrist
    sensor (site frame, rotated by the robot's heading) reads its command at steady state."""
    path = tmp_path / "turned.mcap"
    simulate(
        load_scenario("cb-ants", ["object.yaw=30", "leader.heading=60", "sim.duration=12"]),
        out=path,
    )
    log = read_log(path)
    command = _steady(log, "force_command").mean(axis=0)
    measured = _steady(log, "force_measured").mean(axis=0)
    np.testing.assert_allclose(measured, command, atol=0.01 * np.abs(command).max())
    assert np.degrees(np.abs(log.object["yaw"][-1] - math.radians(30))) < 1.0


def test_paper_law_without_integral_lags_by_its_share(tmp_path) -> None:
    """Eq. 10 alone (no integral): the leader supplies its share mu_k*M*g/N only from a speed
    deficit, so the steady speed is |v_d| - mu_k*M*g/(N*K_p) (with the path correction off)."""
    path = tmp_path / "paper.mcap"
    scenario = load_scenario(
        "cb-ants",
        ["leader.law=paper", "leader.gain=60", "leader.position_gain=0", "sim.duration=12"],
    )
    simulate(scenario, out=path)
    log = read_log(path)
    predicted = analysis.predictions(log.scenario)
    t = log.object["t"]
    speed = np.linalg.norm(log.object["velocity"][t >= t[-1] / 2], axis=1).mean()
    expected = scenario.leader.speed - predicted["boost"] / scenario.leader.gain
    assert speed == pytest.approx(expected, rel=0.03)


@pytest.mark.parametrize("count", [200, 1000, 3000])
def test_large_pianos_slide_on_128_skids(count: int) -> None:
    """`scene.piano_for` scales the skid spacing with the piano, so that a large team's piano
    slides on 128 skids at any size (the friction of a uniform contact all the same, see
    test_skids_stand_for_a_uniform_contact); the physics step does not grow with its area."""
    scenario = load_scenario("cb-ants", piano_for(count, 0.02))
    outline = shapes.shape_outline(scenario.object.shape, scenario.object.size)
    assert len(shapes.support_points(outline, scenario.object.skid_spacing)) == 128


@pytest.mark.parametrize(("mu_s", "direction"), [(0.8, (1.0, 0.0)), (1.2, (-1.0, 2.0))])
def test_static_friction_holds_up_to_mu_s_M_g(mu_s: float, direction: tuple) -> None:
    """With object.mu_s the slab at rest holds against any pull below mu_s*M*g (above the
    kinetic mu_k*M*g too), and breaks away at it: a pull rising at `rate` N/s gains at most
    sqrt(2 m STICK_SPEED rate) more while the slab (and the idle robots it drags, m in all)
    gathers STICK_SPEED."""
    scenario = load_scenario("cb-ants", [f"object.mu_s={mu_s}"])
    scene = build_scene(scenario)
    weight = scenario.object.mass * scenario.sim.gravity
    dragged = float(np.sum(scene.model.body_mass))
    rate = 2.0
    force = break_away(
        scenario, np.array(direction), rate=rate, most=2 * mu_s * weight, scene=scene
    )
    gained = math.sqrt(2.0 * dragged * STICK_SPEED * rate) + rate * scenario.sim.timestep
    assert mu_s * weight <= force <= mu_s * weight + gained
    assert force > 1.3 * scenario.object.mu_k * weight  # not the kinetic friction


def test_without_static_friction_the_soft_contact_creeps() -> None:
    """`object.mu_s = auto` is MuJoCo's own Coulomb friction: its soft contacts creep under a
    pull below mu_k*M*g (why `Stiction` exists), and no friction is switched."""
    scenario = load_scenario("cb-ants")
    weight = scenario.object.mu_k * scenario.object.mass * scenario.sim.gravity
    assert Stiction.of(scenario, build_scene(scenario)) is None
    assert break_away(scenario, np.array([1.0, 0.0]), rate=2.0, most=weight) < weight


def test_with_static_friction_the_leader_breaks_the_slab_away_alone(tmp_path) -> None:
    """With mu_s = 1.2 (more than the leader's first push): a rigid slab held by static
    friction passes the followers no tug, so until it slides each of their wrists reads
    under 1 % of its share; the leader pulls alone up to mu_s*M*g (its wrist within 1 % of
    it in the step before the slab slides); once it slides the followers deliver their
    share (within 3 % over the run's second half: Theorem 1's consensus, on mu_k)."""
    path = tmp_path / "stiction.mcap"
    scenario = load_scenario(
        "cb-ants", ["object.mu_s=1.2", "sim.duration=4", "log.rate=500", "log.foxglove=false"]
    )
    simulate(scenario, out=path, analyse=False)
    log = read_log(path)
    predicted = analysis.predictions(log.scenario)
    t = log.object["t"]
    speed = np.hypot(*log.object["velocity"].T)
    force = np.hypot(*log.robots["force_measured"].transpose(2, 0, 1))  # (T, N)
    slides = int(np.argmax(speed >= STICK_SPEED))
    assert slides > 0 and t[slides] > 0.5  # the leader's first push does not move it
    assert np.max(force[:slides, 1:]) < 0.01 * predicted["boost"]
    weight = scenario.object.mass * scenario.sim.gravity
    assert force[slides - 1, 0] == pytest.approx(1.2 * weight, rel=0.01)
    late = t >= t[-1] / 2
    assert force[late, 1:].mean(axis=0) == pytest.approx(predicted["boost"], rel=0.03)
