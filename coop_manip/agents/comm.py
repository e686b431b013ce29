"""The explicit-communication baseline's radio: broadcasts with delay and packet loss.

    channel = CommChannel(latency=0.05, loss=0.1, rate=50.0, seed=0)
    channel.send(t, leader_force)          # the leader broadcasts (at most every 1/rate s)
    received = channel.receive(t)          # the newest message that has arrived, or zeros

This is what the paper promises to beat: followers that are *told* the leader's command
instead of feeling it. Every follower hears the same broadcast (one shared channel); a lost
message is lost for all. Loss is drawn from a generator seeded by the scenario's seed.
"""

from __future__ import annotations

from collections import deque

import numpy as np


class CommChannel:
    """A broadcast channel: messages sent every 1/rate s arrive `latency` s later, unless
    lost (probability `loss`)."""

    def __init__(self, *, latency: float, loss: float, rate: float, seed: int) -> None:
        self.latency = latency
        self.loss = loss
        self.period = 1.0 / rate
        self.rng = np.random.default_rng(seed)
        self.in_flight: deque[tuple[float, np.ndarray]] = deque()
        self.latest = np.zeros(2)
        self.next_send = 0.0
        self.sent = 0
        self.delivered = 0

    def send(self, t: float, message: np.ndarray) -> None:
        """Broadcast `message` at time t if a send slot has come."""
        if t + 1e-12 < self.next_send:
            return
        self.next_send += self.period * max(1, int((t - self.next_send) / self.period) + 1)
        self.sent += 1
        if self.loss > 0.0 and self.rng.random() < self.loss:
            return
        self.in_flight.append((t + self.latency, np.array(message, dtype=float)))

    def receive(self, t: float) -> np.ndarray:
        """The newest message that has arrived by time t (zeros before the first)."""
        while self.in_flight and self.in_flight[0][0] <= t + 1e-12:
            _, self.latest = self.in_flight.popleft()
            self.delivered += 1
        return self.latest
