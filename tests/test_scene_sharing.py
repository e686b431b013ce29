"""`Scenes`: what many runs share of their scenes is built once, and each run's scene is still
`build_scene`'s for it, field for field (world/scene.py: `scene_key`, `_varied`)."""

from __future__ import annotations

import ast
import inspect

import mujoco
import numpy as np
import pytest

from coop_manip.config.scenario import load_scenario
from coop_manip.record.writer import MemoryLog
from coop_manip.runner.batch import EpisodeBatch
from coop_manip.runner.simulation import RunLog, simulate, simulate_batch
from coop_manip.world import scene as scene_module
from coop_manip.world.scene import Scenes, build_scene, scene_key

# The floor scenes of every kind of object among the built-ins: slab, piano, L, square path,
# obstacles, a person leading, noisy sensors
FLOOR_BASES = ["cb-ants", "piano", "l-shape", "paper-square", "corridor", "human-push", "noisy"]


def _model_fields(model: mujoco.MjModel) -> dict[str, np.ndarray]:
    """Every array of the model and every number of its options and statistics."""
    fields = {}
    for name in dir(model):
        if name.startswith("_"):
            continue
        value = getattr(model, name, None)
        if isinstance(value, np.ndarray):
            fields[name] = value
    for group in ("opt", "stat"):
        part = getattr(model, group)
        for name in dir(part):
            value = getattr(part, name)
            if not name.startswith("_") and isinstance(value, int | float | np.ndarray):
                fields[f"{group}.{name}"] = np.asarray(value)
    return fields


def _assert_same_scene(shared, built) -> None:
    mine, theirs = _model_fields(shared.model), _model_fields(built.model)
    assert mine.keys() == theirs.keys()
    differ = [k for k in theirs if not np.array_equal(mine[k], theirs[k], equal_nan=True)]
    assert differ == []
    assert len(theirs) > 300  # the comparison saw the model
    for name in ("initial_qpos", "outline", "contact_points", "base_points"):
        assert np.array_equal(getattr(shared, name), getattr(built, name)), name
    for name in ("robot_radius", "thickness", "height", "mass", "inertia", "notes"):
        assert getattr(shared, name) == getattr(built, name), name
    assert shared.xml == built.xml
    assert shared.structure == built.structure


@pytest.mark.parametrize("base", FLOOR_BASES)
def test_varied_masses_and_friction_are_the_compiled_scene(base) -> None:
    """On the floor, a scene made from another's model for its own object.mass and mu_k is
    the one `build_scene` compiles for it, every field of the model to the bit (the mass and
    friction as MuJoCo's MJCF writes them, 6 digits), and it settles to the same state.
    Drawn from fixed seeds over 0.01 to 300 kg and mu_k 0.05 to 1.2."""
    rng = np.random.default_rng(FLOOR_BASES.index(base))
    scenes = Scenes()
    first = None
    for _ in range(4):
        mass, mu_k = float(rng.uniform(0.01, 300.0)), float(rng.uniform(0.05, 1.2))
        scenario = load_scenario(base, [f"object.mass={mass!r}", f"object.mu_k={mu_k!r}"])
        shared = scenes.build(scenario)
        first = first or shared
        _assert_same_scene(shared, build_scene(scenario))
    assert shared.model is not first.model  # each its own model, made from the first's


def test_scenes_of_one_key_are_one_scene_and_others_are_not() -> None:
    """What the scene does not hold (the run's length, the path, the laws' gains, the log, a
    seed with a placement that draws nothing) leaves one Scene; what it holds does not."""
    base = load_scenario("cb-ants")
    scenes = Scenes()
    scene = scenes.build(base)
    for overrides in (
        {"sim.duration": 3.0},
        {"leader.trajectory": "circle", "leader.radius": 0.8},
        {"followers.gain": 2.0, "leader.speed": 0.2, "leader.law": "pi"},
        {"log.rate": 20.0},
        {"seed": 9},
    ):
        other = base.with_overrides(overrides)
        assert scene_key(other) == scene_key(base), overrides
        assert scenes.build(other) is scene
    for overrides in (
        {"robots.count": 6},
        {"object.thickness": 0.05},
        {"sim.timestep": 0.001},
        {"leader.mass": 5.0},
        {"robots.placement": "random", "seed": 3},
    ):
        other = base.with_overrides(overrides)
        assert scene_key(other) != scene_key(base), overrides
        built = scenes.build(other)
        assert built is not scene
        _assert_same_scene(built, build_scene(other))


def test_static_friction_scenes_are_their_own() -> None:
    """An object whose static friction exceeds its kinetic gets a model of its own: its run
    switches that model's damping (`physics.Stiction`), so no other run may share it."""
    scenario = load_scenario("cb-ants", ["object.mu_s=0.9"])
    scenes = Scenes()
    assert scenes.build(scenario) is not scenes.build(scenario)
    varied = scenario.with_overrides({"object.mass": 2.5})
    assert scenes.build(varied).model is not scenes.build(scenario).model


# What `build_scene` may read of a scenario: `scene_key`'s parts. A module-level function of
# world/scene.py that takes a `scenario` reads nothing else of it.
_KEY_READS = {
    "object",
    "robots",
    "scene",
    "seed",
    "sim.timestep",
    "sim.integrator",
    "sim.gravity",
    "leader.mass",
}


def _scenario_reads(source: str) -> set[str]:
    """The `scenario.a.b` chains that `source` reads, each its longest (its first two names
    for sim and leader, its first for the sections it reads whole)."""
    tree = ast.parse(source)
    inner = {
        id(node.value) for node in ast.walk(tree) if isinstance(node, ast.Attribute)
    }  # the `scenario.x` of a `scenario.x.y`
    reads = set()
    for node in ast.walk(tree):
        if not isinstance(node, ast.Attribute) or id(node) in inner:
            continue
        chain = []
        value: ast.AST = node
        while isinstance(value, ast.Attribute):
            chain.append(value.attr)
            value = value.value
        if isinstance(value, ast.Name) and value.id == "scenario":
            chain.reverse()
            reads.add(".".join(chain[:2]) if chain[0] in ("sim", "leader") else chain[0])
    return reads


def test_the_builder_reads_only_its_key() -> None:
    """world/scene.py reads of a scenario only what `scene_key` holds (so runs of one key
    have one scene), and the check finds a planted read of the path. What it does not scan,
    the helpers of other modules that the builder hands the scenario or its parts to, read
    within the key too: `automatic.leader_mass` (leader.mass and the robots),
    `shapes.attachment_points` (the seed, for a random placement alone: the key holds it
    then), `config.scenario.settle_steps` (sim.timestep); `automatic.sticks` decides only
    whether a scene is shared."""
    source = inspect.getsource(scene_module)
    reads = _scenario_reads(source)
    assert reads and reads <= _KEY_READS, reads - _KEY_READS
    planted = source + "\n\ndef leak(scenario):\n    return scenario.leader.speed\n"
    assert _scenario_reads(planted) - _KEY_READS == {"leader.speed"}
    key = inspect.getsource(scene_key)
    for part in ("scenario.object", "robots", "scenario.scene", "sim.timestep", "sim.integrator",
                 "sim.gravity", "scenario.leader.mass", "scenario.seed"):  # fmt: skip
        assert part in key


def test_memory_log_writes_the_model_xml_only_when_read() -> None:
    """A varied scene's MJCF is written only when something reads it: a MemoryLog given it
    keeps the function until its log's model_xml is read, and then it is build_scene's."""
    base = load_scenario("cb-ants")
    scenes = Scenes()
    scenes.build(base)
    scenario = base.with_overrides({"object.mass": 2.5})
    varied = scenes.build(scenario)
    assert callable(varied.xml_source)
    written = []

    def source() -> str:
        written.append(1)
        return varied.xml

    log = MemoryLog(scenario=scenario.flat(), model_xml=source, robots=4)
    read = log.log()
    assert written == []
    assert read.model_xml == build_scene(scenario).xml
    assert read.model_xml == varied.xml and written == [1]  # written once


def test_a_batch_of_varied_scenes_runs_each_on_its_own_model() -> None:
    """EpisodeBatch builds its missing scenes through `Scenes`: masses apart give models
    apart (set per simulation), one scenario twice gives one model."""
    base = load_scenario("cb-ants", ["sim.duration=0.01"])
    heavier = base.with_overrides({"object.mass": 3.0})
    batch = EpisodeBatch([base, heavier, base])
    first, second, third = batch.scenes
    assert third is first and second.model is not first.model
    assert not second.same_model(first) and third.same_model(first)
    body = first.model.body("object").id
    assert second.model.body_mass[body] == 3.0 and first.model.body_mass[body] == 2.0


def test_a_mass_whose_written_inertia_would_break_the_compilers_rule_builds() -> None:
    """A thin slab's Ixx + Iyy exceeds its Izz by 2 M t^2 / 12 only, and written to 6
    digits some masses broke MuJoCo's rule (A + B >= C): the compiler refused them. Their
    Izz is now written within the others' sum, a unit of the sixth digit from its value at
    most (the others are within half a unit, as every written number), and `Scenes` gives
    the scene `build_scene` gives (its model given the same written moments)."""
    thin = ["object.thickness=0.001", "object.size=[1.0, 0.6]"]
    scenes = Scenes()
    scenes.build(load_scenario("cb-ants", thin))
    grazing = load_scenario("cb-ants", [*thin, "object.mass=16.53747025217381"])
    obj = grazing.object
    outline = scene_module.shapes.shape_outline(obj.shape, tuple(obj.size), sides=obj.sides)
    props = scene_module.shapes.mass_properties(outline, obj.mass)
    true = scene_module._diagonal_inertia(obj, props)
    written = [scene_module._written(v) for v in true]
    assert written[0] + written[1] < written[2]  # what the compiler refused
    built = build_scene(grazing)
    moments = built.model.body_inertia[built.model.body("object").id]
    assert moments[0] + moments[1] >= moments[2]
    assert np.allclose(moments, true, rtol=1e-5, atol=0.0)  # a unit of the sixth digit
    _assert_same_scene(scenes.build(grazing), built)


@pytest.mark.parametrize(
    ("base", "overrides", "masses"),
    [
        ("piano", scene_module.piano_for(1000, 0.1), (1.0, 20000.0)),
        ("cb-ants", ["object.thickness=0.005", "object.size=[5.0, 3.0]"], (0.01, 1000.0)),
    ],
)
def test_written_moments_always_satisfy_the_compilers_rule(base, overrides, masses) -> None:
    """Over 2000 masses (fixed seed) of a 1000-robot piano (about one in five broke the rule
    written to 6 digits) and of a thin 5 m slab, every moment as written satisfies A + B >= C
    each way, and only those that broke it moved."""
    obj = load_scenario(base, overrides).object
    outline = scene_module.shapes.shape_outline(obj.shape, tuple(obj.size), sides=obj.sides)
    broke = 0
    for mass in np.random.default_rng(5).uniform(*masses, 2000):
        props = scene_module.shapes.mass_properties(outline, float(mass))
        moment = scene_module._diagonal_inertia(obj.__class__(**{**obj.__dict__, "mass": mass}),
                                                props)  # fmt: skip
        before = [scene_module._written(v) for v in moment]
        after = [scene_module._written(v) for v in scene_module._compilable(moment)]
        for i in range(3):
            assert after[i] <= after[(i + 1) % 3] + after[(i + 2) % 3]
        broke += before != after
        assert before == after or before[0] + before[1] < before[2]
    assert broke > 0  # the check met the case it is for


def test_a_run_log_writes_a_varied_scenes_mjcf_once_and_only_when_read(monkeypatch) -> None:
    """Through `RunLog`'s MemoryLog, a varied scene's MJCF is composed only when its log's
    model.xml is read, once for every reader, and it is build_scene's."""
    composed = []
    compose = scene_module._compose

    def counted(scenario):
        composed.append(1)
        return compose(scenario)

    monkeypatch.setattr(scene_module, "_compose", counted)
    base = load_scenario("cb-ants", ["sim.duration=0.02"])
    varied = base.with_overrides({"object.mass": 2.5, "object.mu_k": 0.4})
    batch = EpisodeBatch([base, varied])
    assert len(composed) == 1  # the base's build
    logs = [RunLog(None, episode) for episode in batch.episodes]
    batch.run(logs)
    first = logs[1].writer.log()
    assert len(composed) == 1 and "model_xml=True" in repr(first)
    assert first.model_xml == build_scene(varied).xml  # the build: one compose more
    assert len(composed) == 3
    assert logs[1].writer.log().model_xml == first.model_xml and len(composed) == 3


def test_runs_of_other_masses_and_friction_write_the_bytes_they_write_alone(tmp_path) -> None:
    """On the floor, runs of other masses and mu_k in one batch (their models set from one
    build) write the MCAP bytes that each writes alone, on its own build."""
    base = load_scenario("cb-ants", ["sim.duration=0.3"])
    runs = [base, base.with_overrides({"object.mass": 2.7, "object.mu_k": 0.35}),
            base.with_overrides({"object.mu_k": 0.8})]  # fmt: skip
    outs = [tmp_path / f"batch-{k}.mcap" for k in range(len(runs))]
    simulate_batch(runs, outs=outs)
    for k, scenario in enumerate(runs):
        simulate(scenario, out=tmp_path / "alone.mcap")
        assert outs[k].read_bytes() == (tmp_path / "alone.mcap").read_bytes(), k
