"""The log's channels and their fields, declared once (format version 2, docs/log-format.md).

`CHANNELS` is the table every part of the log reads: the state channels' ROS 2 message
definitions (`coop_manip.record.cdr`), their CDR layouts and the encoder
(`coop_manip.record.encoder`), the per-tick values a run hands over (`LogSample`,
`Sink.write_block`), the in-memory log, the reader (`coop_manip.record.reader`, and the
format 1 reader) and the channel reference in docs/log-format.md, which this module prints::

    python -m coop_manip.record.channels     # the reference section of docs/log-format.md

A field's `type` tells its shape: ``float64`` one number a tick, ``coop_manip/Vector2`` an
(x, y) pair, ``float64[]`` a number per robot, ``coop_manip/Vectors2`` an (x, y) pair per
robot. A field with a `sample` is a value the run hands over under that name; ``t``, ``id``
and ``role`` are the tick's own (its time, the robots' ids, their roles). Adding a field is
one entry here and its value in the run (`coop_manip.runner.simulation`).
"""

from __future__ import annotations

import sys
import textwrap
from dataclasses import dataclass, make_dataclass

TOPIC_OBJECT = "/object/state"
TOPIC_ROBOTS = "/robots/state"
TOPIC_REFERENCE = "/leader/reference"
TOPIC_SCENE = "/scene"
TOPIC_TF = "/tf"
MODEL_ATTACHMENT = "model.xml"  # the run's MuJoCo model, attached to the log
MESSAGE_ENCODING = "cdr"
SCHEMA_ENCODING = "ros2msg"

VECTOR = "coop_manip/Vector2"
VECTORS = "coop_manip/Vectors2"  # one (x, y) pair per robot


@dataclass(frozen=True)
class Field:
    """One field of a state channel's message: one array of the `Log` read back."""

    name: str  # in the message and in the Log's group
    type: str  # ROS 2 type: float64, float64[], coop_manip/Vector2, coop_manip/Vectors2, ...
    unit: str
    doc: str  # its meaning, for the channel reference
    sample: str = ""  # the LogSample attribute / write_block keyword; "" for t, id and role
    comment: str | None = None  # the schema's comment (None: the unit)

    @property
    def per_robot(self) -> bool:
        """Whether the field has a value per robot (an array of the message)."""
        return self.type.endswith("[]") or self.type == VECTORS

    @property
    def vector(self) -> bool:
        """Whether each value is an (x, y) pair."""
        return self.type in (VECTOR, VECTORS)

    def shape(self, robots: int) -> tuple[int, ...]:
        """The shape of one tick's value."""
        return ((robots,) if self.per_robot else ()) + ((2,) if self.vector else ())

    def definition(self) -> str:
        """The field's line of the ROS 2 message definition."""
        comment = self.unit if self.comment is None else self.comment
        return f"{self.type} {self.name}" + (f"  # {comment}" if comment else "")


@dataclass(frozen=True)
class Channel:
    """One channel of the log: a topic and its message type; a state channel (`group` set)
    also has its fields, in schema order (their order on the wire)."""

    topic: str
    type: str  # package/Type
    content: str  # one line, for the channel reference
    group: str = ""  # the Log's attribute of its arrays; "" for the Foxglove channels
    comment: str = ""  # the message definition's first line
    note: str = ""  # said above its fields in the channel reference
    fields: tuple[Field, ...] = ()

    @property
    def values(self) -> tuple[Field, ...]:
        """The fields whose values the run hands over (those with a `sample`)."""
        return tuple(f for f in self.fields if f.sample)

    def definition(self) -> str:
        """The ROS 2 message definition (.msg text) of the channel's type."""
        lines = [f"# {self.comment}"] if self.comment else []
        return "\n".join(lines + [f.definition() for f in self.fields])


_TIME = Field("t", "float64", "s", "simulation time", comment="simulation time, s")
_TRUE = "(true reading, as above)"

CHANNELS: tuple[Channel, ...] = (
    Channel(
        TOPIC_OBJECT,
        "coop_manip/ObjectState",
        "pose and velocity of the object centre",
        group="object",
        comment="Pose and velocity of the carried object's centre, world frame.",
        fields=(
            _TIME,
            Field("position", VECTOR, "m", "object centre, world frame", "object_position"),
            Field("yaw", "float64", "rad", "object yaw", "object_yaw", comment="rad, about +z"),
            Field("velocity", VECTOR, "m/s", "velocity of the object centre", "object_velocity"),
            Field("omega", "float64", "rad/s", "object yaw rate", "object_omega"),
        ),
    ),
    Channel(
        TOPIC_ROBOTS,
        "coop_manip/RobotsState",
        "roles, commands and sensor readings of every robot",
        group="robots",
        comment=("Per-robot state, world frame; every array is indexed by robot (index 0 = id 1)."),
        note=(
            "Arrays have N entries (robot order of `id`; index 0 = robot 1 = leader). `role`"
            " comes last, so every number of a message sits at the same byte whatever the"
            " roles are."
        ),
        fields=(
            _TIME,
            Field("id", "uint32[]", "", "robot ids, 1..N"),
            Field("force_command", VECTORS, "N", "force the controller commands", "force_command"),
            Field(
                "force_measured",
                VECTORS,
                "N",
                "wrist force sensor: the force the robot applies **to the object** (the sensor's"
                " true reading; `sensing.*` noise, bias and delay are what the controllers see,"
                " not logged)",
                "force_measured",
                comment="N, wrist sensor: force applied to the object",
            ),
            Field(
                "contact_velocity",
                VECTORS,
                "m/s",
                f"velocity of the robot's attachment point {_TRUE}",
                "contact_velocity",
                comment="m/s, velocity of the attachment point",
            ),
            Field(
                "torque_command",
                "float64[]",
                "N m",
                "commanded yaw torque (only the leader's is nonzero)",
                "torque_command",
                comment="N m (only the leader's is nonzero)",
            ),
            Field(
                "position",
                VECTORS,
                "m",
                "robot base centre",
                "robot_position",
                comment="m, robot base centre",
            ),
            Field(
                "yaw",
                "float64[]",
                "rad",
                "robot base yaw",
                "robot_yaw",
                comment="rad, robot base heading",
            ),
            Field(  # strings last: every number at the same byte whatever the roles
                "role",
                "string[]",
                "",
                '`"leader"`, `"follower"`, `"human"` (a person\'s hand at robot 1\'s place),'
                ' `"detached"` (weld released), `"failed"` (attached, pushing nothing) or'
                ' `"stuck"` (sensors frozen); it changes at hand-overs and faults',
                comment="leader, follower, human, detached, failed, stuck",
            ),
        ),
    ),
    Channel(
        TOPIC_REFERENCE,
        "coop_manip/LeaderReference",
        "the leader's reference for the object centre",
        group="reference",
        comment="The leader's reference for the object centre, world frame.",
        fields=(
            _TIME,
            Field(
                "position",
                VECTOR,
                "m",
                "the leader's reference for the object centre",
                "reference_position",
            ),
            Field("velocity", VECTOR, "m/s", "reference velocity", "reference_velocity"),
        ),
    ),
    Channel(
        TOPIC_TF,
        "foxglove_msgs/FrameTransforms",
        "frames `object` and `robot_<id>` in `world` (for Foxglove)",
    ),
    Channel(
        TOPIC_SCENE,
        "foxglove_msgs/SceneUpdate",
        "3D scene: slab, robots, force arrows (for Foxglove)",
    ),
)

BY_TOPIC: dict[str, Channel] = {c.topic: c for c in CHANNELS}
STATE_CHANNELS: tuple[Channel, ...] = tuple(c for c in CHANNELS if c.group)
STATE_TOPICS: tuple[str, ...] = tuple(c.topic for c in STATE_CHANNELS)
DISPLAY_TOPICS: tuple[str, ...] = tuple(c.topic for c in CHANNELS if not c.group)
# every value a run hands over per tick (LogSample's fields but t and roles), in table order
VALUES: tuple[Field, ...] = tuple(f for c in STATE_CHANNELS for f in c.values)
FORMAT_VERSION = "2"
READABLE_VERSIONS = ("1", "2")  # format 1: JSON channels, read only

# Log's arrays, by group ("group.name" is one for `read_log`'s `fields`): the tick's own (t,
# and the robots' id and role), then the values in schema order
LOG_FIELDS: dict[str, tuple[str, ...]] = {
    c.group: tuple(f.name for f in c.fields if not f.sample) + tuple(f.name for f in c.values)
    for c in STATE_CHANNELS
}


def schema_name(type_name: str) -> str:
    """The ROS 2 name of a type, `package/msg/Type` (the name Foxglove looks for)."""
    package, name = type_name.split("/")
    return f"{package}/msg/{name}"


def message_definitions() -> dict[str, str]:
    """package/Type -> .msg text of every state channel's message."""
    return {c.type: c.definition() for c in STATE_CHANNELS}


def tick_shapes(robots: int) -> dict[str, tuple[int, ...]]:
    """Every handed-over value's shape for one tick, by its name (`Field.sample`)."""
    return {f.sample: f.shape(robots) for f in VALUES}


def shape_text(f: Field) -> str:
    """A value's shape for one tick, in words: "scalar", "(2,)", "(N,)" or "(N, 2)"."""
    dims = (["N"] if f.per_robot else []) + (["2"] if f.vector else [])
    return f"({', '.join(dims)}{',' if len(dims) == 1 else ''})" if dims else "scalar"


LogSample = make_dataclass(
    "LogSample",
    [("t", "float"), ("roles", "Sequence[str]")]
    + [(f.sample, "np.ndarray" if f.shape(0) else "float") for f in VALUES],
    eq=False,
)
LogSample.__module__ = __name__
LogSample.__doc__ = (
    "One log tick; world frame, SI units, arrays indexed by robot: `t` (s), `roles` (per "
    "robot: leader, follower, ...) and every value of the table: "
    + ", ".join(f"{f.sample} {shape_text(f)}" for f in VALUES)
    + "."
)


WIDTH = 92  # of docs/log-format.md's prose


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def reference_markdown() -> str:
    """The channel reference of docs/log-format.md (its `## Channels` section up to the
    Foxglove channels' details), made from the table."""
    out = [
        "## Channels",
        "",
        "| Topic | Schema name | Content |",
        "|---|---|---|",
    ]
    for c in CHANNELS:
        out.append(f"| `{c.topic}` | `{schema_name(c.type)}` | {_cell(c.content)} |")
    out += [
        "",
        textwrap.fill(
            f"{' and '.join(f'`{t}`' for t in DISPLAY_TOPICS)} are written only with"
            " `LogWriter(..., foxglove=True)` (the default). They are visual channels; the"
            " exact values are in the three state channels. Every number is a full float64.",
            WIDTH,
        ),
        "",
        "The tables list the fields in schema order, which is their order on the wire.",
    ]
    for c in STATE_CHANNELS:
        out += ["", f"### `{c.topic}` (`{schema_name(c.type)}`)", ""]
        if c.note:
            out += [textwrap.fill(c.note, WIDTH), ""]
        out += ["| Field | Type | Unit | Meaning |", "|---|---|---|---|"]
        for f in c.fields:
            row = [f"`{f.name}`", f.type.split("/")[-1], f.unit, _cell(f.doc)]
            out.append(("| " + " | ".join(row) + " |").replace("|  |", "| |"))
    return "\n".join(out) + "\n"


if __name__ == "__main__":  # pragma: no cover
    sys.stdout.write(reference_markdown())
