"""The resolved team (`coop_manip.agents.resolve`): every `auto` decided once, typed and
frozen, logged as the "setup" record and read back by the analysis; the kernels' constants
packed from it by field name."""

from __future__ import annotations

import ast
import dataclasses
from pathlib import Path

import numpy as np
import pytest

from coop_manip.agents import compiled
from coop_manip.agents.resolve import TeamSetup, resolve
from coop_manip.agents.team import Team
from coop_manip.config.scenario import builtin_scenarios, load_scenario
from coop_manip.evaluation import analysis
from coop_manip.runner.simulation import simulate
from coop_manip.world.scene import build_scene

PACKAGE = Path(__file__).parent.parent / "coop_manip"


@pytest.mark.parametrize("name", builtin_scenarios())
def test_every_auto_is_decided_and_read_back_to_the_bit(name: str) -> None:
    scenario = load_scenario(name)
    setup = resolve(scenario, build_scene(scenario))
    flat = setup.flat()
    # every value decided (leader.tuning's `auto` names how its gains were decided)
    assert "auto" not in {v for k, v in flat.items() if k not in ("automatic", "leader.tuning")}
    assert TeamSetup.from_flat(flat) == setup  # floats by repr: every bit back
    auto = {key for key, value in scenario.flat().items() if value == "auto"}
    assert set(setup.automatic) == auto
    with pytest.raises(dataclasses.FrozenInstanceError):
        setup.leader.gain = 1.0  # type: ignore[misc]


def test_a_setup_missing_a_key_or_a_value_is_refused_by_name() -> None:
    scenario = load_scenario("cb-ants")
    flat = resolve(scenario, build_scene(scenario)).flat()
    with pytest.raises(ValueError, match=r"followers\.boost"):
        TeamSetup.from_flat({k: v for k, v in flat.items() if k != "followers.boost"})
    with pytest.raises(ValueError, match=r"robots\.wrist_loop"):
        TeamSetup.from_flat(flat | {"robots.wrist_loop": "yes"})
    with pytest.raises(ValueError, match=r"leader\.gain"):
        TeamSetup.from_flat(flat | {"leader.gain": "auto"})


def test_each_kernel_constant_is_packed_from_its_own_field() -> None:
    """Changing one field of the setup moves its slot of the team's constants alone, and
    every slot of the layout is filled."""
    scenario = load_scenario("cb-ants", ["followers.motion=grip"])
    setup = resolve(scenario, build_scene(scenario))
    base = compiled.pack(compiled.TEAM_LAYOUT, setup)
    assert sorted(compiled.TEAM_LAYOUT) == list(range(compiled.CONSTANTS_WIDTH))
    for slot, path in compiled.TEAM_LAYOUT.items():
        part, name = path.split(".")
        old = getattr(getattr(setup, part), name)
        new = (not old) if isinstance(old, bool) else old + 1.5
        changed = dataclasses.replace(
            setup, **{part: dataclasses.replace(getattr(setup, part), **{name: new})}
        )
        moved = np.flatnonzero(compiled.pack(compiled.TEAM_LAYOUT, changed) != base)
        assert moved.tolist() == [slot], path
    with pytest.raises(ValueError, match="each slot"):
        compiled.pack({0: "followers.boost", 2: "followers.push_gain"}, setup)


def test_the_team_runs_on_the_setup_it_is_given() -> None:
    """A Team built on a setup takes its constants from it (not from the scenario again), and
    its leader's constants are the setup's gains."""
    scenario = load_scenario("p-ants")
    scene = build_scene(scenario)
    setup = resolve(scenario, scene)
    followers = dataclasses.replace(setup.followers, push_gain=2.5)
    leader = dataclasses.replace(setup.leader, gain=77.0)
    team = Team(scenario, scene, dataclasses.replace(setup, followers=followers, leader=leader))
    assert team._kernel_constants[compiled.K_PUSH_GAIN] == 2.5
    assert team.leader.constants[compiled.C_GAIN] == 77.0
    assert team.leader.constants[compiled.C_INTEGRAL_GAIN] == setup.leader.integral_gain
    assert sorted(compiled.LEADER_LAYOUT) == list(range(compiled.LEADER_CONSTANTS_WIDTH))


def test_the_log_keeps_the_setup_and_the_analysis_reads_it(tmp_path) -> None:
    scenario = load_scenario("p-ants", ["sim.duration=1.0"])
    out = tmp_path / "run.mcap"
    simulate(scenario, out=out)
    from coop_manip.record.log import read_log

    log = read_log(out)
    setup = resolve(scenario, build_scene(scenario))
    assert analysis.team_setup(log) == setup
    # the analysis's predictions are the logged setup's: another K in the record moves them
    assert analysis.predictions(log) == analysis.predictions(log.scenario)
    flat = dict(log.metadata["setup"])
    log.metadata["setup"] = flat | {"followers.push_gain": "1.0"}
    amplification = analysis.predictions(log)["amplification"]
    mu_v, count = setup.constants.mu_v, setup.constants.robot_count
    assert amplification == mu_v / (mu_v - (count - 1) * 1.0)
    # a log without the record (an older run) is resolved again from its scenario
    del log.metadata["setup"]
    assert analysis.team_setup(log) == setup


def _auto_comparisons(path: Path) -> list[int]:
    """The lines of `path` that compare something with the string "auto"."""
    lines = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Compare):
            operands = [node.left, *node.comparators]
            if any(isinstance(o, ast.Constant) and o.value == "auto" for o in operands):
                lines.append(node.lineno)
    return lines


def test_auto_is_decided_only_in_config_and_the_resolver() -> None:
    found = {}
    for path in PACKAGE.rglob("*.py"):
        relative = path.relative_to(PACKAGE)
        if relative.parts[0] == "config" or relative == Path("agents/resolve.py"):
            continue
        if lines := _auto_comparisons(path):
            found[str(relative)] = lines
    assert not found, found


def test_the_auto_check_finds_a_planted_comparison(tmp_path) -> None:
    planted = tmp_path / "planted.py"
    planted.write_text('def f(x):\n    return 1 if x.mass == "auto" else 2\n')
    assert _auto_comparisons(planted) == [2]
