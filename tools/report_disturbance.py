"""The rotation disturbance of CB-ANTS with local measurements (the seed paper's Fig. 1).

    python tools/report_disturbance.py [--quick] [--workers 2] [--out ...report_disturbance.png]

With local measurements (eq. 16) follower i pushes mu_k*M*g/N along its own contact-point
velocity v_i = v + omega x r_i instead of along the centre-of-mass velocity v (eq. 9). In the
object's update (eq. 17) this adds the disturbance

    D = sum_{i=2..N} mu_k*g*dt / (N |v + omega x r_i|) * (omega x r_i),

which eq. 19 bounds, while |omega| < |v| / (N |r_max|) (eq. 18), by mu_k*g*dt/N times the
factor (2N-1)/(N^2-N) (the paper's text and Fig. 1); the paper's MATLAB script plots
2N/(N^2-N) instead. Here d = |D| / (mu_k*g*dt/N) = |sum_i (omega x r_i) / |v_i||, which is
dimensionless and independent of mu_k, g, dt and M, is compared with both factors:

1. Kinematics, N = 2..50: N contacts equally spaced on a circle (sum r_i = 0, Assumption 3),
   robot 1 the leader, v along x, |omega| at half the bound of eq. 18 and at the bound; the
   worst case over the layout's orientation (720 phases) and both senses of rotation. The same
   with contacts at random angles (Assumption 3 broken), 2000 layouts per N.
2. MuJoCo, N = 4: CB-ANTS runs where the object turns because the leader applies no torque
   (leader.yaw_gain = leader.omega_gain = 0), with the local law (cb-ants, eq. 16) and with the
   centre-of-mass oracle (cb-ants-com, eq. 9); d is evaluated on every logged tick from the
   logged state (the followers' measured contact velocities, r_i about the centre of mass),
   and the followers' resultant force is split along and across the motion of the centre of
   mass. A last pair keeps the leader's default yaw hold.

Prints two Markdown tables, writes docs/images/report_disturbance.png. About 20 s on 2 cores
(--quick: fewer N, layouts and runs).
"""

from __future__ import annotations

import sys

import numpy as np
from _report import IMAGES, Job, markdown_table, parse_args, pyplot, run_jobs, save_figure

TABLE_N = (2, 3, 4, 5, 6, 8, 10, 16, 20, 30, 50)
PHASES = 720
RANDOM_LAYOUTS = 2000
AT_BOUND = 0.999  # |omega| as a fraction of eq. 18's bound ("at the bound": its supremum)
MIN_SPEED = 0.05  # m/s: ticks slower than this are left out (eq. 18 fails near rest anyway)
SETTLE = 1.0  # s: and the first second (break-away)
FREE = ("leader.yaw_gain=0", "leader.omega_gain=0")  # the leader applies no torque
DISC = ("object.shape=disc", "robots.placement=uniform")

# name -> overrides of the cb-ants scenario (N = 4, 2 kg, mu_k = 0.59, 0.2 m/s)
CASES: dict[str, tuple[str, ...]] = {
    "disc, CoM offset (0.1, 0) m, line": (*FREE, *DISC, "object.com_offset=[0.1, 0.0]"),
    "disc, CoM offset (0, 0.1) m, line": (*FREE, *DISC, "object.com_offset=[0.0, 0.1]"),
    "slab, circle path": (*FREE, "leader.trajectory=circle"),
    "slab, circle path, yaw held": ("leader.trajectory=circle",),
}
LAWS = ("cb-ants", "cb-ants-com")


def factor_text(n):
    """The paper's eq. 19 / Fig. 1 factor."""
    n = np.asarray(n, dtype=float)
    return (2 * n - 1) / (n * n - n)


def factor_script(n):
    """The factor the paper's MATLAB script plots."""
    n = np.asarray(n, dtype=float)
    return 2 * n / (n * n - n)


def disturbance(angles: np.ndarray, omega: np.ndarray, radius: np.ndarray | float = 1.0):
    """d = |sum_{i>=2} (omega x r_i) / |v + omega x r_i|| for |v| = 1 along x.

    `angles` (..., N) place the contacts at `radius` (robot 1, the leader, first); `omega`
    broadcasts against the leading axes. Returns d (...) and the part of the followers'
    resultant (eq. 16 minus eq. 9, in boosts) across the motion, which is d's y component."""
    rx, ry = radius * np.cos(angles), radius * np.sin(angles)
    wx, wy = -omega[..., None] * ry, omega[..., None] * rx  # omega x r_i
    speed = np.hypot(1.0 + wx, wy)  # |v_i|
    dx = np.sum((wx / speed)[..., 1:], axis=-1)
    dy = np.sum((wy / speed)[..., 1:], axis=-1)
    return np.hypot(dx, dy), dy


def kinematic_table(counts, phases: int, layouts: int, seed: int = 0) -> dict[int, dict]:
    """Worst-case d per N for equally spaced and for random contacts (unit circle, |v| = 1)."""
    rng = np.random.default_rng(seed)
    out = {}
    phase = np.linspace(0.0, 2 * np.pi, phases, endpoint=False)
    for n in counts:
        bound = 1.0 / n  # eq. 18: |v| / (N |r_max|) with |v| = |r_max| = 1
        uniform = phase[:, None] + 2 * np.pi * np.arange(n) / n
        row = {}
        for label, scale in (("half", 0.5), ("bound", AT_BOUND)):
            worst = 0.0
            for sign in (1.0, -1.0):
                d, _ = disturbance(uniform, np.full(phases, sign * scale * bound))
                worst = max(worst, float(d.max()))
            row[label] = worst
        random_angles = rng.uniform(0.0, 2 * np.pi, (layouts, n))
        senses = rng.choice([-1.0, 1.0], layouts)
        d, _ = disturbance(random_angles, senses * AT_BOUND * bound)
        row["random_p95"] = float(np.percentile(d, 95))
        row["random_above"] = float(np.mean(d > factor_text(n)))
        out[n] = row
    return out


def run_figures(log, scene, scenario) -> dict:
    """Per-tick rotation figures of one run (runs in the worker, while the log exists)."""
    robots, obj = log.robots, log.object
    ticks = min(len(robots["t"]), len(obj["t"]))
    t = obj["t"][:ticks]
    yaw, omega = obj["yaw"][:ticks], obj["omega"][:ticks]
    c, s = np.cos(yaw), np.sin(yaw)
    offset = np.asarray(scenario.object.com_offset, dtype=float)
    local = scene.contact_points - offset  # r_i about the centre of mass, object frame
    rx = c[:, None] * local[None, :, 0] - s[:, None] * local[None, :, 1]  # (T, N) world
    ry = s[:, None] * local[None, :, 0] + c[:, None] * local[None, :, 1]
    ox, oy = c * offset[0] - s * offset[1], s * offset[0] + c * offset[1]
    # velocity of the centre of mass (the log holds the velocity of the outline's centroid)
    vx = obj["velocity"][:ticks, 0] - omega * oy
    vy = obj["velocity"][:ticks, 1] + omega * ox
    speed = np.hypot(vx, vy)
    followers = robots["role"][:ticks] == "follower"  # (T, N)
    r_max = float(np.max(np.hypot(local[1:, 0], local[1:, 1])))
    count = scene.robot_count
    keep = (t >= SETTLE) & (speed >= MIN_SPEED)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.abs(omega) * count * r_max / speed  # eq. 18 holds while < 1
        contact_speed = np.linalg.norm(robots["contact_velocity"][:ticks], axis=2)
        wx, wy = -omega[:, None] * ry, omega[:, None] * rx
        d = np.hypot(
            np.sum(np.where(followers, wx / contact_speed, 0.0), axis=1),
            np.sum(np.where(followers, wy / contact_speed, 0.0), axis=1),
        )
        ux, uy = vx / speed, vy / speed
    out = {
        "count": count,
        "omega_mean": float(np.mean(np.abs(omega[keep]))),
        "eq18": float(np.mean(ratio[keep] < 1.0)),
        "ratio": ratio[keep][::5].tolist(),  # every 5th tick, for the scatter plot
        "d": d[keep][::5].tolist(),
        "d_max_eq18": float(within.max()) if (within := d[keep & (ratio < 1.0)]).size else np.nan,
        "d_max": float(np.max(d[keep])),
        "above": int(np.sum(keep & (ratio < 1.0) & (d >= factor_text(count)))),
        "speed": float(np.mean(speed[keep])),
    }
    for source in ("force_command", "force_measured"):
        total = np.sum(np.where(followers[..., None], robots[source][:ticks], 0.0), axis=1)
        across = np.abs(total[:, 0] * -uy + total[:, 1] * ux)[keep]
        along = (total[:, 0] * ux + total[:, 1] * uy)[keep]
        out[f"{source}_across_mean"] = float(np.mean(across))
        out[f"{source}_across_max"] = float(np.max(across))
        out[f"{source}_along_mean"] = float(np.mean(along))
    return out


def main(argv=None) -> int:
    args = parse_args(__doc__.splitlines()[0], argv)
    quick = args.quick
    counts = (2, 3, 4, 6, 10, 20) if quick else TABLE_N
    curve_n = np.arange(2, 51)
    phases, layouts = (180, 300) if quick else (PHASES, RANDOM_LAYOUTS)
    cases = dict(list(CASES.items())[:2]) if quick else CASES
    duration = 10.0 if quick else 20.0

    from coop_manip.config import theory
    from coop_manip.config.scenario import load_scenario

    base = load_scenario("cb-ants")
    boost = theory.boost(base.object.mu_k, base.object.mass, base.sim.gravity, base.robots.count)
    jobs = [
        Job(
            (case, law),
            "cb-ants",
            (*o, f"followers.law={law}", f"sim.duration={duration:g}"),
            run_figures,
        )
        for case, o in cases.items()
        for law in LAWS
    ]
    runs = run_jobs(jobs, workers=args.workers, label="disturbance")

    table = kinematic_table(counts, phases, layouts)
    print(
        "Kinematics (eq. 16 vs eq. 9): d = |eq. 17 disturbance| / (mu_k*g*dt/N), contacts on a "
        "circle, |omega| at 1/2 of eq. 18's bound and at the bound (worst case over the layout's "
        "orientation and the sense of rotation); random layouts break Assumption 3.\n"
    )
    print(
        markdown_table(
            [
                "N",
                "(2N-1)/(N^2-N) (text)",
                "2N/(N^2-N) (script)",
                "worst d, 1/2 bound",
                "worst d, at bound",
                "N x worst d",
                "text bound holds",
                "random layouts: 95th pct d",
                "random: share above text bound",
            ],
            [
                [
                    n,
                    float(factor_text(n)),
                    float(factor_script(n)),
                    row["half"],
                    row["bound"],
                    n * row["bound"],
                    bool(row["bound"] < factor_text(n)),
                    row["random_p95"],
                    f"{100 * row['random_above']:.0f} %",
                ]
                for n, row in table.items()
            ],
        )
    )
    print(
        f"\nMuJoCo, N = 4, {duration:g} s at 0.2 m/s; ticks with |v| >= {MIN_SPEED} m/s after "
        f"{SETTLE:g} s. Followers' resultant across the motion of the centre of mass: command "
        f"(the law's output) and wrist sensors (adds the robots' own inertia); boost "
        f"mu_k*M*g/N = {boost:.3f} N. Text bound for N = 4: {float(factor_text(4)):.3f}.\n"
    )
    rows = []
    for (case, law), result in runs.items():
        e = result.extra
        local = law == "cb-ants"
        rows.append(
            [
                case,
                law,
                f"{e['omega_mean']:.3f}",
                f"{100 * e['eq18']:.0f} %",
                e["d_max_eq18"] if local else "—",
                e["above"] if local else "—",
                e["d_max"] if local else "—",
                f"{e['force_command_across_mean']:.3f}",
                f"{e['force_command_across_max']:.3f}",
                f"{e['force_command_across_mean'] / boost:.3f}",
                f"{e['force_measured_across_mean']:.3f}",
                f"{e['speed']:.3f}",
            ]
        )
    print(
        markdown_table(
            [
                "run",
                "followers",
                "mean abs omega (rad/s)",
                "ticks within eq. 18",
                "max d within eq. 18",
                "ticks above bound",
                "max d, all ticks",
                "across, command: mean (N)",
                "max (N)",
                "mean / boost",
                "across, wrist: mean (N)",
                "mean speed (m/s)",
            ],
            rows,
        )
    )

    plt = pyplot()
    fig, (left, right) = plt.subplots(1, 2, figsize=(14, 5.2), layout="constrained")
    left.plot(curve_n, factor_text(curve_n), "k-", lw=2, label="(2N-1)/(N^2-N)  (paper's text)")
    left.plot(curve_n, factor_script(curve_n), "k--", lw=1.5, label="2N/(N^2-N)  (MATLAB script)")
    curve = kinematic_table(curve_n, phases // 2, max(layouts // 4, 100), seed=1)
    left.plot(
        curve_n,
        [curve[n]["bound"] for n in curve_n],
        "C0-o",
        ms=3,
        label="kinematic worst case, equally spaced, |omega| at eq. 18 bound",
    )
    left.plot(
        curve_n,
        [curve[n]["half"] for n in curve_n],
        "C0:",
        lw=1.5,
        label="same, |omega| at half the bound",
    )
    left.plot(
        curve_n,
        [curve[n]["random_p95"] for n in curve_n],
        "C3-",
        lw=1,
        label="random contacts (Assumption 3 broken), 95th percentile, at bound",
    )
    color = {case: f"C{j + 1}" for j, case in enumerate(cases)}
    markers = iter("^vsD")
    for j, case in enumerate(cases):
        value = runs[(case, "cb-ants")].extra["d_max_eq18"]
        if np.isfinite(value) and value > 0:
            left.plot(
                [3.8 + 0.2 * j],
                [value],
                next(markers),
                ms=8,
                color=color[case],
                mec="k",
                label=f"MuJoCo cb-ants, max within eq. 18: {case}",
            )
    left.set_yscale("log")
    left.set_ylim(1e-2, 40)
    left.set_xlabel("number of robots N")
    left.set_ylabel("disturbance d = |D| / (mu_k g dt / N)  (dimensionless)")
    left.set_title("Fig. 1: disturbance factor vs N")
    left.grid(True, which="both", alpha=0.3)
    left.legend(fontsize=7.5)

    s = np.concatenate([np.linspace(1e-3, 1.0, 200), np.linspace(1.0, 3.6, 100)])
    phase = np.linspace(0.0, 2 * np.pi, 360, endpoint=False)
    uniform = phase[:, None] + 2 * np.pi * np.arange(4) / 4
    worst = [
        max(float(disturbance(uniform, np.full(360, sign * x / 4))[0].max()) for sign in (1, -1))
        for x in s
    ]
    right.plot(s, worst, "C0-", label="kinematic worst case, 4 equally spaced contacts")
    right.axhline(float(factor_text(4)), color="k", lw=2, label="(2N-1)/(N^2-N) = 7/12")
    right.axhline(float(factor_script(4)), color="k", ls="--", label="2N/(N^2-N) = 2/3")
    right.axvline(1.0, color="0.5", ls=":", label="eq. 18 bound")
    for case in cases:
        extra = runs[(case, "cb-ants")].extra
        ratio, d = np.array(extra["ratio"]), np.array(extra["d"])
        ok = (ratio > 0) & np.isfinite(d)
        right.plot(
            ratio[ok],
            d[ok],
            ".",
            ms=2.5,
            color=color[case],
            alpha=0.6,
            label=f"MuJoCo cb-ants ticks: {case}",
        )
    right.set_xscale("log")
    right.set_yscale("log")
    right.set_xlim(1e-3, 200)
    right.set_ylim(1e-4, 10)
    right.set_xlabel("|omega| N |r_max| / |v|  (1 = eq. 18 bound)")
    right.set_ylabel("disturbance d (dimensionless)")
    right.set_title("N = 4: disturbance vs rotation, kinematics and MuJoCo runs")
    right.grid(True, which="both", alpha=0.3)
    right.legend(fontsize=7.5, markerscale=3, loc="lower right")
    fig.suptitle("CB-ANTS with local measurements (eq. 16): disturbance of eq. 17 vs the bound")
    save_figure(fig, args.out or IMAGES / "report_disturbance.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
