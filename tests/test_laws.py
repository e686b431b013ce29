"""The table of laws (`coop_manip.config.laws`): every law in it runs, and every stage that
treats laws differently reads its entry (the schema's choices, the kernel's codes, the
plots' and the envelope's figures)."""

from __future__ import annotations

import pytest

from coop_manip.agents import compiled
from coop_manip.agents.team import Team
from coop_manip.config import laws
from coop_manip.config.laws import LAWS
from coop_manip.config.scenario import DEFAULT_SCENARIO, SCHEMA, builtin_scenarios, load_scenario
from coop_manip.evaluation import envelope, plots
from coop_manip.runner.simulation import simulate
from coop_manip.world.scene import build_scene


@pytest.mark.parametrize("name", list(LAWS))
def test_every_law_in_the_table_runs_half_a_second(name: str) -> None:
    """Half a second of each law (on the built-in scenario named after it, if any, else the
    default one): the team is set up as its entry says, the object moves, and the
    followers push as the law's `prediction` says (the boost along the motion; K times
    their own speed), with the figures it names."""
    law = LAWS[name]
    base = name if name in builtin_scenarios() else DEFAULT_SCENARIO
    scenario = load_scenario(base, [f"followers.law={name}", "sim.duration=0.5"])
    team = Team(scenario, build_scene(scenario))
    assert team.law is law and team.oracle == law.oracle
    assert (team.channel is not None) == law.radio
    assert (team.levers is not None) == (law.rotation_hold and scenario.followers.rotation_hold > 0)
    result = simulate(scenario)
    figures = result.metrics
    assert result.sim_time == pytest.approx(0.5, abs=scenario.sim.timestep)
    assert figures["speed"] > 0.03  # the leader got it moving
    assert figures["follower_force_mean"] > 0.0
    assert ("boost_predicted" in figures) == (law.prediction == laws.SHARE)
    assert ("amplification" in figures) == (law.prediction == laws.AMPLIFICATION)
    if law.prediction:  # along the motion, as the theory says
        assert figures["alignment_error_deg"] < 1.0
    if law.prediction == laws.SHARE:
        assert figures["follower_force_mean"] == pytest.approx(figures["boost_predicted"], rel=0.05)
    if law.prediction == laws.AMPLIFICATION:  # |F_i| = K |v_i|
        assert figures["consensus_error_final"] < 0.05


def test_the_schema_offers_the_table_s_laws() -> None:
    assert SCHEMA["followers.law"].choices == tuple(LAWS)
    assert SCHEMA["followers.law"].default in LAWS


def test_each_local_law_has_a_kernel_branch_of_its_own() -> None:
    """A local law runs in the compiled kernel under its own code; the baselines (told
    something no robot measures) have their forces set in Python (PRESET)."""
    local = [law for law in LAWS.values() if law.local]
    assert sorted(law.code for law in local) == sorted({compiled.LAW_CB_ANTS, compiled.LAW_P_ANTS})
    assert all(
        law.code == laws.PRESET == compiled.LAW_PRESET for law in LAWS.values() if not law.local
    )
    assert all(law.radio or law.oracle for law in LAWS.values() if not law.local)


def test_each_law_s_figures_exist() -> None:
    every_cell = set(envelope.SETTLED_FIGURES) | set(envelope.STEADY_FIGURES)
    for law in LAWS.values():
        assert set(law.plots) <= set(plots.FIGURES), law.name
        assert set(law.envelope) <= every_cell, law.name
        assert law.damping in (laws.BOOST_DAMPING, laws.GAIN_DAMPING, laws.NO_DAMPING)
        assert law.prediction in (laws.SHARE, laws.AMPLIFICATION, laws.NO_PREDICTION)
    assert laws.law_named("no such law") is None and laws.law_named(None) is None
