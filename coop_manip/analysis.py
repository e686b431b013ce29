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
import warnings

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


FIT_FLOOR = 1e-3  # the exponential fit stops where the error falls below this
CONSENSUS_THRESHOLD = 0.05  # "reached consensus": magnitude error below 5 % for good


def role_masks(roles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(T, N) masks of the robots that follow (role `follower`) and that lead (`leader` or
    `human`) at each tick."""
    return roles == "follower", (roles == "leader") | (roles == "human")


def consensus_errors(
    force: np.ndarray,
    velocity: np.ndarray,
    contact_velocity: np.ndarray,
    followers: np.ndarray,
    *,
    law: str,
    boost: float,
    gain: float,
    speed_epsilon: float,
) -> tuple[np.ndarray, np.ndarray]:
    """The worst follower's consensus errors per tick: direction |angle(F_i, v)| in degrees,
    and magnitude |F_i|/prediction - 1 (prediction: the boost mu_k*M*g/N for CB-ANTS, K*|v_i|
    for P-ANTS). NaN while the object is at rest (the direction is undefined) or where no
    follower is active. `followers` is a (T, N) mask."""
    v = velocity
    cross = force[..., 0] * v[:, None, 1] - force[..., 1] * v[:, None, 0]
    dot = force[..., 0] * v[:, None, 0] + force[..., 1] * v[:, None, 1]
    moving = np.hypot(v[:, 0], v[:, 1]) >= speed_epsilon
    direction = np.where(followers, np.degrees(np.abs(np.arctan2(cross, dot))), np.nan)
    magnitude = np.hypot(force[..., 0], force[..., 1])
    with np.errstate(divide="ignore", invalid="ignore"):
        if law == "p-ants" and gain > 0:
            local = gain * np.hypot(contact_velocity[..., 0], contact_velocity[..., 1])
            relative = np.where(local >= gain * speed_epsilon, magnitude / local, np.nan)
        elif boost > 0:
            relative = magnitude / boost
        else:
            relative = np.full_like(magnitude, np.nan)
        relative = np.where(followers, np.abs(relative - 1.0), np.nan)
    any_follower = followers.any(axis=1) & moving
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN rows: no follower active
        worst_direction = np.where(any_follower, np.nanmax(direction, axis=1), np.nan)
        worst_magnitude = np.where(any_follower, np.nanmax(relative, axis=1), np.nan)
    return worst_direction, worst_magnitude


def fit_exponential_rate(
    t: np.ndarray, error: np.ndarray, *, floor: float = FIT_FLOOR
) -> float | None:
    """Exponential decay rate (1/s) of a positive error series, or None if it does not decay.

    The fit runs from the error's peak to where the error falls (for good) below
    ``max(floor, noise)``, ``noise`` being 3x the median of the last fifth of the series (the
    noise floor). Over that interval log(error) is fitted linearly on the upper envelope (the
    samples no later sample exceeds), so that an oscillating decay is fitted by its peaks.
    None unless the envelope falls by at least a decade over 5 or more samples with a
    straight-line fit (R^2 >= 0.9).
    """
    fit = exponential_fit(np.asarray(t, dtype=float), np.asarray(error, dtype=float), floor)
    return None if fit is None else fit[0]


def exponential_fit(
    t: np.ndarray, error: np.ndarray, floor: float = FIT_FLOOR
) -> tuple[float, float, tuple[float, float]] | None:
    """(rate, intercept, (t0, t1)) of log(error) ~ intercept - rate*t, see fit_exponential_rate."""
    keep = np.isfinite(t) & np.isfinite(error) & (error > 0)
    t, e = t[keep], error[keep]
    if e.size < 5:
        return None
    noise = 3.0 * float(np.median(e[-max(e.size // 5, 1) :]))
    threshold = max(floor, noise)
    k0 = int(np.argmax(e))
    later_max = np.maximum.accumulate(e[::-1])[::-1]  # max of e[k:] for every k
    below = np.flatnonzero(later_max[k0:] < threshold)  # below for good
    k1 = k0 + int(below[0]) if below.size else e.size
    envelope = np.flatnonzero(e[k0:k1] >= later_max[k0:k1]) + k0
    te, le = t[envelope], np.log(e[envelope])
    if te.size < 5 or le[0] - le[-1] < math.log(10.0) or te[-1] <= te[0]:
        return None
    slope, intercept = np.polyfit(te, le, 1)
    residual = le - (intercept + slope * te)
    spread = float(np.sum((le - le.mean()) ** 2))
    r2 = 1.0 - float(np.sum(residual**2)) / spread if spread > 0 else 0.0
    if slope >= 0 or r2 < 0.9:
        return None
    return float(-slope), float(intercept), (float(te[0]), float(te[-1]))


def metrics(log: Log) -> dict[str, float]:
    """Measured figures and their relative errors against `predictions`.

    Steady-state figures average over the last half of the run, and only over the robots in
    each role at each tick (after a hand-over the new leader counts as the leader; detached
    and failed robots are no followers). A cut log may hold one tick more of one channel
    than of another: the channels are paired over the ticks they share. An empty log gives
    {"samples": 0}.
    """
    scenario = log.scenario
    predicted = predictions(scenario)
    ticks = min(len(log.robots["t"]), len(log.object["t"]))
    if ticks == 0:
        return {"samples": 0.0}
    t = log.robots["t"][:ticks]
    window = t >= t[-1] * (1.0 - STEADY_FRACTION)
    all_forces = log.robots["force_measured"][:ticks]  # (T, N, 2)
    all_motion = log.object["velocity"][:ticks]  # (T, 2)
    following, leading = role_masks(log.robots["role"][:ticks])
    forces, motion = all_forces[window], all_motion[window]
    follow, lead = following[window], leading[window]
    speed = float(np.mean(np.linalg.norm(motion, axis=1)))
    magnitude = np.linalg.norm(forces, axis=2)  # (T, N)
    with np.errstate(invalid="ignore", divide="ignore"):
        follower_magnitude = (magnitude * follow).sum(axis=0) / follow.sum(axis=0)  # per robot
    per_follower = follower_magnitude[np.isfinite(follower_magnitude)]
    follower_sum = float(np.linalg.norm((forces * follow[..., None]).sum(axis=1), axis=1).mean())
    total = float(np.linalg.norm(forces.sum(axis=1), axis=1).mean())
    leader_magnitude = float((magnitude * lead).sum(axis=1).mean())
    result: dict[str, float] = {
        "samples": float(ticks),
        "duration": float(t[-1]),
        "speed": speed,
        "leader_force": leader_magnitude,
        "total_force": total,
        "follower_sum": follower_sum,
    }
    result.update(_effort_figures(log, ticks, all_forces, leading))
    summary = log.metadata.get("summary", {})
    for key in ("obstacle_collisions", "obstacle_contact_time"):
        if key in summary:
            result[key] = float(summary[key])
    if scenario.get("leader.kind", "robot") == "robot":  # a person follows no given path
        result.update(
            speed_predicted=predicted["speed"], speed_error=speed / predicted["speed"] - 1.0
        )
        result.update(_tracking_figures(log, ticks))
    law = scenario.get("followers.law", "")
    if per_follower.size:
        result.update(
            follower_force_mean=float(per_follower.mean()),
            follower_force_min=float(per_follower.min()),
            follower_force_max=float(per_follower.max()),
            alignment_error_deg=float(np.nanmax(_mean_angle_deg(forces, motion, follow))),
        )
        result.update(_consensus_figures(log, ticks, all_forces, all_motion, following, predicted))
    if law.startswith("cb-ants") and per_follower.size:
        boost, phi = predicted["boost"], predicted["phi"]
        result.update(
            boost_predicted=boost,
            phi_predicted=phi,
            follower_force_error=float(np.max(np.abs(per_follower / boost - 1.0))),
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
    if scenario.get("leader.kind", "robot") == "robot" and law in ("cb-ants", "p-ants"):
        result.update(_steady_leg_figures(log))
    return result


# envelope.envelope_figures -> metrics keys (the envelope's targets, docs/control.md)
STEADY_LEG_KEYS = {
    "tracking_rmse": "settled_rmse",
    "yaw_drift_deg": "yaw_drift_deg",
    "share_error": "steady_share_error",
    "internal_force": "steady_internal_force",
    "final_error": "stop_error",
    "rest_after_s": "rest_after_stop",
    "amplification_error": "steady_amplification_error",
}


def _steady_leg_figures(log: Log) -> dict[str, float]:
    """The envelope's figures (after settling, on steady legs; `envelope.envelope_figures`),
    where they are finite: a run too short to settle, or with no steady leg, has none."""
    from coop_manip.envelope import envelope_figures  # it builds on `predictions`

    figures = envelope_figures(log)
    return {
        STEADY_LEG_KEYS[k]: v for k, v in figures.items() if math.isfinite(v)
    }  # fmt: skip


def _tracking_figures(log: Log, ticks: int) -> dict[str, float]:
    """Path tracking: RMSE over the run and the final error of the object's centre."""
    refs = min(ticks, len(log.reference["t"]))
    if refs == 0:
        return {}
    error = np.linalg.norm(log.object["position"][:refs] - log.reference["position"][:refs], axis=1)
    return {
        "tracking_rmse": float(np.sqrt(np.mean(error**2))),
        "tracking_final_error": float(error[-1]),
        "tracking_max_error": float(error.max()),
    }


def _effort_figures(
    log: Log, ticks: int, forces: np.ndarray, leading: np.ndarray
) -> dict[str, float]:
    """Internal (squeeze/tension) force, the largest wrist force, leader effort, energy."""
    t = log.robots["t"][:ticks]
    magnitude = np.linalg.norm(forces, axis=2)  # (T, N)
    internal = magnitude.sum(axis=1) - np.linalg.norm(forces.sum(axis=1), axis=1)
    velocity = log.robots["contact_velocity"][:ticks]
    # total power the robots put in, W; a plain product and sum, not einsum, whose SIMD path
    # (and last bit) depends on the arrays' memory alignment
    power = np.ascontiguousarray(forces * velocity).sum(axis=(1, 2))
    leader = (magnitude * leading).sum(axis=1)
    figures = {
        "internal_force_mean": float(internal.mean()),
        "internal_force_max": float(internal.max()),
        "max_wrist_force": float(magnitude.max()),
        "leader_effort": float(leader.mean()),
    }
    if ticks > 1:
        dt = np.diff(t)
        figures["energy"] = float(np.sum(0.5 * (power[1:] + power[:-1]) * dt))
        figures["leader_impulse"] = float(np.sum(0.5 * (leader[1:] + leader[:-1]) * dt))
    return figures


def _consensus_figures(
    log: Log,
    ticks: int,
    forces: np.ndarray,
    motion: np.ndarray,
    following: np.ndarray,
    predicted: dict[str, float],
) -> dict[str, float]:
    """Worst-follower consensus error: final value, time to stay below 5 %, fitted rate."""
    scenario = log.scenario
    t = log.robots["t"][:ticks]
    _, magnitude = consensus_errors(
        forces,
        motion,
        log.robots["contact_velocity"][:ticks],
        following,
        law=scenario.get("followers.law", ""),
        boost=predicted["boost"],
        gain=float(scenario.get("followers.gain", "nan")),
        speed_epsilon=float(scenario.get("followers.speed_epsilon", "0.01")),
    )
    figures: dict[str, float] = {}
    finite = np.isfinite(magnitude)
    if not finite.any():
        return figures
    figures["consensus_error_final"] = float(magnitude[finite][-1])
    above = np.flatnonzero(~finite | (magnitude >= CONSENSUS_THRESHOLD))
    if above.size == 0:
        figures["consensus_time"] = float(t[0])
    elif above[-1] + 1 < ticks:
        figures["consensus_time"] = float(t[above[-1] + 1])
    rate = fit_exponential_rate(t, magnitude)
    if rate is not None:
        figures["consensus_rate"] = rate
    return figures


def _mean_angle_deg(forces: np.ndarray, motion: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Mean angle (deg) between each robot's force (T, N, 2) and the motion (T, 2), over the
    ticks where `mask` (T, N) holds (NaN for a robot never in the mask)."""
    cross = forces[..., 0] * motion[:, None, 1] - forces[..., 1] * motion[:, None, 0]
    dot = forces[..., 0] * motion[:, None, 0] + forces[..., 1] * motion[:, None, 1]
    angle = np.degrees(np.abs(np.arctan2(cross, dot)))
    with np.errstate(invalid="ignore", divide="ignore"):
        return (angle * mask).sum(axis=0) / mask.sum(axis=0)


def format_report(figures: dict[str, float]) -> str:
    """A short human-readable table of measured vs predicted figures."""
    if "speed" not in figures:
        return "no samples in the log: nothing to measure"
    rows = []
    if "speed_predicted" in figures:
        rows.append(("speed (m/s)", "speed", "speed_predicted", "speed_error"))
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
    if "speed_predicted" not in figures:
        lines.append(f"{'speed (m/s)':22} {figures['speed']:10.4f}")
    if "alignment_error_deg" in figures:
        lines.append(f"{'alignment (deg)':22} {figures['alignment_error_deg']:10.3f}")
    for label, key in (
        ("tracking RMSE (m)", "tracking_rmse"),
        ("internal force (N)", "internal_force_mean"),
        ("consensus at 5 % (s)", "consensus_time"),
        ("consensus rate (1/s)", "consensus_rate"),
        ("collisions", "obstacle_collisions"),
    ):
        if key in figures:  # a count prints as one
            shown = (
                f"{figures[key]:10.0f}" if key == "obstacle_collisions" else f"{figures[key]:10.4f}"
            )
            lines.append(f"{label:22} {shown}")
    steady = [
        ("RMSE after 5 s (m)", "settled_rmse", 1.0),
        ("yaw drift (deg)", "yaw_drift_deg", 1.0),
        ("worst share error (%)", "steady_share_error", 100.0),
        ("internal, % of mu_k M g", "steady_internal_force", 100.0),
        ("stop error (m)", "stop_error", 1.0),
        ("at rest after stop (s)", "rest_after_stop", 1.0),
        ("amplification error (%)", "steady_amplification_error", 100.0),
    ]
    if any(key in figures for _, key, _ in steady):
        lines.append("after settling, on steady legs:")
        for label, key, scale in steady:
            if key in figures:
                lines.append(f"  {label:24} {scale * figures[key]:8.4f}")
    return "\n".join(lines)
