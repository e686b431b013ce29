"""Implicit (CB-ANTS, no radio) vs explicit communication: a latency x loss grid.

    python tools/report_comm.py [--quick] [--workers 2] [--out docs/images/report_comm.png]

The `comm` built-in scenario (4 robots, 2 kg slab, leader on a 1 m circle at 0.2 m/s; here
sim.duration = 20 s) is run with every follower applying the leader's broadcast force command
(followers.law = comm) for comm.latency in {0, 0.05, 0.1, 0.2, 0.3, 0.5} s and comm.loss in
{0, 0.1, 0.3}; lossy points are repeated with seeds 0, 1, 2 (the loss draws are seeded) and
averaged. The same circle with followers.law = cb-ants (eq. 16, each follower's own contact
velocity, no radio) is run once: it does not depend on the radio. Prints a Markdown table
and writes tracking RMSE and internal force vs latency to docs/images/report_comm.png.
About 1 min on 2 cores (--quick: 5 short runs, about 10 s).
"""

from __future__ import annotations

import sys

import numpy as np
from _report import IMAGES, Job, markdown_table, parse_args, pyplot, run_jobs, save_figure

LATENCIES = (0.0, 0.05, 0.1, 0.2, 0.3, 0.5)  # s
LOSSES = (0.0, 0.1, 0.3)
SEEDS = (0, 1, 2)  # for the lossy points (a lossless radio is deterministic)
METRICS = ("tracking_rmse", "internal_force_mean", "max_wrist_force")


def jobs(latencies, losses, seeds, duration: float) -> list[Job]:
    common = (f"sim.duration={duration:g}",)
    out = [Job(("cb-ants", None, None, 0), "comm", (*common, "followers.law=cb-ants"))]
    for loss in losses:
        for latency in latencies:
            for seed in seeds if loss > 0 else seeds[:1]:
                overrides = (*common, f"comm.latency={latency:g}", f"comm.loss={loss:g}")
                out.append(Job(("comm", latency, loss, seed), "comm", (*overrides, f"seed={seed}")))
    return out


def delay_limit() -> float:
    """The broadcast delay at which the explicit baseline's tracking loop goes unstable.

    Linearised along the path, with e the position error of the team (object M plus N robots
    of mass m, M_tot = M + N m): the leader commands C(s) e with
    C(s) = K_p (s + k) + K_i (1 + k/s) (its PI law on v_d - v, v_d = v_ref + k e), and the
    N-1 followers apply the same command tau later, so the characteristic equation is
    M_tot s^2 + C(s) (1 + (N-1) e^{-s tau}) = 0. A root reaches s = j w where
    |M_tot w^2 / C(j w) - 1| = N-1; the smallest such tau is returned."""
    from coop_manip.agents.resolve import resolve
    from coop_manip.config.automatic import robot_mass
    from coop_manip.config.scenario import load_scenario
    from coop_manip.world.scene import build_scene

    scenario = load_scenario("comm")
    count = scenario.robots.count
    # With the wrist loops every robot carries its own base: the loop drives the object alone.
    team_mass = scenario.object.mass + (
        0.0 if scenario.control.wrist_loop else count * robot_mass(scenario.robots)
    )
    lead = resolve(scenario, build_scene(scenario)).leader
    kp, ki, k = lead.gain, lead.integral_gain, lead.position_gain
    w = np.linspace(1e-3, 100.0, 200_001)
    s = 1j * w
    c = kp * (s + k) + ki * (1 + k / s)
    g = team_mass * w**2 / c - 1.0
    crossings = np.flatnonzero(np.diff(np.sign(np.abs(g) - (count - 1))))
    taus = [(-np.angle(g[i] / (count - 1))) % (2 * np.pi) / w[i] for i in crossings]
    return float(min(taus)) if taus else float("inf")


def cells(values) -> list[str]:
    """RMSE to 0.1 mm, forces to 1 mN."""
    return [f"{v:.{d}f}" for v, d in zip(values, (4, 3, 3), strict=True)]


def main(argv=None) -> int:
    args = parse_args(__doc__.splitlines()[0], argv)
    if args.quick:
        latencies, losses, seeds, duration = (0.0, 0.2), (0.0, 0.3), (0,), 10.0
    else:
        latencies, losses, seeds, duration = LATENCIES, LOSSES, SEEDS, 20.0
    results = run_jobs(jobs(latencies, losses, seeds, duration), workers=args.workers, label="comm")

    def summary(latency, loss) -> dict[str, tuple[float, float, float, int]]:
        """metric -> (mean, min, max, runs) over the seeds of one grid point."""
        runs = [r.metrics for k, r in results.items() if k[:3] == ("comm", latency, loss)]
        return {
            m: (
                float(np.mean([r[m] for r in runs])),
                float(np.min([r[m] for r in runs])),
                float(np.max([r[m] for r in runs])),
                len(runs),
            )
            for m in METRICS
        }

    implicit = results[("cb-ants", None, None, 0)].metrics
    grid = {(lat, loss): summary(lat, loss) for loss in losses for lat in latencies}
    rows = [
        ["cb-ants (implicit)", "—", "—", 1, *cells(implicit[m] for m in METRICS)],
    ]
    for (latency, loss), s in grid.items():
        rows.append(
            [
                "comm (explicit)",
                f"{latency:g}",
                f"{loss:g}",
                s[METRICS[0]][3],
                *cells(s[m][0] for m in METRICS),
            ]
        )
    print(
        f"Leader on a 1 m circle at 0.2 m/s, N = 4, {duration:g} s; lossy comm points are the "
        "mean over seeds.\n"
    )
    print(
        markdown_table(
            [
                "followers",
                "latency (s)",
                "loss",
                "seeds",
                "tracking RMSE (m)",
                "internal force mean (N)",
                "max wrist force (N)",
            ],
            rows,
        )
    )
    limit = delay_limit()
    print(
        f"\nLinearised stability limit of the comm team's tracking loop (delay_limit): "
        f"{limit:.3f} s.\n"
    )
    labels = ("tracking RMSE", "internal force", "max wrist force")
    for metric, what in zip(METRICS, labels, strict=True):
        for loss in losses:
            below = [
                f"{lat:g}" for lat in latencies if grid[(lat, loss)][metric][0] < implicit[metric]
            ]
            above = [
                f"{lat:g}" for lat in latencies if grid[(lat, loss)][metric][0] >= implicit[metric]
            ]
            print(
                f"- {what}, loss {loss:g}: comm lower than cb-ants at latency "
                f"{', '.join(below) + ' s' if below else 'none'}; "
                f"as high or higher at {', '.join(above) + ' s' if above else 'none'}"
            )

    plt = pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(16, 4.6), layout="constrained")
    panels = (
        ("tracking_rmse", "tracking RMSE of the object's centre (m)", "Path tracking"),
        ("internal_force_mean", "mean internal force (N)", "Internal (squeeze) force"),
        ("max_wrist_force", "largest wrist force of any robot (N)", "Peak wrist force"),
    )
    for ax, (metric, ylabel, title) in zip(axes, panels, strict=True):
        for loss, marker in zip(losses, "osd^", strict=False):
            s = [grid[(lat, loss)][metric] for lat in latencies]
            mean = np.array([v[0] for v in s])
            low, high = mean - [v[1] for v in s], [v[2] for v in s] - mean
            ax.errorbar(
                latencies,
                mean,
                yerr=[low, high],
                marker=marker,
                capsize=3,
                label=f"comm, loss {loss:g}" + (" (bars: min-max over seeds)" if loss > 0 else ""),
            )
        ax.axhline(implicit[metric], color="k", linestyle="--", label="cb-ants (no radio, eq. 16)")
        ax.axvline(limit, color="0.5", linestyle=":", label=f"linear stability limit {limit:.2f} s")
        ax.set_yscale("log")
        ax.set_xlabel("broadcast latency (s)")
        ax.set_ylabel(ylabel)
        ax.set_title(title)
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle(
        "Explicit communication (followers apply the leader's broadcast force, 50 Hz) vs "
        f"implicit CB-ANTS: N = 4, 1 m circle at 0.2 m/s, {duration:g} s"
    )
    save_figure(fig, args.out or IMAGES / "report_comm.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
