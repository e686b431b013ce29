"""Every documented range is a promise: a walk over every key of the schema, generated from it.

For each key (`SCHEMA`, nothing listed by hand): its smallest and largest allowed values and
the first values past each edge (for a choice, every choice and one that is not; for a
list, every element at the edge; for a table, each field at its edges), each alone on the
default scenario and on `p-ants`. An allowed value ends in a clean run of a few physics
steps (built, simulated, analysed and reported, in-process, under a time cap, with numpy's
warnings as errors and no file left in the current directory) or in a one-line refusal:
a ScenarioError at load (`run` exits 2) or a ValueError from the builder (exit 2, "scenario
cannot be built"). A value past an edge is refused at load. The items of the issue that the
walk does not reach alone (each a reproduction that failed before its fix) follow.
"""

from __future__ import annotations

import math
import signal
import time
import warnings
from pathlib import Path

import pytest

from coop_manip.config.scenario import (
    AUTO_FLOAT,
    BOOL,
    FLOAT,
    FLOATS,
    INT,
    POINTS,
    SCHEMA,
    STR,
    TABLES,
    Key,
    ScenarioError,
    _toml,
    load_scenario,
)

SOURCES = ("cb-ants", "p-ants")
STEPS = 4  # physics steps a case runs (its sim.duration shortened to them)
CASE_SECONDS = 20.0  # a case that takes longer has hung
# The keys a scene's model does not depend on share its scene (`_scene`); every other key
# builds its own.
MODEL_SECTIONS = ("robots.", "object.", "sim.", "scene.")
MODEL_KEYS = {"seed", "leader.mass"}


def _edges(spec: Key, like) -> tuple[list, list]:
    """(allowed, refused) values of one key at its edges; `like` is its resolved default."""
    if spec.type in (INT, FLOAT, AUTO_FLOAT):
        allowed, refused = [], []
        integer = spec.type == INT
        for end, is_open, side in ((spec.min, spec.min_open, -1), (spec.max, spec.max_open, 1)):
            assert end is not None, "every number has both ends"  # test_every_key_has_ends
            inside = end - side if integer else math.nextafter(end, -side * math.inf)
            outside = end + side if integer else math.nextafter(end, side * math.inf)
            allowed.append(inside if is_open else end)
            refused.append(end if is_open else outside)
        if spec.least is not None:
            allowed.append(spec.least)
            refused.append(math.nextafter(spec.least, 0.0))
        if spec.type == AUTO_FLOAT:
            allowed.append("auto")
            refused.append("automatic")
        return allowed, refused
    if spec.type == FLOATS:
        allowed, refused = _edges(Key(FLOAT, 0.0, "", **_ends(spec)), 0.0)
        n = max(len(like), 1)
        return [[x] * n for x in allowed], [[x] * n for x in refused]
    if spec.type == POINTS:
        (lo, hi), (below, above) = _edges(Key(FLOAT, 0.0, "", **_ends(spec)), 0.0)
        return [[[lo, lo], [hi, hi]], [[hi, lo]]], [[[below, 0.0]], [[0.0, above]], []]
    if spec.type == STR:
        if spec.choices:
            return list(spec.choices), [spec.choices[0] + "x"]
        return [like, like + " " * 100], ["a\u2028b"]  # free text: one line
    if spec.type == BOOL:
        return [True, False], ["yes"]
    if spec.type == TABLES:
        base = {name: field.default for name, field in spec.fields}
        allowed, refused = [], [[{**base, "extra": 1}]]
        for name, field in spec.fields:
            inside, outside = _edges(field, field.default)
            allowed += [[{**base, name: value}] for value in inside]
            refused += [[{**base, name: value}] for value in outside]
        return allowed, refused
    raise AssertionError(spec.type)


def _ends(spec: Key) -> dict:
    return {
        "min": spec.min,
        "max": spec.max,
        "min_open": spec.min_open,
        "max_open": spec.max_open,
        "least": spec.least,
    }


def _cases(kind: int) -> list:
    out = []
    for source in SOURCES:
        resolved = load_scenario(source)._values()
        for key, spec in SCHEMA.items():
            values = _edges(spec, resolved[key])[kind]
            out += [
                pytest.param(source, key, v, id=f"{source}-{key}-{_toml(v)[:40]}") for v in values
            ]
    return out


class _Hung(Exception):
    pass


def _alarm(signum, frame):
    raise _Hung


_SCENES: dict = {}


def _scene(scenario, key: str):
    """The scene of `scenario`: built for a key the model depends on, else shared."""
    from coop_manip.world.scene import build_scene

    shared = not (key.startswith(MODEL_SECTIONS) or key in MODEL_KEYS)
    name = (scenario.object.support, scenario.robots.count) if shared else None
    if name is not None and name in _SCENES:
        return _SCENES[name]
    scene = build_scene(scenario)
    if name is not None:
        _SCENES[name] = scene
    return scene


def _run_case(source: str, key: str, value, tmp_path: Path) -> str:
    """'ran' or 'refused: ...' for `key = value` alone on `source`, run for STEPS steps."""
    from coop_manip.evaluation.analysis import format_report
    from coop_manip.runner.simulation import simulate

    try:
        scenario = load_scenario(source, [f"{key}={_toml(value)}"])
    except ScenarioError as error:
        return f"refused: {error}"
    if key != "sim.duration" or value > STEPS * scenario.sim.timestep:
        short = {"sim.duration": STEPS * scenario.sim.timestep}
        if key == "sim.timestep":  # a log tick per step at most
            short["log.rate"] = min(scenario.log.rate, 1.0 / scenario.sim.timestep)
        scenario = scenario.with_overrides(short)  # refused here: a test failure
    try:
        scene = _scene(scenario, key)
    except ValueError as error:  # `run`: "scenario cannot be built: ...", exit 2
        return f"refused: {error}"
    result = simulate(scenario, scene=scene, out=tmp_path / "case.mcap")
    format_report(result.metrics, result.notes, result.verdict)
    return "ran"


def _checked(source: str, key: str, value, tmp_path: Path, monkeypatch) -> str:
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    monkeypatch.chdir(cwd)
    previous = signal.signal(signal.SIGALRM, _alarm)
    signal.setitimer(signal.ITIMER_REAL, CASE_SECONDS)
    started = time.perf_counter()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            outcome = _run_case(source, key, value, tmp_path)
    except _Hung:
        pytest.fail(f"{key} = {value!r} on {source}: more than {CASE_SECONDS} s")
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
    assert time.perf_counter() - started < CASE_SECONDS
    assert list(cwd.iterdir()) == [], f"stray files: {list(cwd.iterdir())}"
    if outcome.startswith("refused"):
        assert "\n" not in outcome and "Traceback" not in outcome
    return outcome


def test_every_key_has_ends() -> None:
    """Every number (and every list of them, and every table's number) has a finite lower
    and upper end: open-ended keys are what the first hostile round found crashing."""
    for key, spec in SCHEMA.items():
        specs = [spec] + [field for _, field in spec.fields]
        for one in specs:
            if one.type in (INT, FLOAT, AUTO_FLOAT, FLOATS, POINTS):
                assert one.min is not None and one.max is not None, key
                assert math.isfinite(one.min) and math.isfinite(one.max), key


@pytest.mark.parametrize(("source", "key", "value"), _cases(0))
def test_an_allowed_value_runs_or_is_refused_in_one_line(
    source, key, value, tmp_path, monkeypatch
) -> None:
    _checked(source, key, value, tmp_path, monkeypatch)


@pytest.mark.parametrize(("source", "key", "value"), _cases(1))
def test_a_value_past_an_edge_is_refused(source, key, value) -> None:
    with pytest.raises(ScenarioError) as caught:
        load_scenario(source, [f"{key}={_toml(value)}"])
    assert "\n" not in str(caught.value)


def test_the_walk_runs_most_edges() -> None:
    """The walk is not all refusals: most allowed edges of the default scenario run."""
    ran = 0
    for key, spec in SCHEMA.items():
        for value in _edges(spec, spec.default)[0]:
            try:
                load_scenario("cb-ants", [f"{key}={_toml(value)}"])
            except ScenarioError:
                continue
            ran += 1
    assert ran > 150


# --- The items of the second hostile round (part A) -----------------------------------------


def _cli(args: list[str], capsys) -> tuple[int, str]:
    from coop_manip.cli.main import main

    status = main(args)
    return status, capsys.readouterr().err


def test_a_timestep_of_1e300_is_refused_at_once(tmp_path, capsys) -> None:
    """A1: 1e-300 s steps (the settling alone was 3e299 steps: it never ended) are refused
    before anything is built, in one line naming the key, exit 2, nothing written."""
    out = tmp_path / "out" / "r.mcap"
    sets = ["--set", "sim.timestep=1e-300", "--set", "sim.duration=1e-299"]
    status, err = _cli(["run", *sets, "--out", str(out)], capsys)
    assert status == 2 and ": must be >= 1e-09, got 1e-" in err
    assert len(err.strip().splitlines()) == 1 and not (tmp_path / "out").exists()
    with pytest.raises(ScenarioError, match=r"the settling's 3000 included.*at least"):
        load_scenario("cb-ants", ["sim.timestep=1e-9", "sim.duration=1"])


def test_the_settling_costs_at_most_3000_steps_whatever_the_timestep(monkeypatch) -> None:
    """A1: at 1e-6 s a 10-step run settled for 300000 steps first (4 s); the settling now
    takes SETTLE_TIME at SETTLE_STEP (1e-4 s) where the step is shorter, and at the
    default step exactly the 150 steps it took before (the default runs' bits)."""
    import mujoco

    from coop_manip.world import scene as scene_module

    calls = []
    step = mujoco.mj_step
    monkeypatch.setattr(
        mujoco, "mj_step", lambda m, d, nstep=1: (calls.append(nstep), step(m, d, nstep=nstep))
    )
    for timestep, expected in ((1e-6, 3000), (0.002, 150)):
        calls.clear()
        built = scene_module.build_scene(
            load_scenario("cb-ants", [f"sim.timestep={timestep}", f"sim.duration={10 * timestep}"])
        )
        assert sum(calls) == expected
        assert built.model.opt.timestep == timestep  # restored after the settling


@pytest.mark.parametrize(
    "setting",
    [
        "object.thickness=1e308",
        "object.skid_spacing=1e-200",
        "robots.max_force=1e200",
        "log.rate=1e-308",
        "control.rate=1e-308",
        "log.foxglove_rate=1e-300",
        "object.skid_spacing=0.002",  # inside the key's own range: too many skids
    ],
)
def test_values_that_crashed_are_refused_in_one_line(setting, tmp_path, capsys) -> None:
    """A2: each was exit 1, "unexpected ..." (or "log kept" at an unreadable file)."""
    out = tmp_path / "out" / "r.mcap"
    status, err = _cli(["run", "--set", setting, "--out", str(out)], capsys)
    assert status == 2, err
    assert err.count("\n") == 1 and setting.partition("=")[0] in err
    assert not (tmp_path / "out").exists()


def test_more_than_1000_robots_get_an_arena_that_fits() -> None:
    """A2: robots.count = 10000 failed to build ("Could not allocate memory"): MuJoCo's own
    arena rule grows as N^2 (about 110 GB). Above ARENA_ROBOTS the builder sets the arena
    (`arena_memory`: 1.9 GB at 10000 robots, where a build was measured to use 800 MB);
    checked here just above ARENA_ROBOTS, where MuJoCo's rule would give 1.3 GB."""
    import mujoco

    from coop_manip.world.scene import ARENA_ROBOTS, arena_memory, build_scene, piano_for

    count = ARENA_ROBOTS + 1
    scenario = load_scenario("cb-ants", [*piano_for(count, 0.1), "sim.duration=0.004"])
    scene = build_scene(scenario)
    assert scene.model.narena == int(arena_memory(count, scenario.object)[:-1]) * 2**20
    assert scene.model.narena < 0.5e9
    data = mujoco.MjData(scene.model)
    scene.reset(data)
    for _ in range(3):
        mujoco.mj_step(scene.model, data)
    assert 0 < data.maxuse_arena < scene.model.narena / 4
    assert int(arena_memory(10000, scenario.object)[:-1]) * 2**20 < 2.5e9


@pytest.mark.parametrize(
    ("source", "setting", "reason"),
    [
        ("cb-ants", "object.mu_k=0", "object.mu_k = 0"),
        ("p-ants", "object.mu_v=0", "object.mu_v = 0"),
    ],
)
def test_a_run_without_friction_or_resistance_is_reported_with_n_a(source, setting, reason) -> None:
    """A3: the run completed, then the analysis divided by the zero prediction ("run
    failed", exit 1). Past the envelope's settling (5 s) too, without a warning."""
    from coop_manip.evaluation.analysis import format_report
    from coop_manip.runner.simulation import simulate

    scenario = load_scenario(source, [setting, "sim.duration=5.2", "log.rate=10"])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        result = simulate(scenario)
        report = format_report(result.metrics, result.notes, result.verdict)
    assert f"n/a: {reason}" in report and "nan" not in report.replace("n/a", "")
    assert "after settling" in report


PROFILES = {
    "empty": b"",
    "header only": b"t, fx, fy, tau\n",
    "NaN": b"t, fx, fy, tau\n0, 1, 0, 0\n1, nan, 0, 0\n",
    "decreasing times": b"0, 1, 0, 0\n2, 1, 0, 0\n1, 1, 0, 0\n",
    "text": b"t, fx, fy, tau\nzero, one, two, three\n",
    "3 columns": b"0, 1, 0\n1, 1, 0\n",
    "binary": bytes(range(256)),
    "a force of 1e308": b"0, 1e308, 0, 0\n",
}


@pytest.mark.parametrize("content", list(PROFILES), ids=list(PROFILES))
def test_a_force_profile_is_checked_at_load(content, tmp_path, capsys) -> None:
    """A4: a bad CSV was "run failed before logging", exit 1, its output directory made."""
    path = tmp_path / "profile.csv"
    path.write_bytes(PROFILES[content])
    out = tmp_path / "out" / "r.mcap"
    args = ["run", "human-push", "--set", f"leader.force_profile={path}", "--out", str(out)]
    status, err = _cli(args, capsys)
    assert status == 2 and "leader.force_profile" in err
    assert err.count("\n") == 1 and not (tmp_path / "out").exists()


def test_a_good_force_profile_still_loads() -> None:
    from coop_manip.agents.controllers import load_force_profile

    scenario = load_scenario("human-stop")
    times, values = load_force_profile(scenario.leader.force_profile)
    assert times[0] == 0.0 and values.shape == (len(times), 3)


@pytest.mark.parametrize("separator", ["\u2028", "\u2029", "\x0b", "\x0c", "\x85", "\x1e"])
def test_a_description_breaks_no_line_by_any_rule(separator, tmp_path) -> None:
    """A5: U+2028, a vertical tab and U+0085 passed the one-line rule."""
    escaped = separator.encode("unicode_escape").decode().replace("\\x", "\\u00")
    with pytest.raises(ScenarioError, match="description: must be a single line"):
        load_scenario("cb-ants", [f'description="one{escaped}two"'])
    path = tmp_path / "s.toml"
    path.write_text(f'description = "one{escaped}two"\n')
    with pytest.raises(ScenarioError, match="description: must be a single line"):
        load_scenario(str(path))


def test_a_divergence_while_settling_is_named_and_leaves_no_file(
    tmp_path, capsys, monkeypatch
) -> None:
    """A6: the build's settling blew up (rk4 on the platform's casters): MuJoCo wrote
    MUJOCO_LOG.TXT into the current directory and the run "diverged at t=0.0120 s". Now the
    build refuses it, saying it happened while settling, and writes nothing."""
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "out" / "r.mcap"
    sets = ["--set", "sim.integrator=rk4", "--set", "object.support=platform"]
    status, err = _cli(["run", *sets, "--out", str(out)], capsys)
    assert status == 2 and err.count("\n") == 1
    assert "diverged while building" in err and "settling" in err and "QACC" in err
    assert list(tmp_path.iterdir()) == []


def test_waypoints_far_away_are_refused_not_warned(tmp_path, capsys) -> None:
    """A7: waypoints at +-1e308 ran with a numpy RuntimeWarning (an overflow): coordinates
    are within MAX_COORDINATE, and the walk runs the edges of that with warnings as errors."""
    out = tmp_path / "out" / "r.mcap"
    sets = ["--set", "leader.trajectory=waypoints", "--set", "leader.waypoints=[[1e308, -1e308]]"]
    status, err = _cli(["run", *sets, "--out", str(out)], capsys)
    assert status == 2 and "leader.waypoints[0]: must be <= 10000" in err
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        status, err = _cli(
            ["run", "--set", "leader.trajectory=waypoints",
             "--set", "leader.waypoints=[[10000, -10000], [-10000, 10000]]",
             "--set", "sim.duration=0.01", "--out", str(out), "-q"],
            capsys,
        )  # fmt: skip
    assert status == 0, err


def test_held_readings_and_messages_are_bounded_at_load() -> None:
    """A8: derived quantities: a sensing delay of 10 s at 1e-7 s steps held 1e8 readings a
    robot in memory, and 10 s of radio at 1e6 Hz ten million messages."""
    with pytest.raises(ScenarioError, match=r"sensing.latency: .* more than 2e\+06"):
        load_scenario("cb-ants", ["sim.timestep=1e-7", "sim.duration=20", "sensing.latency=10"])
    with pytest.raises(ScenarioError, match=r"comm.rate: .* messages in flight"):
        load_scenario(
            "comm", ["sim.timestep=1e-6", "comm.rate=1e6", "comm.latency=10", "log.rate=1"]
        )
