"""Live runs: a run served over the Foxglove WebSocket protocol while it runs, and a person
leading it by publishing Twist messages (coop_manip.runner.live, coop_manip.agents.live).

The protocol tests connect a real client (tests/foxglove_client.py: the protocol spoken over
`websockets`, CDR decoded by mcap-ros2-support from the schemas the server advertises) to a
run on localhost, on a free port. The run goes on a thread of the test, paced at real time;
every wait has a timeout. Timing bounds follow from the design: a push is taken at the next
control step and shows on the next log tick (20 ms); a silent publisher is let go after
leader.live_timeout of wall-clock time; the checks leave a margin of several ticks and of
half a second of wall clock for a loaded machine."""

from __future__ import annotations

import json
import logging
import math
import signal
import socket
import struct
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import sessions
from foxglove_client import FoxgloveClient
from sessions import first_messages, layout_leaves, resolve

from coop_manip.agents.live import LivePush
from coop_manip.config.scenario import ScenarioError, load_scenario
from coop_manip.record.channels import STATE_CHANNELS
from coop_manip.record.log import BlockEncoder, read_log, schemas
from coop_manip.runner import live
from coop_manip.runner.live import PUSH_TOPIC, LiveServer, decode_twist
from coop_manip.runner.simulation import scene_geometry, simulate
from coop_manip.world.scene import build_scene

ROOT = Path(__file__).resolve().parent.parent
LAYOUT = ROOT / "docs" / "foxglove-live-layout.json"
TWIST = "geometry_msgs/msg/Twist"
TICK = 0.02  # s: log.rate 50 Hz
WAIT = 20.0  # s: the most any wait here takes before it fails


class LiveRun:
    """A server on a free port; `start()` runs `simulate(..., live=server.sink(...))` on a
    thread (clients may connect and subscribe before, so that they see every tick)."""

    def __init__(self, scenario, out: Path | None, *, realtime: float = 1.0) -> None:
        self.server = LiveServer(port=0)
        self.result = self.error = None
        self.wall = math.nan
        self.scenario, self.out, self.realtime = scenario, out, realtime

    def start(self, *, watched: bool = True) -> None:
        """Start the run, once a client subscribes when `watched`."""
        scenario, out, realtime = self.scenario, self.out, self.realtime
        deadline = time.monotonic() + WAIT
        while watched and not self.server.watched:
            assert time.monotonic() < deadline, "no client subscribed"
            time.sleep(0.01)

        def run() -> None:
            started = time.perf_counter()
            try:
                self.result = simulate(
                    scenario,
                    out=out,
                    analyse=out is not None,
                    live=self.server.sink(realtime=realtime),
                )
            except BaseException as error:
                self.error = error
            self.wall = time.perf_counter() - started

        self.thread = threading.Thread(target=run, daemon=True)
        self.thread.start()

    def join(self) -> None:
        self.thread.join(WAIT)
        assert not self.thread.is_alive(), "the live run did not end"
        self.server.stop()
        assert self.error is None, self.error


@pytest.fixture
def stop_servers():
    runs: list[LiveRun] = []
    yield runs
    for run in runs:
        run.server.stop()


def _scenario(duration: float, *overrides: str):
    return load_scenario("live-push", [f"sim.duration={duration}", *overrides])


def _robots(client: FoxgloveClient) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sim time, the person's commanded force (x, y) and measured wrist force, per tick."""
    states = [m.message for m in client.messages("/robots/state")]
    t = np.array([m["t"] for m in states])
    command = np.array([[m["force_command"]["x"][0], m["force_command"]["y"][0]] for m in states])
    measured = np.array(
        [[m["force_measured"]["x"][0], m["force_measured"]["y"][0]] for m in states]
    )
    return t, command, measured


def _sim_now(client: FoxgloveClient) -> float:
    return client.wait_for("/robots/state")[-1].message["t"]


def _push_for(client: FoxgloveClient, channel: int, seconds: float, x: float, y: float) -> None:
    """Publish the Twist (x, y) at 20 Hz for `seconds`, as a held Teleop button does."""
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        client.twist(channel, x, y)
        time.sleep(0.05)


# --------------------------------------------------------------------------------------------
# The live push itself, without a server


def test_a_live_push_is_scaled_clamped_and_let_go_after_the_timeout() -> None:
    now = [0.0]
    push = LivePush(force=5.0, torque=2.0, timeout=0.5, clock=lambda: now[0])
    assert push.wrench() == (0.0, 0.0, 0.0)  # nobody has pushed yet
    assert push.set(0.6, -0.8, 0.25) is False
    assert push.wrench() == pytest.approx((3.0, -4.0, 0.5))
    now[0] = 0.5
    assert push.wrench() == pytest.approx((3.0, -4.0, 0.5))  # silent for the timeout: held
    now[0] = 0.5001
    assert push.wrench() == (0.0, 0.0, 0.0)  # silent for longer: let go
    assert push.set(3e300, 4e300, -1e300) is True  # huge: clamped to a full push
    assert push.wrench() == pytest.approx((3.0, 4.0, -2.0))
    for bad in ((math.nan, 0.0, 0.0), (0.0, math.inf, 0.0), (0.0, 0.0, -math.inf)):
        with pytest.raises(ValueError, match="non-finite"):
            push.set(*bad)
    assert push.wrench() == pytest.approx((3.0, 4.0, -2.0))  # a refused push changes nothing
    assert (push.count, push.clamped) == (2, 1)
    push.release()
    assert push.wrench() == (0.0, 0.0, 0.0)


def test_a_twist_decodes_from_json_and_cdr_and_nothing_else() -> None:
    teleop = {"linear": {"x": 1, "y": 0.5, "z": 9}, "angular": {"x": 9, "y": 9, "z": -1}}
    assert decode_twist("json", json.dumps(teleop).encode()) == (1.0, 0.5, -1.0)
    cdr = b"\x00\x01\x00\x00" + struct.pack("<6d", 0.25, -0.5, 9, 9, 9, 0.75)
    assert decode_twist("cdr", cdr) == (0.25, -0.5, 0.75)
    assert decode_twist("json", b"{}") == (0.0, 0.0, 0.0)  # fields left out are 0
    nan = decode_twist("json", b'{"linear": {"x": NaN}}')  # JSON's NaN: refused by LivePush
    assert math.isnan(nan[0])
    for encoding, data in [
        ("json", b"not json"),
        ("json", b"[1, 2]"),
        ("json", b'{"linear": {"x": "1"}}'),
        ("json", b'{"linear": {"x": true}}'),
        ("json", b"\xff\xfe"),
        ("cdr", cdr[:20]),
        ("cdr", b"\x00\x00" + cdr[2:]),  # big endian
    ]:
        with pytest.raises(ValueError):
            decode_twist(encoding, data)


def test_the_live_keys_are_checked_and_a_live_run_without_a_server_pushes_nothing() -> None:
    with pytest.raises(ScenarioError, match=r"live needs leader\.kind = human$"):
        load_scenario("p-ants", ["leader.force_source=live"])
    scenario = _scenario(1.0)
    assert (scenario.leader.kind, scenario.leader.force_source) == ("human", "live")
    assert (scenario.robots.count, scenario.followers.law) == (4, "p-ants")
    result = simulate(scenario)
    assert result.verdict == (
        "none of its own: a person led it live, with whatever push they gave",
        None,
    )
    assert result.metrics["speed"] < 1e-6  # nobody pushed: the platform stays at rest


def test_the_encoders_messages_are_the_logs_bytes(tmp_path) -> None:
    """What a live client receives is what the log holds: the same CDR bytes and log times,
    /scene and /tf on the same ticks (log.foxglove_rate)."""
    scenario = load_scenario("p-ants", ["sim.duration=0.5", "log.foxglove_rate=10"])
    out = tmp_path / "p.mcap"
    simulate(scenario, out=out)
    log = read_log(out)
    encoder = BlockEncoder(
        scene_geometry(build_scene(scenario)), foxglove_every=round(50 / 10)
    )  # fmt: skip
    r, o = log.robots, log.object
    values = {  # every value of the table, from its array in the log
        f.sample: getattr(log, c.group)[f.name] for c in STATE_CHANNELS for f in c.values
    }
    ticks = len(o["t"])
    encoded = []
    for k in range(ticks):  # one tick at a time, as a live run hands them over
        tick = {name: value[k : k + 1] for name, value in values.items()}
        encoded += encoder.messages(o["t"][k : k + 1], tuple(r["role"][k]), k, tick)
    in_file = [(topic, ns, data) for topic, ns, data in _raw_messages(out)]
    assert encoded == in_file
    assert sum(1 for topic, _, _ in encoded if topic == "/scene") == math.ceil(ticks / 5)


def _raw_messages(path: Path) -> list[tuple[str, int, bytes]]:
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        return [
            (channel.topic, message.log_time, message.data)
            for _, channel, message in make_reader(f).iter_messages()
        ]


# --------------------------------------------------------------------------------------------
# The protocol, with a real client


def test_a_client_watches_decodes_and_leads_then_lets_go(tmp_path, stop_servers) -> None:
    """The client subscribes to /object/state and /robots/state, decodes their CDR from the
    advertised schemas (the log's), and pushes: the person's commanded force is the Twist
    times leader.live_force, and the measured wrist force follows it (within 8 %, the
    robot base's own inertia); once it stops publishing, the force is 0 after
    leader.live_timeout. The run is paced at real time and its log is complete."""
    out = tmp_path / "live.mcap"
    scenario = _scenario(5.0, "leader.live_timeout=1.0", "leader.live_force=5.0")
    run = LiveRun(scenario, out)
    stop_servers.append(run)
    client = FoxgloveClient(run.server.url)
    assert client.server_info["supportedEncodings"] == ["json", "cdr"]
    assert "clientPublish" in client.server_info["capabilities"]
    advertised = {c["topic"]: (c["schemaName"], c["schema"]) for c in client.channels.values()}
    assert advertised == schemas()
    assert {c["encoding"] for c in client.channels.values()} == {"cdr"}
    client.subscribe(["/object/state", "/robots/state"])
    run.start()
    client.advertise(1, PUSH_TOPIC, "json", TWIST)
    first = _sim_now(client)
    _push_for(client, 1, 1.0, 1.0, 0.0)
    middle = _sim_now(client)
    _push_for(client, 1, 1.0, 0.3, 0.4)  # a push of half the force, 53 degrees off x
    stopped = _sim_now(client)
    run.join()
    client.close()

    t, command, measured = _robots(client)
    assert np.all(np.diff(t) > 0) and t[-1] == pytest.approx(5.0)
    assert len(t) == round(5.0 / TICK) + 1  # every tick, none dropped
    for start, end, push in [(first, middle, (5.0, 0.0)), (middle, stopped, (1.5, 2.0))]:
        held = (t > start + 0.3) & (t < end - 0.1)
        assert held.sum() >= 20
        assert command[held] == pytest.approx(np.broadcast_to(push, command[held].shape))
        error = np.linalg.norm(measured[held] - push, axis=1) / np.hypot(*push)
        assert error.max() < 0.08, error.max()
    released = t > stopped + 1.0 + 0.5  # the timeout, and half a second of wall clock
    assert released.sum() >= 20
    assert not command[released].any()
    assert np.linalg.norm(measured[released], axis=1).max() < 0.05 * 5.0
    # the clock: paced at real time, and the messages stamped with the simulated time
    assert 5.0 <= run.wall < 5.0 + 1.5, run.wall
    objects = client.messages("/object/state")
    assert [m.log_time for m in objects] == [round(m.message["t"] * 1e9) for m in objects]
    log = read_log(out)
    assert log.complete and log.metadata["summary"]["status"] == "completed"
    assert (
        int(log.metadata["summary"]["live_pushes"]) >= 30
        and log.metadata["summary"]["live_refused"] == "0"
    )
    assert np.array_equal(log.robots["t"], t)
    assert np.array_equal(log.robots["force_command"][:, 0], command)


def test_two_clients_and_one_that_leaves_mid_run_leave_the_run_and_log_intact(
    tmp_path, stop_servers
) -> None:
    """Two clients watch at once; one drops its socket mid-run without a goodbye. The other
    receives every tick to the end, the bytes of the log, and the log is the one the same
    run writes with no viewer (but for the live counts in its summary)."""
    scenario = _scenario(3.0)
    out = tmp_path / "live.mcap"
    run = LiveRun(scenario, out, realtime=2.0)
    stop_servers.append(run)
    stays, leaves = FoxgloveClient(run.server.url), FoxgloveClient(run.server.url)
    for client in (stays, leaves):
        client.subscribe(["/object/state", "/robots/state", "/scene", "/tf"])
    run.start()
    leaves.wait_for("/object/state", 10)
    leaves.drop()
    run.join()
    stays.close()
    assert 1.5 <= run.wall < 1.5 + 1.5, run.wall  # paced at twice real time
    log = read_log(out)
    assert log.complete and log.metadata["summary"]["status"] == "completed"
    assert log.metadata["summary"]["live_clients"] == "2"
    received = [(m.topic, m.log_time, m.data) for m in stays.received]
    assert received == [m for m in _raw_messages(out) if m[0] != "/leader/reference"]
    alone = tmp_path / "alone.mcap"
    simulate(scenario, out=alone)
    assert _raw_messages(alone) == _raw_messages(out)
    assert len(leaves.messages("/object/state")) < len(stays.messages("/object/state"))


def test_bad_client_input_is_refused_or_clamped_logged_and_never_crashes(
    tmp_path, stop_servers, caplog
) -> None:
    """A wrong schema, a wrong encoding, another topic, NaN and infinite values, garbage,
    an oversized message and a flood: each refused, logged once per client and kind (and
    sent to the clients as a status warning), counted in the log's summary; a huge push is
    clamped to a full one. The run keeps its pace and ends completed."""
    caplog.set_level(logging.WARNING, logger="coop_manip.runner.live")
    out = tmp_path / "live.mcap"
    run = LiveRun(_scenario(3.0, "leader.live_force=4.0"), out)
    stop_servers.append(run)
    client = FoxgloveClient(run.server.url)
    client.subscribe(["/robots/state"])
    run.start()
    _sim_now(client)
    client.advertise(1, PUSH_TOPIC, "json", "geometry_msgs/msg/Pose")
    client.advertise(2, PUSH_TOPIC, "protobuf", TWIST)
    client.advertise(3, "/elsewhere", "json", TWIST)
    client.advertise(4, PUSH_TOPIC, "json", TWIST)
    client.advertise(5, PUSH_TOPIC, "cdr", "geometry_msgs/Twist")
    time.sleep(0.1)
    for channel in (1, 2, 3):
        client.twist(channel, 1.0)
    for payload in [
        b'{"linear": {"x": NaN, "y": 0}, "angular": {"z": 0}}',
        b'{"linear": {"x": 1e999}}',
        b"\x00garbage",
        b'{"linear": {"x": "fast"}}',
        b" " * (live.MAX_MESSAGE_BYTES + 1),
    ]:
        client.publish(4, payload)
    client.publish(5, b"\x00\x01\x00\x00" + struct.pack("<6d", math.nan, 0, 0, 0, 0, 0))
    client.twist(4, 1e300, -1e300, 1e300)  # huge: clamped
    time.sleep(0.2)
    huge_at = _sim_now(client)
    for _ in range(3000):  # a flood, as fast as the socket takes it
        client.twist(4, 0.5)
    run.join()
    client.close()

    summary = read_log(out).metadata["summary"]
    assert summary["status"] == "completed"
    counts = {
        k.removeprefix("live_refused_"): int(v)
        for k, v in summary.items()
        if k.startswith("live_refused_")
    }
    for why, least in [
        ("schema", 1),
        ("encoding", 1),
        ("topic", 1),
        ("non-finite", 2),
        ("decode", 2),
        ("size", 1),
        ("flood", 1000),
    ]:
        assert counts.get(why, 0) >= least, (why, summary)
    assert int(summary["live_clamped"]) >= 1
    t, command, _ = _robots(client)
    assert np.linalg.norm(command, axis=1).max() <= 4.0 + 1e-12  # never beyond a full push
    clamped = command[(t > huge_at - 0.12) & (t <= huge_at)]
    assert len(clamped) >= 3
    assert clamped == pytest.approx(np.broadcast_to((4 / 2**0.5, -4 / 2**0.5), clamped.shape))
    logged = [r.getMessage() for r in caplog.records]
    for why in ("schema", "encoding", "topic", "non-finite", "decode", "size", "flood"):
        assert sum(f"({why})" in line for line in logged) == 1, (why, logged)
    assert any(s["message"].startswith("refused from client") for s in client.statuses)
    assert 3.0 <= run.wall < 3.0 + 1.5, run.wall  # the flood did not stall the pace


def test_pushes_to_a_run_without_a_live_person_are_refused(stop_servers, caplog) -> None:
    caplog.set_level(logging.WARNING, logger="coop_manip.runner.live")
    run = LiveRun(load_scenario("p-ants", ["sim.duration=1"]), None, realtime=2.0)
    stop_servers.append(run)
    client = FoxgloveClient(run.server.url)
    client.subscribe(["/robots/state"])
    run.start()
    _sim_now(client)
    client.advertise(1, PUSH_TOPIC, "json", TWIST)
    time.sleep(0.05)
    client.twist(1, 1.0)
    run.join()
    client.close()
    assert run.server.refused == {"no-person": 1}
    assert "this run has no live person" in caplog.text


# --------------------------------------------------------------------------------------------
# The command line


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _start(args: list[str], cwd: Path):
    command = [sys.executable, "-m", "coop_manip", "run", "live-push", "--live", *args]
    return sessions.start(command, cwd=cwd)


def _wait_line(process, text: str) -> str:
    """The first stderr line containing `text` (the process' stderr is read line by line)."""
    deadline = time.monotonic() + WAIT
    while time.monotonic() < deadline:
        line = process.stderr.readline()
        if text in line:
            return line
        assert line or process.poll() is None, f"ended before {text!r}"
    raise AssertionError(f"no line with {text!r}")


def test_the_command_line_serves_holds_and_stops_on_ctrl_c(tmp_path) -> None:
    """`run --live --port P --hold`: serving on localhost, the log written; once the run is
    over it keeps serving until Ctrl-C, then exits 0 with nothing left running."""
    port = _free_port()
    out = tmp_path / "live.mcap"
    options = ["--port", str(port), "--hold", "--realtime", "4", "--out", str(out)]
    process = _start([*options, "--set", "sim.duration=1"], tmp_path)
    line = _wait_line(process, "live: serving")
    assert f"ws://127.0.0.1:{port}" in line
    _wait_line(process, "still serving")
    client = FoxgloveClient(f"ws://127.0.0.1:{port}")
    assert client.server_info["name"] == "coop-manip"
    client.close()
    assert read_log(out).complete
    process.send_signal(signal.SIGINT)
    err, left = sessions.finish(process, timeout=WAIT)
    assert process.returncode == 0, err
    assert not left and "Traceback" not in err
    with socket.socket() as s:  # nothing listens there any more (TIME_WAIT aside)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        s.bind(("127.0.0.1", port))
        s.listen()


def test_the_command_line_ends_a_live_run_on_sigterm_with_its_log(tmp_path) -> None:
    out = tmp_path / "live.mcap"
    process = _start(["--port", "0", "--out", str(out)], tmp_path)  # 180 s at real time
    _wait_line(process, "live: serving")
    time.sleep(0.5)
    process.send_signal(signal.SIGTERM)
    err, left = sessions.finish(process, timeout=WAIT)
    assert process.returncode == 143, err
    assert not left and "terminated at t=" in err
    log = read_log(out)
    assert log.complete and log.metadata["summary"]["status"] == "interrupted"


def test_the_command_line_refuses_bad_live_options(tmp_path, capsys) -> None:
    from coop_manip.cli.main import main

    for args, message in [
        (["--realtime", "2"], "--realtime go(es) with --live"),
        (["--hold", "--no-log"], "--no-log, --hold go(es) with --live"),
        (["--live", "--realtime", "0"], "--realtime must be a positive number"),
        (["--live", "--realtime", "nan"], "--realtime must be a positive number"),
        (["--live", "--no-log", "--out", "x.mcap"], "--out and --no-log contradict"),
        (["--live", "--port", "70000"], "--port must be 0..65535"),
    ]:
        assert main(["run", "live-push", *args]) == 2
        assert message in capsys.readouterr().err
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        assert main(["run", "live-push", "--live", "--no-log", "--port", str(port)]) == 2
        assert f"cannot serve on 127.0.0.1:{port}" in capsys.readouterr().err
    offline = ["--set", "sim.duration=0.1", "--out", str(tmp_path / "x.mcap")]
    assert main(["run", "live-push", *offline]) == 0
    assert "nobody can push without --live" in capsys.readouterr().err


# --------------------------------------------------------------------------------------------
# The layout


def test_the_live_layout_has_the_scene_a_teleop_on_the_push_topic_and_the_force_plots(
    tmp_path,
) -> None:
    layout = json.loads(LAYOUT.read_text())
    panels = layout["configById"]
    assert sorted(layout_leaves(layout["layout"])) == sorted(panels)
    assert sorted(p.split("!")[0] for p in panels) == ["3D", "Plot", "Plot", "Teleop"]
    teleop = next(c for p, c in panels.items() if p.startswith("Teleop!"))
    assert teleop["topic"] == PUSH_TOPIC
    assert teleop["publishRate"] > 2 / _scenario(1.0).leader.live_timeout  # never let go
    fields = {b["field"] for k, b in teleop.items() if k.endswith("Button")}
    assert fields == {"linear-x", "angular-z"}
    out = tmp_path / "live.mcap"
    simulate(_scenario(0.1), out=out)
    messages = first_messages(out)
    (script,) = layout["userNodes"].values()
    source = script["sourceCode"]
    output = source.split('export const output = "')[1].split('"')[0]
    assert output.startswith("/foxglove_script/")
    assert 'export const inputs = ["/robots/state"]' in source
    for name in ("force_measured", "role"):
        assert name in messages["/robots/state"]
    plotted = []
    for panel, config in panels.items():
        if panel.startswith("3D!"):
            assert config["topics"]["/scene"]["visible"] and config["followTf"] == "object"
        for series in config.get("paths", []):
            value = series["value"]
            plotted.append(value)
            if value.startswith(output + "."):
                assert f"  {value.removeprefix(output + '.')}: number;" in source, value
            else:
                assert isinstance(resolve(value, messages), float), value
    assert {f"{output}.person_x", f"{output}.followers_x"} <= set(plotted)


def test_a_person_leads_cb_ants_live_too(stop_servers) -> None:
    """CB-ANTS with a live person: the push moves the slab and the followers, who feel only
    its motion, add their boost along it."""
    scenario = load_scenario(
        "cb-ants", ["leader.kind=human", "leader.force_source=live", "sim.duration=2"]
    )
    obj = scenario.object
    push = 2.0 * obj.mu_k * obj.mass * scenario.sim.gravity  # twice the kinetic friction
    scenario = scenario.with_overrides({"leader.live_force": push})
    run = LiveRun(scenario, None, realtime=1.0)
    stop_servers.append(run)
    client = FoxgloveClient(run.server.url)
    client.subscribe(["/object/state", "/robots/state"])
    run.start()
    client.advertise(1, PUSH_TOPIC, "json", TWIST)
    _sim_now(client)
    _push_for(client, 1, 1.2, 1.0, 0.0)
    run.join()
    client.close()
    late = [m.message for m in client.messages("/robots/state") if 0.8 < m.message["t"] < 1.2]
    assert late and all(m["force_command"]["x"][0] == pytest.approx(push) for m in late)
    assert all(min(m["force_command"]["x"][1:]) > 0 for m in late)  # the followers' boost
    speed = [m.message["velocity"]["x"] for m in client.messages("/object/state")]
    assert max(speed) > 0.005  # the slab moved along the push
