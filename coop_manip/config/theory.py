"""The paper's formulas, once: what the laws use, the team feeds forward, the episode warns
about and the analysis and the envelope compare a run with.

    boost(mu_k, mass, gravity, count)              # mu_k*M*g/N, each follower's push (eq. 9, 16)
    phi(mu_k, mass, gravity, count)                # (N-1)*mu_k*M*g/N (Theorem 1, eq. 14)
    p_ants_stable(mu_v, gain, count)               # (N-1)*K < mu_v
    amplification(mu_v, gain, count)               # mu_v/(mu_v - (N-1)*K)
    braking_internal_force(a, mu_k, gravity, count)  # the leader braking against its followers
    predictions(log.scenario)                      # all of them for a log's metadata

Assumption 1's constants: M the object's mass (kg), mu_k its kinetic friction coefficient,
mu_v a rolling platform's viscous resistance (N s/m), g gravity (m/s^2), N the robot count,
leader included; K is P-ANTS' gain (N s/m). Plain floats, in the order of operations the
simulation has always used (their bits stay the same).
"""

from __future__ import annotations

import math
from collections.abc import Mapping


def friction(mu_k: float, mass: float, gravity: float) -> float:
    """The floor's kinetic friction on the moving object, mu_k*M*g, N."""
    return mu_k * mass * gravity


def boost(mu_k: float, mass: float, gravity: float, count: int) -> float:
    """Each CB-ANTS follower's constant push, mu_k*M*g/N (eq. 9 and 16), N."""
    return mu_k * mass * gravity / count


def phi(mu_k: float, mass: float, gravity: float, count: int) -> float:
    """The followers' boost consensus, (N-1)*mu_k*M*g/N (Theorem 1, eq. 14), N."""
    return (count - 1) * boost(mu_k, mass, gravity, count)


def timestep_bound(count: int, speed: float, mu_k: float, gravity: float) -> float:
    """Theorem 1's bound on the time step, N*|v|/(mu_k*g), s (inf without friction)."""
    return count * speed / (mu_k * gravity) if mu_k > 0 else math.inf


def p_ants_push(gain: float, count: int) -> float:
    """The P-ANTS followers' summed gain, (N-1)*K, N s/m: their push per m/s of speed."""
    return (count - 1) * gain


def p_ants_stable(mu_v: float, gain: float, count: int) -> bool:
    """The P-ANTS step bound, (N-1)*K < mu_v: the followers' push stays below the
    platform's resistance (at or above it, it outgrows the resistance)."""
    return p_ants_push(gain, count) < mu_v


def resistance_left(mu_v: float, gain: float, count: int) -> float:
    """The viscous resistance the P-ANTS followers leave the leader, mu_v - (N-1)*K, N s/m
    (negative past the bound)."""
    return mu_v - p_ants_push(gain, count)


def amplification(mu_v: float, gain: float, count: int) -> float:
    """The P-ANTS team's force over the leader's at a steady speed, mu_v/(mu_v - (N-1)*K)
    (inf past the bound: no steady state)."""
    left = resistance_left(mu_v, gain, count)
    return mu_v / left if left > 0 else math.inf


def braking_internal_force(acceleration, mu_k: float, gravity: float, count: int):
    """The internal force sum |F_i| - |sum F_i| of a CB-ANTS team over mu_k*M*g while the
    object's speed changes at `acceleration` (m/s^2 along its motion, negative slowing; a
    float or an array): each follower pushes b = mu_k*M*g/N along the motion whatever the
    path does, so the leader gives b + M a, a pull backwards once M a < -b:
    ((N-1) b + |b + M a| - |mu_k M g + M a|) / (mu_k M g), 2 (|a|/(mu_k g) - 1/N) for
    -mu_k g < a < -b/M, 0 while it speeds up or slows more gently."""
    x = acceleration / (mu_k * gravity)
    return (count - 1) / count + abs(1.0 / count + x) - abs(1.0 + x)


def braking_deceleration(internal: float, mu_k: float, gravity: float, count: int) -> float:
    """The deceleration (m/s^2) at which `braking_internal_force` is `internal`, below 2 (1 -
    1/N): mu_k g (internal/2 + 1/N)."""
    return mu_k * gravity * (internal / 2.0 + 1.0 / count)


def predicted(
    *,
    mass: float,
    mu_k: float,
    mu_v: float,
    gravity: float,
    count: int,
    gain: float,
    speed: float,
) -> dict[str, float]:
    """The paper's predictions: `boost`, `phi`, `friction`, `speed` (the leader's),
    `timestep_bound` and `amplification`."""
    return {
        "boost": boost(mu_k, mass, gravity, count),
        "phi": phi(mu_k, mass, gravity, count),
        "friction": friction(mu_k, mass, gravity),
        "speed": speed,
        "timestep_bound": timestep_bound(count, speed, mu_k, gravity),
        "amplification": amplification(mu_v, gain, count),
    }


def predictions(scenario: Mapping[str, str]) -> dict[str, float]:
    """`predicted` for a scenario given as a log's dotted-key metadata (every value a
    string; the analysis reads a log's resolved team instead,
    `coop_manip.evaluation.analysis.team_predictions`)."""
    return predicted(
        mass=float(scenario["object.mass"]),
        mu_k=float(scenario["object.mu_k"]),
        mu_v=float(scenario["object.mu_v"]),
        gravity=float(scenario["sim.gravity"]),
        count=int(scenario["robots.count"]),
        gain=float(scenario["followers.gain"]),
        speed=float(scenario["leader.speed"]),
    )
