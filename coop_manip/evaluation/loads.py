"""The load table: the envelope's cells with the load a user brings, on the paper's square.

    overrides = load_overrides(20, 0.01, mu_k=0.05, speed=0.2)       # a 12 g slab on ice
    result = simulate(load_scenario("cb-ants", overrides), out="runs/cell.mcap")
    missed = missed_targets(envelope_figures(read_log("runs/cell.mcap")), 20)

A load cell is an envelope cell (`envelope.cell_overrides`: N robots around the object's
rim, the paper's square) whose object's mass is a multiple of the team's own robot mass
(`team_mass`), with its own floor friction mu_k and leader speed (CB-ANTS), or its own
platform time constant M/mu_v (P-ANTS). The force limits are the robots' defaults where
they suffice, else the least the physics needs (`force_limits`), times `limit_factor`: a cell
with limits 10 or 100 times larger must meet the same targets (no gain follows a limit).
`tools/envelope.py --loads` runs the table; tests/test_loads.py asserts the targets on a
sample of its cells.
"""

from __future__ import annotations

import math

from coop_manip.config import theory
from coop_manip.config.laws import CB_ANTS, P_ANTS, SHARE, law_named
from coop_manip.config.scenario import SCHEMA

# The axes: the object's mass over the team's robot mass, the floor's mu_k, the
# leader's speed (m/s), and for P-ANTS the platform's mass ratio and time constant M/mu_v (s).
MASS_RATIOS = (0.01, 0.1, 1.0, 10.0, 100.0)
FRICTIONS = (0.05, 0.3, 1.0)
SPEEDS = (0.05, 0.2, 0.5)
PLATFORM_RATIOS = (0.1, 1.0, 10.0, 100.0)
TIME_CONSTANTS = (0.25, 2.5, 25.0)
COUNTS = (4, 20, 100, 1000)
PLATFORM_COUNTS = (4, 20, 100)
# At N = 1000 the mass axis alone, at these:
LARGE_TEAM_FRICTION, LARGE_TEAM_SPEED = 0.3, 0.2
# The square's length (envelope.SQUARE_WAYPOINTS from the origin: four legs of 1.5 sqrt(2) m)
# and the time a run goes on after the leader's reference stops at its last waypoint.
SQUARE_LENGTH = 4 * 1.5 * math.sqrt(2.0)  # m
AFTER_STOP = 12.0  # s: the envelope's 42 s square at 0.283 m/s
# A cell's run lasts SQUARE_LENGTH / speed + AFTER_STOP: the square at its cruising speed,
# then 12 s. Each leg's ramps (leader.acceleration, 0.2 m/s^2) add speed/acceleration to it,
# so at 0.5 m/s the path stops 2 s before the run ends: a stop not at rest by then is a miss.
# The least force the physics needs, as a multiple of what the friction or the resistance
# takes: the leader alone breaks the object away from rest and takes it round the square's
# corners, where its velocity turns through 90 degrees (the envelope's 1.5 mu_k M g).
FORCE_MARGIN = 1.5
# The leader alone holds the yaw against the grips' and the corners' torques, which grow with
# the friction times the object's size (the envelope's 0.1 mu_k M g L).
TORQUE_PER_FRICTION_LENGTH = 0.1


def team_mass(overrides: list[str], scheme: str = CB_ANTS.name) -> float:
    """The team's robot mass (the leader's base and every follower's), kg, of a cell."""
    from coop_manip.config.automatic import team_robot_mass
    from coop_manip.config.scenario import load_scenario

    return team_robot_mass(load_scenario(scheme, overrides))


def force_limits(
    resistance: float, extent: float, limit_factor: float = 1.0
) -> tuple[float, float]:
    """robots.max_force (N, per motor axis) and robots.max_torque (N m) of a cell whose load
    resists with `resistance` N at the leader's speed (mu_k M g on the floor, mu_v |v| on a
    platform) and whose object is `extent` m long: the defaults where they suffice, else
    FORCE_MARGIN times the resistance and TORQUE_PER_FRICTION_LENGTH times it times the
    length; both times `limit_factor`."""
    force = max(SCHEMA["robots.max_force"].default, FORCE_MARGIN * resistance)
    torque = max(
        SCHEMA["robots.max_torque"].default, TORQUE_PER_FRICTION_LENGTH * resistance * extent
    )
    return force * limit_factor, torque * limit_factor


def load_overrides(
    count: int,
    mass_ratio: float,
    *,
    shape: str = "rectangle",
    scheme: str = CB_ANTS.name,
    mu_k: float | None = None,
    speed: float = LARGE_TEAM_SPEED,
    time_constant: float | None = None,
    limit_factor: float = 1.0,
) -> list[str]:
    """Scenario overrides (for `load_scenario(scheme, ...)`) of one load cell.

    CB-ANTS (`scheme` cb-ants): the object `mass_ratio` times the team's robot mass on a floor
    of `mu_k`, the leader at `speed` m/s. P-ANTS: the platform `mass_ratio` times the team's
    mass with the resistance mu_v = M/`time_constant`, K the envelope's (`p_ants_gain`: the
    default where (N-1)K < mu_v allows it)."""
    from coop_manip.evaluation.envelope import cell_overrides, p_ants_gain

    for name, value in (("mass_ratio", mass_ratio), ("speed", speed)):
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f"{name} must be a positive number, got {value}")
    if not (math.isfinite(limit_factor) and limit_factor >= 1.0):
        raise ValueError(f"limit_factor must be at least 1, got {limit_factor}")
    law = law_named(scheme)
    if law is CB_ANTS:
        if mu_k is None or time_constant is not None:
            raise ValueError("a CB-ANTS load cell takes mu_k and no time_constant")
        if not (math.isfinite(mu_k) and mu_k > 0):
            raise ValueError(f"mu_k must be a positive number, got {mu_k}")
    elif law is P_ANTS:
        if time_constant is None or mu_k is not None:
            raise ValueError("a P-ANTS load cell takes time_constant and no mu_k")
        if not (math.isfinite(time_constant) and time_constant > 0):
            raise ValueError(f"time_constant must be a positive number, got {time_constant}")
    else:
        raise ValueError(f"scheme must be cb-ants or p-ants, got {scheme!r}")
    from coop_manip.config.automatic import team_robot_mass
    from coop_manip.config.scenario import load_scenario

    base = cell_overrides(count, shape, "square", scheme=scheme)
    cell = load_scenario(scheme, base)
    mass = mass_ratio * team_robot_mass(cell)
    extent = max(cell.object.size)
    gravity = SCHEMA["sim.gravity"].default
    overrides = [*base, f"object.mass={mass:.6g}", f"leader.speed={speed:g}"]
    if law is CB_ANTS:
        resistance = mu_k * mass * gravity
        overrides.append(f"object.mu_k={mu_k:g}")
    else:
        mu_v = mass / time_constant
        # the platform's casters still take the envelope's friction to turn it, and the leader
        # alone sets it going against its inertia: the envelope's limits on that mass too
        resistance = max(mu_v * speed, SCHEMA["object.mu_k"].default * mass * gravity)
        overrides += [f"object.mu_v={mu_v:.6g}", f"followers.gain={p_ants_gain(count, mu_v):.9g}"]
    force, torque = force_limits(resistance, extent, limit_factor)
    overrides += [
        f"robots.max_force={force:.6g}",
        f"robots.max_torque={torque:.6g}",
        f"sim.duration={SQUARE_LENGTH / speed + AFTER_STOP:.6g}",
    ]
    # each key once: the cell's own values replace the envelope cell's
    last = {item.split("=", 1)[0]: item for item in overrides}
    return [item for item in overrides if last[item.split("=", 1)[0]] is item]


def load_cells(
    *, counts: tuple[int, ...] = COUNTS, platform_counts: tuple[int, ...] = PLATFORM_COUNTS
) -> list[tuple[str, int, str, float, float, float]]:
    """The table's cells: (scheme, N, shape, mass ratio, mu_k or M/mu_v, speed)."""
    cells = []
    for count in counts:
        frictions = (LARGE_TEAM_FRICTION,) if count >= 1000 else FRICTIONS
        speeds = (LARGE_TEAM_SPEED,) if count >= 1000 else SPEEDS
        shapes = ("rectangle", "l-shape") if count == 20 else ("rectangle",)
        for shape in shapes:
            for ratio in MASS_RATIOS:
                for mu_k in frictions:
                    for speed in speeds:
                        cells.append((CB_ANTS.name, count, shape, ratio, mu_k, speed))
    for count in platform_counts:
        shapes = ("rectangle", "l-shape") if count == 20 else ("rectangle",)
        for shape in shapes:
            for ratio in PLATFORM_RATIOS:
                for tau in TIME_CONSTANTS:
                    cells.append((P_ANTS.name, count, shape, ratio, tau, LARGE_TEAM_SPEED))
    return cells


def cell_load_overrides(
    cell: tuple[str, int, str, float, float, float], limit_factor: float = 1.0
) -> list[str]:
    """`load_overrides` of one of `load_cells`' cells."""
    scheme, count, shape, ratio, axis, speed = cell
    axes = {"mu_k": axis} if law_named(scheme) is CB_ANTS else {"time_constant": axis}
    return load_overrides(
        count, ratio, shape=shape, scheme=scheme, speed=speed, limit_factor=limit_factor, **axes
    )


def braking_internal_force(log) -> float:
    """The mean internal force (over mu_k*M*g, every tick after SETTLE) that CB-ANTS itself
    forces where the path slows down faster than friction's share: each follower pushes its
    boost b = mu_k*M*g/N along the motion whatever the path does, so while the reference
    decelerates at a the leader must give b + M a, a pull backwards once M a < -b, against
    its N - 1 followers: sum |F_i| - |sum F_i| = (N-1) b + |b + M a| - |mu_k M g + M a|,
    2 (|a|/(mu_k g) - 1/N) of mu_k*M*g for -mu_k g < a < -b/M. `a` is the reference's
    acceleration along its motion (d|v_ref|/dt, from the log's reference). 0 where the path
    never slows faster than that (a line, a circle; leader.acceleration <= mu_k g/N); NaN
    for a log with no tick after SETTLE, or a law whose followers push no share or not on
    the floor."""
    sc = log.scenario
    return _braking(sc, log.reference["t"], log.reference["velocity"])


def path_braking(scenario) -> float:
    """`braking_internal_force` from a scenario before it runs: its leader's reference path
    sampled at its log rate over its duration."""
    import numpy as np

    from coop_manip.agents.trajectory import leader_trajectory

    path = leader_trajectory(scenario.leader)
    t = np.arange(0.0, scenario.sim.duration, 1.0 / scenario.log.rate)
    velocity = np.array([path.reference_xy(float(x))[2:4] for x in t]).reshape(-1, 2)
    return _braking(scenario.flat(), t, velocity)


def _braking(sc, t, velocity) -> float:
    """`braking_internal_force` on the reference's times `t` and velocities (T, 2)."""
    import numpy as np

    from coop_manip.evaluation.envelope import SETTLE

    law = law_named(sc.get("followers.law"))
    if law is None or law.prediction != SHARE or sc.get("object.support", "floor") != "floor":
        return math.nan
    after = t >= SETTLE
    if len(t) < 2 or not after.any():
        return math.nan
    speed = np.hypot(*np.asarray(velocity).T)
    along = np.gradient(speed, t)  # the reference's acceleration along its motion
    internal = theory.braking_internal_force(
        along, float(sc["object.mu_k"]), float(sc["sim.gravity"]), int(sc["robots.count"])
    )
    internal = np.where(speed > 0.0, internal, 0.0)  # at rest nothing pushes
    return max(0.0, float(internal[after].mean()))  # >= 0 but for rounding


def read_rows(path) -> list[dict]:
    """The rows `tools/envelope.py --loads --json` wrote: each cell a tuple, each "inf" and
    "nan" a float again."""
    import json
    from pathlib import Path

    rows = json.loads(Path(path).read_text())
    for row in rows:
        row["cell"] = tuple(row["cell"])
        for key, value in list(row.items()):
            if isinstance(value, str) and value in ("inf", "-inf", "nan"):
                row[key] = float(value)
    return rows


def add_braking(rows: list[dict], extra: tuple[str, ...] = ()) -> None:
    """Each CB-ANTS row's `braking`: its path's own braking floor (`path_braking`) on its
    cell's scenario with the run's `extra` overrides."""
    from coop_manip.config.scenario import load_scenario

    for row in rows:
        if law_named(row["cell"][0]) is CB_ANTS:
            overrides = [*cell_load_overrides(row["cell"]), *extra]
            row["braking"] = path_braking(load_scenario(CB_ANTS.name, overrides))


def braking_only(row: dict) -> bool:
    """Whether a row (a run's status and figures, its `braking` from `add_braking`) misses
    the internal force's target alone, and by no more than its path's own braking forces:
    the cell's own excess over that floor within the target."""
    from coop_manip.evaluation.envelope import TARGETS, missed_targets

    floor = row.get("braking", math.nan)
    if row["status"] != "ok" or not math.isfinite(floor):
        return False
    missed = missed_targets(row, row["cell"][1])
    excess = row.get("internal_force", math.nan) - floor
    return set(missed) == {"internal_force"} and excess <= TARGETS["internal_force"]
