"""The log's messages for a block of ticks: every channel's CDR layout, made once per run
from the table (`coop_manip.record.channels`) and the scene's geometry, and `BlockEncoder`,
which writes a block of ticks into them a few numpy operations at a time (`LogWriter` frames
its rows into the file, the live view publishes them)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from coop_manip.geometry.shapes import counter_clockwise, triangulate
from coop_manip.record.cdr import Layout, Slot, schema_text
from coop_manip.record.channels import (
    BY_TOPIC,
    CHANNELS,
    STATE_CHANNELS,
    STATE_TOPICS,
    TOPIC_ROBOTS,
    TOPIC_SCENE,
    TOPIC_TF,
    Channel,
    schema_name,
)

WORLD_FRAME = "world"
OBJECT_FRAME = "object"
DEFAULT_FORCE_ARROW_SCALE = 0.05  # m of arrow per N of measured force
# the lead of a file's rows: the MCAP Message record header (opcode, length, channel,
# sequence, log and publish times) fills the 31 bytes before the CDR header
LEAD = 40
FIXED = tuple(c for c in STATE_CHANNELS if c.topic != TOPIC_ROBOTS)  # one layout a run


# Colours (r, g, b, a) of the Foxglove scene.
_SLAB_RGBA = (0.85, 0.6, 0.3, 1.0)
_SLAB_EDGE_RGBA = (0.35, 0.2, 0.05, 1.0)
_FOLLOWER_RGB = (0.2, 0.45, 0.8)
_LEADER_RGB = (0.9, 0.2, 0.15)
_ARROW_RGBA = (0.1, 0.75, 0.2, 1.0)


@dataclass(frozen=True, eq=False)
class SceneGeometry:
    """Static geometry of the run, in the object frame (metres)."""

    outline: np.ndarray  # (K, 2) object outline polygon, counter-clockwise
    thickness: float  # slab thickness
    height: float  # z of the slab centre above the floor
    contact_points: np.ndarray  # (N, 2) attachment points r_i in the object frame
    robot_radius: float
    robot_ids: tuple[int, ...]  # 1..N, robot 1 is the leader

    def __post_init__(self) -> None:
        outline = np.array(self.outline, dtype=np.float64)
        contacts = np.array(self.contact_points, dtype=np.float64)
        ids = tuple(int(i) for i in self.robot_ids)
        if outline.ndim != 2 or outline.shape[1] != 2 or outline.shape[0] < 3:
            raise ValueError(f"outline must have shape (K>=3, 2), got {outline.shape}")
        if contacts.ndim != 2 or contacts.shape != (len(ids), 2):
            raise ValueError(
                f"contact_points must have shape ({len(ids)}, 2), got {contacts.shape}"
            )
        if len(set(ids)) != len(ids) or any(i < 1 for i in ids):
            raise ValueError(f"robot_ids must be distinct positive integers, got {ids}")
        object.__setattr__(self, "outline", outline)
        object.__setattr__(self, "contact_points", contacts)
        object.__setattr__(self, "robot_ids", ids)
        for name in ("thickness", "height", "robot_radius"):
            object.__setattr__(self, name, float(getattr(self, name)))


def schemas() -> dict[str, tuple[str, str]]:
    """Topic -> (schema name, ros2msg schema text) for every channel of the format."""
    return {c.topic: (schema_name(c.type), schema_text(c.type)) for c in CHANNELS}


def _xy(name: str, count: int | None = None) -> dict[str, Any]:
    """A Vector2 (count None) or Vectors2 of slots `name_x`, `name_y`."""
    if count is None:
        return {"x": Slot(name + "_x"), "y": Slot(name + "_y")}
    return {"x": [Slot(name + "_x")] * count, "y": [Slot(name + "_y")] * count}


def state_layout(
    channel: Channel,
    lead: int,
    robots: int = 0,
    ids: Sequence[int] | None = None,
    roles: Sequence[str] = (),
) -> Layout:
    """A state channel's layout from its fields: a slot for every value (a value per robot
    for robots' fields), the robots' `ids` fixed (None: slots, for reading) and their
    `roles`; the roles come last, so that every number sits at the same place whatever the
    roles' lengths."""
    value: dict[str, Any] = {}
    for f in channel.fields:
        count = robots if f.per_robot else None
        if f.name == "id":
            value["id"] = [Slot("id")] * robots if ids is None else list(ids)
        elif f.name == "role":
            value["role"] = list(roles)
        elif f.vector:
            value[f.name] = _xy(f.name, count)
        else:
            value[f.name] = Slot(f.name) if count is None else [Slot(f.name)] * count
    return Layout(channel.type, value, lead=lead)


def state_values(channel: Channel, b: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """A state channel's slots' values for a block of ticks `b` (`t` and every value of
    the table by its `sample` name, tick axis first)."""
    values = {"t": b["t"]}
    for f in channel.values:
        value = b[f.sample]
        if f.vector:
            values[f.name + "_x"] = value[..., 0]
            values[f.name + "_y"] = value[..., 1]
        else:
            values[f.name] = value
    return values


def _time_value() -> dict[str, Slot]:
    return {"sec": Slot("sec"), "nanosec": Slot("nanosec")}


def _xyz(x: Any, y: Any, z: Any) -> dict[str, Any]:
    return {"x": x, "y": y, "z": z}


def _rgba(c: Sequence[Any]) -> dict[str, Any]:
    return {"r": c[0], "g": c[1], "b": c[2], "a": c[3]}


def _yaw_pose(prefix: str, z: float) -> dict[str, Any]:
    """A pose at (prefix_x, prefix_y, z) turned by a yaw (quaternion prefix_qz, prefix_qw)."""
    return {
        "position": _xyz(Slot(prefix + "_x"), Slot(prefix + "_y"), z),
        "orientation": {"x": 0.0, "y": 0.0, "z": Slot(prefix + "_qz"), "w": Slot(prefix + "_qw")},
    }


def _scene_layout(g: SceneGeometry, lead: int) -> Layout:
    """/scene: the slab (outline and faces) and per robot a cylinder and a force arrow."""
    half = g.thickness / 2
    outline = counter_clockwise(g.outline)
    k = len(outline)
    # vertices 0..k-1 on the top face, k..2k-1 below them; triangles by index
    points = [_xyz(x, y, half) for x, y in outline.tolist()]
    points += [_xyz(x, y, -half) for x, y in outline.tolist()]
    indices: list[int] = []
    for a, b, c in triangulate(outline).tolist():
        indices += [a, b, c, k + a, k + c, k + b]
    for i in range(k):  # side walls, outward facing
        j = (i + 1) % k
        indices += [k + i, k + j, j, k + i, j, i]
    edge = [_xyz(x, y, half + 0.001) for x, y in outline.tolist()]
    slab = {
        "timestamp": _time_value(),
        "frame_id": WORLD_FRAME,
        "id": "object",
        "lines": [
            {
                "type": 1,  # LINE_LOOP
                "pose": _yaw_pose("object", g.height),
                "thickness": 2.0,
                "scale_invariant": True,
                "points": edge,
                "color": _rgba(_SLAB_EDGE_RGBA),
            }
        ],
        "triangles": [
            {
                "pose": _yaw_pose("object", g.height),
                "points": points,
                "color": _rgba(_SLAB_RGBA),
                "indices": indices,
            }
        ],
    }
    arrow_z = g.height + half + 0.005  # just above the slab top
    cylinder_height = max(g.height, 0.02)
    robots = [
        {
            "timestamp": _time_value(),
            "frame_id": WORLD_FRAME,
            "id": f"robot_{rid}",
            "arrows": [
                {
                    "pose": _yaw_pose("arrow", arrow_z),
                    "shaft_length": Slot("shaft_length"),
                    "shaft_diameter": 0.25 * g.robot_radius,
                    "head_length": Slot("head_length"),
                    "head_diameter": 0.5 * g.robot_radius,
                    "color": _rgba(_ARROW_RGBA),
                }
            ],
            "cylinders": [
                {
                    "pose": _yaw_pose("robot", cylinder_height / 2),
                    "size": _xyz(2 * g.robot_radius, 2 * g.robot_radius, cylinder_height),
                    "bottom_scale": 1.0,
                    "top_scale": 1.0,
                    "color": _rgba((Slot("r"), Slot("g"), Slot("b"), 1.0)),
                }
            ],
        }
        for rid in g.robot_ids
    ]
    return Layout(BY_TOPIC[TOPIC_SCENE].type, {"entities": [slab, *robots]}, lead=lead)


def _tf_layout(g: SceneGeometry, lead: int) -> Layout:
    """/tf: world -> object, and world -> robot_<id> for every robot."""

    def transform(child: str, prefix: str, z: float) -> dict[str, Any]:
        pose = _yaw_pose(prefix, z)
        return {
            "timestamp": _time_value(),
            "parent_frame_id": WORLD_FRAME,
            "child_frame_id": child,
            "translation": pose["position"],
            "rotation": pose["orientation"],
        }

    transforms = [transform(OBJECT_FRAME, "object", g.height)]
    transforms += [transform(f"robot_{rid}", "robot", 0.0) for rid in g.robot_ids]
    return Layout(BY_TOPIC[TOPIC_TF].type, {"transforms": transforms}, lead=lead)


def _vec(value: Any, shape: tuple[int, ...], name: str) -> np.ndarray:
    a = np.asarray(value, dtype=np.float64)
    if a.shape != shape:
        raise ValueError(f"LogSample.{name} must have shape {shape}, got {a.shape}")
    return a


def _time_ns(t: float) -> int:
    if not math.isfinite(t) or t < 0:
        raise ValueError(f"LogSample.t must be finite and >= 0, got {t!r}")
    return round(t * 1e9)


def _times_ns(t: np.ndarray) -> np.ndarray:
    """`_time_ns` of every time (T,), as int64: the same integers (t * 1e9 rounded half to
    even), the same error on the first bad time."""
    with np.errstate(over="ignore"):
        ns = np.rint(t * 1e9)
    if not (np.isfinite(ns).all() and (t >= 0).all() and ns.max(initial=0.0) < 2.0**62):
        return np.array([_time_ns(x) for x in t.tolist()], dtype=np.int64)
    return ns.astype(np.int64)


def _finite(a: np.ndarray) -> np.ndarray:
    """Display values: non-finite numbers (a blown-up run) drawn as 0."""
    return a if np.isfinite(a).all() else np.nan_to_num(a, nan=0.0, posinf=0.0, neginf=0.0)


class BlockEncoder:
    """The log's CDR messages for a block of ticks, every channel's at once: a (T, stride)
    row per message, laid out by the channels' `Layout`s (`coop_manip.record.cdr`), each row
    `lead` bytes and then the message. `LogWriter` frames them into the file's chunks;
    `messages` hands them over one by one (the live view, `coop_manip.runner.live`), the
    same bytes. A block has one set of roles (`_roles`, set before encoding it);
    ``foxglove_every = k`` gives ``/scene`` and ``/tf`` on every k-th tick only, counted from
    the run's first tick."""

    def __init__(
        self,
        geometry: SceneGeometry,
        *,
        foxglove: bool = True,
        force_arrow_scale: float = DEFAULT_FORCE_ARROW_SCALE,
        foxglove_every: int = 1,
        lead: int = 8,
    ) -> None:
        self.geometry = geometry
        self._n = len(geometry.robot_ids)
        self._lead = lead
        self._foxglove_every = max(int(foxglove_every), 1)
        self._scale = float(force_arrow_scale)
        self._roles: tuple[str, ...] | None = None
        self._layouts = {c.topic: state_layout(c, lead) for c in FIXED}
        self._robot_layouts: dict[tuple[str, ...], Layout] = {}
        if foxglove:
            self._layouts[TOPIC_TF] = _tf_layout(geometry, lead)
            self._layouts[TOPIC_SCENE] = _scene_layout(geometry, lead)
        self._scratch_buffers: dict[str, np.ndarray] = {}

    @property
    def topics(self) -> list[str]:
        """The channels encoded, in the order of a tick's messages."""
        return [*STATE_TOPICS, *(t for t in (TOPIC_TF, TOPIC_SCENE) if t in self._layouts)]

    def encode_block(
        self, b: Mapping[str, np.ndarray], ns: np.ndarray, first: int
    ) -> tuple[dict[str, np.ndarray], np.ndarray]:
        """The rows of the T ticks `b` (every `LogSample` field and `t`, tick axis first) at
        log times `ns`, the first being the run's tick `first`: topic -> (T or fewer, stride)
        rows (reused buffers, valid until the next block), and which ticks have the Foxglove
        channels' rows."""
        rows = len(ns)
        encoded = {
            c.topic: (
                self._robots_rows(b, rows)
                if c.topic == TOPIC_ROBOTS
                else self._encode(c.topic, state_values(c, b), rows)
            )
            for c in STATE_CHANNELS
        }
        fox = np.flatnonzero((first + np.arange(rows)) % self._foxglove_every == 0)
        if TOPIC_SCENE in self._layouts and len(fox):
            encoded |= self._foxglove_rows(b, ns, fox)
        return encoded, fox

    def messages(
        self, t: np.ndarray, roles: Sequence[str], first: int, values: Mapping[str, Any]
    ) -> list[tuple[str, int, bytes]]:
        """(topic, log time in ns, CDR message) of the ticks at times `t`, tick by tick in the
        log's order; `values` as `LogWriter.write_block`'s, `first` the run's index of the
        first tick."""
        t = np.asarray(t, dtype=np.float64)
        ns = _times_ns(t)
        self._roles = tuple(roles)
        b = {name: np.asarray(value, dtype=np.float64) for name, value in values.items()}
        encoded, fox = self.encode_block(b | {"t": t}, ns, first)
        fox_row = np.full(len(t), -1)
        fox_row[fox] = np.arange(len(fox))
        layouts = {topic: self._layout(topic) for topic in encoded}
        out = []
        for k, time in enumerate(ns.tolist()):
            for topic, block in encoded.items():
                row = fox_row[k] if topic in (TOPIC_TF, TOPIC_SCENE) else k
                if row >= 0:
                    out.append((topic, time, layouts[topic].message(block[row])))
        return out

    def _laid_out(self, topic: str, layout: Layout) -> None:
        """Called with each layout made for a new set of roles (the file stamps its records'
        constant fields into it)."""

    def _scratch(self, name: str, size: int, width: int = 1) -> np.ndarray:
        """A reused uint8 buffer of at least `size` * `width` bytes, shaped (size, width):
        fresh memory on every block costs page faults."""
        buffer = self._scratch_buffers.get(name)
        if buffer is None or buffer.size < size * width:
            buffer = np.empty(size * width, np.uint8)
            self._scratch_buffers[name] = buffer
        view = buffer[: size * width]
        return view if width == 1 else view.reshape(size, width)

    def _layout(self, topic: str) -> Layout:
        return self._robot_layouts[self._roles] if topic == TOPIC_ROBOTS else self._layouts[topic]

    def _encode(self, topic: str, values: Mapping[str, Any], rows: int) -> np.ndarray:
        layout = self._layout(topic)
        return layout.encode(values, rows, self._scratch(topic, rows, layout.stride))

    def _robots_rows(self, b: dict[str, np.ndarray], rows: int) -> np.ndarray:
        layout = self._robot_layouts.get(self._roles)
        if layout is None:
            robots = BY_TOPIC[TOPIC_ROBOTS]
            layout = state_layout(robots, LEAD, self._n, self.geometry.robot_ids, self._roles)
            self._laid_out(TOPIC_ROBOTS, layout)
            self._robot_layouts[self._roles] = layout
        values = state_values(BY_TOPIC[TOPIC_ROBOTS], b)
        return self._encode(TOPIC_ROBOTS, values, rows)

    def _foxglove_rows(
        self, b: dict[str, np.ndarray], ns: np.ndarray, fox: np.ndarray
    ) -> dict[str, np.ndarray]:
        """/tf and /scene rows for the ticks `fox` of the block."""
        rows = len(fox)
        sec, nanosec = np.divmod(ns[fox], 1_000_000_000)
        yaw = _finite(b["object_yaw"][fox])
        position = _finite(b["object_position"][fox])
        c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
        r = self.geometry.contact_points
        force = _finite(b["force_measured"][fox])
        half_angle = 0.5 * np.arctan2(force[:, :, 1], force[:, :, 0])
        length = self._scale * np.hypot(force[:, :, 0], force[:, :, 1])
        robot = _finite(b["robot_position"][fox])
        half_yaw = 0.5 * _finite(b["robot_yaw"][fox])
        leader = np.array([role == "leader" for role in self._roles], dtype=bool)
        rgb = np.where(leader[:, None], _LEADER_RGB, _FOLLOWER_RGB)
        common = {
            "sec": sec,
            "nanosec": nanosec,
            "object_x": position[:, 0],
            "object_y": position[:, 1],
            "object_qz": np.sin(yaw / 2),
            "object_qw": np.cos(yaw / 2),
            "robot_x": robot[:, :, 0],
            "robot_y": robot[:, :, 1],
            "robot_qz": np.sin(half_yaw),
            "robot_qw": np.cos(half_yaw),
        }
        scene = (
            common
            | {
                "arrow_x": position[:, :1] + c * r[:, 0] - s * r[:, 1],  # tail at the attachment
                "arrow_y": position[:, 1:] + s * r[:, 0] + c * r[:, 1],
                "arrow_qz": np.sin(half_angle),
                "arrow_qw": np.cos(half_angle),
                "shaft_length": 0.7 * length,
                "head_length": 0.3 * length,
                "r": np.broadcast_to(rgb[:, 0], (rows, self._n)),
                "g": np.broadcast_to(rgb[:, 1], (rows, self._n)),
                "b": np.broadcast_to(rgb[:, 2], (rows, self._n)),
            }
        )
        return {
            TOPIC_TF: self._encode(TOPIC_TF, common, rows),
            TOPIC_SCENE: self._encode(TOPIC_SCENE, scene, rows),
        }
