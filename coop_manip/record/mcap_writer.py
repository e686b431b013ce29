"""An MCAP writer that takes a chunk's message records already built.

The `mcap` library's writer costs several microseconds of Python per message, and
`foxglove-sdk`'s, one call a message, costs more per tick than this one at N=4 (measured in
docs/log-format.md, "Why this writer"); the log writes its messages a block at a time with numpy
(`coop_manip.record.cdr`), so it needs a writer that takes a whole chunk of prebuilt message
records at once. The records around them (header, schemas, channels, metadata, attachments,
indexes, statistics, summary, footer) are the library's own record classes, so the file layout
is the library's; only the chunk's contents are built here. The result is a standard indexed
MCAP file (spec: https://mcap.dev/spec), read back by the library's readers, Foxglove and
`coop_manip.record.log.read_log`.

With `background=True` the writing (compression, checksums, file writes: C code that releases
the GIL) runs in order on a thread of its own, so that it overlaps the caller's work, e.g.
MuJoCo's step; the bytes are the same.

    out = ChunkWriter(open("run.mcap", "wb"), library="coop_manip")
    schema = out.register_schema("pkg/Type", "ros2msg", text.encode())
    channel = out.register_channel("/topic", "cdr", schema)
    out.add_chunk(records, {channel: (log_times_ns, offsets_in_records)})
    out.finish()
"""

from __future__ import annotations

import queue
import struct
import threading
import zlib
from collections.abc import Callable, Mapping
from typing import IO, Any

import numpy as np
import zstandard
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Attachment,
    AttachmentIndex,
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)

MAGIC = b"\x89MCAP0\r\n"


def _message_index(channel: int, times: Any, offsets: Any) -> bytes:
    """A MessageIndex record: (log time, offset in the chunk) of each message of a channel
    (the layout of `mcap.records.MessageIndex`)."""
    pairs = np.column_stack([np.asarray(times), np.asarray(offsets)]).astype("<u8")
    head = struct.pack("<BQHI", Opcode.MESSAGE_INDEX, 2 + 4 + pairs.nbytes, channel, pairs.nbytes)
    return head + pairs.tobytes()


class ChunkWriter:
    """Writes an indexed MCAP file whose chunks arrive whole (see the module docstring)."""

    def __init__(
        self,
        stream: IO[bytes],
        *,
        library: str,
        profile: str = "",
        level: int = 1,
        background: bool = False,
    ) -> None:
        self._stream = stream
        self._compressor = zstandard.ZstdCompressor(level=level)
        self._schemas: list[Schema] = []
        self._channels: list[Channel] = []
        self._chunk_indexes: list[ChunkIndex] = []
        self._attachment_indexes: list[AttachmentIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._counts: dict[int, int] = {}
        self._message_count = 0
        self._start = self._end = 0
        self._position = 0
        self._finished = False
        self._failure: BaseException | None = None
        self._queue: queue.Queue | None = None
        self._thread: threading.Thread | None = None
        self._write(MAGIC)
        self._record(Header(profile=profile, library=library))
        if background:
            self._queue = queue.Queue(maxsize=4)  # bounds the chunks waiting in memory
            self._thread = threading.Thread(target=self._work, name="mcap-writer", daemon=True)
            self._thread.start()

    def _submit(
        self, function: Callable[..., Any], *args: Any, done: threading.Event | None = None
    ) -> None:
        """Run `function(*args)` now, or in order on the writer thread; `done` is set after
        it ran (also when it was skipped after an earlier failure)."""
        if self._failure is not None:
            raise RuntimeError(f"the MCAP writer thread failed: {self._failure!r}")
        if self._queue is None:
            try:
                function(*args)
            finally:
                if done is not None:
                    done.set()
        else:
            self._queue.put((function, args, done))

    def _work(self) -> None:
        assert self._queue is not None
        while True:
            item = self._queue.get()
            if item is None:
                return
            function, args, done = item
            if self._failure is None:
                try:
                    function(*args)
                except BaseException as error:  # reported to the caller's next call
                    self._failure = error
            if done is not None:
                done.set()

    def _write(self, data: bytes | memoryview) -> None:
        self._stream.write(data)
        self._position += len(data)

    def _record(self, record) -> int:
        """Write one record; returns its length."""
        builder = RecordBuilder()
        record.write(builder)
        data = builder.end()
        self._write(data)
        return len(data)

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        schema = Schema(id=len(self._schemas) + 1, name=name, encoding=encoding, data=data)
        self._schemas.append(schema)
        self._submit(self._record, schema)
        return schema.id

    def register_channel(
        self,
        topic: str,
        message_encoding: str,
        schema_id: int,
        metadata: Mapping[str, str] | None = None,
    ) -> int:
        channel = Channel(
            id=len(self._channels) + 1,
            topic=topic,
            message_encoding=message_encoding,
            schema_id=schema_id,
            metadata=dict(metadata or {}),
        )
        self._channels.append(channel)
        self._counts[channel.id] = 0
        self._submit(self._record, channel)
        return channel.id

    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        self._submit(self._add_metadata, name, dict(data))

    def _add_metadata(self, name: str, data: dict[str, str]) -> None:
        offset = self._position
        length = self._record(Metadata(name=name, metadata=dict(data)))
        self._metadata_indexes.append(MetadataIndex(offset=offset, length=length, name=name))

    def add_attachment(
        self, name: str, media_type: str, data: bytes, *, log_time: int = 0, create_time: int = 0
    ) -> None:
        self._submit(self._add_attachment, name, media_type, bytes(data), log_time, create_time)

    def _add_attachment(
        self, name: str, media_type: str, data: bytes, log_time: int, create_time: int
    ) -> None:
        offset = self._position
        length = self._record(
            Attachment(
                create_time=create_time,
                log_time=log_time,
                name=name,
                media_type=media_type,
                data=data,
            )
        )
        self._attachment_indexes.append(
            AttachmentIndex(
                offset=offset,
                length=length,
                log_time=log_time,
                create_time=create_time,
                data_size=len(data),
                name=name,
                media_type=media_type,
            )
        )

    def add_chunk(
        self, body: bytes | memoryview | np.ndarray, index: Mapping[int, tuple[Any, Any]]
    ) -> None:
        """Write one chunk: `body` is its Message records end to end; `index[channel]` is
        (log times, byte offsets in `body`) of that channel's records, in time order. The
        chunk's message indexes follow it, as the spec's writers do. Both are copied: the
        caller may reuse its buffers at once."""
        if self._queue is None:  # written before the call returns: nothing to copy
            self._add_chunk(memoryview(body).cast("B"), index)
            return
        copied = {
            channel: (np.array(times, np.int64), np.array(offsets, np.int64))
            for channel, (times, offsets) in index.items()
        }
        self._submit(self._add_chunk, bytes(memoryview(body).cast("B")), copied)

    def _add_chunk(self, body: bytes | memoryview, index: dict[int, tuple[Any, Any]]) -> None:
        counts = {channel: len(times) for channel, (times, _) in index.items()}
        total = sum(counts.values())
        if total == 0:
            return
        all_times = np.concatenate([np.asarray(t, np.int64) for t, _ in index.values()])
        start, end = int(all_times.min()), int(all_times.max())
        data = memoryview(body)
        chunk_start = self._position
        chunk_length = self._record(
            Chunk(
                compression="zstd",
                data=self._compressor.compress(data),
                message_start_time=start,
                message_end_time=end,
                uncompressed_crc=zlib.crc32(data),
                uncompressed_size=len(data),
            )
        )
        index_offsets = {}
        index_start = self._position
        for channel, (times, offsets) in index.items():
            index_offsets[channel] = self._position
            self._write(_message_index(channel, times, offsets))
            self._counts[channel] += counts[channel]
        compressed = chunk_length - (9 + 8 * 4 + 4 + 4 + len("zstd"))
        self._chunk_indexes.append(
            ChunkIndex(
                message_start_time=start,
                message_end_time=end,
                chunk_start_offset=chunk_start,
                chunk_length=chunk_length,
                message_index_offsets=index_offsets,
                message_index_length=self._position - index_start,
                compression="zstd",
                compressed_size=compressed,
                uncompressed_size=len(data),
            )
        )
        if self._message_count == 0:
            self._start, self._end = start, end
        else:
            self._start, self._end = min(self._start, start), max(self._end, end)
        self._message_count += total

    def flush(self) -> threading.Event:
        """Hand all that was given before to the OS; the event is set once it is there (at
        once without the writer thread)."""
        done = threading.Event()
        self._submit(self._stream.flush, done=done)
        return done

    def finish(self) -> None:
        """Write the data end, summary section and footer (after everything given before),
        and stop the writer thread. Idempotent."""
        if self._finished:
            return
        self._finished = True
        try:
            self._submit(self._finish)
        finally:
            if self._queue is not None and self._thread is not None:
                self._queue.put(None)
                self._thread.join()
        if self._failure is not None:
            raise RuntimeError(f"the MCAP writer thread failed: {self._failure!r}")

    def _finish(self) -> None:
        self._record(DataEnd(data_section_crc=0))  # 0: not computed (the library's default)
        summary_start = self._position
        builder = RecordBuilder()
        offsets: list[SummaryOffset] = []
        statistics = Statistics(
            attachment_count=len(self._attachment_indexes),
            channel_count=len(self._channels),
            channel_message_counts=dict(self._counts),
            chunk_count=len(self._chunk_indexes),
            message_count=self._message_count,
            message_end_time=self._end,
            message_start_time=self._start,
            metadata_count=len(self._metadata_indexes),
            schema_count=len(self._schemas),
        )
        groups = [
            (Opcode.SCHEMA, self._schemas),
            (Opcode.CHANNEL, self._channels),
            (Opcode.STATISTICS, [statistics]),
            (Opcode.CHUNK_INDEX, self._chunk_indexes),
            (Opcode.ATTACHMENT_INDEX, self._attachment_indexes),
            (Opcode.METADATA_INDEX, self._metadata_indexes),
        ]
        for opcode, records in groups:
            if not records:
                continue
            group_start = builder.count
            for record in records:
                record.write(builder)
            offsets.append(
                SummaryOffset(
                    group_opcode=opcode,
                    group_start=summary_start + group_start,
                    group_length=builder.count - group_start,
                )
            )
        summary_offset_start = summary_start + builder.count
        for offset in offsets:
            offset.write(builder)
        summary = builder.end()
        crc = zlib.crc32(summary)
        crc = zlib.crc32(
            struct.pack("<BQQQ", Opcode.FOOTER, 8 + 8 + 4, summary_start, summary_offset_start),
            crc,
        )
        self._write(summary)
        self._record(
            Footer(
                summary_start=summary_start,
                summary_offset_start=summary_offset_start,
                summary_crc=crc,
            )
        )
        self._write(MAGIC)
        self._stream.flush()
