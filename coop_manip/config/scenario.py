"""Scenario configuration: load a scenario, apply ``--set`` overrides, validate, freeze.

Usage::

    from coop_manip.config.scenario import ScenarioError, load_scenario

    sc = load_scenario("p-ants", ["robots.count=8", "object.shape=disc"], seed=3)
    sc.robots.count        # 8
    sc.object.size         # (0.4,): the per-shape default
    sc.flat()["seed"]      # '3'
    text = sc.to_toml()    # fully resolved TOML; load_scenario() reads it back

A source is a built-in name (see ``builtin_scenarios()``) or a path to a TOML file (anything
ending in ``.toml`` or an existing file). A file may start from a built-in with a top-level
``base = "p-ants"``. Precedence, lowest first: ``SCHEMA`` defaults < base built-in < file <
``--set key=value`` overrides < the ``seed`` argument. Every user-facing problem raises
``ScenarioError`` with a one-line message that names the key.

``SCHEMA`` is the single source of truth for keys, types, defaults, units and constraints;
``docs/scenario-keys.md`` is ``schema_markdown()`` (regenerate it with
``python -m coop_manip.config.scenario > docs/scenario-keys.md``; a test checks it has not drifted).
"""

from __future__ import annotations

import datetime as _dt
import difflib
import math
import numbers
import os
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from importlib import resources
from types import MappingProxyType
from typing import Any

from coop_manip.config.laws import CB_ANTS, LAWS

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

__all__ = [
    "SCHEMA",
    "FollowersConfig",
    "Key",
    "LeaderConfig",
    "LogConfig",
    "ObjectConfig",
    "RobotsConfig",
    "Scenario",
    "ScenarioError",
    "SimConfig",
    "builtin_scenarios",
    "load_scenario",
    "parse_toml",
    "schema_markdown",
]


class ScenarioError(ValueError):
    """A problem with a scenario, its file or an override; the message is a single line."""

    def __init__(self, message: str) -> None:
        super().__init__(" ".join(str(message).split()))


# --------------------------------------------------------------------------------------------
# Formatting
# --------------------------------------------------------------------------------------------


def _bound(b: float) -> str:
    return str(b) if isinstance(b, int) else repr(float(b))


def _show(value: Any, limit: int = 80) -> str:
    """A value as it appears in an error message (strings quoted, booleans as TOML)."""
    if isinstance(value, str):
        text = repr(value)
    elif isinstance(value, bool):
        text = "true" if value else "false"
    elif isinstance(value, (list, tuple)):
        text = "[" + ", ".join(_show(v, limit) for v in value) + "]"
    elif isinstance(value, Mapping):
        text = "{" + ", ".join(f"{k} = {_show(v, limit)}" for k, v in value.items()) + "}"
    elif isinstance(value, (_dt.date, _dt.time)):
        text = value.isoformat()
    else:
        text = repr(value) if isinstance(value, float) else str(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _flat_str(value: Any) -> str:
    if isinstance(value, str):
        return value
    return _toml(value)


def _toml(value: Any) -> str:
    """A resolved value as a TOML literal."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return _toml_str(value)
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, int):
        return str(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    if isinstance(value, Mapping):
        return "{" + ", ".join(f"{k} = {_toml(v)}" for k, v in value.items()) + "}"
    raise TypeError(f"cannot write {value!r} as TOML")  # pragma: no cover


_TOML_ESCAPES = {'"': '\\"', "\\": "\\\\", "\b": "\\b", "\t": "\\t", "\n": "\\n"}
_TOML_ESCAPES.update({"\f": "\\f", "\r": "\\r"})


def _toml_str(s: str) -> str:
    out = []
    for ch in s:
        if ch in _TOML_ESCAPES:
            out.append(_TOML_ESCAPES[ch])
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04x}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


# --------------------------------------------------------------------------------------------
# Schema
# --------------------------------------------------------------------------------------------

INT, FLOAT, STR, BOOL, FLOATS, POINTS = "int", "float", "str", "bool", "list[float]", "list[[x, y]]"
TABLES = "list[table]"
AUTO = "auto"
DEFAULT_SCENARIO = "cb-ants"  # the built-in scenario a run, a sweep or an environment starts from
MAX_VERTICES = 1000  # object.vertices, as object.sides
MAX_STEPS = 1e9  # sim.duration / sim.timestep: days of wall time at N = 4
# The settling before a run (scene.SETTLE_TIME, at sim.timestep or at least SETTLE_STEP): its
# steps count towards MAX_STEPS. Kept here, beside the check, and asserted equal in scene.py.
SETTLE_TIME = 0.3  # s
SETTLE_STEP = 1e-4  # s
# Finite ends for what physics and float64 carry (every documented range is checked by
# tests/test_ranges.py, which walks each key's edges).
MIN_TIMESTEP = 1e-9  # s; shorter steps are refused, and 1e-9 s allows at most 1 s (MAX_STEPS)
MAX_DURATION = 1e6  # s
MAX_ROBOTS = 10000
MAX_SEED = 2**63 - 1
MAX_COORDINATE = 10000  # m: positions, sizes and outlines (a world 20 km across)
MAX_GAIN = 1e6  # the gains' largest value, in their own units
MIN_RATE = 1e-3  # Hz: the slowest rate (a nonzero control.rate, log.foxglove_rate too)
MAX_RATE = 1e9  # Hz: 1/MIN_TIMESTEP; a rate is also <= 1/sim.timestep
MAX_HELD = 2e6  # readings or messages held in memory for a delay (sensing, comm)
# MuJoCo refuses a moving body's mass or inertia below mjMINVAL (1e-15); the object's are
# refused at load below this (with a margin for the skids' and casters' share).
MIN_INERTIA = 1e-12
AUTO_FLOAT = "float or auto"  # a number, or "auto": derived from the rest of the scenario


class Table(Mapping):
    """One entry of a list-of-tables key (a hand-over, a fault event): a frozen, hashable
    mapping whose fields are also attributes (``event.t``, ``event["t"]``)."""

    __slots__ = ("_items",)

    def __init__(self, items: Mapping[str, Any]) -> None:
        object.__setattr__(self, "_items", tuple(items.items()))

    def __getitem__(self, name: str) -> Any:
        for key, value in self._items:
            if key == name:
                return value
        raise KeyError(name)

    def __getattr__(self, name: str) -> Any:
        try:
            return self[name]
        except KeyError:
            raise AttributeError(name) from None

    def __setattr__(self, name: str, value: Any) -> None:
        raise AttributeError("Table is read-only")

    def __iter__(self):
        return (key for key, _ in self._items)

    def __len__(self) -> int:
        return len(self._items)

    def __hash__(self) -> int:
        return hash(self._items)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Mapping) and dict(self._items) == dict(other.items())

    def __repr__(self) -> str:
        return "Table(" + ", ".join(f"{k}={v!r}" for k, v in self._items) + ")"


@dataclass(frozen=True)
class Key:
    """One scenario key: type, default, unit, meaning and constraint.

    ``type`` is one of ``int``, ``float``, ``str``, ``bool``, ``list[float]`` (each element
    range-checked) or ``list[[x, y]]``. ``choices`` applies to strings; ``min``/``max`` to
    numbers, exclusive when ``min_open``/``max_open``. ``note`` describes a cross-field check.
    """

    type: str
    default: Any
    doc: str
    unit: str = ""
    choices: tuple[str, ...] = ()
    min: float | None = None
    max: float | None = None
    min_open: bool = False
    max_open: bool = False
    note: str = ""
    fields: tuple[tuple[str, Key], ...] = ()  # for list[table]: each table's fields
    least: float | None = None  # a nonzero value must be >= least (0: off, or every step)

    def allowed(self) -> str:
        """Human-readable constraint, as shown in the docs."""
        parts: list[str] = []
        if self.choices:
            parts.append(", ".join(f"`{c}`" for c in self.choices))
        if self.type == BOOL:
            parts.append("`true`, `false`")
        if self.type == AUTO_FLOAT:
            parts.append("`auto` or a number")
        bounds = []
        if self.min is not None:
            bounds.append(f"{'>' if self.min_open else '>='} {_bound(self.min)}")
        if self.max is not None:
            bounds.append(f"{'<' if self.max_open else '<='} {_bound(self.max)}")
        if self.least is not None:
            bounds.append(f"0 or >= {_bound(self.least)}")
        if bounds:
            each = {FLOATS: "each ", POINTS: "each coordinate "}.get(self.type, "")
            parts.append(each + ", ".join(bounds))
        if self.type == POINTS:
            parts.append("at least 1 pair of finite numbers")
        if self.type == TABLES:
            described = []
            for name, field in self.fields:
                allowed = field.allowed()
                described.append(f"`{name}` ({field.type}{': ' + allowed if allowed else ''})")
            parts.append("tables with " + ", ".join(described))
        if self.note:
            parts.append(self.note)
        return "; ".join(parts)


def _key(
    type_: str,
    default: Any,
    doc: str,
    unit: str = "",
    *,
    choices: tuple[str, ...] = (),
    gt: float | None = None,
    ge: float | None = None,
    lt: float | None = None,
    le: float | None = None,
    note: str = "",
    fields: tuple[tuple[str, Key], ...] = (),
    least: float | None = None,
) -> Key:
    return Key(
        fields=fields,
        least=least,
        type=type_,
        default=default,
        doc=doc,
        unit=unit,
        choices=choices,
        min=gt if gt is not None else ge,
        max=lt if lt is not None else le,
        min_open=gt is not None,
        max_open=lt is not None,
        note=note,
    )


# shape -> (default size, what the values mean)
_SHAPE_SIZES: Mapping[str, tuple[tuple[float, ...], str]] = MappingProxyType(
    {
        "rectangle": ((1.0, 0.6), "[length, width]"),
        "disc": ((0.4,), "[radius]"),
        "piano": ((1.5, 1.4), "[length, width]"),
        "polygon": ((0.5,), "[circumradius] (a regular polygon with object.sides sides)"),
        "l-shape": ((1.0, 0.8), "[length, width] (the corner quarter cut away)"),
        "vertices": ((1.0,), "[scale] (the outline object.vertices, scaled)"),
    }
)

SCHEMA: Mapping[str, Key] = MappingProxyType(
    {
        "description": _key(STR, "", "One-line description of the scenario.", note="one line"),
        "seed": _key(INT, 0, "Random seed.", ge=0, le=MAX_SEED),
        "robots.count": _key(
            INT,
            4,
            "N, number of robots including the leader (Assumption 1: every robot knows N).",
            ge=2,
            le=MAX_ROBOTS,
        ),
        "robots.placement": _key(
            STR,
            "centrosymmetric",
            "Attachment points: centrosymmetric pairs (Assumption 3: sum r_i = 0; where no "
            "pairs exist, an odd count or a shape without a centre of symmetry, they are "
            "placed `balanced` and `run` says so on stderr), `uniform` along the perimeter, "
            "`balanced` (equal spacing warped so that the followers' grips balance about the "
            "centre of mass: equal pushes turn nothing; 3 robots or more), `random` along "
            "the perimeter (seeded), or `explicit` (robots.points).",
            choices=("centrosymmetric", "uniform", "balanced", "random", "explicit"),
        ),
        "robots.points": _key(
            POINTS,
            ((0.5, 0.0), (-0.5, 0.0)),
            "Attachment points [x, y] in the object frame for placement = explicit, robot 1 "
            "first; each is moved to the nearest point of the perimeter (at most 1 cm away).",
            "m",
            ge=-MAX_COORDINATE,
            le=MAX_COORDINATE,
            note="one per robot",
        ),
        "robots.mass": _key(
            AUTO_FLOAT,
            AUTO,
            "Mass of each robot base. `auto`: robots.radius sets it by a density "
            "(config.automatic.ROBOT_DENSITY, 1194 kg/m^3: a cylinder of radius r and height "
            "0.8 r, 3 kg at r = 0.1 m), so that robot mass and size scale together; the "
            "chassis' height and inertia follow the radius either way.",
            "kg",
            ge=0.001,
            le=10000,
        ),
        "robots.radius": _key(FLOAT, 0.1, "Robot base radius.", "m", ge=0.01, le=5),
        "robots.max_force": _key(
            FLOAT, 100.0, "Actuator force limit per axis.", "N", ge=0.001, le=1e6
        ),
        "robots.max_torque": _key(
            FLOAT, 20.0, "Yaw actuator torque limit.", "N m", ge=0.001, le=1e6
        ),
        "object.shape": _key(STR, "rectangle", "Object shape.", choices=tuple(_SHAPE_SIZES)),
        "object.size": _key(
            FLOATS,
            (),
            "Object dimensions: "
            + ", ".join(f"{labels} for {shape}" for shape, (_, labels) in _SHAPE_SIZES.items())
            + "; [] means the per-shape default ("
            + ", ".join(f"{shape} {_toml(size)}" for shape, (size, _) in _SHAPE_SIZES.items())
            + ").",
            "m",
            gt=0,
            le=MAX_COORDINATE,
            note="length fits `object.shape`; the outline's area and inertia within what "
            "MuJoCo carries",
        ),
        "object.sides": _key(INT, 6, "Sides of the regular `polygon`.", ge=3, le=1000),
        "object.vertices": _key(
            POINTS,
            ((0.5, -0.3), (0.5, 0.3), (-0.5, 0.3), (-0.5, -0.3)),
            "Outline of the `vertices` shape [x, y] (either winding); it is recentred on its "
            "centroid. Self-intersecting or zero-area outlines are refused. At most "
            f"{MAX_VERTICES} vertices: the self-intersection check compares every pair of "
            "edges (16k vertices took minutes), and `object.sides` has the same bound.",
            "m",
            ge=-MAX_COORDINATE,
            le=MAX_COORDINATE,
            note=f"at least 3 points, at most {MAX_VERTICES}",
        ),
        "object.com_offset": _key(
            FLOATS,
            (0.0, 0.0),
            "Centre of mass [x, y] relative to the outline's centroid (a non-uniform object); "
            "the inertia is taken about it. With an offset, sum r_i = 0 (Assumption 3) no longer "
            "holds about the centre of mass.",
            "m",
            ge=-100,
            le=100,
            note="2 values",
        ),
        "object.thickness": _key(FLOAT, 0.04, "Object thickness.", "m", ge=0.001, le=10),
        "object.mass": _key(FLOAT, 2.0, "M, object mass.", "kg", gt=0, le=100000),
        "object.mu_k": _key(
            FLOAT,
            0.59,
            "Kinetic friction coefficient with the floor (support = floor).",
            ge=0,
            le=5,
        ),
        "object.mu_s": _key(
            AUTO_FLOAT,
            AUTO,
            "Static friction coefficient with the floor (support = floor), >= object.mu_k: "
            "while the object's fastest point moves slower than physics.STICK_SPEED it takes "
            "up to mu_s*M*g to break it away (physics.Stiction). `auto`: mu_k, MuJoCo's own "
            "Coulomb friction, where static and kinetic are one coefficient.",
            ge=0,
            le=5,
        ),
        "object.mu_v": _key(
            FLOAT,
            20.0,
            "Viscous resistance of the rolling platform (support = platform).",
            "N s/m",
            ge=0,
            le=1000000,
        ),
        "object.skid_spacing": _key(
            FLOAT,
            0.25,
            "About one skid per spacing^2 of a dragged slab's area (support = floor): a power "
            "of two, at least 8, one in each of as many equal-area cells, placed so that "
            "sliding and spinning meet a uniform contact's friction. Coarser is faster for "
            "large objects (the 15 m piano: 2048 skids at 0.25 m, 128 at 1 m) at the same "
            "friction.",
            "m",
            ge=0.001,
            le=100,
            note="at most shapes.SUPPORT_MAXIMUM skids",
        ),
        "object.support": _key(
            STR,
            "floor",
            "Dragged on the floor (CB-ANTS) or carried on a rolling platform (P-ANTS).",
            choices=("floor", "platform"),
        ),
        "object.yaw": _key(FLOAT, 0.0, "Initial yaw of the object.", "deg", ge=-360, le=360),
        "leader.trajectory": _key(
            STR, "line", "Desired path of the leader.", choices=("line", "circle", "waypoints")
        ),
        "leader.speed": _key(FLOAT, 0.2, "Desired speed |v_d|.", "m/s", ge=0.001, le=10),
        "leader.heading": _key(
            FLOAT, 0.0, "Direction of the `line` trajectory.", "deg", ge=-360, le=360
        ),
        "leader.radius": _key(
            FLOAT, 1.0, "Radius of the `circle` trajectory.", "m", ge=0.01, le=1000
        ),
        "leader.waypoints": _key(
            POINTS,
            ((1.0, 0.0), (1.0, 1.0), (0.0, 1.0), (0.0, 0.0)),
            "[x, y] points of the `waypoints` trajectory.",
            "m",
            ge=-MAX_COORDINATE,
            le=MAX_COORDINATE,
        ),
        "leader.law": _key(
            STR,
            "pi",
            "Leader force law: eq. 10 exactly (`paper`) or eq. 10 with integral action (`pi`).",
            choices=("paper", "pi"),
        ),
        "leader.tuning": _key(
            STR,
            "auto",
            "How the leader's gains that are left at `auto` are set: `auto` derives them from "
            "what the leader knows (M, J, N, the scheme; docs/control.md) for the same "
            "bandwidth and damping at any scale; `fixed` takes the first release's fixed "
            "gains (30, 20, 1, 20, 5), tuned for 4 robots and a 2 kg slab.",
            choices=("auto", "fixed"),
        ),
        "leader.gain": _key(
            AUTO_FLOAT,
            AUTO,
            "K_p of eq. 10 (the paper's scripts use 6 for massless robots).",
            "N s/m",
            ge=0.001,
            le=MAX_GAIN,
        ),
        "leader.integral_gain": _key(
            AUTO_FLOAT, AUTO, "Integral gain (law = pi).", "N/m", ge=0, le=MAX_GAIN
        ),
        "leader.position_gain": _key(
            AUTO_FLOAT,
            AUTO,
            "Path correction added to the desired velocity.",
            "1/s",
            ge=0,
            le=MAX_GAIN,
        ),
        "leader.yaw_gain": _key(
            AUTO_FLOAT, AUTO, "Yaw hold stiffness for the torque T_1.", "N m/rad", ge=0, le=MAX_GAIN
        ),
        "leader.omega_gain": _key(
            AUTO_FLOAT,
            AUTO,
            "Angular-velocity damping for T_1 (Assumption 2), applied by the leader's yaw "
            "motor's velocity servo.",
            "N m s/rad",
            ge=0,
            le=MAX_GAIN,
        ),
        "leader.acceleration": _key(
            FLOAT,
            0.2,
            "Speed ramp of the reference: from rest up to leader.speed, and down to a stop at "
            "the last waypoint.",
            "m/s^2",
            ge=0.001,
            le=100,
        ),
        "leader.arrival_tolerance": _key(
            FLOAT,
            0.02,
            "Once the path has ended and the object's centre is this close to its end, the "
            "leader stops pushing (and clears its integral): no stick-slip hunting at the goal.",
            "m",
            ge=0.0001,
            le=100,
        ),
        "leader.yaw_mode": _key(
            STR,
            "hold",
            "The object's yaw the leader steers to with its torque T_1 (eq. 6): `hold` keeps "
            "object.yaw; `path` turns the object's x axis along the path's direction (to fit "
            "it through a corridor lengthwise).",
            choices=("hold", "path"),
        ),
        "leader.mass": _key(
            AUTO_FLOAT,
            AUTO,
            "Mass of robot 1's base, the leader at the start. `auto`: robots.mass (the same "
            "robot as the others). A heavier leader base keeps a large pull in its soft weld "
            "(MuJoCo scales a weld's stiffness by the lighter body: a 20 g base stretches its "
            "weld by centimetres at 3 kN, a 3 kg base by 0.7 mm).",
            "kg",
            ge=0.001,
            le=100000,
        ),
        "leader.kind": _key(
            STR,
            "robot",
            "Who leads: robot 1 tracking `leader.trajectory`, or a `human` pushing at robot "
            "1's attachment point (the handle) with `leader.force_profile`; the followers "
            "cannot tell the difference.",
            choices=("robot", "human"),
        ),
        "leader.force_profile": _key(
            STR,
            "push",
            "The human's force and torque over time: `push` (leader.force along "
            "leader.heading), `turn` (the push plus leader.torque from 1/3 to 2/3 of the run), "
            "`stop` (the push for the first half, then nothing), or a CSV file with columns "
            "t, fx, fy, tau (s, N, N, N m; linear between rows, held after the last).",
            note="a built-in name or an existing .csv file",
        ),
        "leader.force": _key(
            FLOAT, 5.0, "The human's push for the built-in profiles.", "N", ge=0, le=1e5
        ),
        "leader.torque": _key(
            FLOAT, 0.5, "The human's torque for the `turn` profile.", "N m", ge=-1e5, le=1e5
        ),
        "leader.force_source": _key(
            STR,
            "profile",
            "Where the human's force and torque come from: `profile` (leader.force_profile) "
            "or `live`, a person publishing geometry_msgs/msg/Twist on /human/push to a "
            "`coop-manip run --live` server (Foxglove's Teleop panel; README, Live): linear.x "
            "and linear.y give the force's direction and share of leader.live_force (their "
            "length clamped to 1), angular.z the share of leader.live_torque (clamped to "
            "[-1, 1]). Without a server, or once the publisher is silent for "
            "leader.live_timeout, the person has let go: force 0.",
            choices=("profile", "live"),
        ),
        "leader.live_force": _key(
            FLOAT,
            5.0,
            "The live person's force at a Twist of unit length (force_source = live).",
            "N",
            ge=0,
            le=1e5,
        ),
        "leader.live_torque": _key(
            FLOAT,
            0.5,
            "The live person's torque at a Twist angular.z of 1 (force_source = live).",
            "N m",
            ge=0,
            le=1e5,
        ),
        "leader.live_timeout": _key(
            FLOAT,
            0.5,
            "A live publisher silent for longer than this (wall-clock time) has let go: the "
            "person's force and torque drop to 0 (force_source = live).",
            "s",
            ge=0.01,
            le=60,
        ),
        "leader.handover": _key(
            TABLES,
            (),
            "Leader hand-overs, e.g. `[{t = 10.0, to = 3}]`: at time t robot `to` becomes "
            "the leader and continues the trajectory; the old leader becomes a follower. "
            "No message passes: the new leader starts from its own measurements.",
            fields=(
                ("t", _key(FLOAT, 0.0, "", "s", ge=0, le=MAX_DURATION)),
                ("to", _key(INT, 1, "", ge=1, le=MAX_ROBOTS)),
            ),
            note="`to` <= robots.count, times increasing",
        ),
        "followers.law": _key(
            STR,
            CB_ANTS.name,
            "Follower law: eq. 16 (`cb-ants`, local contact-point velocity), eq. 9 "
            "(`cb-ants-com`, centre-of-mass velocity, an oracle), P-ANTS (`p-ants`, "
            "force = K v_local), or the explicit-communication baseline (`comm`: each "
            "follower applies the leader's last force command received over the `comm` "
            "channel).",
            choices=tuple(LAWS),
        ),
        "followers.gain": _key(
            FLOAT, 4.0, "K of P-ANTS (law = p-ants).", "N s/m", ge=0, le=MAX_GAIN
        ),
        "followers.omega_gain": _key(
            AUTO_FLOAT,
            AUTO,
            "Each follower's rotation damping: its yaw motor's velocity servo resists the "
            "angular velocity of its own wrist with this damping, so that the followers' "
            "pushes along their own motion (eq. 16-17) do not feed a turn. `auto`: "
            "controllers.follower_damping (docs/control.md).",
            "N m s/rad",
            ge=0,
            le=MAX_GAIN,
        ),
        "followers.rotation_hold": _key(
            FLOAT,
            6.0,
            "Each follower's share of a PD that holds the object's yaw, both poles at minus "
            "this bandwidth on J (stiffness lambda^2 J/N on the turn from the heading it "
            "started with, with leader.yaw_mode = hold; damping 2 lambda J/N on its "
            "attachment's angular velocity), delivered as a force at its own attachment "
            "point (a moment at a distance: a light robot's weld carries forces, not "
            "torques). 0: off (the paper's followers). CB-ANTS and P-ANTS.",
            "rad/s",
            ge=0,
            le=1000,
        ),
        "followers.motion": _key(
            STR,
            "centre",
            "What each follower's law pushes along: `centre`, its own estimate of the "
            "centre's motion, v_i - omega x r_i (eq. 7 inverted with its own attachment gyro "
            "and its own grip r_i from the centroid: the velocity eq. 9's law is stated on), "
            "so that the followers push along one direction while the object turns; `grip`, "
            "its own grip's measured motion v_i (eq. 16, the paper's local approximation), "
            "whose followers push against each other where the object turns faster than it "
            "moves (docs/control.md). CB-ANTS and P-ANTS.",
            choices=("grip", "centre"),
        ),
        "followers.heading_blend": _key(
            FLOAT,
            3.0,
            "Time constant of each follower's blend of its two measures of the object's turn, "
            "which the yaw hold's stiffness acts on: its attachment gyro integrated above "
            "1/tau, its own heading encoder's turn since the start below (a complementary "
            "filter), so that a gyro bias b leaves a bounded error b*tau instead of b*t (P-ANTS "
            "lost 45 % of its amplification to a 0.001 rad/s bias with the gyro alone), and "
            "the encoder's fast twist on a light robot's weld is filtered out (1 s let the "
            "1000-robot squares drift; docs/control.md). 0: the gyro alone.",
            "s",
            ge=0,
            le=1000,
        ),
        "followers.speed_epsilon": _key(
            FLOAT,
            0.01,
            "Below this speed the boost ramps linearly to zero (the direction is undefined "
            "at v = 0).",
            "m/s",
            ge=1e-6,
            le=1,
        ),
        "sim.runaway_distance": _key(
            FLOAT,
            5.0,
            "A run led along a path ends as diverged once the object's centre is this far "
            "from the path's reference (checked every 0.1 s). 0: never.",
            "m",
            ge=0,
            le=10000,
        ),
        "sim.runaway_angle": _key(
            FLOAT,
            180.0,
            "A run that holds the object's yaw (leader.yaw_mode = hold) ends as diverged once "
            "the object has turned this far from its initial yaw (checked every 0.1 s). 0: "
            "never.",
            "deg",
            ge=0,
            le=1000000,
        ),
        "sim.duration": _key(
            FLOAT,
            20.0,
            "Simulated time.",
            "s",
            ge=MIN_TIMESTEP,
            le=MAX_DURATION,
            note=">= `sim.timestep`",
        ),
        "sim.timestep": _key(
            FLOAT,
            0.002,
            "Physics timestep. Before the run the object settles into its supports for "
            "scene.SETTLE_TIME (0.3 s) at this step, or at scene.SETTLE_STEP (1e-4 s) where "
            "this step is shorter, so that the settling costs at most 3000 steps.",
            "s",
            ge=MIN_TIMESTEP,
            le=0.1,
            note="at most 1e9 steps in sim.duration, the settling's included",
        ),
        "sim.gravity": _key(
            FLOAT, 9.81, "g, gravitational acceleration.", "m/s^2", ge=0.01, le=100
        ),
        "sim.integrator": _key(
            STR,
            "implicitfast",
            "MuJoCo's integrator. `implicitfast` (the models' own) integrates the robots' "
            "velocity servos implicitly, which their large dampings need; `euler` does so "
            "only for joint damping (docs/performance.md, the step size).",
            choices=("implicitfast", "implicit", "euler", "rk4"),
        ),
        "log.rate": _key(
            FLOAT, 50.0, "Logging rate.", "Hz", ge=0.001, le=MAX_RATE, note="<= 1/`sim.timestep`"
        ),
        "log.foxglove": _key(BOOL, True, "Write the Foxglove 3D channels."),
        "log.foxglove_rate": _key(
            FLOAT,
            0.0,
            "Rate of the Foxglove 3D channels (/scene, /tf), which cost the most to write; "
            "0: every log tick. Rounded to a whole number of log ticks.",
            "Hz",
            ge=0,
            le=MAX_RATE,
            least=MIN_RATE,
            note="<= `log.rate`",
        ),
        "scene.obstacles": _key(
            TABLES,
            (),
            "Static boxes the object and the robots collide with, e.g. walls: "
            "`[{center = [0.0, 2.0], size = [0.1, 3.0], yaw = 0.0}]` (size = full lengths "
            "along the box's own x and y, in m; yaw in deg). Collisions are counted in the "
            "run's metrics.",
            fields=(
                ("center", _key(FLOATS, (0.0, 0.0), "", "m", ge=-1e4, le=1e4)),
                ("size", _key(FLOATS, (1.0, 1.0), "", "m", ge=0.001, le=1e4)),
                ("yaw", _key(FLOAT, 0.0, "", "deg", ge=-360, le=360)),
            ),
            note="center and size take 2 values",
        ),
        "faults.events": _key(
            TABLES,
            (),
            "Robots failing, leaving and joining, e.g. `[{t = 5.0, robot = 3, kind = "
            '"detach"}]`: `detach` releases the weld (the robot leaves; role `detached`), '
            "`attach` welds it back, `limp` keeps it attached but pushing nothing (role "
            "`failed`), `sensor-stuck` freezes its measurements at their value at t (role "
            "`stuck`). The others are not told.",
            fields=(
                ("t", _key(FLOAT, 0.0, "", "s", ge=0, le=MAX_DURATION)),
                ("robot", _key(INT, 1, "", ge=1, le=MAX_ROBOTS)),
                (
                    "kind",
                    _key(STR, "detach", "", choices=("detach", "attach", "limp", "sensor-stuck")),
                ),
            ),
            note="`robot` <= robots.count",
        ),
        "sensing.force_noise": _key(
            FLOAT, 0.0, "Std of Gaussian noise on each wrist force reading.", "N", ge=0, le=10000
        ),
        "sensing.velocity_noise": _key(
            FLOAT,
            0.0,
            "Std of Gaussian noise on each contact-velocity reading.",
            "m/s",
            ge=0,
            le=10,
        ),
        "sensing.bias": _key(
            FLOATS,
            (0.0, 0.0),
            "Constant offset [x, y] added to every robot's contact-velocity reading "
            "(miscalibrated odometry).",
            "m/s",
            ge=-10,
            le=10,
            note="2 values",
        ),
        "sensing.latency": _key(
            FLOAT,
            0.0,
            "Age of every measurement when a controller sees it (whole controller updates: "
            "physics steps at control.rate 0); the readings of that many updates are held in "
            "memory.",
            "s",
            ge=0,
            le=10,
            note=f"at most {MAX_HELD:.0e} robot readings held (steps of delay x robots.count)",
        ),
        "sensing.gyro_noise": _key(
            FLOAT,
            0.0,
            "Std of Gaussian noise on each gyro reading, a fresh draw per controller update; one "
            "draw per robot serves both of its gyro readings (the wrist's and the attachment's "
            "angular velocity: one gyro on one rigid mount, so the weld's twist rate, their "
            "difference, stays exact). A consumer MEMS gyro's white noise is of order "
            "0.005-0.01 deg/s/sqrt(Hz), about 0.002-0.004 rad/s rms over a 500 Hz bandwidth.",
            "rad/s",
            ge=0,
            le=10,
        ),
        "sensing.gyro_bias": _key(
            FLOAT,
            0.0,
            "Constant offset added to both gyro readings of every robot, which the "
            "gyro-integrated yaw holds turn into a heading drift of this rate. A consumer "
            "(rate-grade) MEMS gyro's bias is of order 0.01-0.1 deg/s, 2e-4-2e-3 rad/s, after a "
            "turn-on calibration (bias drift 10-1000 deg/h); uncalibrated, of order 1 deg/s.",
            "rad/s",
            ge=-1,
            le=1,
        ),
        "sensing.gyro_bias_spread": _key(
            FLOAT,
            0.0,
            "Std of each robot's own gyro bias, drawn once per robot (seeded) and added to "
            "`sensing.gyro_bias`: real robots' gyros differ, so their yaw holds drift apart.",
            "rad/s",
            ge=0,
            le=1,
        ),
        "sensing.heading_noise": _key(
            FLOAT,
            0.0,
            "Std of Gaussian noise on each heading-encoder reading (the robot's yaw, which also "
            "turns its wrist force into the world frame), a fresh draw per controller update.",
            "rad",
            ge=0,
            le=1,
        ),
        "sensing.torque_noise": _key(
            FLOAT,
            0.0,
            "Std of Gaussian noise on each wrist torque reading.",
            "N m",
            ge=0,
            le=10000,
        ),
        "sensing.motor_force_noise": _key(
            FLOAT,
            0.0,
            "Std of Gaussian noise on each motor force reading (x and y, each its own draw).",
            "N",
            ge=0,
            le=10000,
        ),
        "sensing.motor_torque_noise": _key(
            FLOAT,
            0.0,
            "Std of Gaussian noise on each motor torque reading.",
            "N m",
            ge=0,
            le=10000,
        ),
        "control.wrist_loop": _key(
            BOOL,
            True,
            "Each robot's motors close a loop on its own wrist force/torque reading, so that "
            "the object receives the force and torque its law asks for, whatever the robot's "
            "own base does (its inertia, its weld); off: the law's force goes to the motors "
            "as it is (the first release).",
        ),
        "control.rate": _key(
            FLOAT,
            0.0,
            "Controller update rate; commands are held between updates (zero-order hold). "
            "0: every physics step.",
            "Hz",
            ge=0,
            le=MAX_RATE,
            least=MIN_RATE,
            note="<= 1/`sim.timestep`",
        ),
        "comm.latency": _key(
            FLOAT, 0.05, "Delay of each broadcast message (followers.law = comm).", "s", ge=0, le=10
        ),
        "comm.loss": _key(
            FLOAT, 0.0, "Probability that a broadcast message is lost (seeded).", ge=0, lt=1
        ),
        "comm.rate": _key(
            FLOAT,
            50.0,
            "Rate of the leader's broadcasts (at most one per physics step); the messages in "
            "flight (comm.latency times this rate) are held in memory.",
            "Hz",
            ge=MIN_RATE,
            le=MAX_RATE,
            note=f"at most {MAX_HELD:.0e} messages in flight",
        ),
    }
)


# --------------------------------------------------------------------------------------------
# Resolved scenario
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class RobotsConfig:
    """``[robots]``: the team; robot 1 is the leader. See ``SCHEMA`` for units and meaning."""

    count: int
    placement: str
    points: tuple[tuple[float, float], ...]
    mass: float | str  # kg, or "auto"
    radius: float
    max_force: float
    max_torque: float


@dataclass(frozen=True)
class ObjectConfig:
    """``[object]``: the carried object; ``size`` is always resolved (never empty)."""

    shape: str
    size: tuple[float, ...]
    sides: int
    vertices: tuple[tuple[float, float], ...]
    com_offset: tuple[float, ...]
    thickness: float
    mass: float
    mu_k: float
    mu_s: float | str  # or "auto": mu_k
    mu_v: float
    skid_spacing: float
    support: str
    yaw: float


@dataclass(frozen=True)
class LeaderConfig:
    """``[leader]``: the path and force law of robot 1."""

    trajectory: str
    speed: float
    heading: float
    radius: float
    waypoints: tuple[tuple[float, float], ...]
    law: str
    tuning: str
    gain: float | str  # or "auto"
    integral_gain: float | str  # or "auto"
    position_gain: float | str  # or "auto"
    yaw_gain: float | str  # or "auto"
    omega_gain: float | str  # or "auto"
    yaw_mode: str
    acceleration: float
    arrival_tolerance: float
    mass: float | str  # or "auto"
    kind: str
    force_profile: str
    force: float
    torque: float
    force_source: str
    live_force: float
    live_torque: float
    live_timeout: float
    handover: tuple[Table, ...]


@dataclass(frozen=True)
class FollowersConfig:
    """``[followers]``: the force law of robots 2..N."""

    law: str
    gain: float
    speed_epsilon: float
    omega_gain: float | str  # or "auto"
    rotation_hold: float
    heading_blend: float
    motion: str


@dataclass(frozen=True)
class SimConfig:
    """``[sim]``: physics settings."""

    duration: float
    timestep: float
    gravity: float
    integrator: str
    runaway_distance: float
    runaway_angle: float


@dataclass(frozen=True)
class LogConfig:
    """``[log]``: recording settings."""

    rate: float
    foxglove: bool
    foxglove_rate: float


@dataclass(frozen=True)
class SceneConfig:
    """``[scene]``: what else is in the world."""

    obstacles: tuple[Table, ...]


@dataclass(frozen=True)
class FaultsConfig:
    """``[faults]``: robots failing, leaving and joining during the run."""

    events: tuple[Table, ...]


@dataclass(frozen=True)
class SensingConfig:
    """``[sensing]``: what corrupts the robots' measurements."""

    force_noise: float
    velocity_noise: float
    bias: tuple[float, ...]
    latency: float
    gyro_noise: float
    gyro_bias: float
    gyro_bias_spread: float
    heading_noise: float
    torque_noise: float
    motor_force_noise: float
    motor_torque_noise: float


@dataclass(frozen=True)
class ControlConfig:
    """``[control]``: when the controllers run."""

    wrist_loop: bool
    rate: float


@dataclass(frozen=True)
class CommConfig:
    """``[comm]``: the simulated radio of the explicit-communication baseline."""

    latency: float
    loss: float
    rate: float


# Keys added after digests (`Scenario.digest`: run ids, default log names) were first given
# out, at defaults that keep what runs did before: at their default they are left out of the
# digest, so that earlier runs keep their ids. Add each new key of that kind here.
DIGEST_OMITS_AT_DEFAULT = frozenset(
    {
        "sim.integrator",
        "sensing.gyro_noise",
        "sensing.gyro_bias",
        "sensing.gyro_bias_spread",
        "sensing.heading_noise",
        "sensing.torque_noise",
        "sensing.motor_force_noise",
        "sensing.motor_torque_noise",
        "followers.motion",
        "sim.runaway_distance",
        "sim.runaway_angle",
    }
)


_SECTIONS: Mapping[str, type] = MappingProxyType(
    {
        "robots": RobotsConfig,
        "object": ObjectConfig,
        "leader": LeaderConfig,
        "followers": FollowersConfig,
        "sim": SimConfig,
        "log": LogConfig,
        "scene": SceneConfig,
        "faults": FaultsConfig,
        "sensing": SensingConfig,
        "control": ControlConfig,
        "comm": CommConfig,
    }
)


@dataclass(frozen=True)
class Scenario:
    """A fully resolved, validated scenario. Build it with ``load_scenario()``."""

    description: str
    seed: int
    robots: RobotsConfig
    object: ObjectConfig
    leader: LeaderConfig
    followers: FollowersConfig
    sim: SimConfig
    log: LogConfig
    scene: SceneConfig
    faults: FaultsConfig
    sensing: SensingConfig
    control: ControlConfig
    comm: CommConfig

    def _values(self) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for key in SCHEMA:
            section, _, name = key.rpartition(".")
            out[key] = getattr(getattr(self, section), name) if section else getattr(self, key)
        return out

    def flat(self) -> dict[str, str]:
        """Every key as ``dotted.key -> string`` (floats by repr, lists like ``[1.0, 0.6]``)."""
        return {key: _flat_str(value) for key, value in self._values().items()}

    def digest(self) -> str:
        """The SHA-256 (hex) of every resolved key, the seed included: runs that differ in
        any key differ here (a sweep's run ids, `run`'s default log names), and so do runs
        of a version whose defaults differ. A key of `DIGEST_OMITS_AT_DEFAULT` (added later,
        at a default that keeps what runs did before) counts only away from its default, so
        that the runs before it keep their digests."""
        import hashlib
        import json

        changed = [
            (key, value)
            for key, value in self.flat().items()
            if key not in DIGEST_OMITS_AT_DEFAULT or value != _flat_str(SCHEMA[key].default)
        ]
        text = json.dumps(sorted(changed), separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()

    def to_toml(self) -> str:
        """A resolved TOML document that ``load_scenario()`` reads back to an equal Scenario."""
        values = self._values()
        lines = ["# Resolved coop_manip scenario: every key explicit, no base."]
        current = ""
        for key, value in values.items():
            section, _, name = key.rpartition(".")
            if section != current:
                lines += ["", f"[{section}]"]
                current = section
            unit = SCHEMA[key].unit
            lines.append(f"{name} = {_toml(value)}" + (f"  # {unit}" if unit else ""))
        return "\n".join(lines) + "\n"

    def with_overrides(self, overrides: Mapping[str, object]) -> Scenario:
        """A copy with ``{dotted.key: value}`` applied and everything re-validated.

        Values are Python values (not strings to parse). If ``object.shape`` changes while
        ``object.size`` is still the old shape's default, the size follows the new shape.
        """
        values = self._values()
        layer = _flatten(overrides)
        if (
            "object.shape" in layer
            and "object.size" not in layer
            and values["object.size"] == _SHAPE_SIZES[values["object.shape"]][0]
        ):
            values["object.size"] = ()
        values.update(layer)
        return _build(values)


# --------------------------------------------------------------------------------------------
# Loading
# --------------------------------------------------------------------------------------------


def builtin_scenarios() -> dict[str, str]:
    """Built-in scenario name -> its one-line description, sorted by name."""
    return {name: _load_source(name).description for name in _builtin_names()}


def load_scenario(
    source: str | os.PathLike[str] = DEFAULT_SCENARIO,
    overrides: Sequence[str] = (),
    *,
    seed: int | None = None,
) -> Scenario:
    """Load ``source`` (built-in name or TOML path), apply ``key=value`` overrides and ``seed``.

    Raises ``ScenarioError`` (one-line message) for any problem.
    """
    if isinstance(overrides, str):
        overrides = (overrides,)
    merged: dict[str, Any] = {}
    for layer in _source_layers(source, ()):
        merged.update(layer)
    for text in overrides:
        merged.update(_override_layer(text))
    if seed is not None:
        merged["seed"] = seed
    return _build(merged)


def _load_source(source: str) -> Scenario:
    merged: dict[str, Any] = {}
    for layer in _source_layers(source, ()):
        merged.update(layer)
    return _build(merged)


def _builtin_dir() -> Any:
    return resources.files("coop_manip") / "scenarios"


def _builtin_names() -> list[str]:
    return sorted(
        p.name[: -len(".toml")]
        for p in _builtin_dir().iterdir()
        if p.name.endswith(".toml") and p.is_file()
    )


def _no_scenario(name: str) -> str:
    return f"no scenario '{name}' (built-ins: {', '.join(_builtin_names())})"


def _source_layers(source: str | os.PathLike[str], chain: tuple[str, ...]) -> list[dict[str, Any]]:
    """Flat layers, lowest precedence first: the base chain, then ``source`` itself."""
    text = os.fspath(source)
    if text.lower().endswith(".toml") or os.path.isfile(text):
        label, data = text, _read_path(text)
        folder = os.path.dirname(os.path.abspath(text))
    else:
        if text not in _builtin_names():
            raise ScenarioError(_no_scenario(text))
        label = f"built-in scenario '{text}'"
        data = parse_toml(label, (_builtin_dir() / f"{text}.toml").read_bytes())
        folder = str(_builtin_dir())
    layers: list[dict[str, Any]] = []
    base = data.pop("base", None)
    if base is not None:
        if not isinstance(base, str):
            raise ScenarioError(f"{label}: base: expected a built-in name, got {_show(base)}")
        if base not in _builtin_names():
            raise ScenarioError(f"{label}: base: {_no_scenario(base)}")
        if base in chain or base == text:
            raise ScenarioError(f"{label}: base: cycle through '{base}'")
        layers = _source_layers(base, (*chain, text))
    layer = _flatten(data)
    profile = layer.get("leader.force_profile")
    if isinstance(profile, str) and profile.lower().endswith(".csv"):
        # A file named in a scenario file is relative to that file's folder.
        layer["leader.force_profile"] = os.path.join(folder, os.path.expanduser(profile))
    layers.append(layer)
    return layers


def _read_path(path: str) -> dict[str, Any]:
    try:
        with open(path, "rb") as f:
            raw = f.read()
    except OSError as e:
        reason = e.strerror or str(e)
        stem = os.path.basename(path)[: -len(".toml")]
        if isinstance(e, FileNotFoundError) and stem in _builtin_names():
            reason += f" (for the built-in, use '{stem}')"
        raise ScenarioError(f"cannot read '{path}': {reason}") from e
    return parse_toml(path, raw)


def parse_toml(label: str, raw: bytes) -> dict[str, Any]:
    """A TOML document's table; a one-line ScenarioError naming `label` if it is not UTF-8
    or not TOML."""
    try:
        return tomllib.loads(raw.decode("utf-8"))
    except UnicodeDecodeError as e:
        raise ScenarioError(f"{label}: invalid TOML: not UTF-8 (byte {e.start})") from e
    except tomllib.TOMLDecodeError as e:
        raise ScenarioError(f"{label}: invalid TOML: {e}") from e
    except RecursionError:
        raise ScenarioError(f"{label}: invalid TOML: nested too deeply to read") from None


def _override_layer(text: str) -> dict[str, Any]:
    """``key=value`` -> flat layer; value is TOML, else a bare string."""
    if not isinstance(text, str) or "=" not in text:
        raise ScenarioError(f"--set expects key=value, got {_show(text)}")
    key, _, raw = text.partition("=")
    key, raw = key.strip(), raw.strip()
    if not key:
        raise ScenarioError(f"--set expects key=value, got {_show(text)}")
    value: Any = raw
    try:
        doc = tomllib.loads(f"v = {raw}")
    except tomllib.TOMLDecodeError:
        pass
    else:
        # A single value only; TOML dates/times are no key's type, so keep them as text, and
        # a string key keeps the literal text (description=42 means "42").
        parsed = doc.get("v")
        spec = SCHEMA.get(key)
        if not (
            set(doc) != {"v"}
            or isinstance(parsed, (_dt.date, _dt.time))
            or (spec is not None and spec.type == STR and not isinstance(parsed, str))
        ):
            value = parsed
    return _flatten({key: value})


def _flatten(data: Mapping[Any, Any], prefix: str = "") -> dict[str, Any]:
    """Nested tables and/or dotted keys -> ``{dotted.key: value}``; unknown keys raise."""
    if not isinstance(data, Mapping):
        raise ScenarioError(f"overrides: expected a mapping of keys, got {_show(data)}")
    out: dict[str, Any] = {}
    for name, value in data.items():
        key = f"{prefix}{name}"
        if key in SCHEMA:
            out[key] = value
        elif isinstance(value, Mapping) and value:
            out.update(_flatten(value, key + "."))
        elif key in _SECTIONS:
            if not isinstance(value, Mapping):
                raise ScenarioError(f"{key}: expected a table of keys, got {_show(value)}")
        else:
            raise ScenarioError(f"unknown key '{key}'{_suggest(key)}")
    return out


def _suggest(key: str) -> str:
    """`` (did you mean 'x'?)`` for the closest known key(s), or ``""``."""
    leaves: dict[str, list[str]] = {}
    for known in SCHEMA:
        leaves.setdefault(known.rpartition(".")[2], []).append(known)
    by_leaf = difflib.get_close_matches(key.rpartition(".")[2], list(leaves), n=1, cutoff=0.75)
    by_key = difflib.get_close_matches(key, list(SCHEMA), n=1, cutoff=0.6)
    # A bare name ('radius') is matched on the last component, listing every section that has it.
    match = (leaves[by_leaf[0]] if by_leaf else by_key) if "." not in key else by_key
    if not match and by_leaf:
        match = leaves[by_leaf[0]]
    if not match:
        return ""
    return " (did you mean " + " or ".join(f"'{m}'" for m in match) + "?)"


# --------------------------------------------------------------------------------------------
# Validation
# --------------------------------------------------------------------------------------------


def _build(merged: Mapping[str, Any]) -> Scenario:
    """Validate every key of ``merged`` (missing ones take defaults) and freeze the result."""
    raw = {key: merged.get(key, spec.default) for key, spec in SCHEMA.items()}
    values = {key: _check(key, SCHEMA[key], value) for key, value in raw.items()}

    shape, size = values["object.shape"], values["object.size"]
    want, labels = _SHAPE_SIZES[shape]
    if not size:
        values["object.size"] = want
    elif len(size) != len(want):
        n = len(want)
        raise ScenarioError(
            f"object.size: shape '{shape}' takes {n} value{'s' if n > 1 else ''} {labels}, "
            f"got {_show(raw['object.size'])}"
        )
    dt = values["sim.timestep"]
    duration = values["sim.duration"]
    count = values["robots.count"]
    settling = settle_steps(dt)
    if duration / dt + settling > MAX_STEPS:
        shortest = duration / (MAX_STEPS - settling)
        raise ScenarioError(
            f"sim.timestep: {duration:g} s at {dt:g} s is {duration / dt + settling:.3g} "
            f"physics steps, more than {MAX_STEPS:.0e} (the settling's {settling} included; "
            f"a sim.timestep of at least {_round_up(shortest):g} s, or a sim.duration of at "
            f"most {_round_down((MAX_STEPS - settling) * dt):g} s)"
        )
    if values["sim.duration"] < dt:
        raise ScenarioError(
            f"sim.duration: must be >= sim.timestep = {dt:g}, got {_show(raw['sim.duration'])}"
        )
    if values["log.rate"] * dt > 1.0 + 1e-9:
        raise ScenarioError(
            f"log.rate: must be <= 1/sim.timestep = {1.0 / dt:g} Hz, got {_show(raw['log.rate'])}"
        )

    mu_s = values["object.mu_s"]
    if mu_s != AUTO:
        if values["object.support"] != "floor":
            raise ScenarioError(
                "object.mu_s: static friction is the floor's (object.support = floor); a "
                "rolling platform has none"
            )
        if mu_s < values["object.mu_k"]:
            raise ScenarioError(
                f"object.mu_s: must be >= object.mu_k = {values['object.mu_k']:g}, got "
                f"{_show(raw['object.mu_s'])}"
            )
    if len(values["object.com_offset"]) != 2:
        raise ScenarioError(
            f"object.com_offset: takes 2 values [x, y], got {_show(raw['object.com_offset'])}"
        )
    if values["robots.placement"] == "explicit" and len(values["robots.points"]) != count:
        raise ScenarioError(
            f"robots.points: placement explicit needs robots.count = {count} points, got "
            f"{len(values['robots.points'])}"
        )
    if len(values["object.vertices"]) > MAX_VERTICES:
        raise ScenarioError(
            f"object.vertices: at most {MAX_VERTICES} points, got {len(values['object.vertices'])}"
        )
    if values["object.shape"] == "vertices":
        from coop_manip.geometry.shapes import check_outline  # numpy: imported only when needed

        try:
            check_outline(values["object.vertices"])
        except ValueError as error:
            raise ScenarioError(f"object.vertices: {error}") from None
    _check_object(values)
    for i, box in enumerate(values["scene.obstacles"]):
        for name in ("center", "size"):
            if len(box[name]) != 2:
                raise ScenarioError(
                    f"scene.obstacles[{i}].{name}: takes 2 values [x, y], got {_show(box[name])}"
                )
    if len(values["sensing.bias"]) != 2:
        raise ScenarioError(
            f"sensing.bias: takes 2 values [x, y], got {_show(raw['sensing.bias'])}"
        )
    if values["log.foxglove_rate"] > values["log.rate"] + 1e-9:
        raise ScenarioError(
            f"log.foxglove_rate: must be <= log.rate = {values['log.rate']:g} Hz, "
            f"got {_show(raw['log.foxglove_rate'])}"
        )
    for key in ("control.rate",):
        if values[key] * dt > 1.0 + 1e-9:
            raise ScenarioError(
                f"{key}: must be <= 1/sim.timestep = {1.0 / dt:g} Hz, got {_show(raw[key])}"
            )
    steps = round(duration / dt)
    held = (min(round(values["sensing.latency"] / dt), steps) + 1) * count
    if values["sensing.latency"] > 0 and held > MAX_HELD:
        raise ScenarioError(
            f"sensing.latency: {values['sensing.latency']:g} s at sim.timestep {dt:g} s holds "
            f"{held:.3g} robot readings in memory ({count} robots), more than {MAX_HELD:.0e} "
            f"(a latency of at most {_round_down(MAX_HELD / count * dt):g} s)"
        )
    if LAWS[values["followers.law"]].radio:
        rate = min(values["comm.rate"], 1.0 / dt)
        flying = min(values["comm.latency"] * rate, steps)
        if flying > MAX_HELD:
            raise ScenarioError(
                f"comm.rate: {rate:g} Hz over comm.latency {values['comm.latency']:g} s puts "
                f"{flying:.3g} messages in flight, more than {MAX_HELD:.0e} (a comm.rate of "
                f"at most {_round_down(MAX_HELD / values['comm.latency']):g} Hz)"
            )
    last = -1.0
    for i, handover in enumerate(values["leader.handover"]):
        if handover.to > count:
            raise ScenarioError(
                f"leader.handover[{i}].to: must be <= robots.count = {count}, got {handover.to}"
            )
        if handover.t <= last:
            raise ScenarioError(f"leader.handover[{i}].t: times must increase, got {handover.t}")
        last = handover.t
    if values["leader.force_source"] == "live" and values["leader.kind"] != "human":
        raise ScenarioError("leader.force_source: live needs leader.kind = human")
    if values["leader.handover"] and values["leader.kind"] == "human":
        raise ScenarioError("leader.handover: a human leader cannot hand over (leader.kind)")
    for i, event in enumerate(values["faults.events"]):
        if event.robot > count:
            raise ScenarioError(
                f"faults.events[{i}].robot: must be <= robots.count = {count}, got {event.robot}"
            )
    profile = values["leader.force_profile"]
    if profile not in ("push", "turn", "stop"):
        if not profile.lower().endswith(".csv"):
            raise ScenarioError(
                "leader.force_profile: must be push, turn, stop or a .csv file, "
                f"got {_show(profile)}"
            )
        if not os.path.exists(profile):
            raise ScenarioError(f"leader.force_profile: no such file {_show(profile)}")
        if not os.path.isfile(profile):
            raise ScenarioError(
                f"leader.force_profile: not a regular file (a directory, a FIFO or a device) "
                f"{_show(profile)}"
            )
        read_force_profile(profile)

    sections = {
        section: cls(
            **{k.partition(".")[2]: v for k, v in values.items() if k.startswith(section + ".")}
        )
        for section, cls in _SECTIONS.items()
    }
    return Scenario(description=values["description"], seed=values["seed"], **sections)


def settle_steps(timestep: float) -> int:
    """The physics steps the object settles for before a run (`scene._resting`):
    SETTLE_TIME at `timestep`, or at SETTLE_STEP where `timestep` is shorter."""
    return max(1, round(SETTLE_TIME / max(timestep, SETTLE_STEP)))


def _round_up(x: float) -> float:
    """`x` rounded up to 2 significant digits (a value that works, for a message)."""
    step = 10.0 ** (math.floor(math.log10(x)) - 1)
    return math.ceil(x / step) * step


def _round_down(x: float) -> float:
    """`x` rounded down to 2 significant digits."""
    step = 10.0 ** (math.floor(math.log10(x)) - 1)
    return math.floor(x / step) * step


def _check_object(values: dict[str, Any]) -> None:
    """The object's derived quantities that MuJoCo must carry: its mass and inertia (each
    axis, and the casters' share of its mass on a platform) at least MIN_INERTIA, and (on
    the floor) its skids, at most shapes.SUPPORT_MAXIMUM."""
    from coop_manip.geometry import shapes  # numpy: imported only when needed

    obj = {key.partition(".")[2]: v for key, v in values.items() if key.startswith("object.")}
    import numpy as np

    try:
        outline = shapes.shape_outline(
            obj["shape"], tuple(obj["size"]), sides=obj["sides"], vertices=np.array(obj["vertices"])
        )
        area = shapes.polygon_area(outline)
    except (ValueError, ArithmeticError) as error:
        raise ScenarioError(f"object.size: {error}") from None
    try:
        props = shapes.mass_properties(
            outline, obj["mass"], com_offset=np.array(obj["com_offset"], dtype=float)
        )
    except (ValueError, ArithmeticError) as error:
        raise ScenarioError(f"object.com_offset: {error}") from None
    mass, thickness = obj["mass"], obj["thickness"]
    inertia = min(
        mass * (props.second_moment[1] + thickness**2 / 12.0),
        mass * (props.second_moment[0] + thickness**2 / 12.0),
        props.inertia,
    )
    share = mass / 1000.0 if obj["support"] == "platform" else mass  # a caster's ball
    if not (inertia >= MIN_INERTIA and share >= MIN_INERTIA):
        raise ScenarioError(
            f"object.mass: {mass:g} kg on this {area:.3g} m^2 {obj['shape']} gives a mass or "
            f"inertia below {MIN_INERTIA:g} (kg, kg m^2), less than MuJoCo carries (a larger "
            "object.mass or object.size)"
        )
    if obj["support"] == "floor":
        spacing = obj["skid_spacing"]
        skids = area / spacing**2
        if skids > 1.5 * shapes.SUPPORT_MAXIMUM:  # the nearest power of two is larger
            raise ScenarioError(
                f"object.skid_spacing: {spacing:g} m puts about {skids:.3g} skids under this "
                f"{area:.3g} m^2 object, more than {shapes.SUPPORT_MAXIMUM} (a spacing of at "
                f"least {_round_up(math.sqrt(area / shapes.SUPPORT_MAXIMUM)):g} m)"
            )


# leader.force_profile's CSV: at most this many rows, and values within leader.force's range
MAX_PROFILE_ROWS = 100_000
MAX_PROFILE_BYTES = 16 * 2**20


def read_force_profile(path: str) -> list[tuple[float, float, float, float]]:
    """The rows (t, fx, fy, tau) of a force profile CSV (a header line is allowed), checked:
    UTF-8 text, 4 finite numbers a row, times increasing from >= 0 within sim.duration's
    range, forces and torques within leader.force's and leader.torque's. A one-line
    ScenarioError naming leader.force_profile otherwise."""
    label = f"leader.force_profile: {_show(os.path.basename(path))}"
    try:
        with open(path, "rb") as f:
            raw = f.read(MAX_PROFILE_BYTES + 1)
    except OSError as error:
        raise ScenarioError(f"{label}: cannot read it: {error.strerror or error}") from None
    if len(raw) > MAX_PROFILE_BYTES:
        raise ScenarioError(f"{label}: larger than {MAX_PROFILE_BYTES // 2**20} MB")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as error:
        raise ScenarioError(f"{label}: not UTF-8 text (byte {error.start})") from None
    if "\0" in text:
        raise ScenarioError(f"{label}: not text (a NUL byte)")
    limits = (
        ("t", 0.0, MAX_DURATION),
        ("fx", -SCHEMA["leader.force"].max, SCHEMA["leader.force"].max),
        ("fy", -SCHEMA["leader.force"].max, SCHEMA["leader.force"].max),
        ("tau", SCHEMA["leader.torque"].min, SCHEMA["leader.torque"].max),
    )
    rows: list[tuple[float, float, float, float]] = []
    for number, line in enumerate(text.splitlines(), start=1):
        cells = [c.strip() for c in line.split(",")]
        if not line.strip() or (number == 1 and not _is_float(cells[0])):
            continue  # a blank line, or the header
        if len(cells) != 4 or not all(_is_float(c) for c in cells):
            raise ScenarioError(
                f"{label}: line {number}: expected 4 numbers t, fx, fy, tau, got "
                f"{_show(line.strip(), 40)}"
            )
        row = tuple(float(c) for c in cells)
        for x, (name, lo, hi) in zip(row, limits, strict=True):
            if not lo <= x <= hi:  # NaN too
                raise ScenarioError(
                    f"{label}: line {number}: {name} must be within [{lo:g}, {hi:g}], got {x!r}"
                )
        if rows and row[0] <= rows[-1][0]:
            raise ScenarioError(
                f"{label}: line {number}: times must increase, got {row[0]!r} after {rows[-1][0]!r}"
            )
        rows.append(row)  # type: ignore[arg-type]
        if len(rows) > MAX_PROFILE_ROWS:
            raise ScenarioError(f"{label}: more than {MAX_PROFILE_ROWS} rows")
    if not rows:
        raise ScenarioError(f"{label}: no rows of t, fx, fy, tau")
    return rows


def _is_float(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _check(key: str, spec: Key, value: Any) -> Any:
    """Type- and range-check one value; return it normalised (floats, tuples)."""
    if spec.type == INT:
        if isinstance(value, bool) or not isinstance(value, numbers.Integral):
            raise ScenarioError(f"{key}: expected an integer, got {_show(value)}")
        value = int(value)
        _check_range(key, spec, value)
        return value
    if spec.type == AUTO_FLOAT and value == AUTO:
        return AUTO
    if spec.type in (FLOAT, AUTO_FLOAT):
        if isinstance(value, str) and spec.type == AUTO_FLOAT:
            raise ScenarioError(f'{key}: expected a number or "auto", got {_show(value)}')
        x = _number(key, value)
        _check_range(key, spec, x, value)
        return x
    if spec.type == STR:
        if not isinstance(value, str):
            raise ScenarioError(f"{key}: expected a string, got {_show(value)}")
        if spec.choices and value not in spec.choices:
            close = difflib.get_close_matches(value, spec.choices, n=1, cutoff=0.6)
            hint = f" (did you mean '{close[0]}'?)" if close else ""
            raise ScenarioError(
                f"{key}: must be one of {', '.join(spec.choices)}, got {_show(value)}{hint}"
            )
        if _breaks_line(value):
            raise ScenarioError(f"{key}: must be a single line, got {_show(value)}")
        return value
    if spec.type == BOOL:
        if not isinstance(value, bool):
            raise ScenarioError(f"{key}: expected true or false, got {_show(value)}")
        return value
    if spec.type == FLOATS:
        if not isinstance(value, (list, tuple)):
            raise ScenarioError(f"{key}: expected a list of numbers, got {_show(value)}")
        out = []
        for i, item in enumerate(value):
            x = _number(f"{key}[{i}]", item)
            _check_range(f"{key}[{i}]", spec, x, item)
            out.append(x)
        return tuple(out)
    if spec.type == POINTS:
        if not isinstance(value, (list, tuple)):
            raise ScenarioError(f"{key}: expected a list of [x, y] pairs, got {_show(value)}")
        if not value:
            raise ScenarioError(f"{key}: needs at least 1 [x, y] pair, got []")
        points = []
        for i, item in enumerate(value):
            if not isinstance(item, (list, tuple)) or len(item) != 2:
                raise ScenarioError(f"{key}[{i}]: expected an [x, y] pair, got {_show(item)}")
            pair = (_number(f"{key}[{i}]", item[0]), _number(f"{key}[{i}]", item[1]))
            for x, shown in zip(pair, item, strict=True):
                _check_range(f"{key}[{i}]", spec, x, shown)
            points.append(pair)
        return tuple(points)
    if spec.type == TABLES:
        if not isinstance(value, (list, tuple)):
            raise ScenarioError(f"{key}: expected a list of tables, got {_show(value)}")
        tables = []
        names = [name for name, _ in spec.fields]
        for i, item in enumerate(value):
            if not isinstance(item, Mapping):
                like = ", ".join(n + " = ..." for n in names)
                raise ScenarioError(
                    f"{key}[{i}]: expected a table like {{{like}}}, got {_show(item)}"
                )
            unknown = [k for k in item if k not in names]
            if unknown:
                close = difflib.get_close_matches(str(unknown[0]), names, n=1, cutoff=0.5)
                hint = f" (did you mean '{close[0]}'?)" if close else ""
                raise ScenarioError(f"{key}[{i}]: unknown field '{unknown[0]}'{hint}")
            missing = [n for n in names if n not in item]
            if missing:
                raise ScenarioError(f"{key}[{i}]: missing field '{missing[0]}'")
            tables.append(
                Table(
                    {name: _check(f"{key}[{i}].{name}", field, item[name])
                     for name, field in spec.fields}
                )
            )  # fmt: skip
        return tuple(tables)
    raise AssertionError(f"{key}: unknown schema type {spec.type!r}")  # pragma: no cover


def _breaks_line(text: str) -> bool:
    """Whether `text` holds a line break by any of Python's rules (str.splitlines: \\n, \\r,
    vertical tab, form feed, the separators \\x1c-\\x1e, NEL U+0085, U+2028, U+2029)."""
    return bool(text) and text.splitlines() != [text]


def _number(label: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ScenarioError(f"{label}: expected a number, got {_show(value)}")
    try:
        x = float(value)
    except OverflowError:
        x = math.inf
    if not math.isfinite(x):
        raise ScenarioError(f"{label}: must be finite, got {_show(value)}")
    return x


def _check_range(label: str, spec: Key, x: float, shown: Any = None) -> None:
    """Raise unless ``x`` is within the key's bounds; the message shows ``shown`` (as given)."""
    lo, hi = spec.min, spec.max
    shown = x if shown is None else shown
    if lo is not None and (x <= lo if spec.min_open else x < lo):
        raise ScenarioError(
            f"{label}: must be {'>' if spec.min_open else '>='} {_bound(lo)}, got {_show(shown)}"
        )
    if hi is not None and (x >= hi if spec.max_open else x > hi):
        raise ScenarioError(
            f"{label}: must be {'<' if spec.max_open else '<='} {_bound(hi)}, got {_show(shown)}"
        )
    if spec.least is not None and 0 < x < spec.least:
        raise ScenarioError(f"{label}: must be 0 or >= {_bound(spec.least)}, got {_show(shown)}")


# --------------------------------------------------------------------------------------------
# Docs
# --------------------------------------------------------------------------------------------


def schema_markdown() -> str:
    """The reference table of every key; ``docs/scenario-keys.md`` is exactly this text."""

    def cell(text: str) -> str:
        return text.replace("|", "\\|")

    lines = [
        "# Scenario keys",
        "",
        "<!-- Generated from coop_manip.config.scenario.SCHEMA by"
        " `python -m coop_manip.config.scenario > docs/scenario-keys.md`; do not edit by hand. -->",
        "",
        "A scenario is a built-in name or a TOML file (nested tables such as `[robots]` or dotted",
        "keys such as `robots.count = 8`). A file may start from a built-in with a top-level",
        '`base = "p-ants"`. Precedence, lowest first: defaults < base built-in < file <',
        "`--set key=value` (value parsed as TOML, else taken as a bare string) < the seed",
        "argument.",
        "Unknown keys, wrong types, non-finite numbers and out-of-range values are errors.",
        "",
        "## Built-in scenarios",
        "",
        "| name | description |",
        "|---|---|",
    ]
    lines += [f"| `{name}` | {cell(desc)} |" for name, desc in builtin_scenarios().items()]
    lines += [
        "",
        "## Keys",
        "",
        "| key | type | default | unit | allowed | meaning |",
        "|---|---|---|---|---|---|",
    ]
    for key, spec in SCHEMA.items():
        row = [f"`{key}`", spec.type, f"`{_toml(spec.default)}`", spec.unit, spec.allowed()]
        lines.append("| " + " | ".join(cell(c) for c in [*row, spec.doc]) + " |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":  # pragma: no cover
    sys.stdout.write(schema_markdown())
