"""Format 1 logs, read only: the state channels as JSON messages (a field's value as in the
table, `coop_manip.record.channels`, an (x, y) pair as ``{"x": .., "y": ..}`` and a robots'
pair as ``{"x": [N], "y": [N]}``), decoded one by one into the same arrays as format 2's."""

from __future__ import annotations

import json
from typing import Any

import numpy as np

from coop_manip.record.channels import LOG_FIELDS, STATE_CHANNELS, TOPIC_ROBOTS
from coop_manip.record.files import LogError

try:  # twice as fast as the standard library on these messages (10^6-message logs)
    from orjson import loads as _loads
except ImportError:  # pragma: no cover - orjson is a dependency; json is the fallback
    _loads = json.loads

# The fields format 1 has, by group: a field added to the table since is NaN in its logs.
FIELDS = {
    "object": ("t", "position", "yaw", "velocity", "omega"),
    "robots": (
        "t",
        "id",
        "force_command",
        "force_measured",
        "contact_velocity",
        "torque_command",
        "position",
        "yaw",
        "role",
    ),
    "reference": ("t", "position", "velocity"),
}


class JsonState:
    """The state channels' JSON messages, decoded as they come (`add`), then as arrays
    (`groups`); other JSON channels' messages are kept decoded in `extra`."""

    def __init__(self, path: str) -> None:
        self.path = path
        self.values: dict[str, dict[str, list[Any]]] = {
            c.topic: {name: [] for name in FIELDS[c.group] if name != "id"} for c in STATE_CHANNELS
        }
        self.ids: list[int] | None = None
        self.extra: dict[str, list[Any]] = {}

    def add(self, topic: str, log_time: int, data: bytes) -> None:
        """Decode one message; a LogError for a bad one."""
        try:
            msg = _loads(data)
            values = self.values.get(topic)
            if values is None:
                self.extra.setdefault(topic, []).append(msg)
                return
            if topic == TOPIC_ROBOTS:
                if self.ids is None:
                    self.ids = msg["id"]
                elif msg["id"] != self.ids:
                    raise LogError(f"{self.path}: robot ids changed at t={msg['t']}")
            for name, column in values.items():
                value = msg[name]
                column.append((value["x"], value["y"]) if isinstance(value, dict) else value)
        except LogError:
            raise
        except (ValueError, KeyError, TypeError) as exc:
            raise LogError(
                f"{self.path}: bad message on {topic} at log_time {log_time} ns: "
                f"{type(exc).__name__}: {exc}"
            ) from None

    def groups(self) -> dict[str, dict[str, np.ndarray]]:
        """The decoded messages as the Log's arrays, by group."""
        n = len(self.ids or [])
        out = {}
        for c in STATE_CHANNELS:
            values = self.values[c.topic]
            ticks = len(values["t"])
            group: dict[str, np.ndarray] = {}
            fields = {f.name: f for f in c.fields}
            for f in (fields[name] for name in LOG_FIELDS[c.group]):
                if f.name == "id":
                    group["id"] = np.array(self.ids or [], dtype=np.int64)
                elif f.name == "role":
                    roles = values["role"]
                    group["role"] = np.array(roles, dtype=str) if roles else np.empty((0, n), "<U8")
                elif f.name not in values:
                    group[f.name] = np.full((ticks, *f.shape(n)), np.nan)
                elif f.per_robot and f.vector:  # {x: [N], y: [N]} per message -> (T, N, 2)
                    group[f.name] = _floats(values[f.name], (0, 2, n)).transpose(0, 2, 1).copy()
                else:
                    group[f.name] = _floats(values[f.name], (0, *f.shape(n)))
            out[c.group] = group
        return out


def _floats(values: list[Any], empty_shape: tuple[int, ...]) -> np.ndarray:
    if not values:
        return np.zeros(empty_shape)
    return np.array(values, dtype=np.float64)  # JSON null (non-finite when written) -> NaN
