"""Tests for the scenario configuration layer (coop_manip.config.scenario)."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import pytest

from coop_manip.config import scenario as sc_mod
from coop_manip.config.scenario import (
    SCHEMA,
    Key,
    Scenario,
    ScenarioError,
    builtin_scenarios,
    load_scenario,
    schema_markdown,
)

DOC = Path(__file__).resolve().parents[1] / "docs" / "scenario-keys.md"


def write(tmp_path: Path, text: str, name: str = "s.toml") -> str:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return str(path)


def error(fn, *args, **kwargs) -> str:
    """Call ``fn`` expecting a ScenarioError; return its message (checked to be one line)."""
    with pytest.raises(ScenarioError) as info:
        fn(*args, **kwargs)
    message = str(info.value)
    assert "\n" not in message and message.strip() == message and message
    return message


def override_error(*overrides: str) -> str:
    return error(load_scenario, "cb-ants", list(overrides))


# --- defaults, built-ins -------------------------------------------------------------------


def test_defaults_load_from_an_empty_file(tmp_path):
    s = load_scenario(write(tmp_path, ""))
    for key, spec in SCHEMA.items():
        if key != "object.size":
            assert s._values()[key] == spec.default, key
    assert s.object.size == (1.0, 0.6)  # rectangle default
    assert s.leader.waypoints == ((1.0, 0.0), (1.0, 1.0), (0.0, 1.0), (0.0, 0.0))
    assert s.robots.mass == "auto" and isinstance(s.robots.count, int)


def test_default_source_is_cb_ants():
    assert load_scenario() == load_scenario("cb-ants")


def test_builtins_listed_sorted_with_descriptions():
    b = builtin_scenarios()
    assert list(b) == sorted(b)
    assert {"cb-ants", "p-ants"} <= set(b)
    assert b["cb-ants"].startswith("CB-ANTS: 4 robots drag a 2 kg slab")
    assert b["p-ants"].startswith("P-ANTS: 4 robots push a 50 kg slab")
    assert all(d and "\n" not in d for d in b.values())


def test_builtin_cb_ants():
    s = load_scenario("cb-ants")
    assert (s.object.support, s.followers.law, s.robots.count) == ("floor", "cb-ants", 4)
    assert (s.object.mass, s.object.mu_k, s.leader.trajectory) == (2.0, 0.59, "line")
    assert (s.leader.speed, s.sim.duration) == (0.2, 20.0)


def test_builtin_p_ants():
    s = load_scenario("p-ants")
    assert (s.object.support, s.object.mass, s.object.mu_v) == ("platform", 50.0, 20.0)
    assert (s.followers.law, s.followers.gain, s.robots.count) == ("p-ants", 4.0, 4)
    assert (s.leader.speed, s.sim.duration) == (0.2, 30.0)


def test_schema_matches_dataclasses():
    keys = [k for k in SCHEMA if "." not in k]
    for section in (f.name for f in dataclasses.fields(Scenario)):
        cls = type(getattr(load_scenario(), section))
        if dataclasses.is_dataclass(cls):
            keys += [f"{section}.{f.name}" for f in dataclasses.fields(cls)]
    assert sorted(keys) == sorted(SCHEMA)


def test_schema_defaults_are_valid_and_constraints_consistent():
    for key, spec in SCHEMA.items():
        assert isinstance(spec, Key)
        assert spec.doc and spec.type in {
            "int",
            "float",
            "str",
            "bool",
            "list[float]",
            "list[[x, y]]",
            "list[table]",
            "float or auto",
        }
        if spec.choices:
            assert spec.default in spec.choices, key
    with pytest.raises(TypeError):
        SCHEMA["seed"] = SCHEMA["seed"]  # read-only


# --- overrides -----------------------------------------------------------------------------


def test_overrides_of_each_type():
    s = load_scenario(
        "cb-ants",
        [
            "robots.count=8",
            "object.mass=1.5",
            "object.yaw=-90",  # int for a float key
            "log.foxglove=false",
            "object.size=[2.0, 0.5]",
            "object.shape=piano",
            'robots.placement="uniform"',
            "leader.trajectory=waypoints",  # bare string
            "leader.waypoints=[[0, 0], [2, 1.5]]",
            "description=a run with spaces",
        ],
    )
    assert s.robots.count == 8
    assert s.object.mass == 1.5
    assert s.object.yaw == -90.0 and isinstance(s.object.yaw, float)
    assert s.log.foxglove is False
    assert s.object.size == (2.0, 0.5) and s.object.shape == "piano"
    assert s.robots.placement == "uniform"
    assert s.leader.trajectory == "waypoints"
    assert s.leader.waypoints == ((0.0, 0.0), (2.0, 1.5))
    assert s.description == "a run with spaces"


def test_override_value_whitespace_and_string_keys_keep_text():
    s = load_scenario("cb-ants", [" robots.count = 6 ", "description=42", "description=2024-01-01"])
    assert s.robots.count == 6
    assert s.description == "2024-01-01"
    assert load_scenario("cb-ants", ["description=42"]).description == "42"


def test_override_inline_table():
    assert load_scenario("cb-ants", ["robots={count = 6, mass = 2.5}"]).robots.count == 6


def test_size_follows_shape_default():
    assert load_scenario("cb-ants", ["object.shape=disc"]).object.size == (0.4,)
    assert load_scenario("cb-ants", ["object.shape=piano"]).object.size == (1.5, 1.4)
    assert load_scenario("cb-ants", ["object.shape=disc", "object.size=[0.7]"]).object.size == (
        0.7,
    )


def test_precedence_defaults_base_file_set_seed(tmp_path):
    path = write(
        tmp_path,
        'base = "p-ants"\nseed = 1\n[robots]\ncount = 6\n[sim]\nduration = 5\n',
    )
    s = load_scenario(path)
    assert s.object.mass == 50.0  # base built-in over default
    assert s.robots.count == 6  # file over base
    assert s.sim.duration == 5.0  # file over base (30)
    assert s.robots.mass == "auto"  # default
    assert s.seed == 1
    s = load_scenario(path, ["robots.count=7", "seed=2"])
    assert (s.robots.count, s.seed) == (7, 2)  # --set over file
    assert load_scenario(path, ["seed=2"], seed=9).seed == 9  # seed argument over everything
    assert load_scenario("p-ants", ["robots.count=3", "robots.count=5"]).robots.count == 5


def test_base_inheritance_keeps_description_and_default_base_is_defaults(tmp_path):
    s = load_scenario(write(tmp_path, 'base = "p-ants"\n'))
    assert s == load_scenario("p-ants")
    s = load_scenario(write(tmp_path, "[robots]\ncount = 6\n", "nobase.toml"))
    assert s.object.mass == 2.0 and s.description == "" and s.followers.law == "cb-ants"


def test_dotted_keys_and_nested_tables_are_equivalent(tmp_path):
    a = load_scenario(write(tmp_path, "robots.count = 6\nobject.shape = 'disc'\n", "a.toml"))
    b = load_scenario(write(tmp_path, "[robots]\ncount = 6\n[object]\nshape = 'disc'\n", "b.toml"))
    assert a == b and a.robots.count == 6


def test_existing_file_without_toml_suffix_is_a_path(tmp_path):
    assert load_scenario(write(tmp_path, "seed = 4\n", "scenario.cfg")).seed == 4


def test_seed_argument():
    assert load_scenario(seed=42).seed == 42
    assert "seed: must be >= 0, got -1" in error(load_scenario, seed=-1)
    assert "seed: expected an integer, got true" in error(load_scenario, seed=True)


def test_overrides_as_single_string_is_one_override():
    assert load_scenario("cb-ants", "robots.count=5").robots.count == 5


# --- errors --------------------------------------------------------------------------------


def test_unknown_key_suggests_closest():
    assert override_error("robots.cout=3") == (
        "unknown key 'robots.cout' (did you mean 'robots.count'?)"
    )
    assert "did you mean 'object.mass'" in override_error("objet.mass=3")
    assert "did you mean 'robots.count'" in override_error("count=3")
    assert override_error("zzz=1") == "unknown key 'zzz'"
    assert override_error("radius=1") == (
        "unknown key 'radius' (did you mean 'robots.radius' or 'leader.radius'?)"
    )
    assert "did you mean 'robots.max_force'" in override_error("robots.max_forces=1")


def test_unknown_key_and_section_in_file(tmp_path):
    msg = error(load_scenario, write(tmp_path, "[robots]\ncout = 4\n"))
    assert msg == "unknown key 'robots.cout' (did you mean 'robots.count'?)"
    msg = error(load_scenario, write(tmp_path, "[robot]\ncount = 4\n"))
    assert msg == "unknown key 'robot.count' (did you mean 'robots.count'?)"
    msg = error(load_scenario, write(tmp_path, "[camera]\n"))
    assert msg.startswith("unknown key 'camera'")
    msg = error(load_scenario, write(tmp_path, "[robots.extra]\nx = 1\n"))
    assert msg.startswith("unknown key 'robots.extra.x'")
    assert error(load_scenario, write(tmp_path, "robots = 4\n")) == (
        "robots: expected a table of keys, got 4"
    )
    assert "unknown key 'base'" in override_error("base=p-ants")


@pytest.mark.parametrize(
    ("override", "expected"),
    [
        ("robots.count=abc", "robots.count: expected an integer, got 'abc'"),
        ("robots.count=true", "robots.count: expected an integer, got true"),
        ("robots.count=4.0", "robots.count: expected an integer, got 4.0"),
        ("robots.count=2.5", "robots.count: expected an integer, got 2.5"),
        ("object.mass=heavy", "object.mass: expected a number, got 'heavy'"),
        ("object.mass=true", "object.mass: expected a number, got true"),
        (
            "object.shape=[1]",
            "object.shape: must be one of rectangle, disc, piano, polygon, l-shape, vertices, "
            "got '[1]'",
        ),
        ("log.foxglove=1", "log.foxglove: expected true or false, got 1"),
        ("log.foxglove=yes", "log.foxglove: expected true or false, got 'yes'"),
        ("object.size=1.0", "object.size: expected a list of numbers, got 1.0"),
        ("object.size=[1.0, 'a']", "object.size[1]: expected a number, got 'a'"),
        ("object.size=[1.0, true]", "object.size[1]: expected a number, got true"),
        ("leader.waypoints=1", "leader.waypoints: expected a list of [x, y] pairs, got 1"),
        ("leader.waypoints=[]", "leader.waypoints: needs at least 1 [x, y] pair, got []"),
        ("leader.waypoints=[[1, 2, 3]]", "leader.waypoints[0]: expected an [x, y] pair, got"),
        ("leader.waypoints=[1, 2]", "leader.waypoints[0]: expected an [x, y] pair, got 1"),
        ("leader.waypoints=[[0, 0], [nan, 1]]", "leader.waypoints[1]: must be finite, got nan"),
        ("leader.waypoints=[[0, 'a']]", "leader.waypoints[0]: expected a number, got 'a'"),
    ],
)
def test_wrong_types(override, expected):
    assert override_error(override).startswith(expected)


def test_wrong_type_in_file(tmp_path):
    msg = error(load_scenario, write(tmp_path, "[robots]\ncount = 4.0\n"))
    assert msg == "robots.count: expected an integer, got 4.0"
    msg = error(load_scenario, write(tmp_path, "seed = 1979-05-27\n"))
    assert msg == "seed: expected an integer, got 1979-05-27"
    msg = error(load_scenario, write(tmp_path, "[object]\nshape = 1\n"))
    assert msg == "object.shape: expected a string, got 1"
    msg = error(load_scenario, write(tmp_path, "description = ['a']\n"))
    assert msg == "description: expected a string, got ['a']"


@pytest.mark.parametrize(
    ("override", "expected"),
    [
        ("object.mass=-1.0", "object.mass: must be > 0, got -1.0"),
        ("object.mass=0", "object.mass: must be > 0, got 0"),  # open end
        ("object.mass=100001", "object.mass: must be <= 100000, got 100001"),
        ("object.mu_k=-0.1", "object.mu_k: must be >= 0, got -0.1"),
        ("sim.timestep=0.5", "sim.timestep: must be <= 0.1, got 0.5"),
        ("robots.count=1", "robots.count: must be >= 2, got 1"),
        ("robots.count=10001", "robots.count: must be <= 10000, got 10001"),
        ("object.yaw=-360.5", "object.yaw: must be >= -360, got -360.5"),
        ("object.size=[1.0, 0]", "object.size[1]: must be > 0, got 0"),
        (
            "object.shape=disk",
            "object.shape: must be one of rectangle, disc, piano, polygon, l-shape, vertices, "
            "got 'disk'"
            " (did you mean 'disc'?)",
        ),
    ],
)
def test_out_of_range(override, expected):
    assert override_error(override) == expected


def test_choice_error_suggests():
    assert override_error("object.shape=disk").endswith("(did you mean 'disc'?)")


@pytest.mark.parametrize(
    ("override", "ok"),
    [
        ("object.mu_k=0", True),  # closed end
        ("object.mu_k=5", True),
        ("object.mu_k=5.000001", False),
        ("object.mass=100000", True),
        ("robots.count=2", True),
        ("robots.count=10000", True),
        ("sim.timestep=0.1", True),
        ("object.yaw=-360", True),
        ("followers.speed_epsilon=1", True),
        ("followers.speed_epsilon=0", False),
    ],
)
def test_range_ends(override, ok):
    key = override.partition("=")[0]
    if ok:
        load_scenario("cb-ants", [override, "log.rate=1"])
    else:
        assert override_error(override).startswith(f"{key}: must be")


@pytest.mark.parametrize("value", ["nan", "inf", "-inf", "+inf"])
def test_non_finite_rejected(value):
    shown = value.lstrip("+")
    assert override_error(f"object.mass={value}") == f"object.mass: must be finite, got {shown}"
    assert override_error(f"object.size=[{value}, 1.0]").startswith(
        "object.size[0]: must be finite"
    )


def test_non_finite_in_file(tmp_path):
    msg = error(load_scenario, write(tmp_path, "[object]\nmass = nan\n"))
    assert msg == "object.mass: must be finite, got nan"


def test_huge_integer_for_float_is_not_finite():
    msg = error(load_scenario("cb-ants").with_overrides, {"object.mass": 10**400})
    assert msg.startswith("object.mass: must be finite, got 1000")


@pytest.mark.parametrize(
    ("overrides", "expected"),
    [
        (["object.size=[1.0]"], "object.size: shape 'rectangle' takes 2 values [length, width]"),
        (
            ["object.shape=disc", "object.size=[1.0, 0.6]"],
            "object.size: shape 'disc' takes 1 value",
        ),
        (["object.shape=piano", "object.size=[1, 2, 3]"], "object.size: shape 'piano' takes 2"),
    ],
)
def test_bad_size_length(overrides, expected):
    assert override_error(*overrides).startswith(expected)


def test_log_rate_too_high():
    assert override_error("log.rate=1000") == (
        "log.rate: must be <= 1/sim.timestep = 500 Hz, got 1000"
    )
    load_scenario("cb-ants", ["log.rate=500"])  # exactly 1/timestep is fine
    load_scenario("cb-ants", ["log.rate=1000", "sim.timestep=0.001"])


def test_duration_shorter_than_timestep():
    assert override_error("sim.duration=0.001") == (
        "sim.duration: must be >= sim.timestep = 0.002, got 0.001"
    )


def test_description_must_be_one_line():
    assert override_error('description="a\\nb"').startswith("description: must be a single line")


@pytest.mark.parametrize("text", ["robots.count", "", "=4"])
def test_malformed_set(text):
    assert override_error(text) == f"--set expects key=value, got '{text}'"


def test_unknown_builtin():
    names = ", ".join(builtin_scenarios())
    assert error(load_scenario, "foo") == f"no scenario 'foo' (built-ins: {names})"


def test_missing_file(tmp_path):
    path = str(tmp_path / "x.toml")
    assert error(load_scenario, path) == f"cannot read '{path}': No such file or directory"
    assert "use 'p-ants'" in error(load_scenario, "p-ants.toml")


def test_directory_is_unreadable(tmp_path):
    d = tmp_path / "d.toml"
    d.mkdir()
    assert error(load_scenario, str(d)).startswith(f"cannot read '{d}': ")


def test_invalid_toml(tmp_path):
    path = write(tmp_path, "[robots]\ncount = = 4\n")
    msg = error(load_scenario, path)
    assert msg.startswith(f"{path}: invalid TOML: ") and "line 2" in msg
    path = tmp_path / "bin.toml"
    path.write_bytes(b"seed = 1 # \xff\n")
    assert error(load_scenario, str(path)).startswith(f"{path}: invalid TOML: ")


def test_bad_base(tmp_path):
    msg = error(load_scenario, write(tmp_path, 'base = "foo"\n'))
    assert msg.endswith(f"base: no scenario 'foo' (built-ins: {', '.join(builtin_scenarios())})")
    msg = error(load_scenario, write(tmp_path, "base = 3\n"))
    assert "base: expected a built-in name, got 3" in msg


def test_error_is_value_error_with_one_line():
    assert issubclass(ScenarioError, ValueError)
    assert str(ScenarioError("a\nb  c")) == "a b c"


# --- resolved scenario ---------------------------------------------------------------------


def test_flat_contains_every_key_as_strings():
    f = load_scenario("p-ants", ["object.shape=disc"]).flat()
    assert list(f) == list(SCHEMA)
    assert all(isinstance(v, str) for v in f.values())
    assert f["object.size"] == "[0.4]"
    assert load_scenario().flat()["object.size"] == "[1.0, 0.6]"
    assert f["leader.waypoints"] == "[[1.0, 0.0], [1.0, 1.0], [0.0, 1.0], [0.0, 0.0]]"
    assert (f["robots.count"], f["object.mass"], f["log.foxglove"]) == ("4", "50.0", "true")
    assert f["object.shape"] == "disc" and f["sim.timestep"] == repr(0.002)


@pytest.mark.parametrize(
    "overrides",
    [
        [],
        ["object.shape=disc", "seed=7", "object.mass=0.1", "leader.trajectory=circle"],
        ['description="quotes \\" back\\\\slash tab\\t ctl\\u0001 del\\u007f ünï"'],
        ["leader.waypoints=[[0.1, 1e-07], [3, -2.5]]", "sim.timestep=1e-4", "log.rate=1234.5"],
    ],
)
@pytest.mark.parametrize("source", ["cb-ants", "p-ants"])
def test_to_toml_round_trips(tmp_path, source, overrides):
    s = load_scenario(source, overrides)
    path = write(tmp_path, s.to_toml())
    again = load_scenario(path)
    assert again == s
    assert again.to_toml() == s.to_toml()


def test_frozen():
    s = load_scenario()
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.seed = 3  # type: ignore[misc]
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.robots.count = 3  # type: ignore[misc]
    assert isinstance(s.object.size, tuple) and isinstance(s.leader.waypoints[0], tuple)
    hash(s)


def test_with_overrides_revalidates():
    s = load_scenario()
    t = s.with_overrides({"robots.count": 6, "object.mass": 3, "seed": 5})
    assert (t.robots.count, t.object.mass, t.seed) == (6, 3.0, 5)
    assert s.robots.count == 4  # original untouched
    assert s.with_overrides({}) == s
    assert s.with_overrides({"object": {"mass": 4.0}}).object.mass == 4.0
    assert error(s.with_overrides, {"robots.count": 4.0}).startswith("robots.count: expected")
    assert error(s.with_overrides, {"object.mass": math.nan}).startswith("object.mass: must be")
    assert error(s.with_overrides, {"robots.cout": 4}).startswith("unknown key 'robots.cout'")
    assert error(s.with_overrides, {"log.rate": 1000.0}).startswith("log.rate: must be <=")


def test_with_overrides_size_follows_shape_unless_customised():
    s = load_scenario()
    assert s.with_overrides({"object.shape": "disc"}).object.size == (0.4,)
    custom = s.with_overrides({"object.size": [2.0, 1.0]})
    assert error(custom.with_overrides, {"object.shape": "disc"}).startswith("object.size: shape")


# --- docs ----------------------------------------------------------------------------------


def test_doc_matches_schema_markdown():
    expected = schema_markdown()
    assert DOC.read_text(encoding="utf-8") == expected, (
        "docs/scenario-keys.md is stale: "
        "python -m coop_manip.config.scenario > docs/scenario-keys.md"
    )


def test_schema_markdown_lists_every_key():
    md = schema_markdown()
    for key in SCHEMA:
        assert f"| `{key}` |" in md
    assert "| `robots.count` | int | `4` |  | >= 2, <= 10000 |" in md


def test_module_docstring_shows_usage():
    assert "load_scenario(" in "\n".join(sc_mod.__doc__.splitlines()[:8])


def test_list_of_tables_keys():
    s = load_scenario(
        "cb-ants",
        ["leader.handover=[{t = 5.0, to = 3}]", 'faults.events=[{t=1, robot=2, kind="limp"}]'],
    )
    assert s.leader.handover[0].to == 3 and s.leader.handover[0]["t"] == 5.0
    assert s.faults.events[0].kind == "limp" and isinstance(s.faults.events[0].t, float)
    hash(s)


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("leader.handover=[{t = 5.0, to = 9}]", "leader.handover[0].to: must be <= robots.count"),
        ("leader.handover=[{t = 5.0, too = 2}]", "unknown field 'too' (did you mean 'to'?)"),
        ("leader.handover=[{t = 5.0}]", "missing field 'to'"),
        ("leader.handover=[3]", "expected a table"),
        ('faults.events=[{t = 1, robot = 2, kind = "explode"}]', "must be one of detach"),
        ("faults.events=[{t = -1, robot = 2, kind = 'limp'}]", "faults.events[0].t: must be >= 0"),
        ("leader.force_profile=wobble", "must be push, turn, stop or a .csv file"),
        ("leader.force_profile=missing.csv", "no such file"),
        ("sensing.bias=[1.0]", "sensing.bias: takes 2 values"),
        ("comm.loss=1.0", "comm.loss: must be < 1"),
    ],
)
def test_issue_4_keys_are_validated(override, message):
    with pytest.raises(ScenarioError) as caught:
        load_scenario("cb-ants", [override])
    assert message in str(caught.value)


def test_static_friction_is_checked() -> None:
    """object.mu_s: at least mu_k, and only on the floor (a rolling platform has none)."""
    message = error(load_scenario, "cb-ants", ["object.mu_s=0.3"])
    assert message.startswith("object.mu_s: must be >= object.mu_k = 0.59")
    message = error(load_scenario, "p-ants", ["object.mu_s=0.9"])
    assert message.startswith("object.mu_s: static friction is the floor's")
    assert load_scenario("cb-ants", ["object.mu_s=0.9"]).object.mu_s == 0.9
    assert load_scenario("p-ants").object.mu_s == "auto"


def test_the_integrator_is_mujocos_and_checked() -> None:
    import mujoco

    from coop_manip.world.scene import build_scene

    assert load_scenario("cb-ants").sim.integrator == "implicitfast"
    for name, value in (("euler", "mjINT_EULER"), ("implicitfast", "mjINT_IMPLICITFAST")):
        model = build_scene(load_scenario("p-ants", [f"sim.integrator={name}"])).model
        assert model.opt.integrator == int(getattr(mujoco.mjtIntegrator, value))
    assert "sim.integrator" in error(load_scenario, "cb-ants", ["sim.integrator=verlet"])


def test_a_key_added_later_leaves_the_digests_as_before() -> None:
    """Run ids and default log names: a key of DIGEST_OMITS_AT_DEFAULT at its default does
    not count, so a scenario's digest is the SHA-256 of its keys as they were before the
    key existed; away from its default it counts, and so does every other key."""
    import hashlib
    import json

    base = load_scenario("cb-ants", ["robots.count=6"])
    before = {k: v for k, v in base.flat().items() if k not in sc_mod.DIGEST_OMITS_AT_DEFAULT}
    text = json.dumps(sorted(before.items()), separators=(",", ":"))
    assert base.digest() == hashlib.sha256(text.encode()).hexdigest()
    assert base.digest() != base.with_overrides({"sim.integrator": "euler"}).digest()
    assert base.digest() != base.with_overrides({"seed": 1}).digest()
    assert base.digest() != base.with_overrides({"followers.rotation_hold": 4.5}).digest()
