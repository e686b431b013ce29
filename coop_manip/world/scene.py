"""Scene builder: scenario -> compiled MuJoCo model with named indices.

    scene = build_scene(scenario)          # Scenario from coop_manip.config.scenario
    data = mujoco.MjData(scene.model)
    scene.reset(data)                      # the initial state (keyframe "start")

The builder starts from the MJCF files in `models/` (the support scene and the robot model),
reshapes the object from the scenario, attaches N robots with MjSpec, and welds each robot's
wrist site to a site on the object's perimeter (weld site1/site2: the weld holds at the contact
point, not at the object's centre). Robot 1 is the leader.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Callable
from copy import copy, deepcopy
from dataclasses import dataclass, replace
from decimal import ROUND_FLOOR, Decimal
from functools import partial
from pathlib import Path

import mujoco
import numpy as np

from coop_manip.config import scenario as _scenario
from coop_manip.config.automatic import CHASSIS_HALF_HEIGHT, leader_mass, robot_mass, sticks
from coop_manip.config.scenario import Scenario
from coop_manip.geometry import shapes

# models/ ships in the wheel as coop_manip/models; a checkout keeps it beside the package.
_PACKAGE = Path(__file__).resolve().parent.parent  # coop_manip/
MODELS = _PACKAGE / "models" if (_PACKAGE / "models").is_dir() else _PACKAGE.parent / "models"
SCENE_FILES = {
    "floor": MODELS / "cb_ants" / "scene.xml",
    "platform": MODELS / "p_ants" / "scene.xml",
}
ROBOT_FILE = MODELS / "robot" / "holonomic_robot.xml"

WELD_SOLREF = (0.004, 1.0)  # stiff weld: time constant 2 physics steps at the default 2 ms


INTEGRATORS = {
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
    "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
    "euler": mujoco.mjtIntegrator.mjINT_EULER,
    "rk4": mujoco.mjtIntegrator.mjINT_RK4,
}


def weld_solref(timestep: float) -> tuple[float, float]:
    """The welds' solref at `timestep`: WELD_SOLREF's 4 ms time constant, or two steps where
    the step is longer (MuJoCo's soft constraints need a time constant of at least two steps
    to stay stable)."""
    return max(WELD_SOLREF[0], 2.0 * timestep), WELD_SOLREF[1]


GAP = 0.02  # m, clearance between a robot's chassis and the object's edge
OBSTACLE_BIT = 2  # collision bit shared by obstacles (conaffinity) and what hits them (contype)
OBSTACLE_HEIGHT = 0.3  # m
RANDOM_ATTEMPTS = 100
# The default slab's mass on its rolling platform (models/p_ants/platform.xml), kg.
PLATFORM_MASS = 50.0
# The robot's sensors of the object's motion where it holds it (models/robot): the composer
# points them at the object's side of its weld.
ATTACHMENT_SENSORS = ("attachment_velocity", "attachment_angular_velocity")
# Each robot's actuators, in order: the motors' forces x, y and torque, then the dampers of
# the motors' velocity servos (force = -ctrl * joint velocity, ctrl the damping, >= 0).
ACTUATORS = (
    "x",
    "y",
    "yaw",
    "damp_x",
    "damp_y",
    "damp_yaw",
)  # draws of a random placement before giving up on overlaps


@dataclass(frozen=True)
class SceneIndices:
    """Addresses into MjData arrays, one row per robot (robot 1 first)."""

    object_qpos: np.ndarray  # (4,) x, y, z, yaw
    object_qvel: np.ndarray  # (4,)
    robot_qpos: np.ndarray  # (N, 3) x, y, yaw
    robot_body: np.ndarray  # (N,) body ids of the robot bases
    actuator: np.ndarray  # (N, 6) motors x, y, yaw, then their dampers (ACTUATORS)
    force: np.ndarray  # (N, 3) sensordata rows of the wrist force sensor (site frame)
    torque: np.ndarray  # (N, 3)
    contact_velocity: np.ndarray  # (N, 3) world frame
    angular_velocity: np.ndarray  # (N, 3) world frame
    position: np.ndarray  # (N, 3) world frame
    yaw: np.ndarray  # (N,)
    motor: np.ndarray  # (N, 3) what the base's motors apply: force x, y (world), torque z
    attachment_velocity: np.ndarray  # (N, 3) the object's, where the robot holds it
    attachment_angular_velocity: np.ndarray  # (N, 3)
    weld: np.ndarray  # (N,) equality ids

    def ctrl_view(self, data: mujoco.MjData) -> np.ndarray:
        """data.ctrl as an (N, 3) view [fx, fy, torque] per robot (the robots' motors are the
        model's only actuators, in robot order)."""
        return data.ctrl.reshape(len(self.actuator), 6)

    @property
    def sensors(self) -> np.ndarray:
        """(N, 25) sensordata rows per robot: force 3, torque 3, contact velocity 3, angular
        velocity 3, position 3, yaw 1, motor 3, attachment velocity 3, attachment angular
        velocity 3 (one gather reads every robot's sensors)."""
        cached = self.__dict__.get("_sensors")
        if cached is None:
            cached = np.hstack(
                [self.force, self.torque, self.contact_velocity, self.angular_velocity,
                 self.position, self.yaw[:, None], self.motor, self.attachment_velocity,
                 self.attachment_angular_velocity]
            )  # fmt: skip
            object.__setattr__(self, "_sensors", cached)
        return cached

    def sensor_view(self, data: mujoco.MjData) -> np.ndarray | None:
        """data.sensordata as an (N, 25) view laid out as `sensors` (it follows the physics
        step by step), or None when the robots' sensors are not one contiguous block."""
        rows = self.sensors
        start = int(rows[0, 0])
        if not np.array_equal(rows.ravel(), np.arange(start, start + rows.size)):
            return None
        return data.sensordata[start : start + rows.size].reshape(rows.shape)


@dataclass(frozen=True)
class Scene:
    """A compiled scene and everything the loop needs to know about it."""

    model: mujoco.MjModel  # `xml` compiled without its textures (only rendering reads them)
    # the MJCF, textures included (the log's model.xml), or the function that writes it the
    # first time `xml` is read (a scene `Scenes` made from another's model)
    xml_source: str | Callable[[], str]
    indices: SceneIndices
    outline: np.ndarray  # (K, 2) object outline, object frame (origin at the centre of mass)
    contact_points: np.ndarray  # (N, 2) r_i, object frame
    base_points: np.ndarray  # (N, 2) the robots' base centres, object frame
    robot_radius: float
    thickness: float
    height: float  # z of the object's centre at rest
    mass: float  # M
    inertia: float  # J about the vertical axis
    initial_qpos: np.ndarray
    notes: tuple[str, ...] = ()  # what the builder changed of the scenario, one line each

    @property
    def xml(self) -> str:
        """The scene's MJCF, textures included (the log's model.xml attachment)."""
        text = self.__dict__.get("_xml")
        if text is None:
            source = self.xml_source
            text = source if isinstance(source, str) else source()
            object.__setattr__(self, "_xml", text)
        return text

    @property
    def robot_count(self) -> int:
        return len(self.contact_points)

    @property
    def structure(self) -> tuple:
        """Every size of the model (the layout of MjData) and the sensor, motor and joint
        addresses a batch's loop reads: scenes of one structure can share a batch
        (`runner.batch.structure_key`). Worked out once a scene."""
        cached = self.__dict__.get("_structure")
        if cached is None:
            model, ix = self.model, self.indices
            sizes = tuple(
                (name, getattr(model, name))
                for name in sorted(dir(model))
                if name.startswith("n") and isinstance(getattr(model, name, None), int)
            )
            layout = tuple(
                np.ascontiguousarray(a).tobytes()
                for a in (ix.sensors, ix.actuator, ix.object_qpos, ix.object_qvel,
                          ix.robot_qpos, ix.robot_body)
            )  # fmt: skip
            cached = (sizes, layout)
            object.__setattr__(self, "_structure", cached)
        return cached

    def xml_or_writer(self) -> str | Callable[[], str]:
        """The MJCF where it is written, else the function that writes it once for every
        reader (`xml`): for a log that may never read it."""
        source = self.xml_source
        return source if isinstance(source, str) else (lambda: self.xml)

    def same_model(self, other: Scene) -> bool:
        """Whether the two scenes' models are one model (one object, or one MJCF)."""
        if self.model is other.model:
            return True
        mine, theirs = self.xml_source, other.xml_source
        return isinstance(mine, str) and isinstance(theirs, str) and mine == theirs

    def reset(self, data: mujoco.MjData) -> None:
        """Put `data` in the initial state and compute the derived quantities."""
        mujoco.mj_resetData(self.model, data)
        data.qpos[:] = self.initial_qpos
        mujoco.mj_forward(self.model, data)


@dataclass
class _Composed:
    """The scene's MJCF tree and what the builder worked out on the way (`_compose`)."""

    root: ET.Element
    outline: np.ndarray
    props: shapes.MassProperties
    contact_points: np.ndarray
    bases: np.ndarray
    height: float
    notes: list[str]


def build_scene(scenario: Scenario) -> Scene:
    """Compose the scene described by `scenario`."""
    composed = _compose(scenario)
    root, obj = composed.root, scenario.object
    xml = ET.tostring(root, encoding="unicode")
    model = mujoco.MjModel.from_xml_string(_untextured(root))
    indices = _indices(model, scenario.robots.count)
    if not np.array_equal(indices.actuator.ravel(), np.arange(model.nu)):
        raise AssertionError("the robots' motors must be the model's actuators, in order")
    qpos = _initial_qpos(model, indices, composed.bases, math.radians(obj.yaw))
    return Scene(
        model=model,
        xml_source=xml,
        indices=indices,
        outline=composed.outline,
        contact_points=composed.contact_points,
        base_points=composed.bases,
        robot_radius=scenario.robots.radius,
        thickness=obj.thickness,
        height=composed.height,
        mass=obj.mass,
        inertia=composed.props.inertia,
        initial_qpos=_resting(model, qpos),
        notes=tuple(composed.notes),
    )


def scene_xml(scenario: Scenario) -> str:
    """The scene's MJCF, textures included: `build_scene(scenario).xml`, without compiling
    its model or settling it (MjSpec's to_xml still compiles the spec, textures at 1x1)."""
    return ET.tostring(_compose(scenario).root, encoding="unicode")


def _compose(scenario: Scenario) -> _Composed:
    """The scenario's scene as an MJCF tree (`build_scene` compiles it)."""
    obj, robots = scenario.object, scenario.robots
    outline = shapes.shape_outline(
        obj.shape, tuple(obj.size), sides=obj.sides, vertices=np.array(obj.vertices)
    )
    props = shapes.mass_properties(outline, obj.mass, com_offset=np.array(obj.com_offset))
    # A random layout is drawn again (same seed, next attempt) until no robots overlap.
    size, notes = tuple(obj.size), []
    for attempt in range(RANDOM_ATTEMPTS if robots.placement == "random" else 1):
        contact_points, bases, note = _placed(scenario, size, outline, attempt=attempt)
        notes += [note] if note else []
        found = shapes.overlaps(bases, robots.radius, outline)
        if found is None:
            break

    spec = mujoco.MjSpec.from_file(str(SCENE_FILES[obj.support]))
    spec.option.timestep = scenario.sim.timestep
    spec.option.integrator = INTEGRATORS[scenario.sim.integrator]
    spec.option.gravity = [0.0, 0.0, -scenario.sim.gravity]
    body = spec.body("object")
    _shape_object(spec, body, obj.shape, outline, obj.thickness)
    height = _add_supports(spec, body, obj, outline, props)
    body.pos = [0.0, 0.0, height]
    body.mass = obj.mass
    body.inertia = _compilable(_diagonal_inertia(obj, props))
    body.ipos = [obj.com_offset[0], obj.com_offset[1], 0.0]
    body.explicitinertial = True

    _refuse_overlaps(found, scenario)
    obstacles = scenario.scene.obstacles
    if obstacles:
        _add_obstacles(spec, obstacles)
    for i, r in enumerate(contact_points, start=1):
        body.add_site(name=f"contact{i}", pos=[r[0], r[1], 0.0], size=[0.01, 0.0, 0.0])
    root = _attach_robots(
        _spec_xml(spec),
        robots,
        contact_points,
        bases,
        height,
        collide=bool(obstacles),
        leader_mass=leader_mass(scenario),
        weld=weld_solref(scenario.sim.timestep),
    )
    if robots.count > ARENA_ROBOTS:
        _size(root).set("memory", arena_memory(robots.count, obj))
    return _Composed(root, outline, props, contact_points, bases, height, notes)


def _compilable(inertia: list[float]) -> list[float]:
    """`inertia` as MuJoCo's compiler takes it: a slab's principal moments satisfy A + B >= C
    (a thin one's Ixx + Iyy exceeds its Izz by 2 M t^2 / 12 only), but the MJCF holds them to
    6 digits (`_written`), and for some masses the written Izz exceeds the written Ixx + Iyy:
    the compiler refuses that. A moment so written is set to the largest 6-digit value within
    the others' sum (a unit of its sixth digit from its value at most, where the writing
    moves every number by half a unit); any other is left as it is, so every scene the
    compiler took is the scene it was."""
    written = [_written(value) for value in inertia]
    out = list(inertia)
    for i in range(3):
        others = written[(i + 1) % 3] + written[(i + 2) % 3]
        if written[i] > others:  # the compiler's rule: A + B >= C
            out[i] = _floor_written(others)
    return out


def _floor_written(value: float) -> float:
    """The largest number of 6 significant digits at most `value` (> 0)."""
    exact = Decimal(value)
    unit = Decimal(1).scaleb(exact.adjusted() - 5)
    return float((exact / unit).to_integral_value(rounding=ROUND_FLOOR) * unit)


def _diagonal_inertia(obj, props: shapes.MassProperties) -> list[float]:
    """The slab's principal moments about its centre of mass (x, y, z)."""
    return [
        obj.mass * (props.second_moment[1] + obj.thickness**2 / 12.0),
        obj.mass * (props.second_moment[0] + obj.thickness**2 / 12.0),
        props.inertia,
    ]


def scene_key(scenario: Scenario) -> tuple:
    """Everything of `scenario` that `build_scene` reads: scenarios of one key have one scene,
    bit for bit (tests/test_scene_sharing.py holds the builder to it)."""
    random = scenario.robots.placement == "random"
    return (
        scenario.object,
        scenario.robots,
        scenario.scene,
        scenario.sim.timestep,
        scenario.sim.integrator,
        scenario.sim.gravity,
        scenario.leader.mass,
        scenario.seed if random else None,  # the layout's draw
    )


# MuJoCo writes an MJCF number with 6 significant digits (MjSpec's to_xml, which the
# builder's text goes through), so the model holds them so written: what `_compilable`
# checks, and what `_varied` sets in a built model for another object.mass and mu_k.
_WRITTEN = "{:.6g}"


def _written(value: float) -> float:
    return float(_WRITTEN.format(value))


def _sequential_sum(values: np.ndarray) -> float:
    """The sum in index order, as MuJoCo's compiler adds (numpy's sum pairs its terms)."""
    total = 0.0
    for value in values.tolist():
        total += value
    return total


def _varied(base: Scene, scenario: Scenario) -> Scene:
    """`build_scene(scenario)` from `base`, the scene of a scenario that differs from it in
    the floor object's mass and mu_k alone (`Scenes`): `base`'s model with the object's
    mass and inertia and the skids' friction set where the compiler puts them, and what
    follows from them computed again (`mj_setConst`, and the two statistics it leaves), field
    for field the model `build_scene` compiles; then settled as `build_scene` settles it.
    Its `xml` is written when first read."""
    obj = scenario.object
    props = shapes.mass_properties(base.outline, obj.mass, com_offset=np.array(obj.com_offset))
    inertia = [_written(value) for value in _compilable(_diagonal_inertia(obj, props))]
    model = copy(base.model)
    body = model.body("object").id
    model.body_mass[body] = _written(obj.mass)
    model.body_inertia[body] = inertia
    model.geom_friction[skid_geoms(model), 0] = _written(obj.mu_k)
    mujoco.mj_setConst(model, mujoco.MjData(model))
    model.stat.meanmass = _sequential_sum(model.body_mass[1:]) / (model.nbody - 1)
    model.stat.meaninertia = _sequential_sum(model.dof_M0) / model.nv
    qpos = _initial_qpos(model, base.indices, base.base_points, math.radians(obj.yaw))
    scene = replace(
        base,
        model=model,
        xml_source=partial(scene_xml, scenario),
        mass=obj.mass,
        inertia=props.inertia,
        initial_qpos=_resting(model, qpos),
    )
    object.__setattr__(scene, "_structure", base.structure)  # sizes and indices: base's
    return scene


class Scenes:
    """`build_scene` for many scenarios, building what they share once:

        scenes = Scenes()
        scene = scenes.build(scenario)     # == build_scene(scenario), field for field

    Scenarios of one `scene_key` (they differ in what the scene does not hold: the laws, the
    path, the run's length, the log) get one Scene. On the floor, scenarios that differ in
    the object's mass and mu_k alone share one compiled build: each gets the first one's
    model with its own values set (`_varied`), its settling its own. An object with static
    friction above kinetic (`sticks`) gets a build of its own: its run switches its model's
    damping."""

    def __init__(self) -> None:
        self._scenes: dict[tuple, Scene] = {}
        self._families: dict[tuple, Scene] = {}  # the first scene of each family

    def build(self, scenario: Scenario) -> Scene:
        """The scenario's scene (raises as `build_scene` raises)."""
        if sticks(scenario):
            return build_scene(scenario)
        key = scene_key(scenario)
        scene = self._scenes.get(key)
        if scene is not None:
            return scene
        obj = scenario.object
        family = None
        if obj.support == "floor":
            family = (replace(obj, mass=0.0, mu_k=0.0), *key[1:])
        base = self._families.get(family) if family is not None else None
        scene = build_scene(scenario) if base is None else _varied(base, scenario)
        self._scenes[key] = scene
        if family is not None:
            self._families.setdefault(family, scene)
        return scene


def _shape_object(spec: mujoco.MjSpec, body, shape: str, outline: np.ndarray, thickness: float):
    """Replace the default slab geom by one of the scenario's shape (visual, massless)."""
    slab = spec.geom("slab")
    half = thickness / 2.0
    if shape == "rectangle":
        extent = outline.max(axis=0)
        slab.type = mujoco.mjtGeom.mjGEOM_BOX
        slab.size = [extent[0], extent[1], half]
    elif shape == "disc":
        slab.type = mujoco.mjtGeom.mjGEOM_CYLINDER
        slab.size = [float(np.max(np.linalg.norm(outline, axis=1))), half, 0.0]
    else:
        triangles = shapes.triangulate(outline)
        k = len(outline)
        vertices = np.vstack(
            [
                np.column_stack([outline, -half * np.ones(k)]),
                np.column_stack([outline, half * np.ones(k)]),
            ]
        )
        faces = [(a + k, b + k, c + k) for a, b, c in triangles]  # top
        faces += [(a, c, b) for a, b, c in triangles]  # bottom
        for j in range(k):  # sides
            n = (j + 1) % k
            faces += [(j, n, n + k), (j, n + k, j + k)]
        spec.add_mesh(
            name="object_outline",
            uservert=vertices.ravel().tolist(),
            userface=np.ravel(faces).tolist(),
        )
        slab.type = mujoco.mjtGeom.mjGEOM_MESH
        slab.meshname = "object_outline"


def _add_supports(spec, body, obj, outline, props) -> float:
    """Skids (floor) or damped ball casters (platform) under the slab; returns the rest height.

    The model file's own skids or casters (for the default slab) are replaced by ones laid
    out for the scenario's shape.
    """
    for geom in [g for g in body.geoms if g.name.startswith("skid")]:
        spec.delete(geom)
    for child in [b for b in body.bodies if b.name.startswith("caster")]:
        spec.delete(child)
    if obj.support == "floor":
        skid = spec.find_default("skid")
        radius = float(skid.geom.size[0])
        points = shapes.support_points(outline, obj.skid_spacing)
        z = -obj.thickness / 2.0
        for k, p in enumerate(points):
            body.add_geom(
                default=skid, name=f"skid{k}", pos=[p[0], p[1], z], friction=[obj.mu_k, 0.0, 0.0]
            )
        return obj.thickness / 2.0 + radius
    caster = spec.find_default("caster")
    radius = float(caster.geom.size[0])
    # Each ball's mass follows the load it carries, as under the default slab (0.05 kg a
    # ball under 50 kg): MuJoCo's rolling contact is a soft constraint whose give grows as
    # the ball gets lighter against its load. With 0.05 kg balls under a 24.5 t platform
    # (60 kN each) the balls crept: 16 % less resistance on a 1 m circle, and a centripetal
    # force of 680 of the 980 N the circle takes (the same run with load-scaled balls:
    # +0.72 % and +0.5 %, as at 50 kg).
    ball = float(caster.geom.mass) * obj.mass / PLATFORM_MASS
    a, b = np.sqrt(props.second_moment)  # mean |p|^2 of the casters = J/M (Proposition 1)
    cx, cy = obj.com_offset
    positions = [(cx + a, cy + b), (cx - a, cy + b), (cx - a, cy - b), (cx + a, cy - b)]
    damping = obj.mu_v * radius**2 / len(positions)
    z = -obj.thickness / 2.0 - radius
    for k, (x, y) in enumerate(positions):
        wheel = body.add_body(name=f"caster{k}", pos=[x, y, z])
        wheel.add_joint(default=caster, name=f"caster{k}", damping=[damping])
        wheel.add_geom(default=caster, name=f"caster{k}", mass=ball)
    return obj.thickness / 2.0 + 2.0 * radius


def _add_obstacles(spec: mujoco.MjSpec, obstacles) -> None:
    """Static boxes in the world; the slab's geom gets the obstacle bit so it hits them
    (and, with conaffinity 0, still nothing else: the floor carries it on its skids)."""
    for k, box in enumerate(obstacles):
        yaw = math.radians(box.yaw)
        spec.worldbody.add_geom(
            name=f"obstacle{k}",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            pos=[box.center[0], box.center[1], OBSTACLE_HEIGHT / 2.0],
            quat=[math.cos(yaw / 2.0), 0.0, 0.0, math.sin(yaw / 2.0)],
            size=[box.size[0] / 2.0, box.size[1] / 2.0, OBSTACLE_HEIGHT / 2.0],
            contype=0,
            conaffinity=OBSTACLE_BIT,
            rgba=[0.55, 0.55, 0.6, 1.0],
        )
    spec.geom("slab").contype = OBSTACLE_BIT


def skid_geoms(model: mujoco.MjModel) -> np.ndarray:
    """Geom ids of the floor object's skids."""
    return _geoms_named(model, "skid")


def obstacle_geoms(model: mujoco.MjModel) -> np.ndarray:
    """Geom ids of the obstacles."""
    return _geoms_named(model, "obstacle")


def _geoms_named(model: mujoco.MjModel, prefix: str) -> np.ndarray:
    return np.array(
        [i for i in range(model.ngeom) if model.geom(i).name.startswith(prefix)], dtype=int
    )


def piano_for(count: int, radius: float) -> list[str]:
    """Scenario overrides for a piano big enough to carry `count` robots of `radius` around
    its perimeter without overlapping (Wang & Schwager's 1000 robots carrying a piano)."""
    length = max(1.5, count * 2.6 * radius / 3.388)  # 3.388 = perimeter of the unit piano
    return [
        "object.shape=piano",
        f"object.size=[{length:.4g}, {0.933 * length:.4g}]",
        # About 128 skids however large: the friction of a uniform contact all the same
        # (shapes.support_points), and the 15 m piano of 1000 robots steps 2x faster.
        f"object.skid_spacing={max(0.25, length / 15.0):.4g}",
        "robots.placement=uniform",
        f"robots.radius={radius:g}",
        f"robots.count={count}",
    ]


def _place(
    scenario: Scenario,
    size: tuple[float, ...],
    outline: np.ndarray,
    placement: str,
    *,
    attempt: int = 0,
) -> tuple[np.ndarray, np.ndarray]:
    """The scenario's robots around `outline` (its object at `size`): attachment points and
    base centres (`robots.radius` + GAP out)."""
    robots = scenario.robots
    offset = robots.radius + GAP
    points, normals = shapes.attachment_points(
        scenario.object.shape,
        size,
        outline,
        robots.count,
        placement,
        seed=scenario.seed,
        attempt=attempt,
        points=np.array(robots.points),
        radius=robots.radius,
        offset=offset,
        centre=np.array(scenario.object.com_offset, dtype=float),
    )
    return points, points + offset * normals


def _placed(
    scenario: Scenario, size: tuple[float, ...], outline: np.ndarray, *, attempt: int = 0
) -> tuple[np.ndarray, np.ndarray, str]:
    """`_place` with the scenario's own placement, where centrosymmetric pairs do not exist
    (an odd count, a shape without a centre of symmetry) `balanced`, and where that does
    not either `uniform`: attachment points, base centres and the note that says so."""
    try:
        points, bases = _place(scenario, size, outline, scenario.robots.placement, attempt=attempt)
        return points, bases, ""
    except shapes.NotCentrosymmetric as error:
        try:
            points, bases = _place(scenario, size, outline, "balanced")
            instead = "balanced instead (the followers' sum r_i = 0)"
        except ValueError:
            points, bases = _place(scenario, size, outline, "uniform")
            instead = (
                f"uniformly instead (sum r_i = {error.imbalance:.3g} m: Assumption 3 holds "
                "only roughly)"
            )
    return (
        points,
        bases,
        f"robots.placement: no centrosymmetric pairs for {scenario.robots.count} robots on "
        f"this {scenario.object.shape}; placed {instead}",
    )


def _refuse_overlaps(found: tuple | None, scenario: Scenario) -> None:
    """A ValueError naming the robots that would overlap each other or the object (`found`:
    `shapes.overlaps`), with the smallest object.size of its shape that fits them."""
    if found is None:
        return
    radius = scenario.robots.radius
    if len(found) == 3:
        i, j, distance = found
        size = fitting_size(scenario)
        larger = (
            f"an object.size of at least [{', '.join(f'{s:.3g}' for s in size)}]"
            if size is not None
            else "a larger object"
        )
        raise ValueError(
            f"robots {i + 1} and {j + 1} overlap: their bases are {distance:.3g} m apart, less "
            f"than 2 x robots.radius = {2 * radius:.3g} m (use fewer robots, a smaller "
            f"robots.radius or {larger})"
        )
    i, clearance = found
    raise ValueError(
        f"robot {i + 1} overlaps the object: its base is {clearance:.3g} m from the outline, "
        f"less than robots.radius = {radius:.3g} m (move robots.points or change the shape)"
    )


def placement_fits(scenario: Scenario, size: tuple[float, ...] | None = None) -> bool:
    """Whether the scenario's robots, placed as the builder places them (`_placed`), fit
    around its object at `size` (default: its own) without overlapping; False where the
    placement cannot be had at all."""
    obj = scenario.object
    size = tuple(obj.size) if size is None else size
    try:
        outline = shapes.shape_outline(
            obj.shape, size, sides=obj.sides, vertices=np.array(obj.vertices)
        )
        _, bases, _ = _placed(scenario, size, outline)
    except ValueError:
        return False
    return shapes.overlaps(bases, scenario.robots.radius, outline) is None


def fitting_size(scenario: Scenario) -> tuple[float, ...] | None:
    """The smallest object.size, scaled alike, around whose outline the scenario's robots
    fit without overlapping (rounded up to 3 significant digits), or None where the size
    does not set the placement (random or explicit points, a polygon) or 1000x is not
    enough."""
    obj, robots = scenario.object, scenario.robots
    if robots.placement not in ("centrosymmetric", "uniform", "balanced"):
        return None
    if obj.shape == "polygon":
        return None

    def fits(scale: float) -> bool:
        return placement_fits(scenario, tuple(scale * s for s in obj.size))

    low, high = 1.0, 2.0
    while not fits(high):
        low, high = high, 2.0 * high
        if high > 1000.0:
            return None
    for _ in range(30):
        middle = 0.5 * (low + high)
        low, high = (low, middle) if fits(middle) else (middle, high)
    size = []
    for s in obj.size:
        value = high * s
        step = 10.0 ** (math.floor(math.log10(value)) - 2)
        size.append(math.ceil(value / step) * step)
    return tuple(size)


# Attributes of the robot model that name an element of the robot (prefixed per copy).
_NAME_ATTRIBUTES = {"name", "joint", "site", "objname", "body", "target"}


def _spec_xml(spec: mujoco.MjSpec) -> ET.Element:
    """`spec.to_xml()`, parsed, without generating the textures' pixels.

    to_xml compiles the spec, and the scene files' 512x3072 skybox is most of a compile
    (17 of 18 ms): the textures are compiled at 1x1 and their sizes written into the tree.
    """
    textures = list(spec.textures)
    sizes = [(texture.width, texture.height) for texture in textures]
    for texture in textures:
        texture.width = texture.height = 1
    try:
        root = ET.fromstring(spec.to_xml())
    finally:
        for texture, (width, height) in zip(textures, sizes, strict=True):
            texture.width, texture.height = width, height
    for element, (width, height) in zip(root.iter("texture"), sizes, strict=True):
        element.set("width", str(width))
        element.set("height", str(height))
    return root


def _untextured(root: ET.Element) -> str:
    """The scene's MJCF without its textures, for `Scene.model` (modifies `root`).

    Nothing but rendering reads textures, and rendering compiles the log's model.xml, which
    keeps them; the model is otherwise the one `Scene.xml` compiles to, field for field.
    """
    for parent in root.iter("asset"):
        for texture in parent.findall("texture"):
            parent.remove(texture)
        for material in parent.iter("material"):
            material.attrib.pop("texture", None)
    return ET.tostring(root, encoding="unicode")


def _attach_robots(
    root: ET.Element,
    robots,
    contact_points: np.ndarray,
    bases: np.ndarray,
    height: float,
    *,
    collide: bool = False,
    leader_mass: float | None = None,
    weld: tuple[float, float] = WELD_SOLREF,
) -> ET.Element:
    """Insert N copies of the robot model into the scene (`root`, the parsed MJCF) and weld
    each wrist to its contact; returns `root`, indented.

    This works on the MJCF text (ElementTree): attaching 1000 robots with MjSpec.attach and
    writing the result back with MjSpec.to_xml grows quadratically (minutes at N=1000), while
    the text route builds and compiles a 1000-robot scene in about a second.
    """
    robot = ET.parse(ROBOT_FILE).getroot()
    defaults = root.find("default")
    if defaults is None:
        defaults = ET.SubElement(root, "default")
    for element in robot.find("default"):
        defaults.append(element)
    worldbody = root.find("worldbody")
    actuators = _section(root, "actuator")
    sensors = _section(root, "sensor")
    equalities = _section(root, "equality")

    template = robot.find("worldbody/body")
    half_height = CHASSIS_HALF_HEIGHT * robots.radius
    template.find("geom[@name='chassis']").set("size", f"{robots.radius:.9g} {half_height:.9g}")
    template.find("geom[@name='chassis']").set("mass", f"{robot_mass(robots):.9g}")
    if collide:  # the chassis hits obstacles (and nothing else: see OBSTACLE_BIT)
        template.find("geom[@name='chassis']").set("contype", str(OBSTACLE_BIT))
    solref = f"{weld[0]:.9g} {weld[1]:.9g}"
    for i, (r, base) in enumerate(zip(contact_points, bases, strict=True), start=1):
        prefix = f"robot{i}/"
        body = _prefixed(template, prefix)
        body.set("pos", f"{base[0]:.9g} {base[1]:.9g} {height:.9g}")
        wrist = body.find("body")
        wrist.set("pos", f"{r[0] - base[0]:.9g} {r[1] - base[1]:.9g} 0")
        if i == 1:
            body.find("geom").set("rgba", "0.85 0.2 0.2 1")
            if leader_mass is not None:  # robot 1's own base (leader.mass)
                body.find("geom").set("mass", f"{leader_mass:.9g}")
            # Its wrist's slide z carries its base's mass as armature (at least the
            # followers' 0.1 kg). MuJoCo softens a weld by its diagonal approximation of the
            # constraint's inverse mass, body_invweight0, which averages the wrist's x, y and
            # z: with a 0.1 kg carriage under a 3 kg base that is 3.25 1/kg, so the weld gave
            # like one on 0.3 kg whatever the base (3.9e5 N/m in the plane; measured 3.1e5
            # with 3 kg, 4.2e5 with 100 kg), and the 16 t platform of 1000 robots rang on it
            # at 3.4 rad/s. With the base's mass in z the approximation is the base's own
            # 1/m: 3.75e6 N/m for 3 kg. The followers keep their light carriage: 1000 wrists
            # of 3 kg would join a light slab's vertical mode (docs/performance.md).
            carriage = wrist.find("joint")
            armature = max(float(carriage.get("armature")), float(body.find("geom").get("mass")))
            carriage.set("armature", f"{armature:.9g}")
        worldbody.append(body)
        for element in robot.find("actuator"):
            actuators.append(_prefixed(element, prefix))
        for element in robot.find("sensor"):
            sensor = _prefixed(element, prefix)
            if element.get("name") in ATTACHMENT_SENSORS:  # the object's side of the mount
                sensor.set("objname", f"contact{i}")
            sensors.append(sensor)
        ET.SubElement(
            equalities,
            "weld",
            name=f"weld{i}",
            site1=prefix + "attachment",
            site2=f"contact{i}",
            solref=solref,
        )
    ET.indent(root, space="  ")
    return root


def _section(root: ET.Element, tag: str) -> ET.Element:
    found = root.find(tag)
    return found if found is not None else ET.SubElement(root, tag)


def _prefixed(element: ET.Element, prefix: str) -> ET.Element:
    copy = deepcopy(element)
    for node in copy.iter():
        for attribute in _NAME_ATTRIBUTES.intersection(node.keys()):
            node.set(attribute, prefix + node.get(attribute))
    return copy


def _indices(model: mujoco.MjModel, count: int) -> SceneIndices:
    def joint_qpos(name: str) -> int:
        return int(model.jnt_qposadr[model.joint(name).id])

    def joint_dof(name: str) -> int:
        return int(model.jnt_dofadr[model.joint(name).id])

    def sensor(name: str, width: int) -> np.ndarray:
        adr = int(model.sensor_adr[model.sensor(name).id])
        return np.arange(adr, adr + width)

    robots = [f"robot{i}/" for i in range(1, count + 1)]
    return SceneIndices(
        object_qpos=np.array([joint_qpos(n) for n in ("x", "y", "z", "yaw")]),
        object_qvel=np.array([joint_dof(n) for n in ("x", "y", "z", "yaw")]),
        robot_qpos=np.array([[joint_qpos(p + n) for n in ("x", "y", "yaw")] for p in robots]),
        robot_body=np.array([model.body(p + "base").id for p in robots]),
        actuator=np.array([[model.actuator(p + n).id for n in ACTUATORS] for p in robots]),
        force=np.array([sensor(p + "force", 3) for p in robots]),
        torque=np.array([sensor(p + "torque", 3) for p in robots]),
        contact_velocity=np.array([sensor(p + "contact_velocity", 3) for p in robots]),
        angular_velocity=np.array([sensor(p + "angular_velocity", 3) for p in robots]),
        position=np.array([sensor(p + "position", 3) for p in robots]),
        yaw=np.array([sensor(p + "yaw", 1)[0] for p in robots]),
        motor=np.array(
            [[sensor(p + n, 1)[0] for n in ("motor_x", "motor_y", "motor_yaw")] for p in robots]
        ),
        attachment_velocity=np.array([sensor(p + "attachment_velocity", 3) for p in robots]),
        attachment_angular_velocity=np.array(
            [sensor(p + "attachment_angular_velocity", 3) for p in robots]
        ),
        weld=np.array([model.equality(f"weld{i}").id for i in range(1, count + 1)]),
    )


def _initial_qpos(model, indices: SceneIndices, bases: np.ndarray, yaw: float) -> np.ndarray:
    """qpos0 with the whole assembly turned by `yaw` about the object's centre."""
    qpos = model.qpos0.copy()
    qpos[indices.object_qpos[3]] = yaw
    c, s = math.cos(yaw), math.sin(yaw)
    turned = bases @ np.array([[c, s], [-s, c]])
    qpos[indices.robot_qpos[:, 0]] = turned[:, 0] - bases[:, 0]
    qpos[indices.robot_qpos[:, 1]] = turned[:, 1] - bases[:, 1]
    qpos[indices.robot_qpos[:, 2]] = yaw
    return qpos


# How long the object settles into its supports' soft contacts at build time (`_resting`),
# at sim.timestep or, where that is shorter, at SETTLE_STEP: at most 3000 steps whatever the
# step (the scenario counts them towards its MAX_STEPS: `scenario.settle_steps`).
SETTLE_TIME = _scenario.SETTLE_TIME  # s
SETTLE_STEP = _scenario.SETTLE_STEP  # s

# MuJoCo sizes a model's arena (`<size memory>`, unset) by a rule that would need 1.3 GB at
# 1000 robots, 9.8 GB at 3000 and about 110 GB at 10000 ("Could not allocate memory", with
# 22 GB free). A step uses about 8 N^2 bytes (measured, MjData.maxuse_arena: 8 MB at 1000
# robots, 800 MB at 10000, where the build takes 71 s and a step 42 ms). Above ARENA_ROBOTS
# robots the arena is set (`arena_memory`); below, the models are as they were.
ARENA_ROBOTS = 1000


def arena_memory(count: int, obj) -> str:
    """`<size memory>` for `count` robots: twice the 8 N^2 bytes a step was measured to use,
    4 kB for each skid there may be (shapes.SUPPORT_MAXIMUM) and 256 MB besides (10000
    robots: 1.9 GB)."""
    skids = 16384 if obj.support == "floor" else 0
    return f"{256 + (16 * count * count + 4096 * skids) // 2**20}M"


def _size(root: ET.Element) -> ET.Element:
    found = root.find("size")
    return found if found is not None else ET.SubElement(root, "size")


# MuJoCo's warnings that it reset a blown-up state
_BAD_STATE = (
    mujoco.mjtWarning.mjWARN_BADQACC,
    mujoco.mjtWarning.mjWARN_BADQPOS,
    mujoco.mjtWarning.mjWARN_BADQVEL,
)


class SettlingDiverged(ValueError):
    """The scene blew up while the object settled into its supports, before the run."""


def _resting(model, qpos: np.ndarray) -> np.ndarray:
    """`qpos` once the object rests at its height: MuJoCo's soft contacts carry its weight
    only once its supports sink in (3.9 mm on the default skids, whatever the mass). Started
    at the touching height it would fall for the first 10 ms, its supports carrying next to
    no weight (and so no friction), and bounce for 0.2 s; it settles here, robots idle.

    MuJoCo's warnings are caught (none is written to MUJOCO_LOG.TXT); a blow-up (MuJoCo
    reset the state, or it is not finite) raises SettlingDiverged, a ValueError naming it."""
    settled, taken, step, messages = _settle(model, qpos, one_by_one=False)
    if settled is not None:
        return settled
    # it blew up: settle again a step at a time, to say in which step
    _, taken, step, messages = _settle(model, qpos, one_by_one=True)
    cause = f"MuJoCo: {messages[0].strip().rstrip('.')}" if messages else "a non-finite state"
    raise SettlingDiverged(
        f"the scene diverged while building, in step {taken} of the object's settling "
        f"into its supports ({taken * step:.4g} s of {SETTLE_TIME:g} s), before the run "
        f"({cause})"
    )


def _settle(
    model, qpos: np.ndarray, *, one_by_one: bool
) -> tuple[np.ndarray | None, int, float, list[str]]:
    """`_resting`'s steps from `qpos`: (the settled qpos, or None where it blew up; the steps
    taken; the step's length; MuJoCo's warnings). All of them in one mj_step call, or
    `one_by_one`, stopping at the first blow-up (the same steps: mj_step's `nstep` is its
    loop)."""
    data = mujoco.MjData(model)
    data.qpos[:] = qpos
    timestep = model.opt.timestep
    messages: list[str] = []
    steps = _scenario.settle_steps(timestep)
    taken = 0
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(messages.append)
    try:
        model.opt.timestep = step = max(timestep, SETTLE_STEP)
        if not one_by_one:
            mujoco.mj_step(model, data, nstep=steps)
            taken = steps
        else:
            for _ in range(steps):
                mujoco.mj_step(model, data)
                taken += 1
                if any(data.warning[int(w)].number for w in _BAD_STATE):
                    break
    finally:
        model.opt.timestep = timestep
        mujoco.set_mju_user_warning(previous)
    blew_up = any(data.warning[int(w)].number for w in _BAD_STATE)
    if blew_up or not np.all(np.isfinite(data.qpos)):
        return None, taken, step, messages
    return data.qpos.copy(), taken, step, messages
