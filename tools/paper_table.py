"""Measure docs/results.md's "Measured against the paper" table (Markdown on stdout).

    python tools/paper_table.py > /tmp/table.md
    python tools/paper_table.py --write docs/results.md    # the page's table, in place
    python tools/paper_table.py --set sim.timestep=0.005   # the same rows at another setting

docs/results.md's table is this tool's output, between its `paper-table` markers, never edited
by hand (tests/test_docs.py checks that it is what the tool prints).

Runs the calibrations and the default scenarios and prints each figure beside its prediction:
the floor's kinetic friction and normal force, the platform's viscous resistance, CB-ANTS
consensus and speed, P-ANTS amplification and eq. 10 without integral action. The same
measurements are asserted in tests/test_physics.py.
"""

from __future__ import annotations

import argparse
import math
import tempfile
from pathlib import Path

import numpy as np

from coop_manip.config import theory
from coop_manip.config.scenario import load_scenario
from coop_manip.evaluation import analysis
from coop_manip.geometry import shapes
from coop_manip.record.log import read_log
from coop_manip.runner.simulation import simulate
from coop_manip.world.calibration import drive_object, spin_object
from coop_manip.world.scene import build_scene


def row(what: str, predicted: str, measured: str, error: float) -> str:
    return f"| {what} | {predicted} | {measured} | {100 * error:+.2f} % |"


BEGIN = (
    "<!-- paper-table: written by .venv/bin/python tools/paper_table.py --write docs/results.md -->"
)
END = "<!-- paper-table end -->"


def write_into(path: Path, table: str) -> None:
    """Replace the table between the BEGIN and END markers of `path` by `table`."""
    text = path.read_text()
    start, end = text.index(BEGIN) + len(BEGIN), text.index(END)
    path.write_text(text[:start] + "\n" + table + "\n" + text[end:])


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--write", type=Path, metavar="FILE", help="write the table into FILE")
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a scenario key for every row's scenario (repeatable), e.g. sim.timestep=0.005",
    )
    args = parser.parse_args(argv)
    if args.write and args.set:
        parser.error("--write renews docs/results.md's table, which is at the defaults: no --set")
    table = measured_table(args.set)
    if args.write:
        write_into(args.write, table)
    else:
        print(table)


def measured_table(overrides: list[str] | None = None) -> str:
    """The table, Markdown (its header and rows), each scenario with `overrides` applied."""
    given = list(overrides or [])
    rows = []
    cb = load_scenario("cb-ants", given)
    cb_scene = build_scene(cb)
    friction = theory.friction(cb.object.mu_k, cb.object.mass, cb.sim.gravity)
    worst, normal = 0.0, 0.0
    for heading in (0, 90, 225):
        for speed in (0.05, 0.5):
            u = np.array([math.cos(math.radians(heading)), math.sin(math.radians(heading))])
            measured, normal = drive_object(cb, speed * u, scene=cb_scene)
            worst = max(worst, abs(measured / friction - 1), key=abs)
    rows.append(
        row("floor friction, 3 directions, 0.05 and 0.5 m/s (worst)",
            f"mu_k*M*g = {friction:.3f} N", f"{friction * (1 + worst):.3f} N", worst)
    )  # fmt: skip
    weight = cb.object.mass * cb.sim.gravity
    rows.append(row("floor normal force", f"M*g = {weight:.2f} N", f"{normal:.2f} N",
                    normal / weight - 1))  # fmt: skip
    pa = load_scenario("p-ants", given)
    pa_scene = build_scene(pa)
    for speed in (0.1, 0.3):
        measured, _ = drive_object(pa, np.array([speed, 0.0]), seconds=6.0, scene=pa_scene)
        expected = pa.object.mu_v * speed
        rows.append(row(f"platform resistance at {speed} m/s", f"mu_v*v = {expected:.3f} N",
                        f"{measured:.3f} N", measured / expected - 1))  # fmt: skip

    rate = 0.3
    expected = pa.object.mu_v / pa_scene.mass * pa_scene.inertia * rate
    measured, _ = spin_object(pa, rate, seconds=6.0, scene=pa_scene)
    rows.append(row(f"platform yaw resistance at {rate} rad/s (Proposition 1)",
                    f"(mu_v/M)*J*omega = {expected:.4f} N m", f"{measured:.4f} N m",
                    measured / expected - 1))  # fmt: skip
    mean_distance = shapes.rectangle_mean_distance(*cb.object.size)  # the default slab
    for rate in (0.05, 0.5):
        expected = friction * mean_distance
        measured, _ = spin_object(cb, rate, seconds=6.0, scene=cb_scene)
        rows.append(row(f"floor spin friction at {rate} rad/s (uniform contact)",
                        f"mu_k*M*g*mean\\|r\\| = {expected:.4f} N m", f"{measured:.4f} N m",
                        measured / expected - 1))  # fmt: skip

    with tempfile.TemporaryDirectory() as tmp:
        figures = simulate(cb, out=Path(tmp) / "cb.mcap").metrics
        rows += [
            row("CB-ANTS, each follower's force (worst)",
                f"mu_k*M*g/N = {figures['boost_predicted']:.4f} N",
                f"{figures['boost_predicted'] * (1 + figures['follower_force_error']):.4f} N",
                figures["follower_force_error"]),
            row("CB-ANTS, followers' sum", f"phi = {figures['phi_predicted']:.4f} N",
                f"{figures['follower_sum']:.4f} N", figures["phi_error"]),
            row("CB-ANTS, speed", f"{figures['speed_predicted']} m/s",
                f"{figures['speed']:.4f} m/s", figures["speed_error"]),
            f"| CB-ANTS, angle of follower force to motion | 0 deg | "
            f"{figures['alignment_error_deg']:.4f} deg | |",
        ]  # fmt: skip
        figures = simulate(pa, out=Path(tmp) / "pa.mcap").metrics
        rows.append(
            row("P-ANTS, amplification (N=4, K=4, mu_v=20)",
                f"mu_v/(mu_v-(N-1)K) = {figures['amplification_predicted']:.3f}",
                f"{figures['amplification']:.3f}", figures["amplification_error"])
        )  # fmt: skip
        paper = load_scenario(
            "cb-ants", ["leader.law=paper", "leader.gain=60", "leader.position_gain=0",
                        "sim.duration=12", *given]
        )  # fmt: skip
        path = Path(tmp) / "paper.mcap"
        simulate(paper, out=path)
        log = read_log(path)
        t = log.object["t"]
        speed = np.linalg.norm(log.object["velocity"][t >= t[-1] / 2], axis=1).mean()
        expected = paper.leader.speed - analysis.predictions(log.scenario)["boost"] / 60.0
        rows.append(row("eq. 10 alone (K_p = 60), steady speed",
                        f"\\|v_d\\| - mu_k*M*g/(N*K_p) = {expected:.4f} m/s",
                        f"{speed:.4f} m/s", speed / expected - 1))  # fmt: skip
    return "\n".join(["| what | predicted | measured | error |", "|---|---|---|---|", *rows])


if __name__ == "__main__":
    main()
