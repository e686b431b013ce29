"""MCAP run log: the product's data interface (format version "1", see docs/log-format.md).

Write one log per run::

    from coop_manip.log import LogSample, LogWriter, SceneGeometry

    with LogWriter("run.mcap", scenario={"controller.kind": "cb-ants"}, model_xml=xml,
                   geometry=geometry) as log:
        for sample in samples:          # one LogSample per log tick, world frame, SI units
            log.write(sample)
        log.add_metadata("summary", {"success": "true"})

Read it back as numpy arrays (the file may be cut: ``log.complete`` tells)::

    from coop_manip.log import read_log

    log = read_log("run.mcap")
    log.robots["force_measured"][:, 0, 0]   # leader's measured force, x component, N

Channels are JSON with JSON schemas; ``/scene`` and ``/tf`` are Foxglove's well-known
``foxglove.SceneUpdate`` / ``foxglove.FrameTransforms`` for the 3D panel.
"""

from __future__ import annotations

import copy
import functools
import io
import json
import math
import os
import struct
import zlib
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import IO, Any

import numpy as np
import zstandard
from mcap.reader import make_reader
from mcap.records import Attachment, Channel, Footer, Header, Message, Metadata
from mcap.stream_reader import StreamReader
from mcap.writer import LIBRARY_IDENTIFIER, CompressionType, Writer

from . import __version__
from .shapes import counter_clockwise, triangulate

__all__ = [
    "FORMAT_VERSION",
    "STATE_TOPICS",
    "TOPIC_OBJECT",
    "TOPIC_REFERENCE",
    "TOPIC_ROBOTS",
    "TOPIC_SCENE",
    "TOPIC_TF",
    "Log",
    "LogError",
    "LogSample",
    "LogWriter",
    "SceneGeometry",
    "log_summary",
    "read_log",
    "schemas",
]

FORMAT_VERSION = "1"

TOPIC_OBJECT = "/object/state"
TOPIC_ROBOTS = "/robots/state"
TOPIC_REFERENCE = "/leader/reference"
TOPIC_SCENE = "/scene"
TOPIC_TF = "/tf"
STATE_TOPICS = (TOPIC_OBJECT, TOPIC_ROBOTS, TOPIC_REFERENCE)

WORLD_FRAME = "world"
OBJECT_FRAME = "object"

MODEL_ATTACHMENT = "model.xml"
DEFAULT_FORCE_ARROW_SCALE = 0.05  # m of arrow per N of measured force

_MAGIC = b"\x89MCAP0\r\n"
_OPCODE_FOOTER = 0x02
_OPCODE_MESSAGE = 0x05
_OPCODE_CHUNK = 0x06
_OPCODE_ATTACHMENT = 0x09
_OPCODE_METADATA = 0x0C

_SEPARATORS = (",", ":")

# Colours (r, g, b, a) of the Foxglove scene.
_SLAB_RGBA = (0.85, 0.6, 0.3, 1.0)
_SLAB_EDGE_RGBA = (0.35, 0.2, 0.05, 1.0)
_FOLLOWER_RGB = (0.2, 0.45, 0.8)
_LEADER_RGB = (0.9, 0.2, 0.15)
_ARROW_RGBA = (0.1, 0.75, 0.2, 1.0)


def estimated_log_bytes(robot_count: int, ticks: int, *, foxglove: bool = True) -> int:
    """A generous estimate of a log's size on disk (measured: ~130 B per robot and tick with
    the Foxglove channels, ~90 B without, plus ~1 kB per tick), for refusing up front a run
    whose log cannot fit on the disk."""
    per_robot = 140 if foxglove else 90
    return ticks * (1000 + per_robot * robot_count) + 200 * robot_count + 100_000


class LogError(Exception):
    """A log file that cannot be read (not MCAP, cut before any data, unsupported version)."""


# --------------------------------------------------------------------------------------------
# Data model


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


@dataclass(eq=False)
class LogSample:
    """One log tick; everything in the world frame, SI units. Arrays indexed by robot."""

    t: float
    object_position: np.ndarray  # (2,)
    object_yaw: float  # rad
    object_velocity: np.ndarray  # (2,)
    object_omega: float  # rad/s
    reference_position: np.ndarray  # (2,) leader's reference for the object centre
    reference_velocity: np.ndarray  # (2,)
    roles: Sequence[str]  # per robot: "leader" / "follower"
    force_command: np.ndarray  # (N, 2) N
    force_measured: np.ndarray  # (N, 2) N, force the robot applies to the object
    contact_velocity: np.ndarray  # (N, 2) m/s, velocity of the robot's attachment point
    torque_command: np.ndarray  # (N,) N m, yaw torque (only the leader's is nonzero)
    robot_position: np.ndarray  # (N, 2) robot base centres
    robot_yaw: np.ndarray  # (N,)


# --------------------------------------------------------------------------------------------
# JSON schemas


def _number(description: str) -> dict[str, Any]:
    return {"type": "number", "description": description}


def _numbers(description: str) -> dict[str, Any]:
    return {"type": "array", "items": {"type": "number"}, "description": description}


def _xy(description: str) -> dict[str, Any]:
    return {
        "type": "object",
        "description": description,
        "properties": {"x": _number("x component"), "y": _number("y component")},
        "required": ["x", "y"],
    }


def _xy_per_robot(description: str) -> dict[str, Any]:
    return {
        "type": "object",
        "description": description + "; x[i], y[i] belong to robot id[i]",
        "properties": {"x": _numbers("x components"), "y": _numbers("y components")},
        "required": ["x", "y"],
    }


def _message(title: str, description: str, properties: dict[str, Any]) -> dict[str, Any]:
    return {
        "title": title,
        "description": description,
        "type": "object",
        "properties": properties,
        "required": list(properties),
    }


_TIME_S = _number("simulation time, s")

OBJECT_STATE_SCHEMA = _message(
    "coop_manip.ObjectState",
    "Pose and velocity of the carried object's centre, world frame.",
    {
        "t": _TIME_S,
        "position": _xy("object centre position, m"),
        "yaw": _number("object yaw about +z, rad"),
        "velocity": _xy("object centre velocity, m/s"),
        "omega": _number("object yaw rate, rad/s"),
    },
)

ROBOTS_STATE_SCHEMA = _message(
    "coop_manip.RobotsState",
    "Per-robot state, world frame; every array is indexed by robot (index 0 = robot id 1 = "
    "leader).",
    {
        "t": _TIME_S,
        "id": {"type": "array", "items": {"type": "integer"}, "description": "robot ids"},
        "role": {
            "type": "array",
            "items": {"type": "string"},
            "description": "robot roles: leader or follower",
        },
        "force_command": _xy_per_robot("commanded force, N"),
        "force_measured": _xy_per_robot(
            "wrist force/torque sensor: force the robot applies to the object, N"
        ),
        "contact_velocity": _xy_per_robot("velocity of the robot's attachment point, m/s"),
        "torque_command": _numbers("commanded yaw torque, N m (only the leader's is nonzero)"),
        "position": _xy_per_robot("robot base centre position, m"),
        "yaw": _numbers("robot base yaw, rad"),
    },
)

LEADER_REFERENCE_SCHEMA = _message(
    "coop_manip.LeaderReference",
    "The leader's reference for the object centre, world frame.",
    {
        "t": _TIME_S,
        "position": _xy("reference position, m"),
        "velocity": _xy("reference velocity, m/s"),
    },
)


# Foxglove's well-known schemas, rebuilt from their published definitions
# (https://docs.foxglove.dev/docs/visualization/message-schemas).


def _fg(title: str, description: str, properties: dict[str, Any]) -> dict[str, Any]:
    return {
        "title": title,
        "description": description,
        "type": "object",
        "properties": properties,
        "required": list(properties),
    }


def _fg_time(description: str) -> dict[str, Any]:
    return {
        "type": "object",
        "title": "time",
        "description": description,
        "properties": {
            "sec": {"type": "integer", "minimum": 0},
            "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999},
        },
        "required": ["sec", "nsec"],
    }


def _fg_duration(description: str) -> dict[str, Any]:
    return {
        "type": "object",
        "title": "duration",
        "description": description,
        "properties": {
            "sec": {"type": "integer"},
            "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999},
        },
        "required": ["sec", "nsec"],
    }


def _fg_vector3(description: str) -> dict[str, Any]:
    return _fg(
        "foxglove.Vector3",
        description,
        {a: _number(f"{a} coordinate length") for a in "xyz"},
    )


def _fg_point3(description: str) -> dict[str, Any]:
    return _fg(
        "foxglove.Point3", description, {a: _number(f"{a} coordinate position") for a in "xyz"}
    )


def _fg_quaternion(description: str) -> dict[str, Any]:
    return _fg("foxglove.Quaternion", description, {a: _number(f"{a} value") for a in "xyzw"})


def _fg_pose(description: str) -> dict[str, Any]:
    return _fg(
        "foxglove.Pose",
        description,
        {
            "position": _fg_vector3("Point denoting position in 3D space"),
            "orientation": _fg_quaternion("Quaternion denoting orientation in 3D space"),
        },
    )


def _fg_color(description: str) -> dict[str, Any]:
    return _fg(
        "foxglove.Color",
        description,
        {
            "r": _number("Red value between 0 and 1"),
            "g": _number("Green value between 0 and 1"),
            "b": _number("Blue value between 0 and 1"),
            "a": _number("Alpha value between 0 and 1"),
        },
    )


def _fg_array(items: dict[str, Any], description: str) -> dict[str, Any]:
    return {"type": "array", "items": items, "description": description}


def _fg_enum(title: str, description: str, values: Sequence[tuple[str, int]]) -> dict[str, Any]:
    # Foxglove writes enums as oneOf consts; "type" is added so stricter parsers accept it too.
    return {
        "title": title,
        "description": description,
        "type": "integer",
        "oneOf": [{"title": name, "const": value} for name, value in values],
    }


def _fg_bool(description: str) -> dict[str, Any]:
    return {"type": "boolean", "description": description}


def _fg_string(description: str) -> dict[str, Any]:
    return {"type": "string", "description": description}


def _fg_scene_entity() -> dict[str, Any]:
    pose = _fg_pose
    color = _fg_color
    indices = _fg_array({"type": "integer", "minimum": 0}, "Indices into points and colors")
    arrow = _fg(
        "foxglove.ArrowPrimitive",
        "A primitive representing an arrow",
        {
            "pose": pose("Position of the arrow's tail; identity orientation points along +x"),
            "shaft_length": _number("Length of the arrow shaft"),
            "shaft_diameter": _number("Diameter of the arrow shaft"),
            "head_length": _number("Length of the arrow head"),
            "head_diameter": _number("Diameter of the arrow head"),
            "color": color("Color of the arrow"),
        },
    )
    cube = _fg(
        "foxglove.CubePrimitive",
        "A primitive representing a cube or rectangular prism",
        {
            "pose": pose("Position of the center of the cube and orientation of the cube"),
            "size": _fg_vector3("Size of the cube along each axis"),
            "color": color("Color of the cube"),
        },
    )
    sphere = _fg(
        "foxglove.SpherePrimitive",
        "A primitive representing a sphere or ellipsoid",
        {
            "pose": pose("Position of the center of the sphere and orientation of the sphere"),
            "size": _fg_vector3("Size (diameter) of the sphere along each axis"),
            "color": color("Color of the sphere"),
        },
    )
    cylinder = _fg(
        "foxglove.CylinderPrimitive",
        "A primitive representing a cylinder, elliptic cylinder, or truncated cone",
        {
            "pose": pose("Position of the center of the cylinder; flat faces normal to z"),
            "size": _fg_vector3("Size of the cylinder's bounding box"),
            "bottom_scale": _number("0-1, ratio of the bottom face diameter to the bounding box"),
            "top_scale": _number("0-1, ratio of the top face diameter to the bounding box"),
            "color": color("Color of the cylinder"),
        },
    )
    line = _fg(
        "foxglove.LinePrimitive",
        "A primitive representing a series of points connected by lines",
        {
            "type": _fg_enum(
                "foxglove.LineType",
                "Drawing primitive to use for lines",
                [("LINE_STRIP", 0), ("LINE_LOOP", 1), ("LINE_LIST", 2)],
            ),
            "pose": pose("Origin of lines relative to reference frame"),
            "thickness": _number("Line thickness"),
            "scale_invariant": _fg_bool("thickness in screen pixels (true) or world units"),
            "points": _fg_array(_fg_point3("A point in 3D space"), "Points along the line"),
            "color": color("Solid color of the whole line; ignored if colors is non-empty"),
            "colors": _fg_array(color("A color in RGBA format"), "Per-point colors"),
            "indices": indices,
        },
    )
    triangles = _fg(
        "foxglove.TriangleListPrimitive",
        "A primitive representing a set of triangles or a surface tiled by triangles",
        {
            "pose": pose("Origin of triangles relative to reference frame"),
            "points": _fg_array(_fg_point3("A point in 3D space"), "Vertices, as triples"),
            "color": color("Solid color of the whole shape; ignored if colors is non-empty"),
            "colors": _fg_array(color("A color in RGBA format"), "Per-vertex colors"),
            "indices": indices,
        },
    )
    text = _fg(
        "foxglove.TextPrimitive",
        "A primitive representing a text label",
        {
            "pose": pose("Position of the center of the text box and orientation of the text"),
            "billboard": _fg_bool("Whether the text always faces the camera"),
            "font_size": _number("Font size (height of one line of text)"),
            "scale_invariant": _fg_bool("font_size in screen pixels (true) or world units"),
            "color": color("Color of the text"),
            "text": _fg_string("Text"),
        },
    )
    model = _fg(
        "foxglove.ModelPrimitive",
        "A primitive representing a 3D model file loaded from an external URL or embedded data",
        {
            "pose": pose("Origin of model relative to reference frame"),
            "scale": _fg_vector3("Scale factor to apply to the model along each axis"),
            "color": color("Solid color to use for the whole model if override_color is true"),
            "override_color": _fg_bool("Whether to use color instead of embedded materials"),
            "url": _fg_string("URL pointing to model file"),
            "media_type": _fg_string("Media type of embedded model (e.g. model/gltf-binary)"),
            "data": {
                "type": "string",
                "contentEncoding": "base64",
                "description": "Embedded model",
            },
        },
    )
    key_value = _fg(
        "foxglove.KeyValuePair",
        "A key with its associated value",
        {"key": _fg_string("Key"), "value": _fg_string("Value")},
    )
    return _fg(
        "foxglove.SceneEntity",
        "A visual element in a 3D scene, composed of primitives sharing one frame of reference",
        {
            "timestamp": _fg_time("Timestamp of the entity"),
            "frame_id": _fg_string("Frame of reference"),
            "id": _fg_string("Identifier; replaces any prior entity on the topic with this id"),
            "lifetime": _fg_duration("Time after which the entity is removed; zero = never"),
            "frame_locked": _fg_bool("Whether the entity follows frame_id as it moves"),
            "metadata": _fg_array(key_value, "Additional user-provided metadata"),
            "arrows": _fg_array(arrow, "Arrow primitives"),
            "cubes": _fg_array(cube, "Cube primitives"),
            "spheres": _fg_array(sphere, "Sphere primitives"),
            "cylinders": _fg_array(cylinder, "Cylinder primitives"),
            "lines": _fg_array(line, "Line primitives"),
            "triangles": _fg_array(triangles, "Triangle list primitives"),
            "texts": _fg_array(text, "Text primitives"),
            "models": _fg_array(model, "Model primitives"),
        },
    )


SCENE_UPDATE_SCHEMA = _fg(
    "foxglove.SceneUpdate",
    "An update to the entities displayed in a 3D scene",
    {
        "deletions": _fg_array(
            _fg(
                "foxglove.SceneEntityDeletion",
                "Command to remove previously published entities",
                {
                    "timestamp": _fg_time("Only matching entities earlier than this are deleted"),
                    "type": _fg_enum(
                        "foxglove.SceneEntityDeletionType",
                        "Type of deletion action to perform",
                        [("MATCHING_ID", 0), ("ALL", 1)],
                    ),
                    "id": _fg_string("Identifier which must match if type is MATCHING_ID"),
                },
            ),
            "Scene entities to delete",
        ),
        "entities": _fg_array(_fg_scene_entity(), "Scene entities to add or replace"),
    },
)

FRAME_TRANSFORMS_SCHEMA = _fg(
    "foxglove.FrameTransforms",
    "An array of FrameTransform messages",
    {
        "transforms": _fg_array(
            _fg(
                "foxglove.FrameTransform",
                "A transform between two reference frames in 3D space",
                {
                    "timestamp": _fg_time("Timestamp of transform"),
                    "parent_frame_id": _fg_string("Name of the parent frame"),
                    "child_frame_id": _fg_string("Name of the child frame"),
                    "translation": _fg_vector3("Translation component of the transform"),
                    "rotation": _fg_quaternion("Rotation component of the transform"),
                },
            ),
            "Array of transforms",
        )
    },
)

# topic -> (schema name, JSON schema)
_CHANNELS: dict[str, tuple[str, dict[str, Any]]] = {
    TOPIC_OBJECT: ("coop_manip.ObjectState", OBJECT_STATE_SCHEMA),
    TOPIC_ROBOTS: ("coop_manip.RobotsState", ROBOTS_STATE_SCHEMA),
    TOPIC_REFERENCE: ("coop_manip.LeaderReference", LEADER_REFERENCE_SCHEMA),
    TOPIC_SCENE: ("foxglove.SceneUpdate", SCENE_UPDATE_SCHEMA),
    TOPIC_TF: ("foxglove.FrameTransforms", FRAME_TRANSFORMS_SCHEMA),
}


def schemas() -> dict[str, tuple[str, dict[str, Any]]]:
    """Topic -> (schema name, JSON schema) for every channel of the format (a deep copy)."""
    return copy.deepcopy(_CHANNELS)


# --------------------------------------------------------------------------------------------
# Writer helpers


def _dumps(obj: Any) -> bytes:
    """Compact JSON; non-finite floats (which JSON cannot hold) become null."""
    try:
        return json.dumps(obj, separators=_SEPARATORS, allow_nan=False).encode()
    except ValueError:
        return json.dumps(_finite_or_none(obj), separators=_SEPARATORS).encode()


def _finite_or_none(obj: Any) -> Any:
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _finite_or_none(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_finite_or_none(v) for v in obj]
    return obj


def _xy_dict(v: np.ndarray) -> dict[str, float]:
    x, y = v.tolist()
    return {"x": x, "y": y}


def _xy_columns(a: np.ndarray) -> dict[str, list[float]]:
    x, y = a.T.tolist()
    return {"x": x, "y": y}


def _vec(value: Any, shape: tuple[int, ...], name: str) -> np.ndarray:
    a = np.asarray(value, dtype=np.float64)
    if a.shape != shape:
        raise ValueError(f"LogSample.{name} must have shape {shape}, got {a.shape}")
    return a


def _time_ns(t: float) -> int:
    if not math.isfinite(t) or t < 0:
        raise ValueError(f"LogSample.t must be finite and >= 0, got {t!r}")
    return round(t * 1e9)


# Placeholders in the Foxglove message templates: a template is produced by json.dumps of the
# real message structure with marker strings, then the markers become printf conversions, so
# a tick costs one `%` over a flat tuple instead of building thousands of dicts.
_F = "\x00f"  # float, 5 decimals (10 um, 1e-5 quaternion): /scene and /tf are for display
_D = "\x00d"  # integer (Foxglove time fields)
_ZERO_TIME = {"sec": 0, "nsec": 0}


def _template(obj: Any) -> str:
    text = json.dumps(obj, separators=_SEPARATORS).replace("%", "%%")
    return text.replace(json.dumps(_F), "%.5f").replace(json.dumps(_D), "%d")


def _xyz(x: Any, y: Any, z: Any) -> dict[str, Any]:
    return {"x": x, "y": y, "z": z}


def _rgba(c: Sequence[Any]) -> dict[str, Any]:
    return {"r": c[0], "g": c[1], "b": c[2], "a": c[3]}


def _yaw_pose(x: Any, y: Any, z: Any) -> dict[str, Any]:
    return {"position": _xyz(x, y, z), "orientation": {"x": 0.0, "y": 0.0, "z": _F, "w": _F}}


def _entity(entity_id: str, **primitives: list[Any]) -> dict[str, Any]:
    entity: dict[str, Any] = {
        "timestamp": {"sec": _D, "nsec": _D},
        "frame_id": WORLD_FRAME,
        "id": entity_id,
        "lifetime": _ZERO_TIME,
        "frame_locked": False,
        "metadata": [],
    }
    for kind in ("arrows", "cubes", "spheres", "cylinders", "lines", "triangles", "texts"):
        entity[kind] = primitives.get(kind, [])
    entity["models"] = []
    return entity


class _FoxgloveEncoder:
    """Builds the /scene and /tf messages of a tick from precomputed templates."""

    def __init__(self, geometry: SceneGeometry, force_arrow_scale: float) -> None:
        g = geometry
        n = len(g.robot_ids)
        self.contacts = g.contact_points
        self.scale = float(force_arrow_scale)
        half = g.thickness / 2
        outline = counter_clockwise(g.outline)
        k = len(outline)
        top = [_xyz(x, y, half) for x, y in outline.tolist()]
        bottom = [_xyz(x, y, -half) for x, y in outline.tolist()]
        points: list[dict[str, float]] = []
        for a, b, c in triangulate(outline).tolist():
            points += [top[a], top[b], top[c], bottom[a], bottom[c], bottom[b]]
        for i in range(k):  # side walls, outward facing
            j = (i + 1) % k
            points += [bottom[i], bottom[j], top[j], bottom[i], top[j], top[i]]
        edge = [_xyz(x, y, half + 0.001) for x, y in outline.tolist()]
        slab = _entity(
            "object",
            lines=[
                {
                    "type": 1,  # LINE_LOOP
                    "pose": _yaw_pose(_F, _F, g.height),
                    "thickness": 2.0,
                    "scale_invariant": True,
                    "points": edge,
                    "color": _rgba(_SLAB_EDGE_RGBA),
                    "colors": [],
                    "indices": [],
                }
            ],
            triangles=[
                {
                    "pose": _yaw_pose(_F, _F, g.height),
                    "points": points,
                    "color": _rgba(_SLAB_RGBA),
                    "colors": [],
                    "indices": [],
                }
            ],
        )
        arrow_z = g.height + half + 0.005  # just above the slab top
        cyl_height = max(g.height, 0.02)
        robots = [
            _entity(
                f"robot_{rid}",
                arrows=[
                    {
                        "pose": _yaw_pose(_F, _F, arrow_z),
                        "shaft_length": _F,
                        "shaft_diameter": 0.25 * g.robot_radius,
                        "head_length": _F,
                        "head_diameter": 0.5 * g.robot_radius,
                        "color": _rgba(_ARROW_RGBA),
                    }
                ],
                cylinders=[
                    {
                        "pose": _yaw_pose(_F, _F, cyl_height / 2),
                        "size": _xyz(2 * g.robot_radius, 2 * g.robot_radius, cyl_height),
                        "bottom_scale": 1.0,
                        "top_scale": 1.0,
                        "color": _rgba((_F, _F, _F, 1.0)),
                    }
                ],
            )
            for rid in g.robot_ids
        ]
        self.scene_template = (
            '{"deletions":[],"entities":[' + ",".join(_template(e) for e in [slab, *robots]) + "]}"
        )
        transform = {
            "timestamp": {"sec": _D, "nsec": _D},
            "parent_frame_id": WORLD_FRAME,
            "child_frame_id": OBJECT_FRAME,
            "translation": _xyz(_F, _F, g.height),
            "rotation": {"x": 0.0, "y": 0.0, "z": _F, "w": _F},
        }
        parts = [_template(transform)]
        for rid in g.robot_ids:
            transform["child_frame_id"] = f"robot_{rid}"
            transform["translation"] = _xyz(_F, _F, 0.0)
            parts.append(_template(transform))
        self.tf_template = '{"transforms":[' + ",".join(parts) + "]}"
        # per-robot values in template order: sec, nsec, arrow x, y, qz, qw, shaft, head,
        # cylinder x, y, qz, qw, r, g, b; /tf rows: sec, nsec, x, y, qz, qw
        self._scene_values = np.empty((n, 15))
        self._tf_values = np.empty((n + 1, 6))
        self._roles: tuple[str, ...] | None = None
        self._rgb = np.empty((n, 3))

    def encode(self, ns: int, s: _Checked) -> tuple[bytes, bytes]:
        sec, nsec = divmod(ns, 1_000_000_000)
        c, sn = math.cos(s.object_yaw), math.sin(s.object_yaw)
        ox, oy = s.object_position.tolist()
        oqz, oqw = math.sin(s.object_yaw / 2), math.cos(s.object_yaw / 2)
        if s.roles != self._roles:
            self._roles = s.roles
            leader = np.array([r == "leader" for r in s.roles], dtype=bool)
            self._rgb[:] = np.where(leader[:, None], _LEADER_RGB, _FOLLOWER_RGB)

        v = self._scene_values
        v[:, 0] = sec
        v[:, 1] = nsec
        r = self.contacts
        v[:, 2] = ox + c * r[:, 0] - sn * r[:, 1]  # arrow tail at the attachment point
        v[:, 3] = oy + sn * r[:, 0] + c * r[:, 1]
        f = s.force_measured
        half_angle = 0.5 * np.arctan2(f[:, 1], f[:, 0])
        v[:, 4] = np.sin(half_angle)
        v[:, 5] = np.cos(half_angle)
        length = self.scale * np.hypot(f[:, 0], f[:, 1])
        v[:, 6] = 0.7 * length  # shaft
        v[:, 7] = 0.3 * length  # head
        v[:, 8:10] = s.robot_position
        half_yaw = 0.5 * s.robot_yaw
        v[:, 10] = np.sin(half_yaw)
        v[:, 11] = np.cos(half_yaw)
        v[:, 12:15] = self._rgb

        w = self._tf_values
        w[:, 0] = sec
        w[:, 1] = nsec
        w[0, 2:] = (ox, oy, oqz, oqw)
        w[1:, 2:4] = s.robot_position
        w[1:, 4] = v[:, 10]
        w[1:, 5] = v[:, 11]
        if not (np.isfinite(v).all() and np.isfinite(w).all()):
            np.nan_to_num(v, copy=False, nan=0.0, posinf=0.0, neginf=0.0)
            np.nan_to_num(w, copy=False, nan=0.0, posinf=0.0, neginf=0.0)

        slab = [sec, nsec, ox, oy, oqz, oqw, ox, oy, oqz, oqw]
        if not all(map(math.isfinite, slab)):
            slab = [x if math.isfinite(x) else 0.0 for x in slab]
        scene = self.scene_template % tuple(slab + v.ravel().tolist())
        tf = self.tf_template % tuple(w.ravel().tolist())
        return scene.encode(), tf.encode()


@dataclass
class _Checked:
    """A LogSample converted to float64 arrays of the right shapes."""

    t: float
    object_position: np.ndarray
    object_yaw: float
    object_velocity: np.ndarray
    object_omega: float
    reference_position: np.ndarray
    reference_velocity: np.ndarray
    roles: tuple[str, ...]
    force_command: np.ndarray
    force_measured: np.ndarray
    contact_velocity: np.ndarray
    torque_command: np.ndarray
    robot_position: np.ndarray
    robot_yaw: np.ndarray


def _check(s: LogSample, n: int, known_roles: tuple[str, ...] | None) -> _Checked:
    roles = tuple(s.roles)
    if roles != known_roles and (len(roles) != n or not all(isinstance(r, str) for r in roles)):
        raise ValueError(f"LogSample.roles must be {n} strings, got {roles!r}")
    return _Checked(
        t=float(s.t),
        object_position=_vec(s.object_position, (2,), "object_position"),
        object_yaw=float(s.object_yaw),
        object_velocity=_vec(s.object_velocity, (2,), "object_velocity"),
        object_omega=float(s.object_omega),
        reference_position=_vec(s.reference_position, (2,), "reference_position"),
        reference_velocity=_vec(s.reference_velocity, (2,), "reference_velocity"),
        roles=roles,
        force_command=_vec(s.force_command, (n, 2), "force_command"),
        force_measured=_vec(s.force_measured, (n, 2), "force_measured"),
        contact_velocity=_vec(s.contact_velocity, (n, 2), "contact_velocity"),
        torque_command=_vec(s.torque_command, (n,), "torque_command"),
        robot_position=_vec(s.robot_position, (n, 2), "robot_position"),
        robot_yaw=_vec(s.robot_yaw, (n,), "robot_yaw"),
    )


def _string_map(name: str, data: Mapping[str, str]) -> dict[str, str]:
    bad = [k for k, v in data.items() if not isinstance(k, str) or not isinstance(v, str)]
    if bad:
        raise TypeError(f"metadata {name!r}: keys and values must be str, not for {bad[:3]!r}")
    return dict(data)


# --------------------------------------------------------------------------------------------
# Writer


class LogWriter:
    """Writes a run to an MCAP file (zstd chunks, JSON messages, log_time = sim time in ns).

    Use as a context manager: the file is finished (summary and index written) on leaving
    the block, also on an exception or KeyboardInterrupt. Each ``write`` adds one message to
    every channel; ``/scene`` draws force arrows ``force_arrow_scale`` m long per N. Every
    ``flush_interval`` seconds of log time the open chunk is finished and handed to the OS, so
    a process killed outright (``kill -9``) loses at most that much; the rest reads back
    through ``read_log`` (``complete=False``). ``foxglove_every = k`` writes ``/scene`` and
    ``/tf`` on every k-th tick only (they are for display and cost the most to write).
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        scenario: Mapping[str, str],
        model_xml: str,
        geometry: SceneGeometry,
        foxglove: bool = True,
        chunk_size: int = 256 * 1024,
        force_arrow_scale: float = DEFAULT_FORCE_ARROW_SCALE,
        flush_interval: float = 1.0,
        foxglove_every: int = 1,
    ) -> None:
        import mujoco  # imported here: readers of logs need not load MuJoCo

        scenario_map = _string_map("scenario", scenario)
        self.path = os.fspath(path)
        self.geometry = geometry
        self._n = len(geometry.robot_ids)
        self._ids_json = list(geometry.robot_ids)
        self._closed = False
        self._ticks = 0
        self._last_ns = -1
        self._flush_interval_ns = round(flush_interval * 1e9)
        self._foxglove_every = max(int(foxglove_every), 1)
        self._last_flush_ns = 0
        self._roles: tuple[str, ...] | None = None
        self._roles_json: list[str] = []
        self._foxglove = _FoxgloveEncoder(geometry, force_arrow_scale) if foxglove else None
        self._file: IO[bytes] = open(self.path, "wb")  # noqa: SIM115 - closed in close()
        try:
            self._mcap = Writer(self._file, chunk_size=chunk_size, compression=CompressionType.ZSTD)
            self._mcap.start(profile="", library=f"coop_manip/{__version__}; {LIBRARY_IDENTIFIER}")
            topics = [*STATE_TOPICS, TOPIC_TF, TOPIC_SCENE] if foxglove else list(STATE_TOPICS)
            self._channel: dict[str, int] = {}
            for topic in topics:
                name, schema = _CHANNELS[topic]
                schema_id = self._mcap.register_schema(
                    name=name,
                    encoding="jsonschema",
                    data=json.dumps(schema, separators=_SEPARATORS).encode(),
                )
                meta = {}
                if topic == TOPIC_SCENE:
                    meta = {"force_arrow_scale_m_per_N": repr(float(force_arrow_scale))}
                self._channel[topic] = self._mcap.register_channel(
                    topic=topic, message_encoding="json", schema_id=schema_id, metadata=meta
                )
            self._mcap.add_metadata("scenario", dict(sorted(scenario_map.items())))
            self._mcap.add_metadata(
                "coop_manip",
                {
                    "format_version": FORMAT_VERSION,
                    "coop_manip": __version__,
                    "mujoco": mujoco.__version__,
                    "numpy": np.__version__,
                },
            )
            self._mcap.add_attachment(
                create_time=0,
                log_time=0,
                name=MODEL_ATTACHMENT,
                media_type="application/xml",
                data=model_xml.encode(),
            )
        except BaseException:
            self._closed = True
            self._file.close()
            raise

    def __enter__(self) -> LogWriter:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    @property
    def closed(self) -> bool:
        return self._closed

    def write(self, sample: LogSample) -> None:
        """Log one tick: one message on every channel, stamped with ``sample.t``."""
        if self._closed:
            raise ValueError(f"LogWriter for {self.path} is closed")
        s = _check(sample, self._n, self._roles)
        ns = _time_ns(s.t)
        if ns < self._last_ns:
            raise ValueError(f"LogSample.t went backwards: {s.t!r} after {self._last_ns / 1e9!r}")
        if s.roles != self._roles:
            self._roles, self._roles_json = s.roles, list(s.roles)

        t = s.t
        payloads = [
            (
                TOPIC_OBJECT,
                _dumps(
                    {
                        "t": t,
                        "position": _xy_dict(s.object_position),
                        "yaw": s.object_yaw,
                        "velocity": _xy_dict(s.object_velocity),
                        "omega": s.object_omega,
                    }
                ),
            ),
            (
                TOPIC_ROBOTS,
                _dumps(
                    {
                        "t": t,
                        "id": self._ids_json,
                        "role": self._roles_json,
                        "force_command": _xy_columns(s.force_command),
                        "force_measured": _xy_columns(s.force_measured),
                        "contact_velocity": _xy_columns(s.contact_velocity),
                        "torque_command": s.torque_command.tolist(),
                        "position": _xy_columns(s.robot_position),
                        "yaw": s.robot_yaw.tolist(),
                    }
                ),
            ),
            (
                TOPIC_REFERENCE,
                _dumps(
                    {
                        "t": t,
                        "position": _xy_dict(s.reference_position),
                        "velocity": _xy_dict(s.reference_velocity),
                    }
                ),
            ),
        ]
        if self._foxglove is not None and self._ticks % self._foxglove_every == 0:
            scene, tf = self._foxglove.encode(ns, s)
            payloads += [(TOPIC_TF, tf), (TOPIC_SCENE, scene)]
        # every payload is built before the first is added: a failed write adds nothing
        seq = self._ticks & 0xFFFFFFFF
        for topic, data in payloads:
            self._mcap.add_message(
                self._channel[topic], log_time=ns, data=data, publish_time=ns, sequence=seq
            )
        self._ticks += 1
        self._last_ns = ns
        if ns - self._last_flush_ns >= self._flush_interval_ns:
            # Close the chunk and hand it to the OS: a killed run loses at most this much.
            self._mcap.flush()
            self._last_flush_ns = ns

    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        """Add a metadata record (e.g. ``"summary"`` at the end of the run)."""
        if self._closed:
            raise ValueError(f"LogWriter for {self.path} is closed")
        self._mcap.add_metadata(name, _string_map(name, data))

    def close(self) -> None:
        """Finish the file (summary section, indexes, footer) and close it. Idempotent."""
        if self._closed:
            return
        self._closed = True
        try:
            self._mcap.finish()
        finally:
            self._file.close()


# --------------------------------------------------------------------------------------------
# Reader


@dataclass(repr=False)
class Log:
    """A log read back as numpy arrays (see docs/log-format.md for every field)."""

    scenario: dict[str, str]
    versions: dict[str, str]
    metadata: dict[str, dict[str, str]]
    model_xml: str | None
    object: dict[str, np.ndarray]
    robots: dict[str, np.ndarray]
    reference: dict[str, np.ndarray]
    complete: bool
    message_counts: dict[str, int]
    extra: dict[str, list[Any]] = field(default_factory=dict)  # decoded /scene, /tf if asked

    def __repr__(self) -> str:
        ticks = {k: len(v["t"]) for k, v in self._groups().items()}
        return (
            f"Log(complete={self.complete}, robots={len(self.robots['id'])}, ticks={ticks}, "
            f"metadata={sorted(self.metadata)}, model_xml={self.model_xml is not None})"
        )

    def _groups(self) -> dict[str, dict[str, np.ndarray]]:
        return {"object": self.object, "robots": self.robots, "reference": self.reference}


try:  # twice as fast as the standard library on these messages (10^6-message logs)
    from orjson import loads as _loads
except ImportError:  # pragma: no cover - orjson is a dependency; json is the fallback
    _loads = json.loads


class _Collector:
    """Accumulates decoded messages of the wanted topics."""

    def __init__(self, path: str, wanted: set[str]) -> None:
        self.path = path
        self.wanted = wanted
        self.object: dict[str, list[Any]] = {
            k: [] for k in ("t", "position", "yaw", "velocity", "omega")
        }
        self.reference: dict[str, list[Any]] = {k: [] for k in ("t", "position", "velocity")}
        self.robots: dict[str, list[Any]] = {k: [] for k in _ROBOT_FIELDS}
        self.ids: list[int] | None = None
        self.extra: dict[str, list[Any]] = {}
        self.counts: dict[str, int] = {}

    def add(self, topic: str, log_time: int, data: bytes) -> None:
        if topic not in self.wanted:
            return
        try:
            msg = _loads(data)
            if topic == TOPIC_OBJECT:
                o = self.object
                o["t"].append(msg["t"])
                o["position"].append(_xy_of(msg["position"]))
                o["yaw"].append(msg["yaw"])
                o["velocity"].append(_xy_of(msg["velocity"]))
                o["omega"].append(msg["omega"])
            elif topic == TOPIC_REFERENCE:
                r = self.reference
                r["t"].append(msg["t"])
                r["position"].append(_xy_of(msg["position"]))
                r["velocity"].append(_xy_of(msg["velocity"]))
            elif topic == TOPIC_ROBOTS:
                if self.ids is None:
                    self.ids = msg["id"]
                elif msg["id"] != self.ids:
                    raise LogError(f"{self.path}: robot ids changed at t={msg['t']}")
                for key in _ROBOT_FIELDS:
                    value = msg[key]
                    self.robots[key].append(
                        (value["x"], value["y"]) if isinstance(value, dict) else value
                    )
            else:
                self.extra.setdefault(topic, []).append(msg)
        except LogError:
            raise
        except (ValueError, KeyError, TypeError) as exc:
            raise LogError(
                f"{self.path}: bad message on {topic} at log_time {log_time} ns: "
                f"{type(exc).__name__}: {exc}"
            ) from None


_ROBOT_FIELDS = (
    "t",
    "role",
    "force_command",
    "force_measured",
    "contact_velocity",
    "torque_command",
    "position",
    "yaw",
)
_ROBOT_VECTORS = ("force_command", "force_measured", "contact_velocity", "position")


def _xy_of(value: dict[str, Any]) -> tuple[Any, Any]:
    return value["x"], value["y"]


def _floats(values: list[Any], empty_shape: tuple[int, ...]) -> np.ndarray:
    if not values:
        return np.zeros(empty_shape)
    return np.array(values, dtype=np.float64)  # JSON null (non-finite when written) -> NaN


class _Limited(io.RawIOBase):
    """A read-only view of the first `limit` bytes of a file."""

    def __init__(self, f: IO[bytes], limit: int) -> None:
        self._f = f
        self._left = limit

    def readable(self) -> bool:
        return True

    def readinto(self, buffer: Any) -> int:
        n = min(len(buffer), self._left)
        data = self._f.read(n)
        buffer[: len(data)] = data
        self._left -= len(data)
        return len(data)


def _top_level_records(f: IO[bytes]) -> Iterator[tuple[int, int, int]]:
    """(opcode, offset, total length) of every complete top-level record, up to the footer."""
    size = f.seek(0, io.SEEK_END)
    offset = len(_MAGIC)
    while offset + 9 <= size:
        f.seek(offset)
        opcode, length = struct.unpack("<BQ", f.read(9))
        end = offset + 9 + length
        if end > size:
            return
        yield opcode, offset, end - offset
        if opcode == _OPCODE_FOOTER:
            return
        offset = end


def _check_magic(f: IO[bytes], path: str) -> None:
    head = f.read(len(_MAGIC))
    if not head:
        raise LogError(f"{path}: empty file, not an MCAP log")
    if head != _MAGIC:
        raise LogError(f"{path}: not an MCAP file (bad magic bytes)")


def _ends_with_magic(f: IO[bytes]) -> bool:
    size = f.seek(0, io.SEEK_END)
    if size < 2 * len(_MAGIC):
        return False
    f.seek(size - len(_MAGIC))
    return f.read(len(_MAGIC)) == _MAGIC


def _read_indexed(
    f: IO[bytes], path: str, wanted: set[str]
) -> tuple[_Collector, dict[str, Any]] | None:
    """Read through the summary and index; None when the file has no usable summary."""
    if not _ends_with_magic(f):
        return None  # cut: no footer
    f.seek(0)
    reader = make_reader(f, validate_crcs=True)
    summary = reader.get_summary()
    if summary is None or summary.statistics is None:
        return None
    info: dict[str, Any] = {"metadata": {}, "attachments": {}}
    for m in reader.iter_metadata():
        info["metadata"][m.name] = dict(m.metadata)
    for a in reader.iter_attachments():
        info["attachments"][a.name] = a.data
    collector = _Collector(path, wanted)
    channels = summary.channels
    counts = summary.statistics.channel_message_counts
    collector.counts = {channels[cid].topic: n for cid, n in sorted(counts.items())}
    for ch in channels.values():
        collector.counts.setdefault(ch.topic, 0)
    topics = sorted(t for t in wanted if t in collector.counts)
    if topics:
        wanted_ids = {cid: ch.topic for cid, ch in channels.items() if ch.topic in topics}
        indexes = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
        if indexes and all(c.compression in ("zstd", "") for c in indexes):
            for index in indexes:
                _scan_chunk(f, path, index, wanted_ids, collector)
        else:  # another compression: the mcap library's reader (slower)
            for _, channel, message in reader.iter_messages(topics=topics, log_time_order=False):
                collector.add(channel.topic, message.log_time, message.data)
    return collector, info


_MESSAGE_HEADER = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time
_RECORD_HEADER = struct.Struct("<BQ")  # opcode, length


def _scan_chunk(
    f: IO[bytes], path: str, index: Any, wanted: dict[int, str], collector: _Collector
) -> None:
    """Decompress one chunk and hand its messages on wanted channels to the collector.

    Reading the message records with struct is several times faster than the mcap library's
    record objects (which matters for 10^6-message logs); the chunk's CRC is still checked
    (a ValueError on a mismatch sends read_log to its streaming reader, which keeps the chunks
    before the corrupt one).
    Messages are taken in file order, which is time order for these logs."""
    f.seek(index.chunk_start_offset)
    raw = f.read(index.chunk_length)
    body = 9 + 8 + 8 + 8  # opcode, length, message start/end times, uncompressed size
    (crc,) = struct.unpack_from("<I", raw, body)
    (name_length,) = struct.unpack_from("<I", raw, body + 4)
    start = body + 8 + name_length
    (records_length,) = struct.unpack_from("<Q", raw, start)
    records = raw[start + 8 : start + 8 + records_length]
    if index.compression == "zstd":
        records = zstandard.ZstdDecompressor().decompress(
            records, max_output_size=index.uncompressed_size
        )
    if crc and zlib.crc32(records) != crc:
        raise ValueError(f"{path}: chunk at byte {index.chunk_start_offset} fails its CRC")
    position, end = 0, len(records)
    unpack_record, unpack_message = _RECORD_HEADER.unpack_from, _MESSAGE_HEADER.unpack_from
    add = collector.add
    while position < end:
        opcode, length = unpack_record(records, position)
        position += 9
        if opcode == _OPCODE_MESSAGE:
            channel, _, log_time, _ = unpack_message(records, position)
            topic = wanted.get(channel)
            if topic is not None:
                add(topic, log_time, records[position + 22 : position + length])
        position += length


def _read_stream(
    f: IO[bytes], path: str, wanted: set[str]
) -> tuple[_Collector, dict[str, Any], bool]:
    """Read every complete record in file order; returns (collector, info, reached_footer)."""
    end = len(_MAGIC)
    for _, offset, length in _top_level_records(f):
        end = offset + length
    f.seek(0)
    collector = _Collector(path, wanted)
    info: dict[str, Any] = {"metadata": {}, "attachments": {}}
    channels: dict[int, Channel] = {}
    footer = False
    messages: list[tuple[int, str, bytes]] = []
    try:
        for record in StreamReader(_Limited(f, end), validate_crcs=True).records:
            if isinstance(record, Channel):
                channels[record.id] = record
            elif isinstance(record, Message):
                ch = channels.get(record.channel_id)
                if ch is None:
                    continue
                collector.counts[ch.topic] = collector.counts.get(ch.topic, 0) + 1
                if ch.topic in wanted:
                    messages.append((record.log_time, ch.topic, record.data))
            elif isinstance(record, Metadata):
                info["metadata"][record.name] = dict(record.metadata)
            elif isinstance(record, Attachment):
                info["attachments"][record.name] = record.data
            elif isinstance(record, Footer):
                footer = True
    except Exception:  # the cut (or a corrupt record): keep what was read before it
        footer = False
    if not channels:
        raise LogError(f"{path}: cut before its first complete chunk, no messages to read")
    for ch in channels.values():
        collector.counts.setdefault(ch.topic, 0)
    messages.sort(key=lambda m: m[0])  # stable: file order within one log time
    for log_time, topic, data in messages:
        collector.add(topic, log_time, data)
    return collector, info, footer


def _as_log_error(function):
    """Turn any failure of a reader other than LogError / OSError (a corrupt record the mcap
    library trips on, a malformed message) into a one-line LogError naming the file."""

    @functools.wraps(function)
    def wrapper(path, *args, **kwargs):
        try:
            return function(path, *args, **kwargs)
        except (LogError, OSError):
            raise
        except Exception as error:
            reason = " ".join(f"{type(error).__name__}: {error}".split())[:300]
            raise LogError(f"{os.fspath(path)}: not a readable log ({reason})") from error

    return wrapper


@_as_log_error
def read_log(path: str | os.PathLike[str], *, topics: Sequence[str] | None = None) -> Log:
    """Read a log into numpy arrays.

    Reads the state topics by default (``topics`` may add ``/scene`` and ``/tf``, decoded into
    ``Log.extra``). A cut file (no summary) is read through its complete chunks and gives
    ``complete=False``. Raises LogError for files that are not MCAP, hold no data, or are
    corrupt beyond what can be read.
    """
    path = os.fspath(path)
    wanted = set(STATE_TOPICS if topics is None else topics)
    with open(path, "rb") as f:
        _check_magic(f, path)
        complete = True
        try:
            result = _read_indexed(f, path, wanted)
        except LogError:
            raise
        except Exception:
            result = None
        if result is None:
            collector, info, complete = _read_stream(f, path, wanted)
        else:
            collector, info = result
    return _assemble(path, collector, info, complete)


def _assemble(path: str, c: _Collector, info: dict[str, Any], complete: bool) -> Log:
    metadata: dict[str, dict[str, str]] = info["metadata"]
    versions = dict(metadata.get("coop_manip", {}))
    version = versions.get("format_version")
    if version is not None and version != FORMAT_VERSION:
        raise LogError(
            f"{path}: log format version {version!r} is not supported (this reader: "
            f"{FORMAT_VERSION!r})"
        )
    model = info["attachments"].get(MODEL_ATTACHMENT)
    o, r, q = c.object, c.robots, c.reference
    n = len(c.ids or [])
    robots: dict[str, np.ndarray] = {
        "t": _floats(r["t"], (0,)),
        "id": np.array(c.ids or [], dtype=np.int64),
        "role": np.array(r["role"], dtype=str) if r["role"] else np.empty((0, n), dtype="<U8"),
        "torque_command": _floats(r["torque_command"], (0, n)),
        "yaw": _floats(r["yaw"], (0, n)),
    }
    for key in _ROBOT_VECTORS:  # stored as {x: [N], y: [N]} per message -> (T, N, 2)
        robots[key] = _floats(r[key], (0, 2, n)).transpose(0, 2, 1).copy()
    return Log(
        scenario=dict(metadata.get("scenario", {})),
        versions=versions,
        metadata=metadata,
        model_xml=None if model is None else bytes(model).decode(),
        object={
            "t": _floats(o["t"], (0,)),
            "position": _floats(o["position"], (0, 2)),
            "yaw": _floats(o["yaw"], (0,)),
            "velocity": _floats(o["velocity"], (0, 2)),
            "omega": _floats(o["omega"], (0,)),
        },
        robots=robots,
        reference={
            "t": _floats(q["t"], (0,)),
            "position": _floats(q["position"], (0, 2)),
            "velocity": _floats(q["velocity"], (0, 2)),
        },
        complete=complete,
        message_counts=dict(c.counts),
        extra=c.extra,
    )


@_as_log_error
def log_summary(path: str | os.PathLike[str]) -> dict[str, Any]:
    """What a log holds, from its summary section only (no chunk is decompressed).

    Keys: path, complete, library, format_version, topics ({topic: {schema, message_encoding,
    message_count}}), message_count, chunk_count, start_time / end_time / duration (s, None
    without messages), metadata ({name: {key: value}}), attachments (names). For a cut file
    (complete=False) topics are unknown ({}) and counts are None; metadata, attachments and
    the time range come from the complete top-level records.
    """
    path = os.fspath(path)
    with open(path, "rb") as f:
        _check_magic(f, path)
        summary = None
        if _ends_with_magic(f):
            try:
                f.seek(0)
                reader = make_reader(f, validate_crcs=True)
                summary = reader.get_summary()
                header = reader.get_header()
            except Exception:
                summary = None
        if summary is None or summary.statistics is None:
            return _scan_summary(f, path)
        stats = summary.statistics
        metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        topics = {}
        for cid, ch in sorted(summary.channels.items()):
            schema = summary.schemas.get(ch.schema_id)
            topics[ch.topic] = {
                "schema": schema.name if schema else "",
                "message_encoding": ch.message_encoding,
                "message_count": stats.channel_message_counts.get(cid, 0),
            }
        start = stats.message_start_time / 1e9 if stats.message_count else None
        end = stats.message_end_time / 1e9 if stats.message_count else None
        return {
            "path": path,
            "complete": True,
            "library": header.library,
            "format_version": metadata.get("coop_manip", {}).get("format_version"),
            "topics": topics,
            "message_count": stats.message_count,
            "chunk_count": stats.chunk_count,
            "start_time": start,
            "end_time": end,
            "duration": None if start is None or end is None else end - start,
            "metadata": metadata,
            "attachments": [a.name for a in summary.attachment_indexes],
        }


def _scan_summary(f: IO[bytes], path: str) -> dict[str, Any]:
    metadata: dict[str, dict[str, str]] = {}
    attachments: list[str] = []
    starts: list[int] = []
    ends: list[int] = []
    chunks = 0
    library = None
    for opcode, offset, length in list(_top_level_records(f)):
        if opcode == _OPCODE_CHUNK:
            f.seek(offset + 9)
            start, end = struct.unpack("<QQ", f.read(16))
            starts.append(start)
            ends.append(end)
            chunks += 1
        elif opcode in (_OPCODE_METADATA, _OPCODE_ATTACHMENT) or offset == len(_MAGIC):
            f.seek(offset)
            try:
                record = next(StreamReader(_Limited(f, length), skip_magic=True).records)
            except Exception:
                continue
            if isinstance(record, Metadata):
                metadata[record.name] = dict(record.metadata)
            elif isinstance(record, Attachment):
                attachments.append(record.name)
            elif isinstance(record, Header):
                library = record.library
    start_s = min(starts) / 1e9 if starts else None
    end_s = max(ends) / 1e9 if ends else None
    return {
        "path": path,
        "complete": False,
        "library": library,
        "format_version": metadata.get("coop_manip", {}).get("format_version"),
        "topics": {},
        "message_count": None,
        "chunk_count": chunks,
        "start_time": start_s,
        "end_time": end_s,
        "duration": None if start_s is None or end_s is None else end_s - start_s,
        "metadata": metadata,
        "attachments": attachments,
    }
