"""CDR messages with ROS 2 message schemas, encoded and decoded a block of messages at a time.

The log's channels (docs/log-format.md) are CDR, the ROS 2 wire format (little endian, with
the 4-byte encapsulation header), described by `ros2msg` schemas: Foxglove and the
`mcap-ros2-support` decoder read them without ROS. Within a run every message of a channel
has the same layout (the same robots, the same strings), so a message is serialized once, in
pure Python, into a template whose changing values are *slots*; a block of T messages is then
T copies of the template with the slots written by numpy, a few array operations whatever T
and the number of robots. Reading gathers the same slots back::

    layout = Layout("coop_manip/Vector2", {"x": Slot("x"), "y": Slot("y")})
    rows = layout.encode({"x": xs, "y": ys}, len(xs))   # (T, stride) uint8, one message a row
    layout.message(rows[0])                             # the CDR bytes of the first message
    layout.decode(rows)["x"]                            # == xs, shape (T, 1)

Slots hold float64, int32 or uint32 values. A slot name used k times in the template takes a
(T, k) block (or a (T,) one, broadcast to all k places).
"""

from __future__ import annotations

import functools
import struct
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from coop_manip.record.channels import message_definitions

CDR_LE_HEADER = b"\x00\x01\x00\x00"  # plain CDR, little endian

# ROS 2 message definitions (package/Type -> .msg text). The coop_manip types are the log's
# state channels (`coop_manip.record.channels`); the others are ROS 2's and Foxglove's
# published definitions (foxglove_msgs is what Foxglove's 3D panel recognizes in the ROS 2
# encoding).
DEFINITIONS: dict[str, str] = {
    "coop_manip/Vector2": "float64 x\nfloat64 y",
    "coop_manip/Vectors2": (
        "# one entry per robot: x[i], y[i] belong to robot id[i]\nfloat64[] x\nfloat64[] y"
    ),
    **message_definitions(),  # the state channels' types, from the table
    "builtin_interfaces/Time": "int32 sec\nuint32 nanosec",
    "builtin_interfaces/Duration": "int32 sec\nuint32 nanosec",
    "geometry_msgs/Vector3": "float64 x\nfloat64 y\nfloat64 z",
    "geometry_msgs/Point": "float64 x\nfloat64 y\nfloat64 z",
    "geometry_msgs/Quaternion": "float64 x\nfloat64 y\nfloat64 z\nfloat64 w",
    "geometry_msgs/Pose": "geometry_msgs/Point position\ngeometry_msgs/Quaternion orientation",
    "foxglove_msgs/Color": "float64 r\nfloat64 g\nfloat64 b\nfloat64 a",
    "foxglove_msgs/KeyValuePair": "string key\nstring value",
    "foxglove_msgs/ArrowPrimitive": (
        "geometry_msgs/Pose pose\nfloat64 shaft_length\nfloat64 shaft_diameter\n"
        "float64 head_length\nfloat64 head_diameter\nfoxglove_msgs/Color color"
    ),
    "foxglove_msgs/CubePrimitive": (
        "geometry_msgs/Pose pose\ngeometry_msgs/Vector3 size\nfoxglove_msgs/Color color"
    ),
    "foxglove_msgs/SpherePrimitive": (
        "geometry_msgs/Pose pose\ngeometry_msgs/Vector3 size\nfoxglove_msgs/Color color"
    ),
    "foxglove_msgs/CylinderPrimitive": (
        "geometry_msgs/Pose pose\ngeometry_msgs/Vector3 size\nfloat64 bottom_scale\n"
        "float64 top_scale\nfoxglove_msgs/Color color"
    ),
    "foxglove_msgs/LinePrimitive": (
        "uint8 LINE_STRIP=0\nuint8 LINE_LOOP=1\nuint8 LINE_LIST=2\n"
        "uint8 type\ngeometry_msgs/Pose pose\nfloat64 thickness\nbool scale_invariant\n"
        "geometry_msgs/Point[] points\nfoxglove_msgs/Color color\n"
        "foxglove_msgs/Color[] colors\nuint32[] indices"
    ),
    "foxglove_msgs/TriangleListPrimitive": (
        "geometry_msgs/Pose pose\ngeometry_msgs/Point[] points\nfoxglove_msgs/Color color\n"
        "foxglove_msgs/Color[] colors\nuint32[] indices"
    ),
    "foxglove_msgs/TextPrimitive": (
        "geometry_msgs/Pose pose\nbool billboard\nfloat64 font_size\nbool scale_invariant\n"
        "foxglove_msgs/Color color\nstring text"
    ),
    "foxglove_msgs/ModelPrimitive": (
        "geometry_msgs/Pose pose\ngeometry_msgs/Vector3 scale\nfoxglove_msgs/Color color\n"
        "bool override_color\nstring url\nstring media_type\nuint8[] data"
    ),
    "foxglove_msgs/SceneEntity": (
        "builtin_interfaces/Time timestamp\nstring frame_id\nstring id\n"
        "builtin_interfaces/Duration lifetime\nbool frame_locked\n"
        "foxglove_msgs/KeyValuePair[] metadata\nfoxglove_msgs/ArrowPrimitive[] arrows\n"
        "foxglove_msgs/CubePrimitive[] cubes\nfoxglove_msgs/SpherePrimitive[] spheres\n"
        "foxglove_msgs/CylinderPrimitive[] cylinders\nfoxglove_msgs/LinePrimitive[] lines\n"
        "foxglove_msgs/TriangleListPrimitive[] triangles\nfoxglove_msgs/TextPrimitive[] texts\n"
        "foxglove_msgs/ModelPrimitive[] models"
    ),
    "foxglove_msgs/SceneEntityDeletion": (
        "builtin_interfaces/Time timestamp\nuint8 MATCHING_ID=0\nuint8 ALL=1\nuint8 type\nstring id"
    ),
    "foxglove_msgs/SceneUpdate": (
        "foxglove_msgs/SceneEntityDeletion[] deletions\nfoxglove_msgs/SceneEntity[] entities"
    ),
    "foxglove_msgs/FrameTransform": (
        "builtin_interfaces/Time timestamp\nstring parent_frame_id\nstring child_frame_id\n"
        "geometry_msgs/Vector3 translation\ngeometry_msgs/Quaternion rotation"
    ),
    "foxglove_msgs/FrameTransforms": "foxglove_msgs/FrameTransform[] transforms",
}

# primitive type -> struct format (its size is also its CDR alignment)
_PRIMITIVES = {
    "bool": "?",
    "int8": "b",
    "uint8": "B",
    "int16": "h",
    "uint16": "H",
    "int32": "i",
    "uint32": "I",
    "int64": "q",
    "uint64": "Q",
    "float32": "f",
    "float64": "d",
}
_PACKERS = {kind: struct.Struct("<" + fmt) for kind, fmt in _PRIMITIVES.items()}
_SLOT_KINDS = {"float64": "<f8", "int32": "<i4", "uint32": "<u4"}


@dataclass(frozen=True)
class Slot:
    """A value that changes from message to message (a float64, int32 or uint32 field)."""

    name: str


@functools.cache
def fields(type_name: str) -> tuple[tuple[str, str], ...]:
    """(type, name) of every field of a message type, constants and comments left out."""
    try:
        text = DEFINITIONS[type_name]
    except KeyError:
        raise KeyError(f"unknown message type {type_name!r}") from None
    out = []
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if not line or "=" in line:
            continue
        kind, name = line.split()
        out.append((kind, name))
    return tuple(out)


@functools.cache
def _element(kind: str) -> tuple[str, int | None]:
    """'T[]' -> (T, -1), 'T[k]' -> (T, k), 'T' -> (T, None)."""
    if kind.endswith("]"):
        base, size = kind[:-1].split("[")
        return base, int(size) if size else -1
    return kind, None


def _dependencies(type_name: str, seen: list[str]) -> list[str]:
    for kind, _ in fields(type_name):
        base, _ = _element(kind)
        if base not in _PRIMITIVES and base != "string" and base not in seen:
            seen.append(base)
            _dependencies(base, seen)
    return seen


def schema_text(type_name: str) -> str:
    """The `ros2msg` schema of a type: its definition, then every type it uses."""
    parts = [DEFINITIONS[type_name]]
    for dependency in _dependencies(type_name, []):
        parts.append("=" * 80 + f"\nMSG: {dependency}\n" + DEFINITIONS[dependency])
    return "\n".join(parts) + "\n"


class _Builder:
    """Serializes one message, recording where each slot's bytes land."""

    def __init__(self) -> None:
        self.buf = bytearray()
        self.slots: dict[str, tuple[str, list[int]]] = {}
        self.offsets: dict[str, int] = {}  # top-level field -> payload offset

    def align(self, size: int) -> None:
        self.buf += bytes(-len(self.buf) % size)

    def primitive(self, kind: str, value: Any) -> None:
        packer = _PACKERS[kind]
        self.align(packer.size)
        if isinstance(value, Slot):
            if kind not in _SLOT_KINDS:
                raise TypeError(f"slot {value.name!r}: a {kind} cannot be a slot")
            slot_kind, places = self.slots.setdefault(value.name, (_SLOT_KINDS[kind], []))
            if slot_kind != _SLOT_KINDS[kind]:
                raise TypeError(f"slot {value.name!r} is used with two types")
            places.append(len(self.buf))
            value = 0
        self.buf += packer.pack(value)

    def string(self, value: str) -> None:
        data = value.encode()
        self.align(4)
        self.buf += struct.pack("<I", len(data) + 1) + data + b"\x00"

    def value(self, kind: str, value: Any) -> None:
        base, size = _element(kind)
        if size is not None:
            items = list(value) if value is not None else []
            if size >= 0 and len(items) != size:
                raise ValueError(f"{kind}: expected {size} items, got {len(items)}")
            if size < 0:
                self.align(4)
                self.buf += struct.pack("<I", len(items))
            for item in items:
                self.value(base, item)
        elif base in _PRIMITIVES:
            self.primitive(base, 0 if value is None else value)
        elif base == "string":
            self.string("" if value is None else value)
        else:
            self.message(base, value or {}, top=False)

    def message(self, type_name: str, value: Mapping[str, Any], *, top: bool = True) -> None:
        known = fields(type_name)
        unknown = set(value) - {name for _, name in known}
        if unknown:
            raise KeyError(f"{type_name} has no field(s) {sorted(unknown)}")
        for kind, name in known:
            if top:  # where the field starts: after the padding its first value needs
                self.align(_alignment(kind))
                self.offsets[name] = len(self.buf)
            self.value(kind, value.get(name))


def _alignment(kind: str) -> int:
    """CDR alignment of the first byte of a field of this type (a sequence's count and a
    string's length are uint32s; a struct starts with its first field)."""
    base, size = _element(kind)
    if size == -1 or base == "string":
        return 4
    if base in _PRIMITIVES:
        return _PACKERS[base].size
    return _alignment(fields(base)[0][0])


class Layout:
    """One message type filled with fixed values and slots, as a template row.

    A row is `lead` bytes (the last 4 hold the CDR header; the bytes before are free for
    the caller, e.g. an MCAP record header) followed by the payload, padded to a multiple of
    8 bytes. `lead` is a multiple of 8, so that every float64 of the payload (8-aligned in
    CDR) sits on an 8-aligned byte of the row and a slot is a column of a float64 view.
    """

    def __init__(self, type_name: str, value: Mapping[str, Any], *, lead: int = 8) -> None:
        if lead < 4 or lead % 8:
            raise ValueError(f"lead must be a multiple of 8, got {lead}")
        builder = _Builder()
        builder.message(type_name, value)
        payload = bytes(builder.buf)
        self.type_name = type_name
        self.lead = lead
        self.size = 4 + len(payload)  # bytes of one message, header included
        self.stride = lead + len(payload) + (-len(payload) % 8)
        self.offsets = {name: 4 + offset for name, offset in builder.offsets.items()}
        template = np.zeros(self.stride, np.uint8)
        template[lead - 4 : lead] = np.frombuffer(CDR_LE_HEADER, np.uint8)
        template[lead : lead + len(payload)] = np.frombuffer(payload, np.uint8)
        self.template = template
        self.slots: dict[str, tuple[str, np.ndarray]] = {}
        self._kinds = sorted({kind for kind, _ in builder.slots.values()})
        for name, (kind, places) in builder.slots.items():
            itemsize = np.dtype(kind).itemsize
            self.slots[name] = (kind, (lead + np.array(places, np.int64)) // itemsize)

    def encode(
        self, values: Mapping[str, Any], rows: int, out: np.ndarray | None = None
    ) -> np.ndarray:
        """(rows, stride) uint8: the template with every slot set from `values`; written
        into `out` (C-contiguous, that shape) when given, to reuse its memory."""
        missing = set(self.slots) - set(values)
        if missing:
            raise KeyError(f"{self.type_name}: no values for slot(s) {sorted(missing)}")
        if out is None:
            out = np.empty((rows, self.stride), np.uint8)
        elif out.shape != (rows, self.stride) or not out.flags.c_contiguous:
            raise ValueError(f"out must be C-contiguous ({rows}, {self.stride}), got {out.shape}")
        out[:] = self.template
        views = {kind: out.view(kind) for kind in self._kinds}
        for name, (kind, index) in self.slots.items():
            value = np.asarray(values[name])
            if value.ndim == 1:
                value = value[:, None]  # one value a row, to every place of the slot
            views[kind][:, index] = value
        return out

    def decode(self, rows: np.ndarray) -> dict[str, np.ndarray]:
        """Every slot's values, (T, k) per slot, from (T, stride) rows."""
        rows = np.ascontiguousarray(rows)
        return {
            name: np.ascontiguousarray(rows.view(kind)[:, index])
            for name, (kind, index) in self.slots.items()
        }

    def rows_from(self, messages: list[bytes], length: int | None = None) -> np.ndarray:
        """(T, stride) rows holding the first `length` bytes (default: all) of each message."""
        length = self.size if length is None else length
        out = np.zeros((len(messages), self.stride), np.uint8)
        if messages:
            joined = np.frombuffer(b"".join(m[:length] for m in messages), np.uint8)
            out[:, self.lead - 4 : self.lead - 4 + length] = joined.reshape(len(messages), length)
        return out

    def message(self, row: np.ndarray) -> bytes:
        """The CDR bytes of one row."""
        return row[self.lead - 4 : self.lead - 4 + self.size].tobytes()


def read_strings(data: bytes, offset: int) -> Iterator[str]:
    """The strings of a `string[]` whose count is at message byte `offset` (4-aligned)."""
    (count,) = struct.unpack_from("<I", data, offset)
    position = offset + 4
    for _ in range(count):
        position += -(position - 4) % 4
        (length,) = struct.unpack_from("<I", data, position)
        yield data[position + 4 : position + 3 + length].decode()
        position += 4 + length
