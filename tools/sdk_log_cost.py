"""The log's write cost per tick through foxglove-sdk's MCAP writer against LogWriter's own,
side by side (docs/log-format.md, "Why this writer").

    python tools/sdk_log_cost.py              # N = 4, 64 and 1000, Foxglove channels on and off
    python tools/sdk_log_cost.py --counts 4 --ticks 1000 --pairs 9

The SDK variant keeps everything of LogWriter but the framing: the same blocks of ticks are
encoded with numpy (`BlockEncoder.encode_block`), then every message is logged through the SDK,
one `log` call a message with its bytes sliced from the block and its simulated log time, with
the options that keep the log's guarantees: zstd at LogWriter's level 1, compression on the
calling thread (the same bytes on every machine), one chunk a block (a flush after each, so
kill -9 loses at most the flush interval, as with LogWriter). Both run in this one process, in
turn (own, SDK, own, SDK, ...), after a warm-up of each; the ratio is taken pair by pair and
its median printed with the lowest and highest. Both files are read back and compared array by
array. Not a test: nothing is asserted.
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import threading
from collections.abc import Mapping
from importlib.metadata import version
from pathlib import Path
from typing import IO, Any

import foxglove
import numpy as np
from foxglove.mcap import MCAPCompression, MCAPWriteOptions
from log_cost import measure

import coop_manip.record.writer as log_module
from coop_manip.record.log import TOPIC_SCENE, TOPIC_TF, LogWriter, read_log


class SdkSink:
    """What LogWriter asks of its `ChunkWriter` (schemas, channels, metadata, attachments,
    flush, finish), on foxglove-sdk's MCAP writer; the messages go to `channels` directly."""

    def __init__(self, stream: IO[bytes], *, library: str, background: bool = False) -> None:
        self._context = foxglove.Context()  # this file's channels only
        options = MCAPWriteOptions(
            compression=MCAPCompression.Zstd,
            compression_level=1,
            compression_threads=0,
            chunk_size=None,  # a chunk ends at each flush: one a block
            calculate_data_section_crc=False,  # LogWriter's writer leaves it 0 too
        )
        self.writer = foxglove.open_mcap(
            stream.name, allow_overwrite=True, context=self._context, writer_options=options
        )
        self._schemas: list[foxglove.Schema] = []
        self.channels: list[Any] = []  # by channel id - 1: the SDK's low-level channel

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        self._schemas.append(foxglove.Schema(name=name, encoding=encoding, data=data))
        return len(self._schemas)

    def register_channel(
        self, topic: str, message_encoding: str, schema_id: int, metadata: Mapping[str, str]
    ) -> int:
        channel = foxglove.Channel(
            topic,
            message_encoding=message_encoding,
            schema=self._schemas[schema_id - 1],
            metadata=dict(metadata),
            context=self._context,
        )
        self.channels.append(channel.base)  # .base.log: without the wrapper's type checks
        return len(self.channels)

    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        self.writer.write_metadata(name, dict(data))

    def add_attachment(self, name: str, media_type: str, data: bytes) -> None:
        self.writer.attach(
            log_time=0, create_time=0, name=name, media_type=media_type, data=bytes(data)
        )

    def flush(self) -> threading.Event:
        self.writer.flush()
        done = threading.Event()
        done.set()
        return done

    def finish(self) -> None:
        self.writer.close()


class SdkLogWriter(LogWriter):
    """LogWriter with its file written by foxglove-sdk (see the module docstring)."""

    def __init__(self, path: str | os.PathLike[str], **options: Any) -> None:
        own = log_module.ChunkWriter
        log_module.ChunkWriter = SdkSink  # the sink LogWriter's constructor builds
        try:
            super().__init__(path, **options)
        finally:
            log_module.ChunkWriter = own

    def _frame_block(
        self, encoded: dict[str, np.ndarray], fox: np.ndarray, ns: np.ndarray, first: int
    ) -> None:
        """Log the block's messages tick by tick (LogWriter's order), then end the chunk."""
        rows = len(ns)
        has_fox = np.zeros(rows, bool)
        has_fox[fox] = True
        rank = (np.cumsum(has_fox) - 1).tolist()  # a tick's row in the Foxglove blocks
        topics = []
        for topic, block in encoded.items():
            layout = self._layout(topic)
            start = layout.lead - 4  # the CDR header's place in a row
            topics.append(
                (
                    self._out.channels[self._channel[topic] - 1].log,
                    block.tobytes(),
                    start,
                    start + layout.size,
                    layout.stride,
                    topic in (TOPIC_TF, TOPIC_SCENE),
                )
            )
        every = len(fox) == rows
        for k, t in enumerate(ns.tolist()):
            for log, data, a, b, stride, display in topics:
                if display and not every:
                    if not has_fox[k]:
                        continue
                    offset = rank[k] * stride
                else:
                    offset = k * stride
                log(data[offset + a : offset + b], t)
        self._out.writer.flush()


def same_arrays(a: Path, b: Path) -> bool:
    """Whether two logs read back to the same arrays."""
    x, y = read_log(a), read_log(b)
    groups = ("object", "robots", "reference")
    return all(
        np.array_equal(getattr(x, g)[k], getattr(y, g)[k]) for g in groups for k in getattr(x, g)
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--counts", default="4,64,1000", help="robot counts, comma-separated")
    parser.add_argument("--ticks", type=int, default=200)
    parser.add_argument("--rate", type=float, default=50.0, help="ticks per simulated second")
    parser.add_argument("--pairs", type=int, default=9, help="own/SDK pairs counted")
    args = parser.parse_args()
    print(
        f"{os.cpu_count()} cores, {args.ticks} ticks at {args.rate:g} Hz, {args.pairs} pairs "
        f"after a warm-up; foxglove-sdk {version('foxglove-sdk')}."
    )
    print()
    print("| N | Foxglove channels | own, per tick | SDK, per tick | SDK / own | same arrays |")
    print("|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        paths = {LogWriter: Path(tmp) / "own.mcap", SdkLogWriter: Path(tmp) / "sdk.mcap"}
        for n in (int(c) for c in args.counts.split(",")):
            for foxglove_on in (True, False):
                times: dict[type[LogWriter], list[float]] = {w: [] for w in paths}
                for k in range(args.pairs + 1):
                    for writer, path in paths.items():
                        write, _, _ = measure(
                            n, args.ticks, args.rate, foxglove_on, 1, path, writer
                        )
                        if k:  # the first pair warms up
                            times[writer].append(write)
                ratios = [s / o for o, s in zip(times[LogWriter], times[SdkLogWriter], strict=True)]
                own = statistics.median(times[LogWriter])
                sdk = statistics.median(times[SdkLogWriter])
                print(
                    f"| {n} | {'on' if foxglove_on else 'off'} | {own * 1e3:.3f} ms | "
                    f"{sdk * 1e3:.3f} ms | {statistics.median(ratios):.2f} "
                    f"({min(ratios):.2f}-{max(ratios):.2f}) | "
                    f"{'yes' if same_arrays(*paths.values()) else 'NO'} |",
                    flush=True,
                )


if __name__ == "__main__":
    main()
