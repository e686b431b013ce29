"""The load table (coop_manip.evaluation.loads) on a sample of its small cells: 20 robots on
the paper's square at 0.2 m/s and the default 2 ms step, the object 0.01 and 100 times the
team's own robot mass, on floors of mu_k 0.05 and 1.0. Each cell asserts the envelope's
targets (evaluation.envelope.TARGETS, every tick after settling), except where the table
names a measured cause:

- **The path's braking** (mu_k = 0.05): CB-ANTS' followers push their boost along the
  motion whatever the path does, so where it slows faster than friction's share mu_k*g/N
  the leader brakes against them: an internal force of 2 (a/(mu_k g) - 1/N) of mu_k*M*g
  while it slows (`loads.braking_internal_force`), 5.7 % over the run here, above the 5 %
  target. The cell's own excess over that floor is held to the target, and with the
  deceleration the pre-run warning names the same cell meets every target.
- **Bases 100 times the object** (mass ratio 0.01): each robot's wrist loop carries its
  base one physics step late; the object then feels the bases' change of acceleration over
  a step, m (a_k - a_(k-1)), against a friction of a few newtons. Measured at 2 ms: 3.1 cm
  RMSE and 5.8 % internal force on mu_k = 1.0 (strict xfails, so that a fix shows); at a
  1 ms step the same cell meets every target.

And the force limits: no gain follows a limit, so a cell with limits 10 and 100 times larger
resolves the same gains and meets the same targets.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from coop_manip.agents import compiled
from coop_manip.agents.team import Team
from coop_manip.config.scenario import load_scenario
from coop_manip.evaluation import loads
from coop_manip.evaluation.envelope import TARGETS, envelope_figures, missed_targets
from coop_manip.record.log import read_log
from coop_manip.runner.episode import bound_warnings
from coop_manip.runner.simulation import simulate
from coop_manip.world.scene import build_scene

LIGHT = "bases 100 times the object: the wrist loops carry them one 2 ms step late (measured)"
LIGHT_MISS = pytest.mark.xfail(reason=LIGHT, strict=True)


def _run(cell: tuple, tmp_path, *extra: str, limit_factor: float = 1.0):
    scenario = load_scenario(cell[0], [*loads.cell_load_overrides(cell, limit_factor), *extra])
    out = tmp_path / "cell.mcap"
    simulate(scenario, out=out, analyse=False)
    log = read_log(out)
    return scenario, log, envelope_figures(log)


@pytest.mark.parametrize(
    ("ratio", "mu_k"),
    [
        pytest.param(100.0, 1.0, id="heavy-rough"),
        pytest.param(100.0, 0.05, id="heavy-smooth"),
        pytest.param(0.01, 1.0, id="light-rough", marks=LIGHT_MISS),
        pytest.param(0.01, 0.05, id="light-smooth", marks=LIGHT_MISS),
    ],
)  # fmt: skip
def test_a_sample_cell_meets_the_targets_but_what_the_path_forces(
    ratio: float, mu_k: float, tmp_path
) -> None:
    cell = ("cb-ants", 20, "rectangle", ratio, mu_k, 0.2)
    _, log, figures = _run(cell, tmp_path)
    floor = loads.braking_internal_force(log)
    missed = missed_targets(figures, 20)
    if floor > TARGETS["internal_force"]:  # the law's own internal force on this path
        excess = figures["internal_force"] - floor
        assert excess <= TARGETS["internal_force"], (figures["internal_force"], floor)
        missed.pop("internal_force", None)
    assert not missed, f"missed targets {TARGETS}: {missed} (the path's braking: {floor:.4f})"


def test_the_braking_is_the_laws_and_a_gentler_stop_meets_the_target(tmp_path) -> None:
    """The 1x team-mass slab on mu_k = 0.05 at 0.5 m/s: the path slows at 0.2 m/s^2 for 2.5
    s at each of its four stops, 2 (0.2/(0.05 g) - 1/20) = 71.5 % of mu_k*M*g while it
    slows, 27.6 % over the run's settled ticks: measured within a percent of it. At the
    deceleration the warning names, the same cell meets every target."""
    cell = ("cb-ants", 20, "rectangle", 1.0, 0.05, 0.5)
    scenario, log, figures = _run(cell, tmp_path)
    floor = loads.braking_internal_force(log)
    assert floor == pytest.approx(0.276, abs=0.005)
    assert abs(figures["internal_force"] - floor) <= 0.01, (figures["internal_force"], floor)
    (warning,) = bound_warnings(scenario)
    assert "the leader brakes against its followers" in warning and "71.5 %" in warning
    gentle = warning.rsplit("leader.acceleration=", 1)[1].split()[0]
    # its legs take 15 s each at that deceleration: the run goes on 12 s after the last
    slow = [f"leader.acceleration={gentle}", "sim.duration=73"]
    scenario, log, figures = _run(cell, tmp_path, *slow)
    assert bound_warnings(scenario) == []
    assert loads.braking_internal_force(log) <= TARGETS["internal_force"]
    assert not missed_targets(figures, 20), figures


def test_the_light_cell_meets_the_targets_at_a_finer_step(tmp_path) -> None:
    """The cause of the light cells' misses: at a 1 ms step the 0.6 kg slab under twenty
    3 kg robots on mu_k = 1.0 meets every target (3.1 cm RMSE and 5.8 % internal force at
    2 ms; 1.8 cm and 1.5 % measured at 1 ms)."""
    cell = ("cb-ants", 20, "rectangle", 0.01, 1.0, 0.2)
    _, _, figures = _run(cell, tmp_path, "sim.timestep=0.001")
    assert not missed_targets(figures, 20), figures


def test_no_gain_follows_a_limit(tmp_path) -> None:
    """Limits 10 and 100 times larger resolve the same gains and constants (but the limits
    themselves), and the cell meets the same targets."""
    cell = ("cb-ants", 20, "rectangle", 1.0, 0.3, 0.2)
    teams = []
    for factor in (1.0, 10.0, 100.0):
        scenario = load_scenario("cb-ants", loads.cell_load_overrides(cell, factor))
        teams.append(Team(scenario, build_scene(scenario)))
    base = teams[0]
    for team in teams[1:]:
        assert team.gains == base.gains
        assert team.follower_damping == base.follower_damping
        assert (team.hold_stiffness, team.hold_damping) == (base.hold_stiffness, base.hold_damping)
        # every constant the kernels read but the limits (and the leader's moment cap, a
        # share of its torque limit) is the same to the bit
        own = np.ones(compiled.CONSTANTS_WIDTH, bool)
        own[[compiled.K_MAX_FORCE, compiled.K_MAX_TORQUE]] = False
        np.testing.assert_array_equal(team._kernel_constants[own], base._kernel_constants[own])
        lead = np.ones(compiled.LEADER_CONSTANTS_WIDTH, bool)
        lead[[compiled.C_MAX_FORCE, compiled.C_MAX_TORQUE, compiled.C_MOMENT_LIMIT]] = False
        np.testing.assert_array_equal(team.leader.constants[lead], base.leader.constants[lead])
        assert team.max_force > base.max_force
    _, _, figures = _run(cell, tmp_path, limit_factor=10.0)
    assert not missed_targets(figures, 20), figures


def test_the_table_and_its_refusals() -> None:
    cells = loads.load_cells()
    schemes = [c[0] for c in cells]
    # CB-ANTS: N 4, 20, 100 x 5 masses x 3 floors x 3 speeds, the L at 20 too, N = 1000 x 5
    assert schemes.count("cb-ants") == 3 * 45 + 45 + 5
    # P-ANTS: N 4, 20, 100 x 4 masses x 3 time constants, the L at 20 too
    assert schemes.count("p-ants") == 3 * 12 + 12
    overrides = loads.load_overrides(20, 0.01, mu_k=0.05)
    mass = float(next(o for o in overrides if o.startswith("object.mass=")).split("=")[1])
    assert mass == pytest.approx(0.01 * loads.team_mass(overrides), rel=1e-5)
    platform = loads.load_overrides(20, 10.0, scheme="p-ants", time_constant=2.5)
    mu_v = float(next(o for o in platform if o.startswith("object.mu_v=")).split("=")[1])
    assert mu_v == pytest.approx(10.0 * loads.team_mass(platform, "p-ants") / 2.5, rel=1e-5)
    for bad, message in (
        (dict(mass_ratio=0.0, mu_k=0.3), "mass_ratio"),
        (dict(mass_ratio=1.0, mu_k=math.nan), "mu_k"),
        (dict(mass_ratio=1.0), "takes mu_k"),
        (dict(mass_ratio=1.0, mu_k=0.3, limit_factor=0.5), "limit_factor"),
        (dict(mass_ratio=1.0, mu_k=0.3, scheme="comm"), "scheme"),
    ):
        with pytest.raises(ValueError, match=message):
            loads.load_overrides(20, **bad)
