"""Measure the README's "Measured against the paper" table (Markdown on stdout).

    python tools/paper_table.py > /tmp/table.md

Runs the calibrations and the default scenarios and prints each figure beside its prediction:
the floor's kinetic friction and normal force, the platform's viscous resistance, CB-ANTS
consensus and speed, P-ANTS amplification and eq. 10 without integral action. The same
measurements are asserted in tests/test_physics.py.
"""

from __future__ import annotations

import math
import tempfile
from pathlib import Path

import mujoco
import numpy as np

from coop_manip import analysis
from coop_manip.log import read_log
from coop_manip.scenario import load_scenario
from coop_manip.scene import build_scene
from coop_manip.simulation import simulate


def servo(scenario, velocity, seconds: float = 4.0) -> tuple[float, float]:
    """Mean external force that drives the object at `velocity`, and mean normal force."""
    scene = build_scene(scenario)
    model, data = scene.model, mujoco.MjData(scene.model)
    scene.reset(data)
    body, qvel = model.body("object").id, scene.indices.object_qvel
    integral, forces, normals, wrench = np.zeros(2), [], [], np.zeros(6)
    steps = int(seconds / model.opt.timestep)
    for k in range(steps):
        error = velocity - data.qvel[qvel[:2]]
        integral += error * model.opt.timestep
        data.xfrc_applied[body, :2] = 400.0 * error + 4000.0 * integral
        mujoco.mj_step(model, data)
        if k > steps // 2:
            forces.append(data.xfrc_applied[body, :2].copy())
            total = 0.0
            for c in range(data.ncon):
                mujoco.mj_contactForce(model, data, c, wrench)
                total += wrench[0]
            normals.append(total)
    return float(np.linalg.norm(np.mean(forces, axis=0))), float(np.mean(normals))


def row(what: str, predicted: str, measured: str, error: float) -> str:
    return f"| {what} | {predicted} | {measured} | {100 * error:+.2f} % |"


def main() -> None:
    rows = []
    cb = load_scenario("cb-ants")
    friction = cb.object.mu_k * cb.object.mass * cb.sim.gravity
    worst, normal = 0.0, 0.0
    for heading in (0, 90, 225):
        for speed in (0.05, 0.5):
            u = np.array([math.cos(math.radians(heading)), math.sin(math.radians(heading))])
            measured, normal = servo(cb, speed * u)
            worst = max(worst, abs(measured / friction - 1), key=abs)
    rows.append(
        row("floor friction, 3 directions, 0.05 and 0.5 m/s (worst)",
            f"mu_k*M*g = {friction:.3f} N", f"{friction * (1 + worst):.3f} N", worst)
    )  # fmt: skip
    weight = cb.object.mass * cb.sim.gravity
    rows.append(row("floor normal force", f"M*g = {weight:.2f} N", f"{normal:.2f} N",
                    normal / weight - 1))  # fmt: skip
    pa = load_scenario("p-ants")
    for speed in (0.1, 0.3):
        measured, _ = servo(pa, np.array([speed, 0.0]), seconds=6.0)
        expected = pa.object.mu_v * speed
        rows.append(row(f"platform resistance at {speed} m/s", f"mu_v*v = {expected:.3f} N",
                        f"{measured:.3f} N", measured / expected - 1))  # fmt: skip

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
                        "sim.duration=12"]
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
    print("| what | predicted | measured | error |")
    print("|---|---|---|---|")
    print("\n".join(rows))


if __name__ == "__main__":
    main()
