"""MCAP run log: the product's data interface (format version "2", see docs/log-format.md).

Write one log per run::

    from coop_manip.record.log import LogSample, LogWriter, SceneGeometry

    with LogWriter("run.mcap", scenario={"controller.kind": "cb-ants"}, model_xml=xml,
                   geometry=geometry) as log:
        for sample in samples:          # one LogSample per log tick, world frame, SI units
            log.write(sample)
        log.add_metadata("summary", {"success": "true"})

Read it back as numpy arrays (the file may be cut: ``log.complete`` tells)::

    from coop_manip.record.log import read_log

    log = read_log("run.mcap")
    log.robots["force_measured"][:, 0, 0]   # leader's measured force, x component, N

Channels are CDR (the ROS 2 wire format) with ``ros2msg`` schemas; ``/scene`` and ``/tf`` are
Foxglove's well-known ``foxglove_msgs/msg/SceneUpdate`` / ``FrameTransforms`` for the 3D
panel. Format 1 logs (JSON channels) still read back the same way.

The pieces, one module each: `channels` (the table of channels and fields every other part
reads), `encoder` (the messages of a block of ticks), `writer` (`Sink`, `LogWriter`,
`MemoryLog`), `reader` (`read_log`, `messages`), `format1` (format 1's JSON messages) and
`files` (opening a log, `log_summary`); this module gathers their public names.
"""

from __future__ import annotations

from coop_manip.record.channels import (
    FORMAT_VERSION,
    LOG_FIELDS,
    MODEL_ATTACHMENT,
    READABLE_VERSIONS,
    STATE_TOPICS,
    TOPIC_OBJECT,
    TOPIC_REFERENCE,
    TOPIC_ROBOTS,
    TOPIC_SCENE,
    TOPIC_TF,
    LogSample,
)
from coop_manip.record.encoder import (
    DEFAULT_FORCE_ARROW_SCALE,
    OBJECT_FRAME,
    WORLD_FRAME,
    BlockEncoder,
    SceneGeometry,
    schemas,
)
from coop_manip.record.files import LogError, being_written, log_summary, not_regular
from coop_manip.record.reader import Log, messages, read_log
from coop_manip.record.writer import (
    BACKGROUND_TICK_BYTES,
    LogWriter,
    MemoryLog,
    Sink,
    estimated_log_bytes,
)

__all__ = [
    "BACKGROUND_TICK_BYTES",
    "DEFAULT_FORCE_ARROW_SCALE",
    "FORMAT_VERSION",
    "LOG_FIELDS",
    "MODEL_ATTACHMENT",
    "OBJECT_FRAME",
    "READABLE_VERSIONS",
    "STATE_TOPICS",
    "TOPIC_OBJECT",
    "TOPIC_REFERENCE",
    "TOPIC_ROBOTS",
    "TOPIC_SCENE",
    "TOPIC_TF",
    "WORLD_FRAME",
    "BlockEncoder",
    "Log",
    "LogError",
    "LogSample",
    "LogWriter",
    "MemoryLog",
    "SceneGeometry",
    "Sink",
    "being_written",
    "estimated_log_bytes",
    "log_summary",
    "messages",
    "not_regular",
    "read_log",
    "schemas",
]
