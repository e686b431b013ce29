"""Live: a run served over the Foxglove WebSocket protocol while it runs, paced at real time,
and a person's push taken from what a client publishes (the official `foxglove-sdk`).

    server = LiveServer(host="127.0.0.1", port=8765)        # listening from here on
    try:
        simulate(scenario, out="run.mcap", live=server.sink(realtime=1.0))
    finally:
        server.stop()

The channels are the log's, with the same schemas and the same CDR bytes
(`coop_manip.record.log.BlockEncoder`): /object/state, /robots/state, /leader/reference, and
/tf and /scene for the 3D panel, one message each per log tick (log.rate; /tf and /scene at
log.foxglove_rate), stamped with the simulated time, which the server also broadcasts as its
clock. The sink (`LiveSink`) takes the log's place in the loop and hands every tick on to
the log, so the file is what the same run writes without a viewer.

A client may publish `geometry_msgs/msg/Twist` (or `geometry_msgs/Twist`) on `/human/push`,
JSON or CDR, as Foxglove's Teleop panel does: with `leader.force_source = "live"` it is the
person's push (`coop_manip.agents.live.LivePush`: linear.x, linear.y the force's direction
and share of leader.live_force, angular.z the share of leader.live_torque). Anything else a
client sends is refused and counted: another schema or encoding, a message over
MAX_MESSAGE_BYTES or that does not decode, a non-finite value, more than MAX_RATE messages a
second on one channel (a flood), a push when the run has no live person; values beyond a
full push are clamped; and frames the SDK's server rejects itself (a channel never
advertised, an unknown opcode: kind `protocol`, from its own log, which is kept off stderr
while a server runs). The first refusal of each kind per client is logged (logger
`coop_manip.runner.live`) and shown to the clients as a status warning; the counts go into
the log's summary (live_*; live_clients counts every connection the SDK registered), and
`LiveServer.refused_note` sums them up in one line. Nothing a client sends raises out of the
server's callbacks. A client that leaves, or several at once, change nothing else.
"""

from __future__ import annotations

import json
import logging
import math
import re
import struct
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

from coop_manip.record.log import BlockEncoder, schemas
from coop_manip.runner.simulation import _LogRecorder, scene_geometry

if TYPE_CHECKING:
    from coop_manip.agents.live import LivePush
    from coop_manip.runner.episode import Episode, StepSink

__all__ = [
    "DEFAULT_HOST",
    "DEFAULT_PORT",
    "PUSH_TOPIC",
    "TWIST_SCHEMAS",
    "LiveError",
    "LiveServer",
    "LiveSink",
    "decode_twist",
]

log = logging.getLogger(__name__)

DEFAULT_HOST = "127.0.0.1"  # this machine only
DEFAULT_PORT = 8765  # Foxglove's default for a WebSocket connection
PUSH_TOPIC = "/human/push"
TWIST_SCHEMAS = ("geometry_msgs/msg/Twist", "geometry_msgs/Twist")
PUSH_ENCODINGS = ("json", "cdr")
MAX_MESSAGE_BYTES = 4096  # a Twist is 52 bytes of CDR, about 80 of JSON
MAX_RATE = 200.0  # messages per second on one client channel (Teleop sends 10)
BURST = 50  # messages one channel may send at once before MAX_RATE applies
LAG = 0.25  # s of wall time behind the pace that are forgiven (never caught up in a burst)
_TWIST_CDR = struct.Struct("<6d")  # linear x, y, z, angular x, y, z after the CDR header


class LiveError(Exception):
    """The live server cannot start (the SDK missing, the address taken); one line."""


def decode_twist(encoding: str, data: bytes) -> tuple[float, float, float]:
    """(linear.x, linear.y, angular.z) of a geometry_msgs/Twist in `encoding` (json or cdr,
    little endian); raises ValueError, with why, on anything else."""
    if encoding == "cdr":
        if len(data) < 4 + _TWIST_CDR.size or data[:2] != b"\x00\x01":
            raise ValueError(f"not a little-endian CDR Twist ({len(data)} bytes)")
        lx, ly, _, _, _, az = _TWIST_CDR.unpack_from(data, 4)
        return lx, ly, az
    try:
        message = json.loads(data)
    except RecursionError:
        raise ValueError("not JSON: nested too deeply") from None
    except ValueError as error:  # JSONDecodeError, UnicodeDecodeError, a 5000-digit number
        raise ValueError(f"not JSON: {error}") from None
    if not isinstance(message, dict):
        raise ValueError("not a JSON object")
    values = []
    for part, name in (("linear", "x"), ("linear", "y"), ("angular", "z")):
        group = message.get(part, {})
        value = group.get(name, 0.0) if isinstance(group, dict) else None
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ValueError(f"{part}.{name} is not a number")
        try:
            values.append(float(value))
        except OverflowError:  # an integer of 400 digits
            raise ValueError(f"{part}.{name} is too large for a float") from None
    return values[0], values[1], values[2]


class _Publisher:
    """A channel a client advertised: whether it is a push, and its token bucket."""

    __slots__ = ("at", "client", "encoding", "refused", "tokens", "topic")

    def __init__(self, client: int, topic: str, encoding: str, refused: str | None) -> None:
        self.client, self.topic, self.encoding, self.refused = client, topic, encoding, refused
        self.tokens, self.at = float(BURST), time.monotonic()

    def take(self, now: float) -> bool:
        """One message's token (MAX_RATE a second, BURST at once), or False: a flood."""
        self.tokens = min(BURST, self.tokens + (now - self.at) * MAX_RATE)
        self.at = now
        if self.tokens < 1.0:
            return False
        self.tokens -= 1.0
        return True


class _SdkLog(logging.Handler):
    """The foxglove-sdk's own log records while a LiveServer serves (logger `foxglove`,
    kept from stderr): a client's connection ("Registered client") is counted, and what it
    says about a client's bad input, once per message (a frame for a channel never
    advertised, an unknown opcode: 50,000 of them were 50,000 lines on stderr), is refused
    and counted as kind `protocol`, the first said once; any other warning of the SDK is
    said once a kind. Installed while any server runs; the records go to the one server
    running (with several in one process, to none: each then counts its clients from its
    callbacks alone, and the SDK's notes are said once a kind)."""

    def __init__(self) -> None:
        super().__init__(logging.INFO)
        self.servers: list[LiveServer] = []
        self.saved: tuple[int, bool] | None = None

    def attach(self, server: LiveServer) -> None:
        with _SDK_LOCK:
            if not self.servers:
                logger = logging.getLogger("foxglove")
                self.saved = (logger.level, logger.propagate)
                logger.setLevel(logging.INFO)
                logger.propagate = False
                logger.addHandler(self)
            self.servers.append(server)

    def detach(self, server: LiveServer) -> None:
        with _SDK_LOCK:
            if server not in self.servers:
                return
            self.servers.remove(server)
            if not self.servers and self.saved is not None:
                logger = logging.getLogger("foxglove")
                logger.removeHandler(self)
                logger.setLevel(self.saved[0])
                logger.propagate = self.saved[1]

    def emit(self, record: logging.LogRecord) -> None:
        servers = self.servers
        server = servers[0] if len(servers) == 1 else None
        try:
            message = record.getMessage()
        except Exception:  # pragma: no cover - a record the SDK could not format
            return
        if record.levelno < logging.WARNING:
            if server is not None and message.startswith("Registered client"):
                server._connected()
            return
        about_input = record.name.startswith("foxglove.websocket.connected_client")
        if server is not None and about_input:  # a client's frame the SDK rejected
            server._refuse(None, "protocol", message)
        elif (kind := _shape(message)) not in _SAID:  # anything else: said once a kind
            _SAID.add(kind)
            log.warning("%s; more like it are not shown", message)


def _shape(message: str) -> str:
    """A message with its numbers and addresses taken out: one of a kind."""
    return re.sub(r"[0-9a-fA-F.:\[\]]*\d[0-9a-fA-F.:\[\]]*", "#", message)[:80]


_SDK_LOCK = threading.Lock()
_SAID: set[str] = set()
_SDK_LOG = _SdkLog()


class LiveServer:
    """A Foxglove WebSocket server (foxglove-sdk) with the log's channels, on its own SDK
    context, listening from construction until `stop` (see the module). `port` is the one
    bound (port 0: a free one); `url` is what a client opens."""

    def __init__(
        self, *, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT, name: str = "coop-manip"
    ) -> None:
        try:
            import foxglove
            from foxglove.websocket import Capability
        except ImportError as error:  # pragma: no cover - a dependency of the package
            raise LiveError(f"--live needs the foxglove-sdk package: {error}") from None
        self._foxglove = foxglove
        self._lock = threading.Lock()
        self._publishers: dict[tuple[int, int], _Publisher] = {}
        self._logged: set[tuple[int, str]] = set()
        self._notes: list[str] = []
        self._subscriptions: set[tuple[int, int]] = set()
        self._clients: set[int] = set()
        self._push: Callable[[], LivePush | None] = lambda: None
        self._waiting = "the run has not started"
        self.counts: dict[str, int] = {"pushes": 0, "clamped": 0, "refused": 0, "clients": 0}
        self.refused: dict[str, int] = {}
        self.last_push = -math.inf  # time.monotonic() of the latest push taken
        self._registered = 0  # connections the SDK registered (its log, `_SdkLog`)
        self.context = foxglove.Context()
        _SDK_LOG.attach(self)
        try:
            self.server = foxglove.start_server(
                name=name,
                host=host,
                port=port,
                capabilities=[Capability.ClientPublish, Capability.Time],
                supported_encodings=list(PUSH_ENCODINGS),
                server_listener=self,
                context=self.context,
            )
        except Exception as error:
            _SDK_LOG.detach(self)
            raise LiveError(f"cannot serve on {host}:{port}: {error}") from None
        self.host, self.port = host, self.server.port
        self.channels = {
            topic: foxglove.Channel(
                topic,
                schema=foxglove.Schema(name=name, encoding="ros2msg", data=text.encode()),
                message_encoding="cdr",
                context=self.context,
            )
            for topic, (name, text) in schemas().items()
        }
        self._stopped = False

    @property
    def url(self) -> str:
        """The WebSocket address a client opens (an IPv6 host in brackets)."""
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"ws://{host}:{self.port}"

    @property
    def watched(self) -> bool:
        """Whether a client subscribes to any channel now (else nothing need be encoded)."""
        return bool(self._subscriptions)

    def attach(self, push: Callable[[], LivePush | None], why_not: str) -> None:
        """Pushes go to `push()` from now on; `why_not` says why one is refused when it
        gives None (the run has no live person)."""
        self._push, self._waiting = push, why_not

    def publish(self, messages: Sequence[tuple[str, int, bytes]], now_ns: int) -> None:
        """Send (topic, log time in ns, CDR) messages to the subscribed clients, the server's
        clock set to `now_ns`; and the notes the listener collected, as status warnings."""
        if self._stopped:
            return
        channels = self.channels
        for topic, ns, data in messages:
            channels[topic].log(data, log_time=ns)
        self.server.broadcast_time(now_ns)
        if self._notes:
            with self._lock:
                notes, self._notes = self._notes, []
            from foxglove import StatusLevel

            for note in notes:
                self.server.publish_status(note, StatusLevel.Warning)

    def summary(self) -> dict[str, str]:
        """The counts for the log's summary: live_pushes, live_clamped, live_refused (and
        live_refused_<why> per kind), live_clients (connected over the run)."""
        with self._lock:
            record = {f"live_{name}": str(value) for name, value in self.counts.items()}
            record |= {f"live_refused_{why}": str(n) for why, n in sorted(self.refused.items())}
        return record

    def stop(self) -> None:
        """Stop serving (the clients are disconnected); idempotent."""
        if self._stopped:
            return
        self._stopped = True
        try:
            for channel in self.channels.values():
                channel.close()
            self.server.stop()
        finally:
            _SDK_LOG.detach(self)

    def refused_note(self) -> str | None:
        """One line on all the client input refused over the run, by kind, or None."""
        with self._lock:
            total, kinds = self.counts["refused"], sorted(self.refused.items())
        if not total:
            return None
        return f"refused {total} client message(s) in all: " + ", ".join(
            f"{why} {n}" for why, n in kinds
        )

    def _connected(self) -> None:
        with self._lock:
            self._registered += 1
            self.counts["clients"] = max(self._registered, len(self._clients))

    def _seen(self, client: int) -> None:
        """A client met in a callback (under the lock): counted once."""
        self._clients.add(client)
        self.counts["clients"] = max(self._registered, len(self._clients))

    # ---------------------------------------------------------------------------------------
    # The SDK's ServerListener (called on the server's threads)

    def _refuse(self, client: int | None, why: str, detail: str) -> None:
        """Count a refused message; the first of its kind from a client (or, for the SDK's
        `protocol` notes, which name no client id, from any) is logged."""
        with self._lock:
            self.counts["refused"] += 1
            self.refused[why] = self.refused.get(why, 0) + 1
            first = (client, why) not in self._logged
            if first:
                self._logged.add((client, why))
                source = "a client" if client is None else f"client {client}"
                note = f"refused from {source} ({why}): {detail}; more are only counted"
                self._notes.append(note)
        if first:
            log.warning("%s", note)

    def on_client_advertise(self, client: Any, channel: Any) -> None:
        refused = None
        if channel.topic != PUSH_TOPIC:
            refused = "topic"
            detail = f"{channel.topic!r} is not read; a push goes to {PUSH_TOPIC}"
        elif channel.schema_name not in TWIST_SCHEMAS:
            refused = "schema"
            detail = f"{PUSH_TOPIC} takes {TWIST_SCHEMAS[0]}, not {channel.schema_name!r}"
        elif channel.encoding not in PUSH_ENCODINGS:
            refused = "encoding"
            detail = f"{PUSH_TOPIC} takes json or cdr, not {channel.encoding!r}"
        with self._lock:
            self._seen(client.id)
            self._publishers[(client.id, channel.id)] = _Publisher(
                client.id, channel.topic, channel.encoding, refused
            )
        if refused is not None:
            self._refuse(client.id, refused, f"channel {channel.id}: {detail}")

    def on_client_unadvertise(self, client: Any, client_channel_id: int) -> None:
        with self._lock:
            self._publishers.pop((client.id, client_channel_id), None)

    def on_message_data(self, client: Any, client_channel_id: int, data: bytes) -> None:
        try:
            self._message(client, client_channel_id, data)
        except Exception as error:  # never out of the callback: refused and counted
            self._refuse(client.id, "error", f"{type(error).__name__}: {error}"[:200])

    def _message(self, client: Any, client_channel_id: int, data: bytes) -> None:
        publisher = self._publishers.get((client.id, client_channel_id))
        if publisher is None:
            return  # the SDK drops messages on channels never advertised
        if publisher.refused is not None:
            self._refuse(client.id, publisher.refused, "its channel was refused")
            return
        if not publisher.take(time.monotonic()):
            self._refuse(client.id, "flood", f"over {MAX_RATE:g} messages a second")
            return
        if len(data) > MAX_MESSAGE_BYTES:
            self._refuse(client.id, "size", f"{len(data)} bytes, over {MAX_MESSAGE_BYTES}")
            return
        try:
            x, y, turn = decode_twist(publisher.encoding, data)
        except ValueError as error:
            self._refuse(client.id, "decode", str(error))
            return
        push = self._push()
        if push is None:
            self._refuse(client.id, "no-person", self._waiting)
            return
        try:
            clamped = push.set(x, y, turn)
        except ValueError as error:
            self._refuse(client.id, "non-finite", str(error))
            return
        with self._lock:
            self.counts["pushes"] += 1
            self.counts["clamped"] += clamped
            first = clamped and (client.id, "clamped") not in self._logged
            if first:
                self._logged.add((client.id, "clamped"))
        self.last_push = time.monotonic()
        if first:
            log.warning(
                "clamped from client %d: a push beyond leader.live_force / live_torque "
                "(Twist (%g, %g, %g)); more are only counted",
                client.id,
                x,
                y,
                turn,
            )

    def on_subscribe(self, client: Any, channel: Any) -> None:
        with self._lock:
            self._seen(client.id)
            self._subscriptions.add((client.id, channel.id))

    def on_unsubscribe(self, client: Any, channel: Any) -> None:
        with self._lock:
            self._subscriptions.discard((client.id, channel.id))

    def sink(
        self, *, realtime: float = 1.0, clock: Callable[[], float] = time.perf_counter
    ) -> Callable[[Episode, StepSink | None], LiveSink]:
        """What `simulate(..., live=...)` takes: a `LiveSink` for the run's episode, in
        front of its log, pacing `realtime` simulated seconds to the wall second."""

        def make(episode: Episode, log_sink: StepSink | None) -> LiveSink:
            return LiveSink(episode, self, log_sink, realtime=realtime, clock=clock)

        return make


class _Messages:
    """The writer side of a `_LogRecorder` (a `record.writer.Sink`): every tick handed over
    at once, encoded by the log's `BlockEncoder` and published while a client watches."""

    def __init__(self, encoder: BlockEncoder, server: LiveServer) -> None:
        self.encoder, self.server = encoder, server
        self.ticks = 0  # ticks handed over: /scene and /tf count from the run's first

    def flush_due(self, t: float) -> bool:
        return True

    def write_block(self, t: Any, roles: Sequence[str], **values: Any) -> None:
        first, self.ticks = self.ticks, self.ticks + len(t)
        if self.server.watched:
            messages = self.encoder.messages(t, roles, first, values)
            self.server.publish(messages, messages[-1][1])

    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        """Nothing: a live view has no metadata (the run's log has)."""

    def close(self) -> None:
        """Nothing to finish."""


class LiveSink:
    """The loop's sink in a live run: each log tick is published (`LiveServer`) and the run
    paced, never ahead of `realtime` simulated seconds a wall second (a run that falls
    behind goes on at its own speed, and more than LAG behind is not caught up in a burst);
    every tick also goes to `log_sink` (the run's log), finished with the live counts in
    its summary. `lateness` keeps the worst wall-clock time a tick was published after its
    time (the first tick's wall time plus its simulated time over `realtime`)."""

    def __init__(
        self,
        episode: Episode,
        server: LiveServer,
        log_sink: StepSink | None,
        *,
        realtime: float = 1.0,
        clock: Callable[[], float] = time.perf_counter,
    ) -> None:
        if not (realtime > 0 and math.isfinite(realtime)):
            raise ValueError(f"realtime must be a positive number, got {realtime!r}")
        scenario, scene = episode.scenario, episode.scene
        self.episode, self.server, self.log = episode, server, log_sink
        self.realtime, self.clock = float(realtime), clock
        self.every = max(round(1.0 / (scenario.log.rate * episode.timestep)), 1)
        self.period = self.every * episode.timestep  # s of simulated time between ticks
        rate = scenario.log.foxglove_rate
        encoder = BlockEncoder(
            scene_geometry(scene),
            foxglove=scenario.log.foxglove,
            foxglove_every=max(round(scenario.log.rate / rate), 1) if rate > 0 else 1,
        )
        self.messages = _Messages(encoder, server)
        self.recorder = _LogRecorder(self.messages, episode.state, episode.sensors, episode.team, 2)
        self.origin: float | None = None  # wall time of simulated time 0
        self.lateness = 0.0
        human = episode.team.human
        server.attach(
            lambda: episode.team.human.live if episode.team.human else None,
            "this run has no live person (leader.kind = human, leader.force_source = live)"
            if human is None or human.live is None
            else "",
        )

    def add(self, t: float) -> None:
        """Hand the step on to the log; at a log tick publish it, then wait for the next
        tick's time: the steps up to it are computed after the wait, with the latest push,
        so a push shows on the next tick (at most one log period later)."""
        if self.log is not None:
            self.log.add(t)
        if self.episode.step % self.every:
            return
        self.recorder.add(t)
        now = self.clock()
        if self.origin is None:
            self.origin = now - t / self.realtime
        late = now - (self.origin + t / self.realtime)
        self.lateness = max(self.lateness, late)
        if late > LAG:
            self.origin += late - LAG  # forgive the lag beyond LAG: never catch up in a burst
        ahead = self.origin + (t + self.period) / self.realtime - now
        if ahead > 0:
            time.sleep(ahead)

    def finish(self, status: str, summary: dict[str, str] | None = None) -> None:
        """Publish the last ticks and finish the log with the live counts in its summary."""
        try:
            self.recorder.hand_over()
        finally:
            if self.log is not None:
                self.log.finish(status, (summary or {}) | self.server.summary())
