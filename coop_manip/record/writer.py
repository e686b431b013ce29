"""Writing a run's log: the `Sink` a run writes to, and its two kinds, `LogWriter` (an MCAP
file, zstd chunks, CDR messages, log_time = sim time in ns) and `MemoryLog` (the same
ticks kept as the `Log` that reading the file would give). The ticks' values are the
table's (`coop_manip.record.channels`); their messages are `BlockEncoder`'s."""

from __future__ import annotations

import functools
import os
import struct
import threading
from collections.abc import Callable, Mapping, Sequence
from typing import IO, Any, Protocol, runtime_checkable

import numpy as np

from coop_manip import __version__
from coop_manip.record.cdr import Layout, schema_text
from coop_manip.record.channels import (
    CHANNELS,
    FORMAT_VERSION,
    LOG_FIELDS,
    MESSAGE_ENCODING,
    MODEL_ATTACHMENT,
    SCHEMA_ENCODING,
    STATE_CHANNELS,
    TOPIC_SCENE,
    TOPIC_TF,
    LogSample,
    schema_name,
    tick_shapes,
)
from coop_manip.record.encoder import (
    DEFAULT_FORCE_ARROW_SCALE,
    LEAD,
    BlockEncoder,
    SceneGeometry,
    _time_ns,
    _times_ns,
    _vec,
)
from coop_manip.record.files import lock_writing
from coop_manip.record.mcap_writer import ChunkWriter
from coop_manip.record.reader import Log


@runtime_checkable
class Sink(Protocol):
    """What a run writes its log to (`LogWriter`, `MemoryLog`, the live view's publisher):
    blocks of ticks, every value of the table (`channels.VALUES`) by its name, tick axis
    first; then metadata records, and `close` at the end."""

    def write_block(self, t: Any, roles: Sequence[str], **values: Any) -> None:
        """Log T ticks at times `t` (T,), with `roles` for all of them."""
        ...

    def flush_due(self, t: float) -> bool:
        """Whether a tick at time `t` ends a flush interval (hand the ticks over then)."""
        ...

    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        """Add a metadata record (str keys and values)."""
        ...

    def close(self) -> None:
        """Finish the log."""
        ...


def estimated_log_bytes(
    robot_count: int, ticks: int, *, foxglove: bool = True, outline_vertices: int = 0
) -> int:
    """A generous estimate of a log's size on disk (measured: ~130 B per robot and tick with
    the Foxglove channels, ~90 B without, plus ~1 kB per tick; an outline vertex costs
    ~105 B once, in model.xml, and ~1.3 B a tick on /scene), for refusing up front a run
    whose log cannot fit on the disk."""
    per_robot = 140 if foxglove else 90
    outline = outline_vertices * (150 + (2 * ticks if foxglove else 0))
    return ticks * (1000 + per_robot * robot_count) + 200 * robot_count + 100_000 + outline


def _string_map(name: str, data: Mapping[str, str]) -> dict[str, str]:
    bad = [k for k, v in data.items() if not isinstance(k, str) or not isinstance(v, str)]
    if bad:
        raise TypeError(f"metadata {name!r}: keys and values must be str, not for {bad[:3]!r}")
    return dict(data)


BACKGROUND_TICK_BYTES = 16 * 1024  # LogWriter's default: a writer thread from this tick size
_F64 = np.dtype(np.float64)

# where the MCAP Message record starts in a row of lead LEAD: 31 bytes before the CDR header
_RECORD_START = LEAD - 4 - 31


def _stamp_record(layout: Layout, channel: int) -> None:
    """Put a Message record's constant fields (opcode, length, channel) into the template."""
    constant = struct.pack("<BQH", 0x05, 22 + layout.size, channel)
    layout.template[_RECORD_START : _RECORD_START + len(constant)] = np.frombuffer(
        constant, np.uint8
    )


@functools.cache
def _record_header(stride: int) -> np.dtype:
    return np.dtype(
        {
            "names": ["sequence", "log_time", "publish_time"],  # the rest is in the template
            "formats": ["<u4", "<u8", "<u8"],
            "offsets": [_RECORD_START + k for k in (11, 15, 23)],
            "itemsize": stride,
        }
    )


class LogWriter(BlockEncoder):
    """Writes a run to an MCAP file (zstd chunks, CDR messages, log_time = sim time in ns).

    Use as a context manager: the file is finished (summary and index written) on leaving
    the block, also on an exception or KeyboardInterrupt. Each ``write`` adds one message to
    every channel; ``/scene`` draws force arrows ``force_arrow_scale`` m long per N.

    The ticks are kept in arrays and encoded a block at a time (`coop_manip.record.cdr`): a block
    ends, and becomes one chunk of the file, when it reaches ``chunk_size`` bytes, when the
    roles change, and every ``flush_interval`` seconds of log time, when the file is also
    handed to the OS. With ``background`` the chunks are compressed and written on a thread
    of their own, in order (the same bytes), while the caller goes on (MuJoCo's step
    releases the GIL); at each flush the writer waits until the previous flush is done. The
    default (None) uses the thread when a tick is at least ``BACKGROUND_TICK_BYTES`` (about
    30 robots): below that the GIL hand-overs cost more than the compression it moves. A
    process killed outright (``kill -9``) loses at most one flush interval without the
    thread and two with it; the default interval (1 s, 0.5 s with the thread) bounds that to
    1 s. The rest reads back through ``read_log`` (``complete=False``).
    ``foxglove_every = k`` writes ``/scene`` and ``/tf`` on every k-th tick only.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        scenario: Mapping[str, str],
        model_xml: str,
        geometry: SceneGeometry,
        foxglove: bool = True,
        chunk_size: int = 4 * 1024 * 1024,
        force_arrow_scale: float = DEFAULT_FORCE_ARROW_SCALE,
        flush_interval: float | None = None,
        foxglove_every: int = 1,
        background: bool | None = None,
    ) -> None:
        scenario_map = _string_map("scenario", scenario)
        self.path = os.fspath(path)
        super().__init__(
            geometry,
            foxglove=foxglove,
            force_arrow_scale=force_arrow_scale,
            foxglove_every=foxglove_every,
            lead=LEAD,
        )
        n = self._n
        self._closed = False
        self._ticks = 0  # ticks written, all blocks
        self._last_ns = -1
        self._last_flush_ns = 0
        self._flushed: threading.Event | None = None
        self._shapes = tick_shapes(n)
        tick_bytes = sum(layout.stride for layout in self._layouts.values()) + 100 * n
        capacity = int(min(max(chunk_size // tick_bytes, 1), 4096))
        self._buffer = {name: np.empty((capacity, *shape)) for name, shape in self._shapes.items()}
        self._buffer["t"] = np.empty(capacity)
        self._columns = [(name, shape, self._buffer[name]) for name, shape in self._shapes.items()]
        self._arrays = [column for column in self._columns if column[1]]
        self._scalars = [(name, column) for name, shape, column in self._columns if not shape]
        self._ns = np.empty(capacity, np.int64)
        self._fill = 0
        self._file: IO[bytes] = open(self.path, "wb")  # noqa: SIM115 - closed in close()
        try:
            lock_writing(self._file)  # another process sees a run writing it (`being_written`)
            if background is None:  # a thread pays off only for big chunks (GIL hand-overs)
                background = tick_bytes >= BACKGROUND_TICK_BYTES
            if flush_interval is None:  # either way, a killed run loses at most 1 s
                flush_interval = 0.5 if background else 1.0
            self._flush_interval_ns = round(flush_interval * 1e9)
            self._out = ChunkWriter(
                self._file, library=f"coop_manip/{__version__}", background=background
            )
            self._channel: dict[str, int] = {}
            for channel in CHANNELS if foxglove else STATE_CHANNELS:
                topic = channel.topic
                schema_id = self._out.register_schema(
                    name=schema_name(channel.type),
                    encoding=SCHEMA_ENCODING,
                    data=schema_text(channel.type).encode(),
                )
                meta = {}
                if topic == TOPIC_SCENE:
                    meta = {"force_arrow_scale_m_per_N": repr(self._scale)}
                self._channel[topic] = self._out.register_channel(
                    topic, MESSAGE_ENCODING, schema_id, meta
                )
            for topic, layout in self._layouts.items():
                _stamp_record(layout, self._channel[topic])
            self._out.add_metadata("scenario", dict(sorted(scenario_map.items())))
            self._out.add_metadata("coop_manip", versions())
            self._out.add_attachment(MODEL_ATTACHMENT, "application/xml", model_xml.encode())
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
        """Log one tick: one message on every channel, stamped with ``sample.t``. The
        sample's values are copied at once: its arrays may change after the call."""
        if self._closed:
            raise ValueError(f"LogWriter for {self.path} is closed")
        t = sample.t
        ns = _time_ns(float(t))
        if ns < self._last_ns:
            raise ValueError(f"LogSample.t went backwards: {t!r} after {self._last_ns / 1e9!r}")
        self._use_roles(sample.roles)
        # The values go straight into row `i`, each checked first; the row counts only once
        # all are in, so a failed write adds nothing.
        i = self._fill
        for name, shape, column in self._arrays:
            value = getattr(sample, name)
            if type(value) is not np.ndarray or value.dtype is not _F64 or value.shape != shape:
                value = _vec(value, shape, name)
            column[i] = value
        self._buffer["t"][i] = t
        for name, column in self._scalars:
            column[i] = float(getattr(sample, name))
        self._ns[i] = ns
        self._fill = i + 1
        self._last_ns = ns
        self._rows_added(ns)

    def write_block(self, t: Any, roles: Sequence[str], **values: Any) -> None:
        """Log T ticks at once (the same as T calls of ``write``, the same bytes): `t` is
        (T,), `roles` hold for all T ticks, and every `LogSample` field is given as an
        array with the tick axis first (``force_measured`` (T, N, 2), ``object_yaw`` (T,),
        ...). The values are copied at once."""
        if self._closed:
            raise ValueError(f"LogWriter for {self.path} is closed")
        t = np.asarray(t, dtype=np.float64)
        if t.ndim != 1:
            raise ValueError(f"t must have shape (T,), got {t.shape}")
        count = len(t)
        expected = set(self._shapes)
        if set(values) != expected:
            raise TypeError(
                f"write_block needs exactly {sorted(expected)}; missing "
                f"{sorted(expected - set(values))}, unknown {sorted(set(values) - expected)}"
            )
        arrays = {
            name: _vec(values[name], (count, *shape), name) for name, shape in self._shapes.items()
        }
        if count == 0:
            return
        ns = _times_ns(t)
        if ns[0] < self._last_ns or (np.diff(ns) < 0).any():
            raise ValueError(f"t went backwards (after {self._last_ns / 1e9!r} s)")
        self._use_roles(roles)
        arrays["t"] = t
        i = 0
        while i < count:
            # up to the block's end, or up to and including the next tick due for a flush
            room = len(self._ns) - self._fill
            due = np.flatnonzero(ns[i : i + room] - self._last_flush_ns >= self._flush_interval_ns)
            j = i + (int(due[0]) + 1 if len(due) else min(room, count - i))
            f, k = self._fill, self._fill + j - i
            for name, array in arrays.items():
                self._buffer[name][f:k] = array[i:j]
            self._ns[f:k] = ns[i:j]
            self._fill = k
            self._last_ns = int(ns[j - 1])
            self._rows_added(self._last_ns)
            i = j

    def flush_due(self, t: float) -> bool:
        """Whether a tick at time `t` would end a flush interval (the block is then written
        and handed to the OS): a caller that collects ticks itself hands them over then."""
        return _time_ns(t) - self._last_flush_ns >= self._flush_interval_ns

    def _use_roles(self, roles: Sequence[str]) -> None:
        """The roles of the next ticks; new roles end the block (a block has one set)."""
        roles = tuple(roles)
        if roles != self._roles:
            if len(roles) != self._n or not all(isinstance(r, str) for r in roles):
                raise ValueError(f"LogSample.roles must be {self._n} strings, got {roles!r}")
            self._end_block()
            self._roles = roles

    def _laid_out(self, topic: str, layout: Layout) -> None:
        """A layout made for the roles of a block: its records' constant fields."""
        _stamp_record(layout, self._channel[topic])

    def _rows_added(self, ns: int) -> None:
        """After rows up to log time `ns` are in: end the block when it is full, or flush."""
        if ns - self._last_flush_ns >= self._flush_interval_ns:
            # Write the chunk and hand it to the OS. Waiting for the previous flush to be
            # done (the writer thread lags by at most one interval) bounds what a killed run
            # loses to two intervals.
            self._end_block()
            flushed = self._out.flush()
            if self._flushed is not None:
                self._flushed.wait()
            self._flushed = flushed
            self._last_flush_ns = ns
        elif self._fill == len(self._ns):
            self._end_block()

    def _end_block(self) -> None:
        """Encode the buffered ticks (`encode_block`) and write them as one chunk."""
        rows = self._fill
        if rows == 0:
            return
        first = self._ticks
        b = {name: array[:rows] for name, array in self._buffer.items()}
        ns = self._ns[:rows]
        encoded, fox = self.encode_block(b, ns, first)
        self._frame_block(encoded, fox, ns, first)
        self._ticks += rows
        self._fill = 0

    def _frame_block(
        self, encoded: dict[str, np.ndarray], fox: np.ndarray, ns: np.ndarray, first: int
    ) -> None:
        """Make a block's rows (`encode_block`'s, of the ticks at log times `ns`, the first
        being the run's tick `first`) MCAP Message records, tick by tick, and write them as
        one chunk."""
        rows = len(ns)
        # stamp the record headers, then lay the records out tick by tick
        sequence = (first + np.arange(rows)) & 0xFFFFFFFF
        lengths = {}
        for topic, block in encoded.items():
            ticks = fox if topic in (TOPIC_TF, TOPIC_SCENE) else slice(None)
            layout = self._layout(topic)
            header = block.view(_record_header(layout.stride))[:, 0]  # opcode etc.: in the template
            header["sequence"] = sequence[ticks]
            header["log_time"] = ns[ticks]
            header["publish_time"] = ns[ticks]
            lengths[topic] = 31 + layout.size
        index: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        if all(len(block) == rows for block in encoded.values()):  # every tick, every channel
            tick_bytes = sum(lengths.values())
            body = self._scratch("body", rows * tick_bytes)
            grid = body.reshape(rows, tick_bytes)
            column = 0
            for topic, block in encoded.items():
                length = lengths[topic]
                grid[:, column : column + length] = block[:, _RECORD_START : _RECORD_START + length]
                index[self._channel[topic]] = (ns, np.arange(rows) * tick_bytes + column)
                column += length
        else:  # the Foxglove channels on some ticks only
            total = sum(lengths[topic] * len(block) for topic, block in encoded.items())
            body = self._scratch("body", total)
            has_fox = np.zeros(rows, bool)
            has_fox[fox] = True
            offsets: dict[str, list[int]] = {topic: [] for topic in encoded}
            position = 0
            for row in range(rows):
                for topic, block in encoded.items():
                    if topic in (TOPIC_TF, TOPIC_SCENE) and not has_fox[row]:
                        continue
                    length = lengths[topic]
                    k = len(offsets[topic])
                    body[position : position + length] = block[
                        k, _RECORD_START : _RECORD_START + length
                    ]
                    offsets[topic].append(position)
                    position += length
            for topic, places in offsets.items():
                times = ns[fox] if topic in (TOPIC_TF, TOPIC_SCENE) else ns
                index[self._channel[topic]] = (times, np.array(places, np.int64))
        self._out.add_chunk(body, index)

    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        """Add a metadata record (e.g. ``"summary"`` at the end of the run)."""
        if self._closed:
            raise ValueError(f"LogWriter for {self.path} is closed")
        self._end_block()
        self._out.add_metadata(name, _string_map(name, data))

    def close(self) -> None:
        """Finish the file (the last ticks, summary section, indexes, footer) and close it.
        Idempotent."""
        if self._closed:
            return
        self._closed = True
        try:
            self._end_block()
            self._out.finish()
        finally:
            self._file.close()


class MemoryLog:
    """A run's log kept in memory: the sink `LogWriter` is, without the file. Its `log()` is
    the `Log` that `read_log` would return for the same ticks (the same values: the MCAP
    keeps float64 as they are), so the metrics come from it with no file written."""

    def __init__(
        self,
        *,
        scenario: Mapping[str, str],
        model_xml: str | Callable[[], str],
        robots: int,
        foxglove: bool = True,
    ) -> None:
        """`model_xml` may be the function that writes it: it is called when the log's
        `model_xml` is first read."""
        self.scenario = dict(sorted(_string_map("scenario", scenario).items()))
        self.model_xml = model_xml
        self._n = robots
        self._topics = [c.topic for c in (CHANNELS if foxglove else STATE_CHANNELS)]
        self._shapes = tick_shapes(robots)
        self._blocks: list[dict[str, np.ndarray]] = []
        self._roles: list[np.ndarray] = []
        self.metadata: dict[str, dict[str, str]] = {}
        self.closed = False

    def write_block(self, t: Any, roles: Sequence[str], **values: Any) -> None:
        """As `LogWriter.write_block` (the values are copied at once)."""
        if self.closed:
            raise ValueError("MemoryLog is closed")
        t = np.array(t, dtype=np.float64)
        count = len(t)
        block = {"t": t}
        block |= {
            name: _vec(values[name], (count, *shape), name).copy()
            for name, shape in self._shapes.items()
        }
        if len(roles) != self._n:
            raise ValueError(f"expected {self._n} roles, got {len(roles)}")
        self._blocks.append(block)
        self._roles.append(np.array([list(roles)] * count, dtype=str).reshape(count, self._n))

    def flush_due(self, t: float) -> bool:
        """Never: nothing is handed to the OS."""
        return False

    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        self.metadata[name] = _string_map(name, data)

    def close(self) -> None:
        self.closed = True

    def log(self) -> Log:
        """The ticks so far as a `Log` (complete once closed)."""
        if self._blocks:
            column = {k: np.concatenate([b[k] for b in self._blocks]) for k in self._blocks[0]}
            roles = np.concatenate(self._roles)
        else:
            column = {"t": np.zeros(0)}
            column |= {k: np.zeros((0, *v)) for k, v in self._shapes.items()}
            roles = np.zeros((0, self._n), dtype=str)
        t, count = column["t"], len(column["t"])
        own = {"t": t, "id": np.arange(1, self._n + 1, dtype=np.int64), "role": roles}
        groups = {}
        for c in STATE_CHANNELS:
            sample = {f.name: f.sample for f in c.values}
            groups[c.group] = {
                name: column[sample[name]] if name in sample else own[name]
                for name in LOG_FIELDS[c.group]
            }
        return Log(
            scenario=dict(self.scenario),
            versions=versions(),
            metadata={"scenario": dict(self.scenario), **self.metadata},
            model_xml=self.model_xml,
            **groups,
            complete=self.closed,
            message_counts={topic: count for topic in self._topics},
        )


def versions() -> dict[str, str]:
    """The log's `coop_manip` metadata: its format and the versions that wrote it."""
    import mujoco  # imported here: readers of logs need not load MuJoCo

    return {
        "format_version": FORMAT_VERSION,
        "coop_manip": __version__,
        "mujoco": mujoco.__version__,
        "numpy": np.__version__,
    }
