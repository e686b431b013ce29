"""Convergence rate of CB-ANTS vs the number of robots N.

    python tools/report_convergence.py [--quick] [--workers 2] [--out ...report_convergence.png]

Runs the first release's configuration (leader.tuning = fixed, no wrist loop, 3 kg robots,
no follower rotation damping: the "stock" and "scaled" series, which the linear model below
describes) and today's defaults (the "auto" series: automatic tuning, wrist loops, robots
whose mass follows their size) on the cb-ants scenario (2 kg slab, 1 x 0.6 m, line at
0.2 m/s) with robots.count = N for
N in {2, 4, 6, 8, 12, 16} and robots.radius = 0.05 m (so that 16 robots fit on the slab),
60 s each (the slowest team needs it), and reads the metrics `consensus_rate` (fitted
exponential decay rate of the worst follower's force-magnitude error |F_i|/boost - 1, from the
wrist sensors), `consensus_time` (when that error stays below 5 %) and `speed_error`.

Beside them: the rate predicted by the linearised speed loop. Once the object moves, every
follower's command is exactly the boost (eq. 16), followers plus friction leave a constant
-mu_k*M*g/N, and what still converges is the team's speed under the leader's PI law with path
correction: (M + N m) s^3 + K_p s^2 + (K_p k + K_i) s + K_i k = 0 (M the object, m a robot,
K_p = leader.gain, K_i = leader.integral_gain, k = leader.position_gain). A wrist sensor reads
the command minus the robot's own m*a, so the force error decays with the slowest oscillatory
root. A second series scales K_p and K_i with the team mass (equal to the stock gains at
N = 4), which should make the rate independent of N. Then "at scale": today's defaults on
the envelope's rectangle-on-a-line cells (`coop_manip.evaluation.envelope.cell_overrides`: the
object grows so that N robots fit, the robots shrink) for N = 2 to 1000. Prints two Markdown
tables, writes docs/images/report_convergence.png. About 3 min on 2 cores (--quick: N = 2
and 8, shorter).
"""

from __future__ import annotations

import sys

import numpy as np
from _report import IMAGES, Job, markdown_table, parse_args, pyplot, run_jobs, save_figure

COUNTS = (2, 4, 6, 8, 12, 16)
RADIUS = 0.05  # m
DURATION = 60.0  # s, stock gains
SCALED_DURATION = 30.0  # s, gains scaled with the team mass
REFERENCE_N = 4  # the scaled gains equal the stock ones here
BEYOND = 28  # an extra team past the stock loop's stability limit (Routh), full runs only
SCALE_COUNTS = (2, 4, 8, 20, 50, 100, 1000)  # the envelope's counts


# The first release: fixed gains, the law's force straight to the motors, 3 kg robots.
FIRST_RELEASE = (
    "leader.tuning=fixed",
    "control.wrist_loop=false",
    "robots.mass=3.0",
    "followers.omega_gain=0",
)


def team_mass(scenario, count: int) -> float:
    """M + N m: the object and the robots welded to it (the wrists' 10 g left out)."""
    return scenario.object.mass + count * scenario.robots.mass


def stability_limit(scenario) -> float:
    """Largest N for which the stock speed loop is stable (Routh: a2 a1 > a3 a0), as a real."""
    from coop_manip.agents.controllers import FIXED_GAINS

    gain, integral, k = (FIXED_GAINS[n] for n in ("gain", "integral_gain", "position_gain"))
    heaviest = gain * (gain * k + integral) / (integral * k)
    return (heaviest - scenario.object.mass) / scenario.robots.mass


def predicted_rates(scenario, count: int, gain: float, integral_gain: float) -> tuple[float, float]:
    """(-Re of the oscillatory pair, -real root) of the linearised speed loop, 1/s."""
    from coop_manip.agents.controllers import FIXED_GAINS

    k = FIXED_GAINS["position_gain"]
    roots = np.roots(
        [team_mass(scenario, count), gain, gain * k + integral_gain, integral_gain * k]
    )
    complex_roots = roots[np.abs(roots.imag) > 1e-9]
    real_roots = roots[np.abs(roots.imag) <= 1e-9]
    pair = float(-complex_roots.real.max()) if complex_roots.size else float("nan")
    real = float(-real_roots.real.max()) if real_roots.size else float("nan")
    return pair, real


def main(argv=None) -> int:
    args = parse_args(__doc__.splitlines()[0], argv)
    from coop_manip.config.scenario import load_scenario

    base = load_scenario("cb-ants", list(FIRST_RELEASE))
    from coop_manip.agents.controllers import FIXED_GAINS

    counts = (2, 8) if args.quick else (*COUNTS, BEYOND)
    duration, scaled_duration = (30.0, 20.0) if args.quick else (DURATION, SCALED_DURATION)
    gain, integral = FIXED_GAINS["gain"], FIXED_GAINS["integral_gain"]
    jobs, gains = [], {}
    for n in counts:
        common = (f"robots.count={n}", f"robots.radius={RADIUS:g}")
        stock = (*common, *FIRST_RELEASE)
        jobs.append(Job(("stock", n), "cb-ants", (*stock, f"sim.duration={duration:g}")))
        jobs.append(Job(("auto", n), "cb-ants", (*common, f"sim.duration={scaled_duration:g}")))
        scale = team_mass(base, n) / team_mass(base, REFERENCE_N)
        gains[n] = (gain * scale, integral * scale)
        scaled = (
            f"leader.gain={gains[n][0]:.6g}",
            f"leader.integral_gain={gains[n][1]:.6g}",
            f"sim.duration={scaled_duration:g}",
        )
        jobs.append(Job(("scaled", n), "cb-ants", (*stock, *scaled)))
    from coop_manip.evaluation.envelope import cell_overrides, robot_radius

    scale_counts = (2, 8) if args.quick else SCALE_COUNTS
    for n in scale_counts:
        jobs.append(Job(("scale", n), "cb-ants", tuple(cell_overrides(n, "rectangle", "line"))))
    runs = run_jobs(jobs, workers=args.workers, label="convergence")

    rows, series = [], {"stock": [], "scaled": [], "pair": [], "real": [], "pair_scaled": []}
    for n in counts:
        stock, scaled = runs[("stock", n)].metrics, runs[("scaled", n)].metrics
        pair, real = predicted_rates(base, n, gain, integral)
        pair_scaled, _ = predicted_rates(base, n, *gains[n])
        series["stock"].append(stock.get("consensus_rate", np.nan))
        series["scaled"].append(scaled.get("consensus_rate", np.nan))
        series["pair"].append(pair)
        series["real"].append(real)
        series["pair_scaled"].append(pair_scaled)
        rows.append(
            [
                n,
                f"{team_mass(base, n):g}",
                stock.get("consensus_rate"),
                pair,
                real,
                stock.get("consensus_time"),
                f"{100 * stock['speed_error']:+.3f} %",
                f"{100 * stock['consensus_error_final']:.2f} %",
                f"{gains[n][0]:.1f} / {gains[n][1]:.1f}",
                scaled.get("consensus_rate"),
                pair_scaled,
                scaled.get("consensus_time"),
                f"{100 * scaled['speed_error']:+.3f} %",
                runs[("auto", n)].metrics.get("consensus_rate"),
                runs[("auto", n)].metrics.get("consensus_time"),
                f"{100 * runs[('auto', n)].metrics['speed_error']:+.3f} %",
            ]
        )
    print(
        f"CB-ANTS, 2 kg slab on the floor, line at 0.2 m/s, robots.radius = {RADIUS:g} m, "
        f"robot mass {base.robots.mass:g} kg; stock leader gains K_p = {gain:g} N s/m, "
        f"K_i = {integral:g} N/m ({duration:g} s runs); scaled gains x (M + N m)/(M + "
        f"{REFERENCE_N} m) ({scaled_duration:g} s runs). Rates in 1/s, times in s; '—': the "
        "error did not fall a decade within the run (no fit).\n"
    )
    limit = stability_limit(base)
    print(
        markdown_table(
            [
                "N",
                "team mass M + N m (kg)",
                "consensus_rate",
                "predicted: oscillatory pair",
                "predicted: real root",
                "consensus_time",
                "speed error",
                "final error",
                "scaled K_p / K_i",
                "scaled: consensus_rate",
                "scaled: predicted",
                "scaled: consensus_time",
                "scaled: speed error",
                "auto: consensus_rate",
                "auto: consensus_time",
                "auto: speed error",
            ],
            rows,
        )
    )
    print(
        f"\nStock gains: the linearised speed loop is stable only for M + N m < "
        f"K_p (K_p k + K_i) / (K_i k), i.e. N < {limit:.1f} (Routh); a predicted rate <= 0 "
        "means it is not."
    )

    print(
        "\nAt scale: today's defaults on the envelope's rectangle-on-a-line cells (the object "
        "grows so that N robots fit, its mass with its area; robots of radius "
        "min(0.1, 0.6/sqrt(N)) m, their mass with their size), 20 s at 0.2 m/s.\n"
    )
    scale_rows = []
    for n in scale_counts:
        metrics = runs[("scale", n)].metrics
        overrides = dict(o.split("=", 1) for o in cell_overrides(n, "rectangle", "line"))
        scale_rows.append(
            [
                n,
                f"{float(overrides['object.mass']):.4g}",
                f"{100 * robot_radius(n):.3g}",
                metrics.get("consensus_time"),
                f"{100 * metrics['consensus_error_final']:.2f} %",
                f"{100 * metrics['speed_error']:+.3f} %",
                f"{100 * metrics['settled_rmse']:.2f}" if "settled_rmse" in metrics else None,
            ]
        )
    print(
        markdown_table(
            [
                "N",
                "object mass (kg)",
                "robot radius (cm)",
                "consensus_time (s)",
                "final error",
                "speed error",
                "settled RMSE (cm)",
            ],
            scale_rows,
        )
    )

    plt = pyplot()
    fig, (left, right) = plt.subplots(1, 2, figsize=(14, 5.8), layout="constrained")
    fine = np.linspace(2, max(counts), 400)
    predicted = np.array([predicted_rates(base, n, gain, integral)[0] for n in fine])
    left.plot(
        fine,
        np.where(predicted > 0, predicted, np.nan),
        "C0-",
        label="predicted, stock gains (oscillatory pair of the speed loop)",
    )
    if limit < max(counts):
        for ax in (left, right):
            ax.axvline(
                limit,
                color="C3",
                ls=":",
                label=f"stock loop unstable beyond N = {limit:.1f} (Routh)",
            )
    left.plot(counts, series["stock"], "C0o", ms=8, label="measured consensus_rate, stock gains")
    left.plot(counts, series["pair_scaled"], "C1-", label="predicted, gains scaled with team mass")
    left.plot(counts, series["scaled"], "C1s", ms=8, label="measured, gains scaled with team mass")
    anchor = next((r for r in series["stock"] if np.isfinite(r)), np.nan)
    left.plot(
        fine,
        anchor * fine / counts[0],
        "k--",
        lw=1,
        label=f"rate proportional to N (Wang & Schwager's trend), anchored at N = {counts[0]}",
    )
    left.set_yscale("log")
    left.set_ylim(1e-2, 30)
    unsettled = [n for n in counts if "consensus_rate" not in runs[("stock", n)].metrics]
    if unsettled:
        left.plot(
            unsettled,
            [0.013] * len(unsettled),
            "C0x",
            ms=10,
            mew=2,
            label="stock gains: no fit, the error never falls a decade",
        )
    left.set_xlabel("number of robots N")
    left.set_ylabel("consensus rate (1/s)")
    left.set_title("Exponential rate of the followers' force error")
    left.grid(True, which="both", alpha=0.3)
    handles, labels = left.get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=3, fontsize=8)
    for key, marker, label in (("stock", "o-", "stock gains"), ("scaled", "s-", "scaled gains")):
        times = [runs[(key, n)].metrics.get("consensus_time", np.nan) for n in counts]
        right.plot(counts, times, marker, ms=7, label=label)
    never = [n for n in counts if "consensus_time" not in runs[("stock", n)].metrics]
    if never:
        top = max(runs[("stock", n)].metrics.get("consensus_time", 0.0) for n in counts)
        right.plot(
            never,
            [top] * len(never),
            "C0x",
            ms=10,
            mew=2,
            label=f"stock gains: never within 5 % ({duration:g} s run)",
        )
    right.set_xlabel("number of robots N")
    right.set_ylabel("consensus time: error below 5 % for good (s)")
    right.set_title("Time to consensus")
    right.grid(True, alpha=0.3)
    right.legend(fontsize=8)
    fig.suptitle("CB-ANTS convergence vs N: 2 kg slab, 3 kg robots, line at 0.2 m/s")
    save_figure(fig, args.out or IMAGES / "report_convergence.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
