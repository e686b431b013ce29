"""Helpers of the tests: a command started in a session of its own and signalled (start it,
wait for it to end, and find (then kill) whatever of its session outlives it); metrics
compared to the last bit; Foxglove message paths resolved in a log's messages; a batch's
mixed scenarios."""

from __future__ import annotations

import dataclasses
import math
import os
import re
import signal
import subprocess
import time
from pathlib import Path

import numpy as np

from coop_manip.config.scenario import load_scenario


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


# Foxglove layouts: message paths checked against a real log


def first_messages(path: Path) -> dict[str, dict]:
    """Each topic's first message in the log at `path`, decoded (dicts and lists)."""
    from coop_manip.record.log import messages as log_messages

    first: dict[str, dict] = {}
    for topic, _, message in log_messages(path):
        first.setdefault(topic, message)
    return first


_STEP = re.compile(r"\.([A-Za-z_][A-Za-z0-9_]*)|\[(\d+)\]")


def resolve(path: str, messages: dict[str, dict]):
    """The value of a Foxglove message path (``/topic.field.sub[3]``) in decoded messages."""
    topics = [t for t in messages if path == t or path.startswith((t + ".", t + "["))]
    assert topics, f"{path}: no such topic in the log"
    topic = max(topics, key=len)
    value, rest = messages[topic], path[len(topic) :]
    while rest:
        step = _STEP.match(rest)
        assert step, f"{path}: cannot parse {rest!r}"
        field, index = step.groups()
        if field is not None:
            assert isinstance(value, dict) and field in value, f"{path}: no field {field!r}"
            value = value[field]
        else:
            assert isinstance(value, list) and int(index) < len(value), f"{path}: no [{index}]"
            value = value[int(index)]
        rest = rest[step.end() :]
    return value


def layout_leaves(node) -> list[str]:
    """The panel ids of a Foxglove layout's tree (its "layout")."""
    if isinstance(node, str):
        return [node]
    return layout_leaves(node["first"]) + layout_leaves(node["second"])


def robot_moved(measured, j: int, by: float = 1.0):
    """A copy of `Measurements` with every reading of robot j (row j) moved by `by`, the
    others as they were (for the environments' locality tests)."""
    changed = dataclasses.replace(
        measured,
        **{
            f.name: np.array(getattr(measured, f.name), dtype=float)
            for f in dataclasses.fields(measured)
            if f.name != "load"
        },
    )
    for f in dataclasses.fields(changed):
        if f.name != "load":
            getattr(changed, f.name)[j] += by
    return changed


# A batch's mixed runs: one structure (N = 4 on the floor), every other parameter mixed: the
# object's mass, the seed, the path (its kind, its legs), the yaw mode, the leader's law and
# tuning, the control rate, the followers' law's settings, sensor noise (the Python path),
# hand-overs and faults
VARIANTS = [
    {},
    {"object.mass": 2.5},
    {"seed": 7},
    {"leader.trajectory": "circle", "leader.radius": 0.8},
    {"leader.trajectory": "waypoints", "leader.waypoints": [[0.05, 0.0], [0.05, 0.05]]},
    {"leader.yaw_mode": "path", "leader.trajectory": "circle"},
    {"leader.law": "paper", "leader.tuning": "fixed"},
    {"control.rate": 100.0},
    {"followers.motion": "grip"},
    {"followers.rotation_hold": 0.0},
    {"sensing.force_noise": 0.05},
    {"leader.handover": [{"t": 0.2, "to": 3}]},
    {"faults.events": [{"t": 0.15, "robot": 2, "kind": "detach"}]},
    {"faults.events": [{"t": 0.1, "robot": 4, "kind": "limp"}]},
    {"faults.events": [{"t": 0.25, "robot": 3, "kind": "sensor-stuck"}]},
    {"sim.runaway_distance": 0.0, "sim.runaway_angle": 0.0},
]


def mixed_scenarios(count: int, duration: float) -> list:
    """`count` scenarios of one structure (N = 4, cb-ants, `duration` s), each a VARIANT in
    turn with its mass a little apart from the others'."""
    base = load_scenario("cb-ants", [f"sim.duration={duration}"])
    out = []
    for k in range(count):
        variant = dict(VARIANTS[k % len(VARIANTS)])
        variant["object.mass"] = variant.get("object.mass", 2.0) * (1.0 + 0.001 * k)
        out.append(base.with_overrides(variant))
    return out
