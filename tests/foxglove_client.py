"""A Foxglove WebSocket protocol client for the tests (tests/test_live.py): it speaks the
protocol itself over `websockets` (subprotocol foxglove.sdk.v1, as foxglove-sdk serves it),
subscribes to channels, decodes their CDR with mcap-ros2-support's decoder from the schemas
the server advertises, and publishes on channels of its own. A reader thread keeps every
message received, with the wall-clock time it came; every wait has a timeout."""

from __future__ import annotations

import contextlib
import json
import socket
import struct
import threading
import time
from typing import Any

from mcap.records import Schema
from mcap_ros2.decoder import DecoderFactory
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

SUBPROTOCOL = "foxglove.sdk.v1"
_MESSAGE_DATA, _TIME = 0x01, 0x02  # server -> client binary opcodes
_CLIENT_MESSAGE_DATA = 0x01  # client -> server


def as_dict(value: Any) -> Any:
    """A decoded ROS 2 message as nested dicts and lists."""
    if isinstance(value, list):
        return [as_dict(v) for v in value]
    if hasattr(value, "__slots__"):
        return {name: as_dict(getattr(value, name)) for name in value.__slots__}
    return value


class Received:
    """One message: topic, log time (ns), raw CDR, decoded (dicts), wall time it came."""

    __slots__ = ("data", "log_time", "message", "topic", "wall")

    def __init__(self, topic: str, log_time: int, data: bytes, message: Any, wall: float):
        self.topic, self.log_time, self.data, self.message, self.wall = (
            topic,
            log_time,
            data,
            message,
            wall,
        )


class FoxgloveClient:
    """Connects to `url`; `subscribe(topics)`, `advertise(...)`, `publish(...)`; received
    messages are in `received` (under `lock`), the server's status notes in `statuses`."""

    def __init__(self, url: str, *, timeout: float = 10.0, decode: bool = True) -> None:
        self._stack = contextlib.ExitStack()
        self.ws = self._stack.enter_context(
            connect(url, subprotocols=[SUBPROTOCOL], open_timeout=timeout)
        )
        # no Nagle delay on what the client sends (as browsers' WebSockets do)
        self.ws.socket.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.lock = threading.Lock()
        self.channels: dict[int, dict[str, Any]] = {}  # advertised by the server, by id
        self.subscriptions: dict[int, dict[str, Any]] = {}
        self.decoders: dict[int, Any] = {}
        self.received: list[Received] = []
        self.statuses: list[dict[str, Any]] = []
        self.server_time = 0
        self.closed = False
        self.decode = decode  # False: keep the raw CDR only (message None)
        self.server_info = json.loads(self.ws.recv(timeout=timeout))
        assert self.server_info["op"] == "serverInfo", self.server_info
        self._advertised = threading.Event()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        assert self._advertised.wait(timeout), "no channels advertised"

    def _read(self) -> None:
        factory = DecoderFactory()
        try:
            while True:
                frame = self.ws.recv()
                if isinstance(frame, str):
                    self._control(json.loads(frame), factory)
                    continue
                if frame[0] == _TIME:
                    (self.server_time,) = struct.unpack_from("<Q", frame, 1)
                elif frame[0] == _MESSAGE_DATA:
                    subscription, log_time = struct.unpack_from("<IQ", frame, 1)
                    data = bytes(frame[13:])
                    channel = self.subscriptions[subscription]
                    message = as_dict(self.decoders[channel["id"]](data)) if self.decode else None
                    item = Received(channel["topic"], log_time, data, message, time.monotonic())
                    with self.lock:
                        self.received.append(item)
        except (ConnectionClosed, OSError):
            self.closed = True

    def _control(self, message: dict[str, Any], factory: DecoderFactory) -> None:
        if message["op"] == "advertise":
            for channel in message["channels"]:
                schema = Schema(
                    id=channel["id"],
                    name=channel["schemaName"],
                    encoding=channel["schemaEncoding"],
                    data=channel["schema"].encode(),
                )
                self.decoders[channel["id"]] = factory.decoder_for(channel["encoding"], schema)
                self.channels[channel["id"]] = channel
            self._advertised.set()
        elif message["op"] == "status":
            with self.lock:
                self.statuses.append(message)

    def topic_channel(self, topic: str) -> dict[str, Any]:
        return next(c for c in self.channels.values() if c["topic"] == topic)

    def subscribe(self, topics: list[str]) -> None:
        subscriptions = []
        for topic in topics:
            channel = self.topic_channel(topic)
            subscription = len(self.subscriptions) + 1
            self.subscriptions[subscription] = channel
            subscriptions.append({"id": subscription, "channelId": channel["id"]})
        self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subscriptions}))

    def advertise(self, channel_id: int, topic: str, encoding: str, schema_name: str) -> None:
        channel = {"id": channel_id, "topic": topic, "encoding": encoding}
        channel["schemaName"] = schema_name
        self.ws.send(json.dumps({"op": "advertise", "channels": [channel]}))

    def publish(self, channel_id: int, payload: bytes) -> None:
        self.ws.send(struct.pack("<BI", _CLIENT_MESSAGE_DATA, channel_id) + payload)

    def twist(self, channel_id: int, x: float, y: float = 0.0, turn: float = 0.0) -> None:
        """A geometry_msgs/Twist as Foxglove's Teleop panel sends it (JSON)."""
        message = {"linear": {"x": x, "y": y, "z": 0.0}, "angular": {"x": 0.0, "y": 0.0, "z": turn}}
        self.publish(channel_id, json.dumps(message).encode())

    def messages(self, topic: str) -> list[Received]:
        with self.lock:
            return [m for m in self.received if m.topic == topic]

    def wait_for(self, topic: str, count: int = 1, timeout: float = 10.0) -> list[Received]:
        """The messages of `topic` once there are `count` of them (AssertionError at the
        timeout)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            found = self.messages(topic)
            if len(found) >= count:
                return found
            time.sleep(0.01)
        raise AssertionError(f"{count} messages on {topic} not received in {timeout} s")

    def close(self) -> None:
        self._stack.close()
        self._reader.join(5.0)

    def drop(self) -> None:
        """Leave without a closing handshake: the socket just goes."""
        self.ws.socket.shutdown(socket.SHUT_RDWR)
        self.ws.socket.close()
        self._reader.join(5.0)
