"""The envelope: teams of any size on the paper's paths, and the figures that judge them.

    overrides = cell_overrides(20, "rectangle", "square")     # scenario keys of one cell
    result = simulate(load_scenario("cb-ants", overrides), out="runs/cell.mcap")
    figures = envelope_figures(read_log("runs/cell.mcap"))   # after settling
    missed = missed_targets(figures, 20)                     # {} where the cell meets them

A cell is a robot count N, a path (`line`, `circle`, the paper's `square`) and a shape. Its
object grows with the team: its outline is scaled so that N robots fit around its rim (2.6
robot radii apart, 4.2 on the L-shape), and its mass follows its area at the default slab's
areal density (2 kg on 0.6 m^2), never below the default 2 kg. The robots shrink as N
grows, r = min(0.1, 0.6/sqrt(N)) m, and their mass follows their size (`robots.mass =
"auto"`). From rest the leader alone breaks the object away, so its force limit is
raised to 1.5 mu_k*M*g where 100 N would not do; it alone holds the yaw, so its torque
limit is raised to 0.1 mu_k*M*g times the object's length where 20 N m would not do.
The leader is a full-size 3 kg robot at any N (`LEADER_MASS`), so that its weld carries
that pull.
A P-ANTS cell's platform resists in proportion to its load (RESISTANCE_PER_KG: mu_v = 20 N s/m
on the default 50 kg), and keeps the default K where the bound (N-1)K < mu_v allows it,
scaled down beyond (`p_ants_gain`).
The figures count every tick after SETTLE (corners, stops and restarts included), but for
the shares and the P-ANTS amplification, which the theory gives for a steady leg
(`envelope_figures`); a figure that does not apply to a cell is left out
(`applicable_figures`), and any other that is not finite is a miss (`missed_targets`).
`tools/envelope.py` runs the grid and prints the table; tests/test_envelope.py asserts the
targets on the small cells.
"""

from __future__ import annotations

import math

import numpy as np

from coop_manip.config import theory
from coop_manip.config.laws import AMPLIFICATION, law_named
from coop_manip.config.scenario import DEFAULT_SCENARIO, SCHEMA
from coop_manip.evaluation.logged import team_predictions, team_setup
from coop_manip.record.log import Log

PATHS = ("line", "circle", "square")
SHAPES = ("rectangle", "disc", "piano", "l-shape")
# The seed's MATLAB CB-ANTS path: four legs at (+-0.2, +-0.2) m/s, as waypoints at 0.283 m/s.
SQUARE_WAYPOINTS = "[[-1.5, 1.5], [0.0, 3.0], [1.5, 1.5], [0.0, 0.0]]"
SQUARE_SPEED = 0.283  # m/s, |(0.2, 0.2)|
DURATIONS = {"line": 20.0, "circle": 32.0, "square": 42.0}  # s: a lap of the 1 m circle
SETTLE = 5.0  # s: the figures start here
STEADY = 2.0  # s: a tick is on a steady leg once the reference has cruised this long
STEADY_SPEED = 0.01  # P-ANTS amplification: and the object within 1 % of the reference speed
# Each shape's default size and its perimeter at that size (shapes.shape_outline).
_DEFAULT_SIZE = {
    "rectangle": (1.0, 0.6),
    "disc": (0.4,),
    "piano": (1.5, 1.4),
    "l-shape": (1.0, 0.8),
}
# Rim length per robot, in robot radii: the L's inner corner needs more room.
_SPACING = {"rectangle": 2.6, "disc": 2.6, "piano": 2.6, "l-shape": 4.2}
# The scale issue's targets (envelope_figures' names and ticks): m, relative, degrees, s.
TARGETS = {
    "tracking_rmse": 0.03,  # 0.05 at N = 1000 (LARGE_TEAM_RMSE)
    "share_error": 0.03,
    "yaw_drift_deg": 2.0,
    "internal_force": 0.05,
    "final_error": 0.02,
    "rest_after_s": 3.0,
    "amplification_error": 0.03,  # P-ANTS, magnitude
}
LARGE_TEAM, LARGE_TEAM_RMSE = 1000, 0.05
# The leader is a full-size robot whatever N (robots.mass "auto" at r = 0.1 m): from rest it
# alone pulls up to 1.5 mu_k*M*g, and MuJoCo's weld, whose stiffness scales with the lighter
# body, would stretch by centimetres under kN on a 20 g base (a stick-slip at N = 1000).
LEADER_MASS = 3.0  # kg
# A P-ANTS cell's viscous resistance per kg of its platform: the p-ants scenario's 20 N s/m
# on 50 kg.
RESISTANCE_PER_KG = 0.4  # N s/m/kg
_DEFAULT_AREA = 0.6  # m^2, the default slab's
_DEFAULT_MASS = 2.0  # kg


def robot_radius(count: int) -> float:
    """The robots' radius in a cell of `count` robots, m."""
    return min(0.1, 0.6 / math.sqrt(count))


def p_ants_gain(count: int, mu_v: float | None = None) -> float:
    """K of a P-ANTS cell: the scenario's default where its amplification mu_v/(mu_v-(N-1)K)
    stays within the p-ants scenario's 2.5 ((N-1)K <= 0.6 mu_v: N <= 4 at K = 4, mu_v = 20),
    else mu_v/(2(N-1)): the team then doubles the leader's push for any larger N (nearer the
    bound (N-1)K < mu_v the ratio is ill-conditioned: at 5.7, a 0.3 N lag of the leader's
    8 N read as -3 %). `mu_v`: the cell's (default: the schema's)."""
    gain = SCHEMA["followers.gain"].default
    mu_v = SCHEMA["object.mu_v"].default if mu_v is None else mu_v
    if theory.p_ants_push(gain, count) <= 0.6 * mu_v:
        return gain
    return mu_v / (2.0 * (count - 1))


def cell_overrides(
    count: int, shape: str, path: str, *, scheme: str = DEFAULT_SCENARIO, com_offset: float = 0.0
) -> list[str]:
    """Scenario overrides (for `load_scenario(scheme, ...)`) of one envelope cell. `scheme`
    is the built-in scenario named after its law: a law whose theory is the amplification
    (P-ANTS) gets the rolling platform's cell.

    `com_offset`: the object's centre of mass off its outline's centroid by this fraction of
    its length, along (1, 1)/sqrt(2) in its frame (0: at the centroid). The robots' grips
    still balance about the true centre of mass where `balanced` placement fits (Assumption
    3 is the placement's), but every robot's own estimate of its grip r_i is measured from
    the centroid, and so wrong by that offset."""
    if not (math.isfinite(com_offset) and 0.0 <= com_offset <= 0.25):
        raise ValueError(f"com_offset must be within [0, 0.25] of the length, got {com_offset}")
    from coop_manip.geometry import shapes  # numpy geometry, only when a cell is built

    if shape not in SHAPES:
        raise ValueError(f"shape must be one of {', '.join(SHAPES)}, got {shape!r}")
    if path not in PATHS:
        raise ValueError(f"path must be one of {', '.join(PATHS)}, got {path!r}")
    if count < 2:
        raise ValueError(f"a cell needs at least 2 robots, got {count}")
    radius = robot_radius(count)
    size = _DEFAULT_SIZE[shape]
    outline = shapes.shape_outline(shape, size, sides=6, vertices=np.zeros((0, 2)))
    perimeter = float(np.sum(np.linalg.norm(np.roll(outline, -1, axis=0) - outline, axis=1)))
    scale = max(1.0, count * _SPACING[shape] * radius / perimeter)
    area = abs(_area(outline)) * scale**2
    mass = max(_DEFAULT_MASS, _DEFAULT_MASS * area / _DEFAULT_AREA)
    law = law_named(scheme)
    viscous = law is not None and law.prediction == AMPLIFICATION
    if viscous:
        mass *= 25.0  # the P-ANTS slab: 50 kg at the default size
        # and its casters' rolling resistance follows their load, as the floor's friction
        # does: the default platform's 20 N s/m per 50 kg, so that the platform's time
        # constant M/mu_v stays 2.5 s (at the default 20 N s/m a 12 t object's was 600 s,
        # and no leg of the square came near the steady state the amplification is about)
        mu_v = RESISTANCE_PER_KG * mass
    extent = scale * max(size)
    # From rest the leader alone breaks the object away (a rigid object held by static
    # friction passes no tug to the followers until it moves): it needs mu_k*M*g along any
    # one motor axis. A stronger leader, not a different law: the others keep 100 N.
    friction = theory.friction(SCHEMA["object.mu_k"].default, mass, SCHEMA["sim.gravity"].default)
    force_limit = max(SCHEMA["robots.max_force"].default, 1.5 * friction)
    # and it alone holds the yaw (T_1, Assumption 2) against the grip's and the corners'
    # torques, which grow with the friction times the object's size.
    torque_limit = max(SCHEMA["robots.max_torque"].default, 0.1 * friction * extent)
    overrides = [
        f"robots.count={count}",
        f"robots.radius={radius:.6g}",
        f"object.shape={shape}",
        f"object.size=[{', '.join(f'{scale * s:.6g}' for s in size)}]",
        f"object.mass={mass:.6g}",
        f"robots.max_force={force_limit:.6g}",
        f"robots.max_torque={torque_limit:.6g}",
        f"leader.mass={LEADER_MASS:g}",
        f"object.skid_spacing={max(0.25, extent / 12.0):.6g}",
        f"sim.duration={DURATIONS[path]:g}",
        "log.foxglove=false",
    ]
    if viscous:
        overrides += [f"object.mu_v={mu_v:.6g}", f"followers.gain={p_ants_gain(count, mu_v):.9g}"]
    if com_offset > 0.0:
        along = com_offset * extent / math.sqrt(2.0)
        overrides.append(f"object.com_offset=[{along:.6g}, {along:.6g}]")
    overrides.insert(2, f"robots.placement={_placement(overrides, scheme)}")
    if path == "circle":
        overrides.append("leader.trajectory=circle")
    elif path == "square":
        overrides += [
            "leader.trajectory=waypoints",
            f"leader.waypoints={SQUARE_WAYPOINTS}",
            f"leader.speed={SQUARE_SPEED}",
        ]
    return overrides


def _placement(overrides: list[str], scheme: str) -> str:
    """`balanced` where it fits (the followers' grips balance about the centre, Assumption
    3 on any shape: equal shares then turn nothing; uniform spacing put the L's 6 % of its
    radius off), else `uniform` (2 robots; 4, whose spacing would have to vary more than
    twofold; 8 on the L, whose bases it would crowd)."""
    from coop_manip.config.scenario import load_scenario
    from coop_manip.world.scene import placement_fits

    balanced = load_scenario(scheme, [*overrides, "robots.placement=balanced"])
    return "balanced" if placement_fits(balanced) else "uniform"


def _area(outline: np.ndarray) -> float:
    x, y = outline[:, 0], outline[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def _amplification_error(
    predicted: float,
    steady: np.ndarray,
    object_velocity: np.ndarray,
    reference_velocity: np.ndarray,
    force: np.ndarray,
) -> float:
    """P-ANTS: the team's force along the motion over the leader's, against
    mu_v/(mu_v-(N-1)K) (relative), on the `steady` ticks where the object also moves within
    STEADY_SPEED of the reference speed (the ratio is a steady state's, M a = 0). Along the
    motion, where the theory applies: on a curve the centripetal part of the forces is not
    what P-ANTS amplifies. NaN where no steady tick is at the reference speed, where the
    leader pushes nothing, or past the bound (N-1)K >= mu_v (no finite prediction): each a
    miss of a figure that applies (`missed_targets`). `predicted`: mu_v/(mu_v-(N-1)K)."""
    if predicted == math.inf:
        return math.nan
    speed = np.hypot(*object_velocity.T)
    reference = np.hypot(*reference_velocity.T)
    steady = steady & (np.abs(speed - reference) <= STEADY_SPEED * reference)
    if not steady.any():
        return math.nan
    velocity = object_velocity[steady]
    direction = velocity / np.maximum(np.linalg.norm(velocity, axis=1), 1e-12)[:, None]
    along = np.einsum("tnk,tk->tn", force[steady], direction)  # (T, N)
    leader = along[:, 0].mean()  # the leader is robot 1 in the envelope's cells
    return float(along.sum(axis=1).mean() / leader / predicted - 1.0) if leader > 0 else math.nan


def _ticks(log: Log) -> int:
    """The ticks the object, reference and robot channels share (a cut log may hold one
    more of one channel than of another)."""
    return min(len(log.object["t"]), len(log.reference["t"]), len(log.robots["t"]))


def steady_mask(log: Log) -> np.ndarray:
    """Ticks on steady legs: after SETTLE, with the reference cruising at the desired speed
    for at least STEADY seconds (from the reference path alone, over the ticks the log's
    channels share)."""
    ticks = _ticks(log)
    t = log.reference["t"][:ticks]
    speed = team_setup(log).leader.speed
    reference = np.hypot(*log.reference["velocity"][:ticks].T)
    cruising = np.abs(reference - speed) < 1e-6 * speed
    since = np.full(len(t), -np.inf)
    start = None
    for i, on in enumerate(cruising.tolist()):
        if not on:
            start = None
            continue
        start = t[i] if start is None else start
        since[i] = t[i] - start
    return (t >= SETTLE) & (since >= STEADY)


# envelope_figures' figures by the ticks they count: every settled tick (t >= SETTLE:
# corners, stops and restarts included); the steady legs only (steady_mask), where the
# theory's steady state holds; the path's stop (the end of the run).
SETTLED_FIGURES = (
    "tracking_rmse",
    "tracking_max",
    "yaw_drift_deg",
    "internal_force",
    "internal_force_peak",
)
STEADY_FIGURES = ("share_error", "amplification_error")
STOP_FIGURES = ("final_error", "rest_after_s")


def applicable_figures(log: Log) -> frozenset[str]:
    """The figures of `envelope_figures` that apply to a run, from its scenario and its
    reference path alone, never from what the team did:

    - none if the run ends before SETTLE (nothing settled to judge);
    - `tracking_rmse`, `tracking_max`: always; `yaw_drift_deg` unless the object turns with
      the path (leader.yaw_mode = path);
    - `internal_force`, `internal_force_peak`: CB-ANTS (P-ANTS' followers push with the
      motion, K v each, against no friction to share);
    - `share_error` (CB-ANTS), `amplification_error` (P-ANTS): where the path has a steady
      leg (`steady_mask`);
    - `final_error`, `rest_after_s`: a path that stops (`waypoints`), whether or not the
      run lasts until it does.

    A figure that applies and has no tick to measure it on is NaN, a miss (`missed_targets`);
    one that does not apply is left out of the figures."""
    ticks = _ticks(log)
    if not ticks or not (log.reference["t"][:ticks] >= SETTLE).any():
        return frozenset()
    lead = (setup := team_setup(log)).leader
    names = {"tracking_rmse", "tracking_max"}
    if lead.yaw_mode != "path":
        names.add("yaw_drift_deg")
    law = law_named(setup.followers.law)
    steady = bool(steady_mask(log).any())
    own = set(law.envelope) if law is not None else set()  # the law's own figures
    names |= own if steady else own - set(STEADY_FIGURES)
    if lead.trajectory == "waypoints":
        names |= set(STOP_FIGURES)
    return frozenset(names)


def targets_for(count: int) -> dict[str, float]:
    """TARGETS for a cell of `count` robots (the tracking RMSE's 5 cm at LARGE_TEAM)."""
    targets = dict(TARGETS)
    if count >= LARGE_TEAM:
        targets["tracking_rmse"] = LARGE_TEAM_RMSE
    return targets


def missed_targets(figures: dict[str, float], count: int) -> dict[str, float]:
    """The figures of a cell of `count` robots that miss their TARGETS (`targets_for`).

    `figures` holds the figures that apply to the cell (`envelope_figures` leaves out those
    that do not: `applicable_figures`); every one of them with a target is judged, and
    misses unless it is finite and within its target: inf (never at rest) is a miss, and so
    is NaN (a figure that applies with no tick to measure it on, e.g. a P-ANTS amplification
    with no steady tick at the reference speed). A figure absent does not apply: no miss.
    Other keys (the figures with no target, a table row's own) are ignored."""
    return {
        name: figures[name]
        for name, target in targets_for(count).items()
        if name in figures and not (math.isfinite(figures[name]) and abs(figures[name]) <= target)
    }


def envelope_figures(log: Log) -> dict[str, float]:
    """The figures of one cell, from its log: those that apply to it (`applicable_figures`),
    over the ticks the log's channels share. Over every settled tick (t >= SETTLE, the
    square's corners, stops and restarts included):

    - `tracking_rmse`: the centre's distance to the reference, RMS, m;
    - `tracking_max`: its largest, m (reported, no target);
    - `yaw_drift_deg`: the largest |yaw - initial yaw|, degrees;
    - `internal_force` (CB-ANTS): the mean of sum |F_i| - |sum F_i| over mu_k*M*g;
    - `internal_force_peak` (CB-ANTS): its largest over mu_k*M*g (reported, no target).

    On steady legs only (`steady_mask`: the reference cruising for STEADY s), where the
    theory's steady state holds:

    - `share_error` (CB-ANTS): the worst follower's mean wrist-force magnitude against
      mu_k*M*g/N (relative; the robots that follow on every steady tick);
    - `amplification_error` (P-ANTS): the team's force along the motion over the leader's,
      against mu_v/(mu_v-(N-1)K), on the steady ticks with the object within STEADY_SPEED
      of the reference speed.

    For a path that stops: `final_error`, the centre's distance to its end at the last
    tick, m; `rest_after_s`, how long after the reference stopped the object came to rest
    (below 1 mm/s for good; inf if it never did, or the run ends before the reference
    stops).

    NaN: a figure that applies with no tick to measure it on (a miss, `missed_targets`).
    """
    names = applicable_figures(log)
    if not names:
        return {}
    predicted = team_predictions(team_setup(log))
    friction, boost = predicted["friction"], predicted["boost"]
    ticks = _ticks(log)
    obj, robots = log.object, log.robots
    t = obj["t"][:ticks]
    position, velocity = obj["position"][:ticks], obj["velocity"][:ticks]
    reference_velocity = log.reference["velocity"][:ticks]
    after = t >= SETTLE
    error = np.hypot(*(position - log.reference["position"][:ticks]).T)
    steady = steady_mask(log)
    force = robots["force_measured"][:ticks]  # (T, N, 2)
    magnitude = np.hypot(force[..., 0], force[..., 1])
    figures = {
        "tracking_rmse": float(np.sqrt(np.mean(error[after] ** 2))),
        "tracking_max": float(np.max(error[after])),
    }
    if "yaw_drift_deg" in names:
        yaw = obj["yaw"][:ticks]
        figures["yaw_drift_deg"] = float(np.degrees(np.max(np.abs(yaw[after] - yaw[0]))))
    if "internal_force" in names:
        internal = magnitude[after].sum(axis=1) - np.hypot(*force[after].sum(axis=1).T)
        figures["internal_force"] = float(internal.mean() / friction)
        figures["internal_force_peak"] = float(internal.max() / friction)
    if "share_error" in names:
        # the robots that follow on every steady tick (a detached or failed one pushes nothing)
        pushing = (robots["role"][:ticks][steady] == "follower").all(axis=0)
        share = magnitude[steady][:, pushing].mean(axis=0)
        figures["share_error"] = (
            float(np.max(np.abs(share - boost)) / boost) if share.size else math.nan
        )
    if "amplification_error" in names:
        figures["amplification_error"] = _amplification_error(
            predicted["amplification"], steady, velocity, reference_velocity, force
        )
    if "final_error" in names:
        figures["final_error"] = float(error[-1])
        reference_speed = np.hypot(*reference_velocity.T)
        moving = np.flatnonzero(reference_speed > 0)
        stopped = t[moving[-1] + 1] if len(moving) and moving[-1] + 1 < len(t) else math.inf
        speed = np.hypot(*velocity.T)
        resting = (t >= stopped) & (speed < 1e-3)
        # at rest from some tick on, to the end of the run
        moving_after = np.flatnonzero(~resting & (t >= stopped))
        if not resting[-1]:
            rest = math.inf
        elif len(moving_after):
            rest = float(t[moving_after[-1] + 1] - stopped)
        else:
            rest = 0.0
        figures["rest_after_s"] = float(rest)
    return figures
