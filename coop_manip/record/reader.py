"""Reading a log back as numpy arrays (`read_log`), the state channels' CDR messages decoded
a batch at a time by the table's layouts (`coop_manip.record.channels`); format 1's JSON
messages by `coop_manip.record.format1`; `messages`, every message as nested dicts."""

from __future__ import annotations

import json
import os
import struct
import zlib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import IO, Any

import numpy as np
import zstandard
from mcap.reader import make_reader
from mcap.records import Attachment, Footer, Message, Metadata, Schema
from mcap.records import Channel as McapChannel
from mcap.stream_reader import StreamReader

from coop_manip.record.cdr import CDR_LE_HEADER, Layout, read_strings, schema_text
from coop_manip.record.channels import (
    BY_TOPIC,
    LOG_FIELDS,
    MESSAGE_ENCODING,
    MODEL_ATTACHMENT,
    READABLE_VERSIONS,
    SCHEMA_ENCODING,
    STATE_CHANNELS,
    STATE_TOPICS,
    TOPIC_OBJECT,
    TOPIC_REFERENCE,
    TOPIC_ROBOTS,
    TOPIC_SCENE,
    TOPIC_TF,
    Channel,
    schema_name,
)
from coop_manip.record.encoder import FIXED, state_layout
from coop_manip.record.files import (
    _MAGIC,
    _OPCODE_FOOTER,
    _OPCODE_MESSAGE,
    LogError,
    _as_log_error,
    _check_magic,
    _ends_with_magic,
    _Limited,
    _open_log,
    _top_level_records,
    _topic_list,
)
from coop_manip.record.format1 import JsonState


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
    # one line per chunk that was skipped because it failed its CRC (or did not decompress)
    damaged: list[str] = field(default_factory=list)

    def __repr__(self) -> str:
        ticks = {k: len(v["t"]) for k, v in self._groups().items()}
        return (
            f"Log(complete={self.complete}, robots={len(self.robots['id'])}, ticks={ticks}, "
            f"metadata={sorted(self.metadata)}, "
            f"model_xml={self.__dict__['_model_xml'] is not None})"  # without writing it
        )

    def _groups(self) -> dict[str, dict[str, np.ndarray]]:
        return {c.group: getattr(self, c.group) for c in STATE_CHANNELS}


def _model_xml(log: Log) -> str | None:
    """The log's model.xml attachment: given as the function that writes it (a MemoryLog's
    of a scene whose MJCF is written only when read), it is written here, once."""
    text = log.__dict__["_model_xml"]
    if callable(text):
        text = log.__dict__["_model_xml"] = text()
    return text


def _set_model_xml(log: Log, text: str | Callable[[], str] | None) -> None:
    log.__dict__["_model_xml"] = text


# `Log.model_xml` (a dataclass field, set by its __init__) read through `_model_xml`
Log.model_xml = property(_model_xml, _set_model_xml)  # type: ignore[assignment]


class _Collector:
    """Accumulates the messages of the wanted topics: JSON ones (format 1) decoded one by
    one, CDR ones (format 2) of the state topics decoded a batch at a time (`_CdrState`),
    those of /scene and /tf kept as bytes and decoded all at once by `_assemble`."""

    def __init__(self, path: str, wanted: set[str], keep: frozenset[str] | None = None) -> None:
        self.path = path
        self.wanted = wanted
        self.keep = keep  # the arrays to keep ("group.name"), None: all
        self.json = JsonState(path)  # format 1
        self.extra = self.json.extra
        self.counts: dict[str, int] = {}
        self.encodings: dict[str, str] = {}  # topic -> message encoding
        self.raw: dict[str, list[bytes]] = {}  # CDR messages of /scene, /tf, in time order
        self._state: _CdrState | None = None
        self.added = 0  # messages of the wanted topics taken
        self.damaged: list[str] = []  # chunks skipped, one line each

    def add(self, topic: str, log_time: int, data: bytes) -> None:
        if topic not in self.wanted:
            return
        self.added += 1
        if self.encodings.get(topic) == MESSAGE_ENCODING:
            if topic in STATE_TOPICS:
                self.state().add(topic, data)
            else:
                self.raw.setdefault(topic, []).append(data)
            return
        self.json.add(topic, log_time, data)

    def state(self) -> _CdrState:
        """The state topics' CDR decoder, made at the first message (the counts known by
        then make its arrays; at most a message per 4 bytes of the file: a damaged summary
        cannot ask for more)."""
        if self._state is None:
            try:
                most = os.stat(self.path).st_size // 4
            except OSError:
                most = 0
            self._state = _CdrState(self.path, self.counts, most, self.keep)
        return self._state


def _read_indexed(
    f: IO[bytes], path: str, wanted: set[str], keep: frozenset[str] | None = None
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
    collector = _Collector(path, wanted, keep)
    channels = summary.channels
    counts = summary.statistics.channel_message_counts
    collector.counts = {channels[cid].topic: n for cid, n in sorted(counts.items())}
    collector.encodings = {ch.topic: ch.message_encoding for ch in channels.values()}
    for ch in channels.values():
        collector.counts.setdefault(ch.topic, 0)
    topics = sorted(t for t in wanted if t in collector.counts)
    if topics:
        wanted_ids = {cid: ch.topic for cid, ch in channels.items() if ch.topic in topics}
        indexes = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
        if indexes and all(c.compression in ("zstd", "") for c in indexes):
            bad = []
            for k, index in enumerate(indexes, start=1):
                try:
                    _scan_chunk(f, path, index, wanted_ids, collector)
                except (ValueError, zstandard.ZstdError, struct.error) as exc:
                    if "alloc" in str(exc).lower():  # zstd out of memory: not a bad chunk
                        raise MemoryError(str(exc)) from exc
                    bad.append(k)  # skipped: the other chunks are read all the same
            if bad:
                expected = sum(collector.counts[t] for t in topics)
                lost = expected - collector.added
                which = ", ".join(map(str, bad))
                collector.damaged.append(
                    f"chunk{'s' if len(bad) > 1 else ''} {which} of {len(indexes)} failed "
                    f"{'their' if len(bad) > 1 else 'its'} CRC; {lost} messages lost"
                )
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
    f: IO[bytes], path: str, wanted: set[str], keep: frozenset[str] | None = None
) -> tuple[_Collector, dict[str, Any], bool]:
    """Read every complete record in file order; returns (collector, info, reached_footer)."""
    end, last = len(_MAGIC), None
    for opcode, offset, length in _top_level_records(f):
        end, last = offset + length, opcode
    if last == _OPCODE_FOOTER:
        f.seek(end)
        if f.read(len(_MAGIC)) == _MAGIC:
            end += len(_MAGIC)  # the closing magic: the stream reader expects it there
    f.seek(0)
    collector = _Collector(path, wanted, keep)
    info: dict[str, Any] = {"metadata": {}, "attachments": {}}
    channels: dict[int, McapChannel] = {}
    footer = False
    messages: list[tuple[int, str, bytes]] = []
    try:
        for record in StreamReader(_Limited(f, end), validate_crcs=True).records:
            if isinstance(record, McapChannel):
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
    except MemoryError:
        raise
    except Exception as exc:  # the cut (or a corrupt record): keep what was read before it
        if isinstance(exc, zstandard.ZstdError) and "alloc" in str(exc).lower():
            raise MemoryError(str(exc)) from exc  # zstd out of memory: not a cut
        footer = False
    if not channels:
        raise LogError(f"{path}: cut before its first complete chunk, no messages to read")
    for ch in channels.values():
        collector.counts.setdefault(ch.topic, 0)
        collector.encodings[ch.topic] = ch.message_encoding
    messages.sort(key=lambda m: m[0])  # stable: file order within one log time
    for log_time, topic, data in messages:
        collector.add(topic, log_time, data)
    return collector, info, footer


def read_log(
    path: str | os.PathLike[str],
    *,
    topics: Sequence[str] | None = None,
    fields: Sequence[str] | None = None,
) -> Log:
    """Read a log into numpy arrays.

    Reads the state topics by default (``topics`` may add ``/scene`` and ``/tf``, decoded into
    ``Log.extra``). ``fields`` ("robots.force_measured", ...: `LOG_FIELDS`; default all) keeps
    only those arrays, the others are left out of the Log's dicts: the memory of the rest
    is never taken. The messages are checked all the same, and the arrays kept are the same.
    The state messages are decoded a batch at a time into the arrays: reading takes little
    more memory than the arrays it returns. A cut file (no summary) is read through its
    complete chunks and gives ``complete=False``. Raises LogError for files that are not
    MCAP, hold no data, or are corrupt beyond what can be read, and for anything but a
    regular file (a directory, a FIFO, a device); OSError where the file cannot be opened,
    MemoryError where the arrays do not fit; TypeError for `topics` that are not a topic
    (one string) or a list of them, and for such `fields`; ValueError for an unknown field.
    """
    keep = None if fields is None else frozenset(_field_list(fields))
    return _read_log(os.fspath(path), set(_topic_list(topics, STATE_TOPICS)), keep)


def _field_list(fields: Sequence[str]) -> list[str]:
    """`fields` as a list of "group.name", each one of `LOG_FIELDS`."""
    listed = _topic_list(fields, None) or []
    known = {f"{group}.{name}" for group, names in LOG_FIELDS.items() for name in names}
    unknown = [name for name in listed if name not in known]
    if unknown:
        raise ValueError(f"unknown log fields {unknown}: fields are {sorted(known)}")
    return listed


@_as_log_error
def _read_log(path: str, wanted: set[str], keep: frozenset[str] | None = None) -> Log:
    with _open_log(path) as f:
        _check_magic(f, path)
        complete = True
        try:
            result = _read_indexed(f, path, wanted, keep)
        except (LogError, MemoryError):
            raise
        except Exception:
            result = None
        if result is None:
            collector, info, complete = _read_stream(f, path, wanted, keep)
        else:
            collector, info = result
    return _assemble(path, collector, info, complete)


def _assemble(path: str, c: _Collector, info: dict[str, Any], complete: bool) -> Log:
    metadata: dict[str, dict[str, str]] = info["metadata"]
    versions = dict(metadata.get("coop_manip", {}))
    version = versions.get("format_version")
    if version is not None and version not in READABLE_VERSIONS:
        raise LogError(
            f"{path}: log format version {version!r} is not supported (this reader: "
            f"{', '.join(map(repr, READABLE_VERSIONS))})"
        )
    model = info["attachments"].get(MODEL_ATTACHMENT)
    if any(c.encodings.get(topic) == MESSAGE_ENCODING for topic in STATE_TOPICS):
        groups = _cdr_groups(path, c)
    else:
        groups = c.json.groups()
    if c.keep is not None:
        groups = {
            group: {name: a for name, a in arrays.items() if f"{group}.{name}" in c.keep}
            for group, arrays in groups.items()
        }
    return Log(
        scenario=dict(metadata.get("scenario", {})),
        versions=versions,
        metadata=metadata,
        model_xml=None if model is None else bytes(model).decode(),
        object=groups["object"],
        robots=groups["robots"],
        reference=groups["reference"],
        complete=complete,
        message_counts=dict(c.counts),
        extra=c.extra,
        damaged=list(c.damaged),
    )


# CDR messages of the state topics are decoded a batch of about this many bytes at a time
_BATCH_BYTES = 1 << 20


class _Columns:
    """A topic's arrays, `rows` ticks first, filled a batch at a time: made at the count
    the log's summary gives (when there is one), grown in place past it, cut to the ticks
    read at the end (`ndarray.resize`: no second copy of the log's arrays)."""

    def __init__(self, shapes: Mapping[str, tuple[tuple[int, ...], Any]], rows: int) -> None:
        self.arrays = {
            name: np.empty((rows, *shape), dtype) for name, (shape, dtype) in shapes.items()
        }
        self.rows = rows
        self.fill = 0

    def reserve(self, count: int) -> slice:
        """Room for `count` more ticks: their rows."""
        need = self.fill + count
        if need > self.rows:
            self._resize(max(need, 2 * self.rows))
        return slice(self.fill, need)

    def _resize(self, rows: int) -> None:
        for array in self.arrays.values():
            array.resize((rows, *array.shape[1:]), refcheck=False)  # no view of it is kept
        self.rows = rows

    def done(self) -> dict[str, np.ndarray]:
        if self.fill != self.rows:
            self._resize(self.fill)
        return self.arrays


class _CdrState:
    """Format 2: the state topics' CDR messages decoded a batch at a time (`add`, then
    `finish`) into arrays of the whole log, so that reading takes little more memory than
    the arrays it returns. The values, and the checks and the error raised for a bad message
    (the first in the order of `_CHECKS`), are those of decoding every message at once."""

    def __init__(
        self, path: str, counts: Mapping[str, int], most: int, keep: frozenset[str] | None
    ) -> None:
        self.path = path
        self.keep = keep
        self.hint = {topic: max(min(int(counts.get(topic, 0)), most), 0) for topic in STATE_TOPICS}
        self.pending: dict[str, list[bytes]] = {topic: [] for topic in STATE_TOPICS}
        self.pending_bytes = 0
        self.seen = dict.fromkeys(STATE_TOPICS, 0)  # messages checked so far, per topic
        self.errors: dict[str, str] = {}  # by _CHECKS: the first of each kind
        # the channels of a fixed layout (all but the robots'), and their arrays
        self.layouts = {c.topic: state_layout(c, 8) for c in FIXED}
        self.columns = {c.topic: self._columns(c, 0) for c in FIXED}
        self.robots: _Columns | None = None
        self.first_robots = b""  # the first message on /robots/state
        self.numbers = 0  # its bytes before the roles
        self.robots_layout: Layout | None = None
        self.n = 0  # robots, from the first message
        self.ids: np.ndarray | None = None  # the first message's
        self.roles: dict[bytes, int] = {}  # the roles' bytes -> index into role_sets
        self.role_sets: list[tuple[str, ...]] = []

    def _kept(self, group: str, name: str) -> bool:
        return self.keep is None or f"{group}.{name}" in self.keep

    def _columns(self, channel: Channel, n: int) -> _Columns:
        """A channel's arrays (those kept) for `n` robots; a role is an index into
        `role_sets`, the ids are the first message's."""
        shapes: dict[str, tuple[tuple[int, ...], Any]] = {}
        for f in channel.fields:
            if f.name != "id" and self._kept(channel.group, f.name):
                shapes[f.name] = ((), np.int64) if f.name == "role" else (f.shape(n), np.float64)
        return _Columns(shapes, self.hint[channel.topic])

    def add(self, topic: str, data: bytes) -> None:
        self.pending[topic].append(data)
        self.pending_bytes += len(data)
        if self.pending_bytes >= _BATCH_BYTES:
            self.flush()

    def flush(self) -> None:
        for topic, batch in self.pending.items():
            if batch:
                self.pending[topic] = []
                if topic == TOPIC_ROBOTS:
                    self._robots(batch)
                else:
                    self._plain(topic, batch)
                self.seen[topic] += len(batch)
        self.pending_bytes = 0

    def _bad_message(self, topic: str, batch: list[bytes], need: int, exact: bool) -> str | None:
        """`_slots`' check of the messages of a batch: the first one too short (or, `exact`,
        of another length) or not little-endian CDR."""
        for k, message in enumerate(batch):
            if len(message) < need or (exact and len(message) != need):
                return (
                    f"{self.path}: bad message {self.seen[topic] + k} on {topic}: "
                    f"{len(message)} bytes, expected {'' if exact else 'at least '}{need}"
                )
            if message[:4] != CDR_LE_HEADER:
                where = f"message {self.seen[topic] + k} on {topic}"
                return f"{self.path}: bad {where}: not little-endian CDR"
        return None

    def _plain(self, topic: str, batch: list[bytes]) -> None:
        """/object/state or /leader/reference: a fixed layout, every slot a float."""
        if topic in self.errors:
            return
        layout, columns = self.layouts[topic], self.columns[topic]
        error = self._bad_message(topic, batch, layout.size, exact=True)
        if error is not None:
            self.errors[topic] = error
            columns.arrays = {}  # no more values: the read fails
            return
        values = layout.decode(layout.rows_from(batch))
        rows = columns.reserve(len(batch))
        _fill(BY_TOPIC[topic], columns.arrays, rows, values)
        columns.fill = rows.stop

    def _robots(self, batch: list[bytes]) -> None:
        """/robots/state: the robot count (of the first message) the same in every message,
        then `_cdr_robots`' checks and values."""
        errors = self.errors
        if "count" in errors:
            return
        if self.robots_layout is None:
            first = batch[0]
            n = struct.unpack_from("<I", first, 12)[0] if len(first) >= 16 else 0
            if len(first) < 16 or n > len(first):
                self._count_changed()
                return
            self.first_robots, self.n = first, n
            self.robots_layout = state_layout(BY_TOPIC[TOPIC_ROBOTS], 8, n)
            self.numbers = self.robots_layout.offsets["role"]  # every number comes before the roles
            self.robots = self._columns(BY_TOPIC[TOPIC_ROBOTS], n)
        count = self.first_robots[12:16]
        if any(m[12:16] != count for m in batch):
            self._count_changed()
            return
        if TOPIC_ROBOTS in errors:
            return  # a bad message: only a change of the count would come before it
        error = self._bad_message(TOPIC_ROBOTS, batch, self.numbers, exact=False)
        if error is not None:
            errors[TOPIC_ROBOTS] = error
            self.robots = None
            return
        if "ids" in errors:
            return
        layout = self.robots_layout
        r = layout.decode(layout.rows_from(batch, self.numbers))
        n = self.n
        ids = r["id"].astype(np.int64) if "id" in r else np.zeros((len(batch), 0), np.int64)
        if self.ids is None:
            self.ids = ids[0]
        changed = (ids != self.ids).any(axis=1)
        if changed.any():
            k = int(np.flatnonzero(changed)[0])
            errors["ids"] = f"{self.path}: robot ids changed at t={r['t'][k, 0]}"
            self.robots = None
            return
        if "roles" in errors:
            return  # only a change of ids would come before it
        which = np.empty(len(batch), np.int64)
        for k, message in enumerate(batch):
            tail = message[self.numbers :]
            index = self.roles.get(tail)
            if index is None:
                try:
                    roles = tuple(read_strings(message, self.numbers))
                except (struct.error, UnicodeDecodeError) as exc:
                    errors["roles"] = f"{self.path}: bad roles on {TOPIC_ROBOTS}: {exc}"
                    self.robots = None
                    return
                if len(roles) != n:
                    errors["roles"] = f"{self.path}: {len(roles)} roles for {n} robots"
                    self.robots = None
                    return
                index = self.roles[tail] = len(self.role_sets)
                self.role_sets.append(roles)
            which[k] = index
        columns = self.robots
        assert columns is not None
        rows = columns.reserve(len(batch))
        arrays = columns.arrays
        if "role" in arrays:
            arrays["role"][rows] = which
        _fill(BY_TOPIC[TOPIC_ROBOTS], arrays, rows, r)
        columns.fill = rows.stop

    def _count_changed(self) -> None:
        self.errors["count"] = (
            f"{self.path}: the robot count changes between messages on {TOPIC_ROBOTS}"
        )
        self.robots = None

    def finish(self) -> dict[str, dict[str, np.ndarray]]:
        """The state groups (`_cdr_groups`); a LogError for the first bad message."""
        self.flush()
        for check in _CHECKS:
            if check in self.errors:
                raise LogError(self.errors[check])
        groups = {}
        for c in STATE_CHANNELS:
            if c.topic == TOPIC_ROBOTS:
                groups[c.group] = self._robot_arrays()
            else:
                arrays = self.columns[c.topic].done()
                groups[c.group] = {n: arrays[n] for n in LOG_FIELDS[c.group] if n in arrays}
        return groups

    def _robot_arrays(self) -> dict[str, np.ndarray]:
        if self.robots is None:
            return _no_robots()
        r = self.robots.done()
        assert self.ids is not None
        r["id"] = self.ids
        if "role" in r:
            roles = np.array(self.role_sets, dtype=str).reshape(len(self.role_sets), self.n)
            r["role"] = roles[r["role"]]
        return {name: r[name] for name in LOG_FIELDS["robots"] if name in r}


# _CdrState's checks, in the order the first failing one is raised: a bad message on the
# object's, then on the reference's topic; the robot count changing; a bad message on the
# robots' topic; their ids changing; their roles
_CHECKS = (TOPIC_OBJECT, TOPIC_REFERENCE, "count", TOPIC_ROBOTS, "ids", "roles")


def _cdr_groups(path: str, c: _Collector) -> dict[str, dict[str, np.ndarray]]:
    """Format 2: the state topics' arrays (`_CdrState`), and /scene and /tf if asked."""
    groups = c.state().finish()
    for topic in (TOPIC_SCENE, TOPIC_TF):
        if topic in c.raw:
            c.extra[topic] = _decode_display(topic, c.raw[topic])
    return groups


def _no_robots() -> dict[str, np.ndarray]:
    robots = {"t": np.zeros(0), "id": np.zeros(0, np.int64), "role": np.empty((0, 0), "<U8")}
    robots |= {f.name: np.zeros((0, *f.shape(0))) for f in BY_TOPIC[TOPIC_ROBOTS].values}
    return {name: robots[name] for name in LOG_FIELDS["robots"]}


def _fill(channel: Channel, arrays: dict[str, np.ndarray], rows: slice, r: Mapping) -> None:
    """Put a batch's decoded slots `r` ((T, k) each) into the channel's arrays (those kept)
    at `rows`: its time and every value of the table."""
    if "t" in arrays:
        arrays["t"][rows] = r["t"][:, 0]
    for f in channel.values:
        array = arrays.get(f.name)
        if array is None:
            continue
        for key, k in ((f.name + "_x", 0), (f.name + "_y", 1)) if f.vector else ((f.name, None),):
            if key in r:  # a team of no robots has no such slots
                view = array[rows] if k is None else array[rows, ..., k]
                view[...] = r[key].reshape(view.shape)


def messages(
    path: str | os.PathLike[str], *, topics: Sequence[str] | None = None
) -> list[tuple[str, int, dict[str, Any]]]:
    """Every message (of `topics`, default all) as (topic, log time in ns, message as nested
    dicts and lists), in log-time order: the raw view of a log, e.g. for Foxglove message
    paths. CDR messages (format 2) are decoded by the mcap-ros2-support decoder from the
    schemas in the file, JSON ones (format 1) by json."""
    return _messages(os.fspath(path), _topic_list(topics, None))


@_as_log_error
def _messages(path: str, topics: list[str] | None) -> list[tuple[str, int, dict[str, Any]]]:
    from mcap_ros2.decoder import DecoderFactory

    out = []
    factory = DecoderFactory()
    decoders: dict[int, Any] = {}
    with _open_log(path) as f:
        _check_magic(f, path)
        f.seek(0)
        reader = make_reader(f, validate_crcs=True)
        for schema, channel, message in reader.iter_messages(topics=topics, log_time_order=True):
            if channel.message_encoding == "json":
                out.append((channel.topic, message.log_time, json.loads(message.data)))
                continue
            if channel.id not in decoders:
                decoders[channel.id] = factory.decoder_for(channel.message_encoding, schema)
            decode = decoders[channel.id]
            if decode is None:
                raise LogError(f"{path}: no decoder for {channel.message_encoding!r} messages")
            out.append((channel.topic, message.log_time, _as_dict(decode(message.data))))
    return out


def _decode_display(topic: str, messages: list[bytes]) -> list[dict[str, Any]]:
    """/scene and /tf messages as nested dicts, through the mcap-ros2-support decoder."""
    from mcap_ros2.decoder import DecoderFactory

    name = BY_TOPIC[topic].type
    schema = Schema(
        id=1, name=schema_name(name), encoding=SCHEMA_ENCODING, data=schema_text(name).encode()
    )
    decode = DecoderFactory().decoder_for(MESSAGE_ENCODING, schema)
    return [_as_dict(decode(message)) for message in messages]


def _as_dict(value: Any) -> Any:
    if isinstance(value, list):
        return [_as_dict(v) for v in value]
    slots = getattr(value, "__slots__", None)
    if slots is not None and not isinstance(value, (str, bytes)):
        return {name: _as_dict(getattr(value, name)) for name in slots}
    return value
