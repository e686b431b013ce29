"""Analysis: the measured figures of a run beside the paper's predictions.

    log = read_log("runs/cb-ants.mcap")
    figures = metrics(log)          # flat dict of floats
    print(format_report(figures))

Everything is computed from the log alone (its `scenario` metadata and its state channels), so
a log read back later gives the same figures as the run that wrote it. Steady-state figures
average over the second half of the run (`STEADY_FRACTION`).

Predictions (Assumption 1 constants M, mu_k, mu_v, g, N; `coop_manip.config.theory`, by the
law's `prediction` in the table of laws, `coop_manip.config.laws`):
- CB-ANTS: every follower's force -> mu_k*M*g/N along the motion (eq. 9/16), their sum ->
  phi = (N-1)*mu_k*M*g/N (Theorem 1, eq. 14), the object's speed -> the desired speed.
- P-ANTS: followers push K*v each; at steady speed v the resistance is mu_v*v, so the team
  applies mu_v/(mu_v - (N-1)*K) times the leader's force (the amplification).
"""

from __future__ import annotations

import math
import warnings
from typing import TYPE_CHECKING, Any

import numpy as np

from coop_manip.config import theory
from coop_manip.config.laws import AMPLIFICATION, CB_ANTS, LAWS, P_ANTS, SHARE, Law, law_named
from coop_manip.evaluation.envelope import (
    SETTLE,
    STEADY,
    applicable_figures,
    envelope_figures,
    missed_targets,
    targets_for,
)
from coop_manip.evaluation.logged import logged_scenario as logged_scenario  # its public name
from coop_manip.evaluation.logged import team_predictions, team_setup
from coop_manip.record.log import Log

if TYPE_CHECKING:
    from coop_manip.agents.resolve import TeamSetup

STEADY_FRACTION = 0.5  # the steady-state window is the last half of the run


def predictions(scenario: Any) -> dict[str, float]:
    """The paper's predictions for a log (its resolved team, `team_setup`) or for a
    scenario given as a log's dotted-key metadata (`theory.predictions`)."""
    if isinstance(scenario, Log):
        return team_predictions(team_setup(scenario))
    return theory.predictions(scenario)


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
    law: Law | None,
    boost: float,
    gain: float,
    speed_epsilon: float,
) -> tuple[np.ndarray, np.ndarray]:
    """The worst follower's consensus errors per tick: direction |angle(F_i, v)| in degrees,
    and magnitude |F_i|/prediction - 1 (prediction: the boost mu_k*M*g/N for CB-ANTS, K*|v_i|
    for P-ANTS). NaN while the object is at rest (the direction is undefined) or where no
    follower is active. `followers` is a (T, N) mask; `law` the run's (None: unknown)."""
    v = velocity
    cross = force[..., 0] * v[:, None, 1] - force[..., 1] * v[:, None, 0]
    dot = force[..., 0] * v[:, None, 0] + force[..., 1] * v[:, None, 1]
    moving = np.hypot(v[:, 0], v[:, 1]) >= speed_epsilon
    direction = np.where(followers, np.degrees(np.abs(np.arctan2(cross, dot))), np.nan)
    magnitude = np.hypot(force[..., 0], force[..., 1])
    with np.errstate(divide="ignore", invalid="ignore"):
        if law is not None and law.gain and gain > 0:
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
    setup = team_setup(log)
    predicted = team_predictions(setup)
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
    robot_led = setup.leader.kind == "robot"
    if robot_led:  # a person follows no given path
        result.update(
            speed_predicted=predicted["speed"], speed_error=speed / predicted["speed"] - 1.0
        )
        result.update(_tracking_figures(log, ticks))
    law = law_named(setup.followers.law)
    prediction = law.prediction if law is not None else ""
    if per_follower.size:
        result.update(
            follower_force_mean=float(per_follower.mean()),
            follower_force_min=float(per_follower.min()),
            follower_force_max=float(per_follower.max()),
            alignment_error_deg=float(np.nanmax(_mean_angle_deg(forces, motion, follow))),
        )
        result.update(
            _consensus_figures(log, ticks, all_forces, all_motion, following, setup, predicted)
        )
    if prediction == SHARE and per_follower.size:
        boost, phi = predicted["boost"], predicted["phi"]
        result.update(
            boost_predicted=boost,
            phi_predicted=phi,
            follower_force_error=float(np.max(np.abs(per_follower / boost - 1.0)))
            if boost > 0
            else math.nan,  # no friction (mu_k = 0): no share to measure against
            phi_error=_relative_error(follower_sum, phi),
            friction_predicted=predicted["friction"],
            friction_error=_relative_error(total, predicted["friction"]),
        )
    elif prediction == AMPLIFICATION:
        mu_v = setup.constants.mu_v
        amplification = total / leader_magnitude if leader_magnitude > 0 else math.inf
        result.update(
            amplification=amplification,
            amplification_predicted=predicted["amplification"],
            amplification_error=amplification / predicted["amplification"] - 1.0,
            resistance_predicted=mu_v * speed,
            resistance_error=_relative_error(total, mu_v * speed),
        )
    if robot_led and law is not None and law.local:
        result.update(_envelope_figures(log, setup))
    return result


def _relative_error(measured: float, predicted: float) -> float:
    """measured/predicted - 1, or NaN (n/a) where the prediction is zero."""
    return measured / predicted - 1.0 if predicted != 0 else math.nan


# envelope.envelope_figures -> metrics keys (the envelope's figures, docs/control.md): the
# `settled_` ones count every tick after settling, the `steady_` ones the steady legs only
ENVELOPE_KEYS = {
    "tracking_rmse": "settled_rmse",
    "tracking_max": "settled_max_error",
    "yaw_drift_deg": "yaw_drift_deg",
    "internal_force": "settled_internal_force",
    "internal_force_peak": "settled_internal_force_peak",
    "share_error": "steady_share_error",
    "amplification_error": "steady_amplification_error",
    "final_error": "stop_error",
    "rest_after_s": "rest_after_stop",
}


def _envelope_figures(log: Log, setup: TeamSetup) -> dict[str, float]:
    """The envelope's figures (`envelope.envelope_figures`: those that apply to the run,
    inf and NaN kept, for `criterion` judges them as the envelope does), by ENVELOPE_KEYS; a
    run too short to settle has none."""
    if not _zero_prediction(setup):
        return {ENVELOPE_KEYS[k]: v for k, v in envelope_figures(log).items()}
    # no friction or resistance: the figures in its units (and the shares) are n/a
    with np.errstate(divide="ignore", invalid="ignore"):
        figures = envelope_figures(log)
    return {ENVELOPE_KEYS[k]: v for k, v in figures.items() if k not in _SCALED_BY_PREDICTION}


# the envelope's figures relative to a prediction (mu_k*M*g, the shares, the amplification)
_SCALED_BY_PREDICTION = {"internal_force", "internal_force_peak", "share_error"}
_SCALED_BY_PREDICTION |= {"amplification_error"}


def envelope_missed(figures: dict[str, float], count: int) -> dict[str, float] | None:
    """The envelope's targets a run's `metrics` miss (`envelope.missed_targets` on the
    figures under ENVELOPE_KEYS), by the envelope's names; None where the run has none of
    the envelope's figures (too short to settle)."""
    settled = {name: figures[key] for name, key in ENVELOPE_KEYS.items() if key in figures}
    return missed_targets(settled, count) if settled else None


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
    setup: TeamSetup,
    predicted: dict[str, float],
) -> dict[str, float]:
    """Worst-follower consensus error: final value, time to stay below 5 %, fitted rate."""
    t = log.robots["t"][:ticks]
    _, magnitude = consensus_errors(
        forces,
        motion,
        log.robots["contact_velocity"][:ticks],
        following,
        law=law_named(setup.followers.law),
        boost=predicted["boost"],
        gain=setup.followers.push_gain,
        speed_epsilon=setup.followers.speed_epsilon,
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


# `criterion`: a run's object is at rest below this speed, and must be within this long of
# a person letting go (human-stop).
REST_SPEED = 1e-3  # m/s
RELEASE_TOLERANCE = 0.05  # the slowing after a release, against the theory's
SHARE_TOLERANCE = 0.03  # the remaining followers' shares after a detach (the envelope's)


def not_applicable(log: Log) -> dict[str, str]:
    """Why a row of the steady-state predictions (`format_report`'s rows: "speed",
    "forces", "sum", "amplification") does not hold over the last half of the run, by row;
    the rows that hold are absent. The theory's steady state is a cruise: the reference
    at its speed, the object sliding (or rolling) with it, the team as it started."""
    setup = team_setup(log)
    ticks = min(len(log.robots["t"]), len(log.object["t"]), len(log.reference["t"]))
    if ticks == 0:
        return {}
    t = log.robots["t"][:ticks]
    window = t >= t[-1] * (1.0 - STEADY_FRACTION)
    reasons: dict[str, str] = {}
    if setup.leader.kind == "robot":
        speed = setup.leader.speed
        reference = np.hypot(*log.reference["velocity"][:ticks][window].T)
        off = np.flatnonzero(np.abs(reference - speed) > 0.01 * speed)
        if off.size:
            at = float(t[window][off[0]])
            why = f"the path stops or slows at t={at:.1f} s (see the figures after settling below)"
            reasons.update(speed=why, forces=why, sum=why, amplification=why)
    moving = np.hypot(*log.object["velocity"][:ticks][window].T)
    resting = np.flatnonzero(moving < REST_SPEED)
    if resting.size and "forces" not in reasons:
        why = f"the object is at rest from t={float(t[window][resting[0]]):.1f} s"
        reasons.update(forces=why, sum=why, amplification=why)
    roles = log.robots["role"][:ticks]
    gone = sorted({int(i) + 1 for i in np.flatnonzero(np.isin(roles[-1], ("detached", "failed")))})
    if gone and "sum" not in reasons:
        robots = ", ".join(str(i) for i in gone)
        reasons["sum"] = (
            f"robot{'s' if len(gone) > 1 else ''} {robots} no longer "
            f"push{'' if len(gone) > 1 else 'es'}: the sum is of "
            f"{int(np.sum(roles[-1] == 'follower'))} followers, not N-1"
        )
    if setup.leader.yaw_mode == "path" and "sum" not in reasons:
        reasons["sum"] = "the object turns with the path: the followers' pushes do not align"
    law = law_named(setup.followers.law)
    zero = _zero_prediction(setup)
    if zero:
        for row in ("forces", "sum") if law.prediction == SHARE else ("forces",):
            reasons.setdefault(row, zero)
    if law is not None and law.prediction == AMPLIFICATION and "amplification" not in reasons:
        if team_predictions(setup)["amplification"] == math.inf:
            reasons["amplification"] = "(N-1)K >= mu_v: past the bound, no steady state"
        elif setup.leader.trajectory != "line":
            reasons["amplification"] = (
                "on a curve the centripetal forces are not amplified: see the amplification "
                "along the motion below"
            )
    reasons.update(_settled_not_applicable(log, setup, float(t[-1])))
    return reasons


def _settled_not_applicable(log: Log, setup: TeamSetup, end: float) -> dict[str, str]:
    """Why a figure after settling does not apply to a robot-led CB-ANTS or P-ANTS run, by
    its metrics key (`format_report` prints "n/a (why)" on its row); "settled" for a run
    that ends before the figures start."""
    law = law_named(setup.followers.law)
    if setup.leader.kind != "robot" or law is None or not law.local:
        return {}
    names = applicable_figures(log)
    if not names:
        return {"settled": f"needs more than {SETTLE:g} s (this run ends at t = {end:.3g} s)"}
    why = {
        "yaw_drift_deg": "the object turns with the path: leader.yaw_mode = path",
        "share_error": f"no steady leg: the reference never cruises {STEADY:g} s after "
        f"t = {SETTLE:g} s",
        "amplification_error": f"no steady leg: the reference never cruises {STEADY:g} s "
        f"after t = {SETTLE:g} s",
        "final_error": "the path does not stop (no waypoints)",
        "rest_after_s": "the path does not stop (no waypoints)",
    }
    zero = _zero_prediction(setup)
    reasons, rows = {}, settled_rows(law)
    for name, key in ENVELOPE_KEYS.items():
        if key not in rows:
            continue
        if name in names and zero and name in _SCALED_BY_PREDICTION:
            reasons[key] = zero
        elif name not in names and name in why:
            reasons[key] = why[name]
    return reasons


def _zero_prediction(setup: TeamSetup) -> str:
    """Why the forces' predictions are zero (no friction, no resistance), or ""."""
    law = law_named(setup.followers.law)
    prediction = law.prediction if law is not None else ""
    if prediction == SHARE and setup.constants.mu_k == 0:
        return "object.mu_k = 0: no friction, so no share of it to predict"
    if prediction == AMPLIFICATION and setup.constants.mu_v == 0:
        return "object.mu_v = 0: no resistance to predict"
    return ""


def criterion(log: Log, figures: dict[str, float]) -> tuple[str, bool | None] | None:
    """The run's own success criterion, as (what was required and measured, passed), or
    None where it has none:
    - obstacles: passed without a collision;
    - a person who lets go: the followers slow the object as the theory says
      (`_release_criterion`); a person who pushes on: the shares or the amplification
      (`_share_criterion`);
    - after a detach: the remaining followers keep their share (within SHARE_TOLERANCE);
    - noisy or late readings: the shares and the speed within SHARE_TOLERANCE;
    - the radio baseline, the eq. 9 oracle and a person leading live: none of their own
      (passed None);
    - otherwise a robot-led CB-ANTS or P-ANTS run: the envelope's targets
      (coop_manip.evaluation.envelope.TARGETS) on the envelope's figures, judged as the
      envelope judges a cell (`envelope_missed`: after settling, the shares and the
      amplification on steady legs; inf, and NaN where a figure applies, are misses)."""
    scenario = log.scenario
    if "obstacle_collisions" in figures:
        hits = int(figures["obstacle_collisions"])
        return (
            f"past the obstacles without a collision: collisions {hits} (none allowed)",
            hits == 0,
        )
    ticks = min(len(log.robots["t"]), len(log.object["t"]))
    if ticks == 0:
        return None
    if scenario.get("leader.force_source") == "live":
        return "none of its own: a person led it live, with whatever push they gave", None
    if scenario.get("leader.kind", "robot") == "human":
        released = _release_criterion(log, ticks)
        if released is not None:
            return released
        if float(np.hypot(*log.object["velocity"][ticks - 1])) < REST_SPEED:
            return "none: the object is at rest at the end, held by friction", None
        return _share_criterion(figures, "the person's push")
    gone = np.isin(log.robots["role"][ticks - 1], ("detached", "failed")).any()
    if gone and "follower_force_error" in figures:  # the shares are of those still following
        return _share_criterion(figures, "", subject="the remaining followers at their share")
    setup = team_setup(log)
    law = law_named(setup.followers.law)
    if law is None:
        return None
    if not law.local:
        return (
            "none of its own: a baseline the local laws are compared with "
            "(tools/report_comm.py, docs/reports.md)",
            None,
        )
    noisy = any(
        float(scenario.get(key, "0")) > 0
        for key in ("sensing.force_noise", "sensing.velocity_noise", "sensing.latency")
    )
    if noisy:  # the envelope's targets are a noise-free team's
        judged = _share_criterion(figures, "noisy, late readings")
        if judged is None or "speed_error" not in figures:
            return judged
        text, passed = judged
        speed = figures["speed_error"]
        fast = abs(speed) <= SHARE_TOLERANCE
        return (
            f"{text}, |speed error| {100 * abs(speed):.2f} % {'<=' if fast else '>'} "
            f"{100 * SHARE_TOLERANCE:g} %",
            passed and fast,
        )
    count = setup.constants.robot_count
    missed = envelope_missed(figures, count)
    if missed is None:
        return _too_short(float(log.robots["t"][ticks - 1]), SETTLE)
    return f"the envelope's targets after settling: {_targets_text(figures, count)}", not missed


def _too_short(end: float, settle: float) -> tuple[str, None]:
    """The verdict of a run that ends before its figures after settling begin."""
    return (
        f"not judged: needs more than {settle:g} s (the figures after settling start at "
        f"t = {settle:g} s; this run ends at t = {end:.3g} s)",
        None,
    )


def _targets_text(figures: dict[str, float], count: int) -> str:
    """Each envelope target a run's figures are judged on, in the summary's units with its
    threshold: the misses first, with their keys ("worst share 4.98 % > 3 %
    (share_error)"), then "met: ..." ("RMSE 0.0004 m <= 0.03 m")."""
    from coop_manip.evaluation.figures import figure

    settled = {name: figures[key] for name, key in ENVELOPE_KEYS.items() if key in figures}
    missed = missed_targets(settled, count)
    misses, met = [], []
    for name, target in targets_for(count).items():
        if name not in settled:
            continue
        f, value = figure(ENVELOPE_KEYS[name]), settled[name]
        shown = f.quantity(abs(value) if math.isfinite(value) else value)
        if name in missed:
            misses.append(f"{f.short} {shown} > {f.limit(target)} ({name})")
        else:
            met.append(f"{f.short} {shown} <= {f.limit(target)}")
    if not misses:
        return ", ".join(met)
    return ", ".join(misses) + (f"; met: {', '.join(met)}" if met else "")


def _share_criterion(
    figures: dict[str, float], what: str, *, subject: str = "every follower at its share"
) -> tuple[str, bool] | None:
    """CB-ANTS: every follower at its share mu_k*M*g/N within SHARE_TOLERANCE; P-ANTS: the
    amplification (of `what`) within it; over the last half of the run."""
    tolerance = f"{100 * SHARE_TOLERANCE:g} %"
    if "follower_force_error" in figures:
        error = figures["follower_force_error"]
        ok = error <= SHARE_TOLERANCE  # NaN: a miss
        return (
            f"{subject} mu_k*M*g/N{f' ({what})' if what else ''}, over the last half: "
            f"worst share {100 * error:.2f} % {'<=' if ok else '>'} {tolerance}",
            ok,
        )
    if "amplification_error" in figures:
        error = figures["amplification_error"]
        ok = abs(error) <= SHARE_TOLERANCE
        return (
            f"the team amplifies {what} mu_v/(mu_v-(N-1)K), over the last half: "
            f"|amplification error| {100 * abs(error):.2f} % {'<=' if ok else '>'} {tolerance}",
            ok,
        )
    return None


def _release_criterion(log: Log, ticks: int) -> tuple[str, bool] | None:
    """A person lets go: the followers alone then slow the object as the theory says, with
    the person's robot base (m_1, not carried by a wrist loop) coasting along. CB-ANTS: they
    push (N-1) b against mu_k*M*g, a net -b, so it slows at b/(M + m_1) until their ramp
    below speed_epsilon; P-ANTS: (N-1)K v against mu_v v, so its speed decays at
    (mu_v - (N-1)K)/(M + m_1). Measured from the release to a fifth of the speed at it,
    within RELEASE_TOLERANCE; and the object at rest (REST_SPEED) by the end of the run.
    None where the person never lets go."""
    import mujoco  # the log's own model gives m_1

    setup = team_setup(log)
    t = log.robots["t"][:ticks]
    push = np.hypot(*log.robots["force_command"][:ticks, 0].T)
    held = np.flatnonzero(push > 0.0)
    if not held.size or held[-1] + 1 >= ticks:
        return None
    release = held[-1] + 1
    speed = np.hypot(*log.object["velocity"][:ticks].T)
    slow = np.flatnonzero((t > t[release]) & (speed <= 0.2 * speed[release]))
    if speed[release] < 10 * REST_SPEED or not slow.size:
        return None
    model = mujoco.MjModel.from_xml_string(log.model_xml)
    mass = setup.constants.mass + float(model.body("robot1/base").mass[0])
    predicted = team_predictions(setup)
    span = slice(release, slow[0] + 1)
    law = law_named(setup.followers.law)
    viscous = law is not None and law.prediction == AMPLIFICATION
    if viscous:
        constants, gain = setup.constants, setup.followers.push_gain
        left = theory.resistance_left(constants.mu_v, gain, constants.robot_count)
        expected = left / mass
        rate = -np.polyfit(t[span], np.log(speed[span]), 1)[0]
        what, unit = "its speed decays at (mu_v - (N-1)K)/(M + m_1)", "1/s"
    else:
        expected = predicted["boost"] / mass
        rate = -np.polyfit(t[span], speed[span], 1)[0]
        what, unit = "the followers slow it at b/(M + m_1)", "m/s^2"
    if not expected > 0:  # no friction or resistance: no slowing to predict
        return None
    error = rate / expected - 1.0
    ok = abs(error) <= RELEASE_TOLERANCE
    text = (
        f"after the release at t={t[release]:.2f} s {what} = {expected:.4g} {unit}: "
        f"measured {rate:.4g} {unit}, |error| {100 * abs(error):.2f} % "
        f"{'<=' if ok else '>'} {100 * RELEASE_TOLERANCE:g} %"
    )
    if viscous:  # a viscous decay never quite ends
        return text, abs(error) <= RELEASE_TOLERANCE
    resting = bool(speed[-1] < REST_SPEED)  # friction stops it: at rest by the end
    text += ", at rest by the end" if resting else ", still moving at the end"
    return text, abs(error) <= RELEASE_TOLERANCE and resting


def format_report(
    figures: dict[str, float],
    notes: dict[str, str] | None = None,
    verdict: tuple[str, bool | None] | None = None,
    *,
    count: int | None = None,
) -> str:
    """A short human-readable table of measured vs predicted figures: each prediction
    where the theory applies, "n/a (k)" with a footnote where it does not (`notes`, from
    `not_applicable`), the whole run's figures, the figures after settling beside the
    envelope's targets (of a team of `count` robots; default: a small team), and the run's
    own criterion (`verdict`, from `criterion`). Every label and unit is a row of
    `coop_manip.evaluation.figures.FIGURES` (docs/reading-the-summary.md); a row that does
    not apply says so ("n/a (why)", "never") instead of vanishing."""
    from coop_manip.evaluation.figures import figure

    if "speed" not in figures:
        return "no samples in the log: nothing to measure"
    notes = notes or {}
    footnotes: list[str] = []  # each reason once, numbered in the order the rows need them

    def footnote(reason: str) -> str:
        if reason not in footnotes:
            footnotes.append(reason)
        return f"n/a ({footnotes.index(reason) + 1})"

    width = 26
    rows: list[tuple[str, str | None, float | None, str | None, float | None]] = []
    # (measured key, predicted key, error, the row of `not_applicable`, measured value)
    if "speed_predicted" in figures:
        rows.append(("speed", "speed_predicted", figures["speed_error"], "speed", None))
    else:
        rows.append(("speed", None, None, None, None))
    if "boost_predicted" in figures:  # CB-ANTS: the shares, their sum, the friction
        boost = figures["boost_predicted"]
        low, high = figures["follower_force_min"], figures["follower_force_max"]
        worst = max(low, high, key=lambda f: abs(f / boost - 1.0)) if boost > 0 else high
        rows += [
            ("follower_force_mean", "boost_predicted", _ratio(figures, "follower_force_mean",
             boost), "forces", None),
            ("follower_force_worst", "boost_predicted", _ratio({"w": worst}, "w", boost),
             "forces", worst),
            ("follower_sum", "phi_predicted", figures["phi_error"], "sum", None),
            ("total_force", "friction_predicted", figures["friction_error"], "forces", None),
        ]  # fmt: skip
    elif "follower_force_mean" in figures and "amplification" not in figures:
        rows.append(("follower_force_mean", None, None, None, None))  # no prediction (comm)
    if "amplification" in figures:  # P-ANTS: the amplification and the resistance
        rows += [
            ("amplification", "amplification_predicted", figures["amplification_error"],
             "amplification", None),
            ("total_force", "resistance_predicted", figures["resistance_error"], "forces", None),
        ]  # fmt: skip
    if "alignment_error_deg" in figures:
        rows.append(("alignment_error_deg", None, None, "forces", None))
    half = figures.get("duration", 0.0) * (1.0 - STEADY_FRACTION)
    lines = [
        f"last half of the run (t >= {half:.3g} s):",
        f"{'':{width}} {'measured':>10} {'predicted':>10} {'error':>8}",
    ]
    for key, predicted, error, row, value in rows:
        f = figure(key)
        value = figures[key] if value is None else value
        measured = f"{f.show(value):>10}"
        if row in notes:
            lines.append(f"{f.heading:{width}} {measured} {footnote(notes[row]):>10}")
        elif predicted is None:
            lines.append(f"{f.heading:{width}} {measured}")
        else:
            shown = f"{100 * error:7.2f}%" if error is not None and math.isfinite(error) else ""
            lines.append(
                f"{f.heading:{width}} {measured} {figure(predicted).show(figures[predicted]):>10}"
                f" {shown or 'n/a':>8}"
            )
    lines += [f"  ({k}) n/a: {reason}" for k, reason in enumerate(footnotes, start=1)]
    lines.append("whole run:")
    whole = [key for key in ("tracking_rmse", "internal_force_mean") if key in figures]
    for key in whole:
        lines.append(f"{figure(key).heading:{width}} {figure(key).show(figures[key]):>10}")
    if "follower_force_mean" in figures:  # followers: their consensus, or why none
        moving = "consensus_error_final" in figures
        for key, missing in (
            ("consensus_time", "never" if moving else "n/a (no tick with the object moving)"),
            ("consensus_rate", "n/a (no exponential decay to fit)"),
        ):
            shown = figure(key).show(figures[key]) if key in figures else missing
            lines.append(f"{figure(key).heading:{width}} {shown:>10}")
    if "obstacle_collisions" in figures:
        f = figure("obstacle_collisions")
        lines.append(f"{f.heading:{width}} {f.show(figures['obstacle_collisions']):>10}")
    lines += _settled_lines(figures, notes, count)
    if verdict is None:
        lines.append("criterion: none of its own")
    else:
        text, passed = verdict
        judged = "" if passed is None else ("passed: " if passed else "FAILED: ")
        lines.append(f"criterion: {judged}{text}")
    return "\n".join(lines)


def _ratio(figures: dict[str, float], key: str, predicted: float) -> float:
    return figures[key] / predicted - 1.0 if predicted > 0 else math.nan


def settled_rows(law: Law) -> tuple[str, ...]:
    """The metrics keys of the rows after settling of a robot-led run of `law`, in
    ENVELOPE_KEYS' order: the envelope's figures of every cell, and the law's own
    (`Law.envelope`), not the other laws'."""
    owned = {name for other in LAWS.values() for name in other.envelope}
    return tuple(
        key for name, key in ENVELOPE_KEYS.items() if name not in owned or name in law.envelope
    )


def _settled_lines(figures: dict[str, float], notes: dict[str, str], count: int | None) -> list:
    """The block after settling: each of its law's figures beside its envelope target, or
    n/a with why; one line where the run is too short to settle."""
    from coop_manip.evaluation.figures import figure

    if "settled" in notes:
        return [f"after settling (t >= {SETTLE:g} s): not judged: {notes['settled']}"]
    keys = [key for key in ENVELOPE_KEYS.values() if key in figures]
    if not keys:
        return []
    viscous = "amplification" in figures or "steady_amplification_error" in keys
    targets = {ENVELOPE_KEYS[name]: t for name, t in targets_for(count or 2).items()}
    lines = [
        f"after settling (t >= {SETTLE:g} s, corners and stops included):",
        f"  {'':40} {'value':>10}    target",
    ]
    for key in settled_rows(P_ANTS if viscous else CB_ANTS):
        f = figure(key)
        if key in figures:
            target = f"<= {f.scale * targets[key]:g}" if key in targets else ""
            lines.append(f"  {f.heading:40} {f.show(figures[key]):>10}    {target}".rstrip())
        else:
            lines.append(f"  {f.heading:40} n/a ({notes.get(key, 'does not apply to this run')})")
    return lines
