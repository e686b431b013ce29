"""Helpers of the tests: a command started in a session of its own and signalled (start it,
wait for it to end, and find (then kill) whatever of its session outlives it); metrics
compared to the last bit."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import time
from pathlib import Path


def start(command: list[str], **options) -> subprocess.Popen:
    """`command` in a new session (its process group is the session's id, its pid), text
    output piped."""
    options.setdefault("stdout", subprocess.PIPE)
    return subprocess.Popen(
        command, stderr=subprocess.PIPE, text=True, start_new_session=True, **options
    )


def finish(process: subprocess.Popen, timeout: float = 60.0) -> tuple[str, list[str]]:
    """Wait for `process` to end; its stderr, and the processes of its session still running
    (`running_in_session`), which are then killed so that nothing outlives the test."""
    try:
        _, err = process.communicate(timeout=timeout)
    finally:
        process.kill()
        left = running_in_session(process.pid)
        for pid in left:
            os.kill(int(pid), signal.SIGKILL)
    return err, left


def running_in_session(session: int, grace: float = 2.0) -> list[str]:
    """The processes of a session that still run `grace` seconds on (a zombie, dead but not
    yet reaped by init in a container, runs nothing and holds no pipe): what outlives a
    command's death by kill -9 ends as it notices (a fork server at its parent's pipe)."""
    deadline = time.monotonic() + grace
    while True:
        running = _running_in_session(session)
        if not running or time.monotonic() > deadline:
            return running
        time.sleep(0.05)


def _running_in_session(session: int) -> list[str]:
    found = subprocess.run(["pgrep", "-s", str(session)], capture_output=True, text=True)
    running = []
    for pid in found.stdout.split():
        try:
            state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except (OSError, IndexError):
            continue  # gone meanwhile
        if state != "Z":
            running.append(pid)
    return running


def same_metrics(a: dict[str, float], b: dict[str, float]) -> bool:
    """Equal to the last bit (NaN equal to NaN)."""
    if a.keys() != b.keys():
        return False
    return all(
        x == y or (math.isnan(x) and math.isnan(y))
        for x, y in zip(a.values(), b.values(), strict=True)
    )
