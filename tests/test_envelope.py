"""The closed loop across the small cells of the envelope (coop_manip.evaluation.envelope): N = 2, 8
and 20 on the line, the circle and the paper's square, at the default 2 ms step, with the
automatic tuning and no hand-set gain. Each cell asserts the targets of the scale issue:

- tracking RMSE over every tick after settling (the square's corners included) <= 3 cm;
- each follower's mean wrist force within 3 % of mu_k*M*g/N on steady legs (on the circle
  too: the yaw is held, so the motion is a pure translation);
- yaw drift <= 2 degrees after settling (leader.yaw_mode = hold);
- mean internal force <= 5 % of mu_k*M*g over every tick after settling;
- a stop at the last waypoint within 2 cm, at rest within 3 s of the reference's stop.

A figure that applies and is not finite is a miss; the run's own criterion
(analysis.criterion) judges a cell as the envelope does.

The cells that miss a target today are strict xfails naming the measured miss, so that a fix
shows (the test then fails until the mark goes). tools/envelope.py prints the whole table.
"""

from __future__ import annotations

import math

import pytest

from coop_manip.config.scenario import load_scenario
from coop_manip.evaluation import analysis
from coop_manip.evaluation.envelope import (
    LARGE_TEAM,
    LARGE_TEAM_RMSE,
    TARGETS,
    cell_overrides,
    envelope_figures,
    missed_targets,
)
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
    assert {"share_error", "internal_force", "internal_force_peak", "tracking_max"} <= set(figures)
    assert ("final_error" in figures) == (path == "square"), figures  # only a path that stops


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
    assert not missed_targets(figures, count), figures
    # no friction to share: the shares and the internal force do not apply to P-ANTS
    assert not {"share_error", "internal_force"} & set(figures), figures


def test_swarm_piano_is_the_envelopes_thousand_robot_piano_cell() -> None:
    """The built-in `swarm-piano` (1000 robots, too long a run for the suite) is the cell
    that tools/envelope.py measures at N = 1000 on the piano and the square, up to how
    often it logs, so docs/results.md's figures for that cell are the scenario's."""
    built_in = load_scenario("swarm-piano").flat()
    cell = load_scenario("cb-ants", cell_overrides(1000, "piano", "square")).flat()
    differ = {k for k in built_in if built_in[k] != cell[k]}
    assert differ <= {"description", "log.rate", "log.foxglove", "log.foxglove_rate"}, differ


def test_a_figure_that_applies_and_is_not_finite_is_a_miss() -> None:
    """inf (a stop never at rest) and NaN (a figure that applies with no tick to measure it
    on) miss their targets; a figure left out does not apply and is no miss; a figure with
    no target (the largest error, the internal force's peak) is never judged."""
    met = {"tracking_rmse": 0.01, "yaw_drift_deg": 0.5, "tracking_max": 1.0}
    assert missed_targets(met, 2) == {}  # no share, no stop: P-ANTS on a line, say
    assert missed_targets({**met, "internal_force_peak": 0.9}, 2) == {}
    assert set(missed_targets({**met, "rest_after_s": math.inf}, 2)) == {"rest_after_s"}
    nan = missed_targets({**met, "amplification_error": math.nan}, 4)
    assert set(nan) == {"amplification_error"} and math.isnan(nan["amplification_error"])
    assert set(missed_targets({**met, "share_error": math.nan}, 2)) == {"share_error"}
    assert set(missed_targets({**met, "amplification_error": -0.031}, 4)) == {
        "amplification_error"
    }  # a magnitude: -3.1 % misses 3 %
    assert set(missed_targets({**met, "internal_force": 0.051}, 2)) == {"internal_force"}
    between = {**met, "tracking_rmse": 0.5 * (TARGETS["tracking_rmse"] + LARGE_TEAM_RMSE)}
    assert set(missed_targets(between, LARGE_TEAM - 1)) == {"tracking_rmse"}
    assert missed_targets(between, LARGE_TEAM) == {}


# Small, short cells for the run's own criterion: (scheme, N, path, run length in s). The
# squares are cut at 20 s, before their reference stops (at 4 x 7.5 s): at rest never
# (inf), a miss for both.
SHORT_CELLS = [
    ("cb-ants", 2, "line", 12.0),
    ("cb-ants", 4, "circle", 12.0),
    ("cb-ants", 4, "square", 20.0),
    ("p-ants", 2, "line", 12.0),
    ("p-ants", 4, "square", 20.0),
]


@pytest.mark.parametrize(
    ("scheme", "count", "path", "duration"),
    SHORT_CELLS,
    ids=[f"{s}-N{n}-{p}-{d:g}s" for s, n, p, d in SHORT_CELLS],
)
def test_the_runs_criterion_is_the_envelopes_verdict(
    scheme: str, count: int, path: str, duration: float, tmp_path
) -> None:
    """analysis.criterion judges a cell as missed_targets(envelope_figures(...)) does: the
    same figures (metrics carries them, inf and NaN included), the same targets, the same
    misses, and the verdict's text names each miss."""
    overrides = cell_overrides(count, "rectangle", path, scheme=scheme)
    scenario = load_scenario(scheme, [*overrides, f"sim.duration={duration:g}"])
    out = tmp_path / "cell.mcap"
    simulate(scenario, out=out, analyse=False)
    log = read_log(out)
    figures = envelope_figures(log)
    missed = missed_targets(figures, count)
    metrics = analysis.metrics(log)
    for name, value in figures.items():  # the same figures, by metrics' keys
        kept = metrics[analysis.ENVELOPE_KEYS[name]]
        assert kept == value or (math.isnan(kept) and math.isnan(value)), name
    judged = analysis.envelope_missed(metrics, count)
    assert judged is not None and set(judged) == set(missed)
    assert all(
        judged[k] == v or (math.isnan(judged[k]) and math.isnan(v)) for k, v in missed.items()
    )
    verdict = analysis.criterion(log, metrics)
    assert verdict is not None
    text, passed = verdict
    assert passed is (not missed), (text, missed)
    assert all(name in text for name in missed), (text, missed)
    if path == "square":  # cut before the reference stops: never at rest
        assert missed.get("rest_after_s") == math.inf, (figures, text)
        assert "at rest after stop never > 3 s (rest_after_s)" in text and not passed
