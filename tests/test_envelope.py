"""The closed loop across the small cells of the envelope (coop_manip.evaluation.envelope): N = 2, 8
and 20 on the line, the circle and the paper's square, at the default 2 ms step, with the
automatic tuning and no hand-set gain. Each cell asserts the targets of the scale issue:

- tracking RMSE after settling <= 3 cm;
- each follower's mean wrist force within 3 % of mu_k*M*g/N on steady legs (on the circle
  too: the yaw is held, so the motion is a pure translation);
- yaw drift <= 2 degrees (leader.yaw_mode = hold);
- mean internal force <= 5 % of mu_k*M*g on steady legs;
- a stop at the last waypoint within 2 cm, at rest within 3 s of the reference's stop.

The cells that miss a target today are strict xfails naming the measured miss, so that a fix
shows (the test then fails until the mark goes). tools/envelope.py prints the whole table.
"""

from __future__ import annotations

import math

import pytest

from coop_manip.config.scenario import load_scenario
from coop_manip.evaluation.envelope import TARGETS, cell_overrides, envelope_figures, missed_targets
from coop_manip.record.log import read_log
from coop_manip.runner.simulation import simulate

# Cells that miss a target today, with the measured miss: none (tools/envelope.py).
MISSES: dict[tuple[int, str], str] = {}


def cells():
    for count in (2, 8, 20):
        for path in ("line", "circle", "square"):
            marks = []
            if (count, path) in MISSES:
                marks.append(pytest.mark.xfail(reason=MISSES[count, path], strict=True))
            yield pytest.param(count, path, id=f"N{count}-{path}", marks=marks)


@pytest.mark.parametrize(("count", "path"), list(cells()))
def test_cell_meets_the_targets(count: int, path: str, tmp_path) -> None:
    scenario = load_scenario("cb-ants", cell_overrides(count, "rectangle", path))
    out = tmp_path / "cell.mcap"
    simulate(scenario, out=out, analyse=False)
    figures = envelope_figures(read_log(out))
    missed = missed_targets(figures, count)
    assert not missed, f"missed targets {TARGETS}: {missed}"
    assert all(math.isfinite(figures[k]) for k in ("share_error", "internal_force"))


@pytest.mark.parametrize("path", ["line", "circle"])
def test_l_shape_cell_of_20_meets_the_targets(path: str, tmp_path) -> None:
    """20 robots around the L: equal spacing would put a base in the inner corner's notch,
    so the placement skips the corner (shapes.corner_keep_out); the team then meets every
    target although sum r_i != 0 on this outline."""
    scenario = load_scenario("cb-ants", cell_overrides(20, "l-shape", path))
    out = tmp_path / "cell.mcap"
    simulate(scenario, out=out, analyse=False)
    figures = envelope_figures(read_log(out))
    assert not missed_targets(figures, 20), figures


@pytest.mark.parametrize(
    ("count", "path"),
    [
        (4, "line"),
        (4, "circle"),
        (4, "square"),
        (20, "line"),
        (20, "square"),
        (50, "circle"),
        (50, "square"),
    ],
)
def test_p_ants_cell_amplifies_along_the_motion(count: int, path: str, tmp_path) -> None:
    """P-ANTS: the team's force along the motion on steady legs is mu_v/(mu_v-(N-1)K) times
    the leader's, within 3 %: 2.5 at N = 4 (K = 4, (N-1)K = 12 < mu_v = 20), 2 at N = 20
    (the cell scales K to mu_v/(2(N-1)), `p_ants_gain`); the path and the yaw are held as
    for CB-ANTS. At N = 50 on the circle the yaw is held by the followers' moments at a
    distance (followers.rotation_hold): the leader's torque barely reaches the object through
    its light base's weld. At N = 50 on the square the 594 kg platform, which only the leader
    stops, is at rest within 3 s of each stop (3.6 s with the hold at 4 rad/s)."""
    overrides = cell_overrides(count, "rectangle", path, scheme="p-ants")
    scenario = load_scenario("p-ants", overrides)
    out = tmp_path / "cell.mcap"
    simulate(scenario, out=out, analyse=False)
    figures = envelope_figures(read_log(out))
    assert abs(figures["amplification_error"]) <= 0.03, figures
    for name in ("tracking_rmse", "yaw_drift_deg", "final_error", "rest_after_s"):
        if name in figures:
            assert figures[name] <= TARGETS[name], (name, figures)


def test_swarm_piano_is_the_envelopes_thousand_robot_piano_cell() -> None:
    """The built-in `swarm-piano` (1000 robots, too long a run for the suite) is the cell
    that tools/envelope.py measures at N = 1000 on the piano and the square, up to how
    often it logs, so the README's figures for that cell are the scenario's."""
    built_in = load_scenario("swarm-piano").flat()
    cell = load_scenario("cb-ants", cell_overrides(1000, "piano", "square")).flat()
    differ = {k for k in built_in if built_in[k] != cell[k]}
    assert differ <= {"description", "log.rate", "log.foxglove", "log.foxglove_rate"}, differ
