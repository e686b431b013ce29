"""Every model loads, compiles and stays stable, as a menagerie model must."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

from coop_manip.config.scenario import load_scenario
from coop_manip.geometry import shapes
from coop_manip.world.scene import build_scene

MODELS = Path(__file__).resolve().parent.parent / "models"


@pytest.mark.parametrize(
    "path", sorted(MODELS.glob("*/*.xml")), ids=lambda p: p.parent.name + "/" + p.name
)
def test_model_file_compiles(path: Path) -> None:
    assert mujoco.MjModel.from_xml_path(str(path)).nbody >= 2


STANDALONE = ["robot/holonomic_robot.xml", "cb_ants/scene.xml", "p_ants/scene.xml"]


@pytest.mark.parametrize("name", STANDALONE)
def test_model_stays_at_rest(name: str) -> None:
    """The robot alone (gravity-compensated) and each scene with its default slab settle."""
    model = mujoco.MjModel.from_xml_path(str(MODELS / name))
    data = mujoco.MjData(model)
    for _ in range(500):
        mujoco.mj_step(model, data)
    assert np.all(np.isfinite(data.qpos))
    assert np.all(np.abs(data.qvel) < 1e-3)
    assert np.all(np.abs(data.qpos - model.qpos0) < 1e-2)


@pytest.mark.parametrize(
    "overrides",
    [
        [],
        ["object.shape=disc", "robots.count=3"],
        ["object.shape=piano", "robots.placement=uniform", "robots.count=7"],
        ["object.support=platform", "object.mass=50", "robots.count=2"],
        ["robots.count=16", "robots.radius=0.03"],
        ["object.yaw=45"],
    ],
    ids=lambda o: " ".join(o) or "default",
)
def test_composed_scene_is_at_rest_and_compiles_from_its_xml(overrides: list[str]) -> None:
    """Idle robots: the composed scene settles without drift, the welds hold at the contact
    points, and its XML (the log's model.xml) compiles on its own."""
    scene = build_scene(load_scenario("cb-ants", overrides))
    data = mujoco.MjData(scene.model)
    scene.reset(data)
    start = data.qpos[scene.indices.object_qpos].copy()
    for _ in range(1000):
        mujoco.mj_step(scene.model, data)
    moved = data.qpos[scene.indices.object_qpos] - start
    assert np.all(np.abs(moved[[0, 1, 3]]) < 1e-4)
    # Settling into the soft contact: the skids' solimp width (1 cm) bounds the penetration.
    assert abs(moved[2]) < 0.01
    wrist = data.site_xpos[
        [scene.model.site(f"robot{i}/attachment").id for i in range(1, scene.robot_count + 1)]
    ]
    contact = data.site_xpos[
        [scene.model.site(f"contact{i}").id for i in range(1, scene.robot_count + 1)]
    ]
    assert np.max(np.linalg.norm(wrist - contact, axis=1)) < 1e-4
    assert mujoco.MjModel.from_xml_string(scene.xml).nbody == scene.model.nbody


# What compiling without textures changes: the textures, the materials' texture ids, and the
# name buffer (the textures' names, and the addresses of the names stored after them).
_TEXTURE_FIELDS = ("ntex", "ntexdata", "mat_texid", "nnames", "nnames_map", "names_map",
                   "nbuffer", "signature")  # fmt: skip


@pytest.mark.parametrize(
    ("base", "overrides"),
    [
        ("cb-ants", []),
        ("p-ants", []),
        ("cb-ants", ["object.shape=piano", "robots.placement=uniform"]),
    ],
)
def test_scene_model_is_its_xml_compiled_without_textures(base, overrides) -> None:
    """`Scene.model` skips the textures' pixels; every other field is the one the log's
    model.xml compiles to, bit for bit, so a run on either model is the same run."""
    scene = build_scene(load_scenario(base, overrides))
    full = mujoco.MjModel.from_xml_string(scene.xml)
    assert full.ntex > 0 and scene.model.ntex == 0
    compared = 0
    for name in dir(full):
        value = getattr(full, name)
        if name.startswith(("_", "tex_", "name_")) or name in _TEXTURE_FIELDS:
            continue
        if isinstance(value, np.ndarray):
            mine = getattr(scene.model, name)
            assert value.shape == mine.shape and value.tobytes() == mine.tobytes(), name
            compared += 1
        elif isinstance(value, (int, float)):
            assert value == getattr(scene.model, name), name
    assert compared > 100
    for kind, count in (("BODY", "nbody"), ("JOINT", "njnt"), ("GEOM", "ngeom"),
                        ("SITE", "nsite"), ("ACTUATOR", "nu"), ("SENSOR", "nsensor"),
                        ("EQUALITY", "neq")):  # fmt: skip
        objtype = getattr(mujoco.mjtObj, f"mjOBJ_{kind}")
        for i in range(getattr(full, count)):
            name = mujoco.mj_id2name(full, objtype, i)
            assert mujoco.mj_id2name(scene.model, objtype, i) == name


def test_centrosymmetric_placement_satisfies_assumption_3() -> None:
    for shape, count in (("rectangle", 4), ("rectangle", 10), ("disc", 5), ("disc", 8)):
        scene = build_scene(
            load_scenario("cb-ants", [f"object.shape={shape}", f"robots.count={count}"])
        )
        assert np.linalg.norm(scene.contact_points.sum(axis=0)) < 1e-9


def test_impossible_centrosymmetric_placement_falls_back_to_balanced() -> None:
    # Five robots on a rectangle cannot come in opposite pairs: the builder places them
    # balanced (the same points as placement = balanced) and says so in its notes; four on
    # the L, where balanced spacing would have to vary more than twofold, uniformly.
    scene = build_scene(load_scenario("cb-ants", ["robots.count=5"]))
    balanced = build_scene(
        load_scenario("cb-ants", ["robots.count=5", "robots.placement=balanced"])
    )
    np.testing.assert_array_equal(scene.contact_points, balanced.contact_points)
    (note,) = scene.notes
    assert "placed balanced instead" in note and balanced.notes == ()
    with pytest.raises(ValueError, match="centrosymmetric placement is impossible"):
        shapes.perimeter_points(scene.outline, 5, centrosymmetric=True)
    l_shape = ["object.shape=l-shape", "object.size=[1.0, 0.8]", "robots.radius=0.05"]
    scene = build_scene(load_scenario("cb-ants", l_shape))
    uniform = build_scene(load_scenario("cb-ants", [*l_shape, "robots.placement=uniform"]))
    np.testing.assert_array_equal(scene.contact_points, uniform.contact_points)
    (note,) = scene.notes
    assert "placed uniformly instead" in note


@pytest.mark.parametrize(
    ("shape", "size", "count"),
    [("rectangle", "[1.0, 0.6]", 9), ("l-shape", "[2.0, 1.6]", 12), ("piano", "[1.5, 1.4]", 9)],
)
def test_balanced_placement_balances_the_followers(shape: str, size: str, count: int) -> None:
    """`balanced`: the followers' grips sum to zero about the centre of mass (here 5 cm off
    the centroid), so equal pushes along any direction have no moment about it."""
    keys = [f"object.shape={shape}", f"object.size={size}", f"robots.count={count}"]
    keys += ["robots.placement=balanced", "object.com_offset=[0.05, -0.02]", "robots.radius=0.05"]
    scene = build_scene(load_scenario("cb-ants", keys))
    followers = np.asarray(scene.contact_points)[1:] - np.array([0.05, -0.02])
    assert np.linalg.norm(followers.sum(axis=0)) < 1e-9 * count
    on_rim = shapes._distance_to_boundary(np.asarray(scene.contact_points), scene.outline)
    assert np.max(on_rim) < 1e-9  # every grip on the outline


def test_balanced_placement_needs_three_robots() -> None:
    with pytest.raises(ValueError, match="at least 3 robots"):
        build_scene(load_scenario("cb-ants", ["robots.count=2", "robots.placement=balanced"]))


def test_mass_and_inertia_come_from_the_shape() -> None:
    scene = build_scene(load_scenario("cb-ants", ["object.mass=3", "object.size=[2.0, 1.0]"]))
    body = scene.model.body("object")
    assert body.mass[0] == pytest.approx(3.0)
    assert body.inertia[2] == pytest.approx(3.0 * (2.0**2 + 1.0**2) / 12.0)


@pytest.mark.parametrize(
    "overrides",
    [
        ["object.shape=polygon", "object.sides=5", "robots.count=5", "robots.placement=uniform"],
        ["object.shape=l-shape", "robots.placement=uniform", "robots.count=5",
         "robots.radius=0.04"],
        [
            "object.shape=vertices",
            "object.vertices=[[0, 0], [1.2, 0], [1.2, 0.4], [0.6, 0.8], [0, 0.4]]",
            "robots.placement=uniform",
        ],
        ["object.com_offset=[0.1, -0.05]"],
        ["robots.placement=random", "seed=3", "robots.radius=0.03"],
        ["robots.placement=explicit", "robots.points=[[0.5, 0.1], [-0.5, -0.1], [0.2, 0.3]]",
         "robots.count=3"],
    ],
    ids=lambda o: " ".join(o),
)  # fmt: skip
def test_shapes_and_placements_build_and_settle(overrides: list[str]) -> None:
    scene = build_scene(load_scenario("cb-ants", overrides))
    data = mujoco.MjData(scene.model)
    scene.reset(data)
    start = data.qpos[scene.indices.object_qpos].copy()
    for _ in range(500):
        mujoco.mj_step(scene.model, data)
    assert np.all(np.abs((data.qpos[scene.indices.object_qpos] - start)[[0, 1, 3]]) < 1e-4)


def test_vertices_give_the_polygon_mass_properties() -> None:
    """A 2 x 1 rectangle given as vertices (clockwise, off-centre): recentred, CCW, and
    J = M (a^2 + b^2) / 12."""
    scenario = load_scenario(
        "cb-ants",
        ["object.shape=vertices", "object.vertices=[[3, 1], [3, 2], [5, 2], [5, 1]]",
         "object.mass=6", "robots.placement=uniform"],
    )  # fmt: skip
    scene = build_scene(scenario)
    assert scene.inertia == pytest.approx(6.0 * (4.0 + 1.0) / 12.0)
    np.testing.assert_allclose(scene.outline.mean(axis=0), 0.0, atol=1e-12)


def test_com_offset_moves_the_centre_of_mass_and_lowers_j() -> None:
    scene = build_scene(load_scenario("cb-ants", ["object.com_offset=[0.1, 0.0]"]))
    body = scene.model.body("object")
    np.testing.assert_allclose(body.ipos, [0.1, 0.0, 0.0])
    # (the model's XML keeps 6 significant digits)
    assert body.inertia[2] == pytest.approx(2.0 * (1.36 / 12.0 - 0.01), rel=1e-5)


def test_random_placement_is_seeded() -> None:
    def placed(seed: int):
        sets = ["robots.placement=random", f"seed={seed}", "robots.radius=0.02"]
        return build_scene(load_scenario("cb-ants", sets))

    a, b, c = placed(1), placed(1), placed(2)
    np.testing.assert_array_equal(a.contact_points, b.contact_points)
    assert not np.allclose(a.contact_points, c.contact_points)


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        (["robots.count=40"], "overlap: their bases are"),
        (["robots.placement=explicit", "robots.count=2", "robots.points=[[0.5, 0], [0, 0]]"],
         "from the object's outline"),
        (["object.shape=vertices", "object.vertices=[[0, 0], [1, 1], [1, 0], [0, 2]]"],
         "intersects itself"),
        (["object.com_offset=[0.45, 0.0]"], "too far from the centroid"),
    ],
)  # fmt: skip
def test_impossible_layouts_are_refused(overrides, message) -> None:
    with pytest.raises(Exception, match=message):
        build_scene(load_scenario("cb-ants", overrides))


@pytest.mark.parametrize("shape", ["rectangle", "l-shape"])
def test_a_crowded_team_is_refused_with_the_smallest_size_that_fits(shape) -> None:
    # 20 robots of 0.1 m do not fit around the default 1 x 0.6 m slab; the refusal names the
    # smallest object.size of the shape that fits them, and that size builds.
    crowded = [f"object.shape={shape}", "robots.count=20"]
    with pytest.raises(ValueError, match=r"object\.size of at least \[") as error:
        build_scene(load_scenario("cb-ants", crowded))
    size = str(error.value).split("object.size of at least ")[1].rstrip(")")
    scene = build_scene(load_scenario("cb-ants", [*crowded, f"object.size={size}"]))
    assert scene.robot_count == 20


@pytest.mark.parametrize(
    ("timestep", "time_constant"), [(0.001, 0.004), (0.002, 0.004), (0.005, 0.01)]
)
def test_the_welds_time_constant_is_at_least_two_steps(timestep, time_constant) -> None:
    # MuJoCo's soft constraints need a time constant of at least two steps: the welds keep
    # their 4 ms where the step allows it and take two steps beyond.
    scene = build_scene(load_scenario("cb-ants", [f"sim.timestep={timestep}"]))
    np.testing.assert_allclose(scene.model.eq_solref[:, 0], time_constant)
