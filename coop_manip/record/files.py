"""A log as a file: opening one safely, the records of an MCAP file seen from outside, whether
a run is writing it, and `log_summary`, what a log holds from its summary section alone."""

from __future__ import annotations

import functools
import io
import os
import stat
import struct
from collections.abc import Iterator, Sequence
from typing import IO, Any

from mcap.reader import make_reader
from mcap.records import Attachment, Channel, Footer, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader

from coop_manip.record.mcap_writer import MAGIC as _MAGIC

_OPCODE_FOOTER = 0x02
_OPCODE_MESSAGE = 0x05
_OPCODE_CHUNK = 0x06
_OPCODE_ATTACHMENT = 0x09
_OPCODE_METADATA = 0x0C


class LogError(Exception):
    """A log file that cannot be read (not MCAP, cut before any data, unsupported version)."""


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


_KINDS = (
    (stat.S_ISDIR, "a directory"),
    (stat.S_ISFIFO, "a FIFO"),
    (stat.S_ISSOCK, "a socket"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
)


def _kind(mode: int) -> str:
    return next((name for test, name in _KINDS if test(mode)), "not a regular file")


def not_regular(path: str | os.PathLike[str]) -> str | None:
    """What `path` is when it exists and is not a regular file ("a directory", "a FIFO",
    "a socket", "a character device", ...), else None (a regular file, or nothing there:
    opening it tells why). Every file a command reads is checked with it first: a FIFO
    would block the read for ever."""
    try:
        mode = os.stat(path).st_mode
    except (OSError, ValueError):
        return None
    return None if stat.S_ISREG(mode) else _kind(mode)


def _open_log(path: str) -> IO[bytes]:
    """`path` opened for reading; a LogError for anything but a regular file. Opened without
    blocking (a FIFO with no writer would block the open itself), then checked on the open
    descriptor, so nothing can be swapped in between."""
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0)
    fd = os.open(path, flags | getattr(os, "O_CLOEXEC", 0))
    try:
        mode = os.fstat(fd).st_mode
        if not stat.S_ISREG(mode):
            raise LogError(f"cannot read {path}: {_kind(mode)}, not a regular file")
        os.set_blocking(fd, True)
        return os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise


def _topic_list(topics: Sequence[str] | None, default: Sequence[str] | None) -> list[str] | None:
    """`topics` as a list: one string is one topic (not its characters); anything else must
    be an iterable of strings (a TypeError otherwise)."""
    if topics is None:
        return None if default is None else list(default)
    if isinstance(topics, str | bytes):
        topics = [topics]
    try:
        listed = list(topics)
    except TypeError:
        raise TypeError(
            f"topics must be a topic or a list of topics, got {type(topics).__name__}"
        ) from None
    for topic in listed:
        if not isinstance(topic, str):
            raise TypeError(f"topics must be strings, got {topic!r}")
    return listed


def lock_writing(f: IO[bytes]) -> None:
    """Mark a log as being written: a shared advisory lock (flock) on it while the writer
    has it open; the system drops it when the file is closed or the process dies (kill -9),
    so a log a killed run left is never taken for one being written."""
    try:
        import fcntl

        fcntl.flock(f.fileno(), fcntl.LOCK_SH | fcntl.LOCK_NB)
    except (ImportError, OSError):  # no flock here (another system, a file system without)
        pass


def being_written(path: str | os.PathLike[str]) -> bool:
    """Whether a live LogWriter (of this or another process) has `path` open now: its
    lock (`lock_writing`) stops an exclusive one. False where it cannot be told."""
    try:
        import fcntl

        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_NOCTTY", 0))
    except (ImportError, OSError):
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    except OSError:
        return False
    finally:
        os.close(fd)  # closing drops the test lock, if it was taken
    return False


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


def _as_log_error(function):
    """Turn any failure of a reader other than LogError / OSError (a corrupt record the mcap
    library trips on, a malformed message) into a one-line LogError naming the file."""

    @functools.wraps(function)
    def wrapper(path, *args, **kwargs):
        try:
            return function(path, *args, **kwargs)
        except (LogError, OSError, MemoryError):  # MemoryError: the log may be fine
            raise
        except Exception as error:
            reason = " ".join(f"{type(error).__name__}: {error}".split())[:300]
            raise LogError(f"{os.fspath(path)}: not a readable log ({reason})") from error

    return wrapper


@_as_log_error
def log_summary(path: str | os.PathLike[str]) -> dict[str, Any]:
    """What a log holds, from its summary section only (no chunk is decompressed).

    Keys: path, complete, library, format_version, topics ({topic: {schema, message_encoding,
    message_count}}), message_count, chunk_count, start_time / end_time / duration (s, None
    without messages), metadata ({name: {key: value}}), attachments (names), summary_section
    (whether the file has one). For a cut file (complete=False) topics are unknown ({}) and
    counts are None; metadata, attachments and the time range come from the complete
    top-level records. A complete file without a summary section (the format allows it) is
    read through to give the same keys (complete=True, summary_section=False).
    """
    path = os.fspath(path)
    with _open_log(path) as f:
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
            return _scan_unsummarised(f, path) or _scan_summary(f, path)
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
        return _summary(
            path,
            library=header.library,
            metadata=metadata,
            attachments=[a.name for a in summary.attachment_indexes],
            times=(start, end),
            chunks=stats.chunk_count,
            topics=topics,
            messages=stats.message_count,
            summary_section=True,
        )


def _summary(
    path: str,
    *,
    library: str | None,
    metadata: dict[str, dict[str, str]],
    attachments: list[str],
    times: tuple[float | None, float | None],
    chunks: int,
    topics: dict[str, Any] | None = None,
    messages: int | None = None,
    summary_section: bool = False,
) -> dict[str, Any]:
    """`log_summary`'s keys; `topics` None: a cut file (complete False, counts unknown)."""
    start, end = times
    return {
        "path": path,
        "complete": topics is not None,
        "library": library,
        "format_version": metadata.get("coop_manip", {}).get("format_version"),
        "topics": {} if topics is None else topics,
        "message_count": messages,
        "chunk_count": chunks,
        "start_time": start,
        "end_time": end,
        "duration": None if start is None or end is None else end - start,
        "metadata": metadata,
        "attachments": attachments,
        "summary_section": summary_section,
    }


def _scan_unsummarised(f: IO[bytes], path: str) -> dict[str, Any] | None:
    """`log_summary` of a complete MCAP file without a summary section (or without its
    statistics), which the format allows: every record read in file order, the counts
    and times taken from the messages. None when the file is cut (no footer and closing
    magic after its last complete record) or a record is damaged."""
    records = list(_top_level_records(f))
    if not records or records[-1][0] != _OPCODE_FOOTER:
        return None
    _, offset, length = records[-1]
    if f.seek(0, io.SEEK_END) != offset + length + len(_MAGIC) or not _ends_with_magic(f):
        return None
    f.seek(0)
    schemas_by_id: dict[int, str] = {}
    channels: dict[int, Channel] = {}
    counts: dict[int, int] = {}
    metadata: dict[str, dict[str, str]] = {}
    attachments: list[str] = []
    chunks = sum(opcode == _OPCODE_CHUNK for opcode, _, _ in records)
    library, start, end, footer = None, None, None, False
    try:
        for record in StreamReader(f, validate_crcs=True).records:
            if isinstance(record, Header):
                library = record.library
            elif isinstance(record, Schema):
                schemas_by_id[record.id] = record.name
            elif isinstance(record, Channel):
                channels[record.id] = record
                counts.setdefault(record.id, 0)
            elif isinstance(record, Message):
                counts[record.channel_id] = counts.get(record.channel_id, 0) + 1
                start = record.log_time if start is None else min(start, record.log_time)
                end = record.log_time if end is None else max(end, record.log_time)
            elif isinstance(record, Metadata):
                metadata[record.name] = dict(record.metadata)
            elif isinstance(record, Attachment):
                attachments.append(record.name)
            elif isinstance(record, Footer):
                footer = True
    except Exception:
        return None
    if not footer:
        return None
    topics = {
        ch.topic: {
            "schema": schemas_by_id.get(ch.schema_id, ""),
            "message_encoding": ch.message_encoding,
            "message_count": counts.get(cid, 0),
        }
        for cid, ch in sorted(channels.items())
    }
    return _summary(
        path,
        library=library,
        metadata=metadata,
        attachments=attachments,
        times=(None if start is None else start / 1e9, None if end is None else end / 1e9),
        chunks=chunks,
        topics=topics,
        messages=sum(counts.values()),
    )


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
    return _summary(
        path,
        library=library,
        metadata=metadata,
        attachments=attachments,
        times=(min(starts) / 1e9 if starts else None, max(ends) / 1e9 if ends else None),
        chunks=chunks,
    )
