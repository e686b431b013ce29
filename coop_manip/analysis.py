"""Analysis: the measured figures of a run beside the paper's predictions.

    log = read_log("runs/cb-ants.mcap")
    figures = metrics(log)          # flat dict of floats
    print(format_report(figures))

Everything is computed from the log alone (its `scenario` metadata and its state channels), so
a log read back later gives the same figures as the run that wrote it. Steady-state figures
average over the second half of the run (`STEADY_FRACTION`).

Predictions (Assumption 1 constants M, mu_k, mu_v, g, N):
- CB-ANTS: every follower's force -> mu_k*M*g/N along the motion (eq. 9/16), their sum ->
  phi = (N-1)*mu_k*M*g/N (Theorem 1, eq. 14), the object's speed -> the desired speed.
- P-ANTS: followers push K*v each; at steady speed v the resistance is mu_v*v, so the team
  applies mu_v/(mu_v - (N-1)*K) times the leader's force (the amplification).
"""

from __future__ import annotations

import math

import numpy as np

from coop_manip.log import Log

STEADY_FRACTION = 0.5  # the steady-state window is the last half of the run


def predictions(scenario: dict[str, str]) -> dict[str, float]:
    """The paper's predictions for a scenario given as the log's dotted-key metadata."""
    mass = float(scenario["object.mass"])
    mu_k = float(scenario["object.mu_k"])
    mu_v = float(scenario["object.mu_v"])
    gravity = float(scenario["sim.gravity"])
    count = int(scenario["robots.count"])
    gain = float(scenario["followers.gain"])
    boost = mu_k * mass * gravity / count
    predicted = {
        "boost": boost,
        "phi": (count - 1) * boost,
        "friction": mu_k * mass * gravity,
        "speed": float(scenario["leader.speed"]),
        "timestep_bound": count * float(scenario["leader.speed"]) / (mu_k * gravity)
        if mu_k > 0
        else math.inf,
    }
    denominator = mu_v - (count - 1) * gain
    predicted["amplification"] = mu_v / denominator if denominator > 0 else math.inf
    return predicted


def metrics(log: Log) -> dict[str, float]:
    """Measured steady-state figures and their relative errors against `predictions`.

    A cut log may hold one tick more of one channel than of another: the channels are
    paired over the ticks they share. An empty log gives {"samples": 0}.
    """
    scenario = log.scenario
    predicted = predictions(scenario)
    ticks = min(len(log.robots["t"]), len(log.object["t"]))
    if ticks == 0:
        return {"samples": 0.0}
    t = log.robots["t"][:ticks]
    window = t >= t[-1] * (1.0 - STEADY_FRACTION)
    forces = log.robots["force_measured"][:ticks][window]  # (T, N, 2)
    motion = log.object["velocity"][:ticks][window]  # (T, 2)
    speed = float(np.mean(np.linalg.norm(motion, axis=1)))
    followers = forces[:, 1:, :]
    leader = forces[:, 0, :]
    follower_magnitude = np.linalg.norm(followers, axis=2).mean(axis=0)  # per follower
    follower_sum = float(np.linalg.norm(followers.sum(axis=1), axis=1).mean())
    total = float(np.linalg.norm(forces.sum(axis=1), axis=1).mean())
    leader_magnitude = float(np.linalg.norm(leader, axis=1).mean())
    result: dict[str, float] = {
        "samples": float(ticks),
        "duration": float(t[-1]),
        "speed": speed,
        "speed_predicted": predicted["speed"],
        "speed_error": speed / predicted["speed"] - 1.0,
        "leader_force": leader_magnitude,
        "total_force": total,
        "follower_sum": follower_sum,
    }
    if followers.shape[1] > 0:
        result.update(
            follower_force_mean=float(follower_magnitude.mean()),
            follower_force_min=float(follower_magnitude.min()),
            follower_force_max=float(follower_magnitude.max()),
            alignment_error_deg=float(np.max(_mean_angle_deg(followers, motion))),
        )
    law = scenario.get("followers.law", "")
    if law.startswith("cb-ants") and followers.shape[1] > 0:
        boost, phi = predicted["boost"], predicted["phi"]
        result.update(
            boost_predicted=boost,
            phi_predicted=phi,
            follower_force_error=float(np.max(np.abs(follower_magnitude / boost - 1.0))),
            phi_error=follower_sum / phi - 1.0,
            friction_predicted=predicted["friction"],
            friction_error=total / predicted["friction"] - 1.0,
        )
    elif law == "p-ants":
        mu_v = float(scenario["object.mu_v"])
        amplification = total / leader_magnitude if leader_magnitude > 0 else math.inf
        result.update(
            amplification=amplification,
            amplification_predicted=predicted["amplification"],
            amplification_error=amplification / predicted["amplification"] - 1.0,
            resistance_predicted=mu_v * speed,
            resistance_error=total / (mu_v * speed) - 1.0 if speed > 0 else math.nan,
        )
    return result


def _mean_angle_deg(forces: np.ndarray, motion: np.ndarray) -> np.ndarray:
    """Mean angle (deg) between each robot's force (T, N, 2) and the motion (T, 2)."""
    cross = forces[..., 0] * motion[:, None, 1] - forces[..., 1] * motion[:, None, 0]
    dot = forces[..., 0] * motion[:, None, 0] + forces[..., 1] * motion[:, None, 1]
    return np.degrees(np.abs(np.arctan2(cross, dot))).mean(axis=0)


def format_report(figures: dict[str, float]) -> str:
    """A short human-readable table of measured vs predicted figures."""
    if "speed" not in figures:
        return "no samples in the log: nothing to measure"
    rows = [("speed (m/s)", "speed", "speed_predicted", "speed_error")]
    if "follower_force_error" in figures:
        rows += [
            (
                "follower force (N)",
                "follower_force_mean",
                "boost_predicted",
                "follower_force_error",
            ),
            ("followers' sum (N)", "follower_sum", "phi_predicted", "phi_error"),
            ("total force (N)", "total_force", "friction_predicted", "friction_error"),
        ]
    if "amplification" in figures:
        rows += [
            ("amplification", "amplification", "amplification_predicted", "amplification_error"),
            ("total force (N)", "total_force", "resistance_predicted", "resistance_error"),
        ]
    lines = [f"{'':22} {'measured':>10} {'predicted':>10} {'error':>8}"]
    for label, measured, predicted, error in rows:
        lines.append(
            f"{label:22} {figures[measured]:10.4f} {figures[predicted]:10.4f} "
            f"{100 * figures[error]:7.2f}%"
        )
    if "alignment_error_deg" in figures:
        lines.append(f"{'alignment (deg)':22} {figures['alignment_error_deg']:10.3f}")
    return "\n".join(lines)
