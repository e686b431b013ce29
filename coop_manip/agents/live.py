"""A person's push, live: the latest force and torque a client published, for a `HumanLeader`
with `leader.force_source = "live"`.

    push = LivePush(force=5.0, torque=0.5, timeout=0.5)
    push.set(1.0, 0.0, 0.0)          # a server thread: a Twist's linear.x, linear.y, angular.z
    push.wrench()                    # the loop: (5.0, 0.0, 0.0) N, N, N m; (0, 0, 0) once stale

The values are shares of the person's force and torque: the direction (x, y) is clamped to a
length of at most 1 and the turn to [-1, 1], so no input pushes harder than
`leader.live_force` / `leader.live_torque`; a non-finite value is refused (ValueError) and
changes nothing. A push older than `timeout` seconds of the clock (wall-clock time by
default) means the person has let go: the wrench is 0 until the next one. The server
(`coop_manip.runner.live`) writes from its threads and the loop reads: one lock guards the
latest push.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from typing import Any


class LivePush:
    """The latest push of a person at the handle, scaled and timed out (see the module)."""

    def __init__(
        self,
        *,
        force: float,
        torque: float,
        timeout: float,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.force = float(force)
        self.torque = float(torque)
        self.timeout = float(timeout)
        self.clock = clock
        self._lock = threading.Lock()
        self._latest = (0.0, 0.0, 0.0)
        self._at = -math.inf  # clock time of the latest push
        self.count = 0  # pushes taken
        self.clamped = 0  # of which clamped

    @classmethod
    def of(cls, leader: Any) -> LivePush | None:
        """The push of a scenario's `leader` section when its force source is live, or None."""
        if getattr(leader, "force_source", "profile") != "live":
            return None
        return cls(force=leader.live_force, torque=leader.live_torque, timeout=leader.live_timeout)

    def set(self, x: float, y: float, turn: float) -> bool:
        """Take a push: direction (x, y) and turn, shares of the force and the torque. Returns
        whether it was clamped; raises ValueError (nothing changed) on a non-finite value."""
        x, y, turn = float(x), float(y), float(turn)
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(turn)):
            raise ValueError(f"non-finite push ({x!r}, {y!r}, {turn!r})")
        length = math.hypot(x, y)
        clamped = length > 1.0 or abs(turn) > 1.0
        if length > 1.0:
            x, y = x / length, y / length
        turn = min(max(turn, -1.0), 1.0)
        now = self.clock()
        with self._lock:
            self._latest = (x * self.force, y * self.force, turn * self.torque)
            self._at = now
            self.count += 1
            self.clamped += clamped
        return clamped

    def release(self) -> None:
        """The person lets go now (a publisher that leaves)."""
        with self._lock:
            self._latest = (0.0, 0.0, 0.0)
            self._at = -math.inf

    def wrench(self) -> tuple[float, float, float]:
        """The person's force x, y (N) and torque (N m) now: 0 once the push is stale."""
        with self._lock:
            latest, at = self._latest, self._at
        return latest if self.clock() - at <= self.timeout else (0.0, 0.0, 0.0)
