"""Files, IO, the live server and the Python API under hostile use (the second hostile
round's part B: tests/test_robustness.py's index names the test that keeps each item fixed).

Every test here is bounded in time: a FIFO that the code under test would block on is
opened for writing (and closed) by a helper thread after a moment, so that a regression
fails on its message instead of hanging the suite."""

from __future__ import annotations

import contextlib
import logging
import os
import re
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from mcap.reader import make_reader
from mcap.writer import IndexType, Writer
from websockets.exceptions import ConnectionClosed

from coop_manip.cli.main import main
from coop_manip.config.scenario import load_scenario
from coop_manip.record.log import LogError, log_summary, messages, read_log
from coop_manip.runner.simulation import simulate

PREFIX = "coop-manip: error:"


def one_error_line(err: str) -> str:
    """The single stderr line of a refused command (checked), without the prefix."""
    lines = [line for line in err.splitlines() if not line.startswith("usage:")]
    assert len(lines) == 1, err
    assert lines[0].startswith(PREFIX), err
    assert "Traceback" not in err
    return lines[0][len(PREFIX) :].strip()


def entries(root: Path) -> set[str]:
    return {str(p.relative_to(root)) for p in root.rglob("*")}


@pytest.fixture(scope="module")
def small_log(tmp_path_factory) -> Path:
    """A complete 0.1 s CB-ANTS log, shared (read only)."""
    path = tmp_path_factory.mktemp("log") / "small.mcap"
    simulate(load_scenario("cb-ants", ["sim.duration=0.1"]), out=path, analyse=False)
    return path


@contextlib.contextmanager
def unblocked(fifo: Path, after: float = 1.0) -> Iterator[None]:
    """While inside: a thread that, `after` s on, keeps opening `fifo` for writing and
    closing it at once, so that a reader blocked on it gets an end of file."""
    done = threading.Event()

    def writer() -> None:
        if done.wait(after):
            return
        while not done.is_set():
            with contextlib.suppress(OSError):  # ENXIO: no reader yet
                os.close(os.open(fifo, os.O_WRONLY | os.O_NONBLOCK))
            done.wait(0.05)

    thread = threading.Thread(target=writer, daemon=True)
    thread.start()
    try:
        yield
    finally:
        done.set()
        thread.join(5)


# --------------------------------------------------------------------------------------------
# B2: any file a command opens is a regular file, checked before it is read


def _special(kind: str, tmp_path: Path, name: str) -> Path:
    path = tmp_path / name
    if kind == "device":
        path.symlink_to("/dev/null")
    elif kind == "fifo":
        os.mkfifo(path)
    else:
        path.mkdir()
    return path


_WHAT = {"fifo": "a FIFO", "directory": "a directory", "device": "a character device"}


@pytest.mark.parametrize("kind", ["fifo", "directory", "device"])
def test_read_log_and_log_summary_refuse_what_is_not_a_regular_file(tmp_path, kind) -> None:
    """A FIFO blocked read_log for ever, a directory raised IsADirectoryError: each is a
    LogError naming what the path is, at once."""
    path = _special(kind, tmp_path, "x.mcap")
    for reader in (read_log, log_summary, messages):
        started = time.monotonic()
        with unblocked(path), pytest.raises(LogError, match=f"{_WHAT[kind]}, not a regular"):
            reader(path)
        assert time.monotonic() - started < 0.9  # refused before the helper unblocks it


@pytest.mark.parametrize("kind", ["fifo", "directory", "device"])
@pytest.mark.parametrize("command", ["plot", "render", "inspect"])
def test_every_command_refuses_a_log_that_is_not_a_regular_file(
    tmp_path, capsys, monkeypatch, kind, command
) -> None:
    """`plot` blocked on a FIFO, `render` called it "no such log": one line, exit 2, no
    output written."""
    monkeypatch.chdir(tmp_path)
    path = _special(kind, tmp_path, "x.mcap")
    with unblocked(path):
        assert main([command, str(path)]) == 2
    assert f"cannot read {path}: {_WHAT[kind]}, not a regular file" in one_error_line(
        capsys.readouterr().err
    )
    assert entries(tmp_path) == {"x.mcap"}


@pytest.mark.parametrize(
    "argv",
    [
        ["run", "{f}", "--set", "sim.duration=0.01", "--out", "o.mcap"],
        ["render", "{f}", "--set", "sim.duration=0.01", "--out", "o.mp4"],
        ["sweep", "{f}", "--out", "sw"],
    ],
    ids=["run", "render", "sweep"],
)
def test_a_scenario_or_spec_file_that_is_a_fifo_is_refused(tmp_path, capsys, monkeypatch, argv):
    monkeypatch.chdir(tmp_path)
    fifo = tmp_path / "s.toml"
    os.mkfifo(fifo)
    with unblocked(fifo):
        assert main([a.replace("{f}", "s.toml") for a in argv]) == 2
    assert "s.toml: a FIFO, not a regular file" in one_error_line(capsys.readouterr().err)
    assert entries(tmp_path) == {"s.toml"}


def test_sweep_files_that_are_fifos_are_refused_or_redone(tmp_path, capsys) -> None:
    """sweep-plot's results.csv and sweep.json, and a sweep's saved rows, are read only when
    they are regular files."""
    out = tmp_path / "sw"
    out.mkdir()
    os.mkfifo(out / "results.csv")
    with unblocked(out / "results.csv"):
        assert main(["sweep-plot", str(out)]) == 2
    assert "results.csv: a FIFO, not a regular file" in one_error_line(capsys.readouterr().err)
    (out / "results.csv").unlink()
    (out / "results.csv").write_text("run_id,robots.count,seed,status,speed\nab,2,0,ok,0.1\n")
    os.mkfifo(out / "sweep.json")
    with unblocked(out / "sweep.json"):
        assert main(["sweep-plot", str(out)]) == 2
    assert "sweep.json: a FIFO, not a regular file" in one_error_line(capsys.readouterr().err)


# --------------------------------------------------------------------------------------------
# B6: a valid MCAP without a summary section is complete


def _without_summary(source: Path, target: Path) -> None:
    """`source`'s records rewritten with the official writer, with no summary section (no
    statistics, no indexes, no repeated schemas or channels): a valid, complete MCAP."""
    with open(source, "rb") as f, open(target, "wb") as g:
        reader = make_reader(f)
        writer = Writer(
            g,
            index_types=IndexType.NONE,
            repeat_channels=False,
            repeat_schemas=False,
            use_statistics=False,
            use_summary_offsets=False,
        )
        header = reader.get_header()
        writer.start(header.profile, header.library)
        schema_ids: dict[int, int] = {}
        channel_ids: dict[int, int] = {}
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            if schema.id not in schema_ids:
                schema_ids[schema.id] = writer.register_schema(
                    schema.name, schema.encoding, schema.data
                )
            if channel.id not in channel_ids:
                channel_ids[channel.id] = writer.register_channel(
                    channel.topic, channel.message_encoding, schema_ids[schema.id]
                )
            writer.add_message(
                channel_ids[channel.id], message.log_time, message.data, message.publish_time
            )
        for record in reader.iter_metadata():
            writer.add_metadata(record.name, record.metadata)
        for item in reader.iter_attachments():
            writer.add_attachment(
                item.log_time, item.create_time, item.name, item.media_type, item.data
            )
        writer.finish()
    with open(target, "rb") as g:
        assert make_reader(g).get_summary() is None  # no summary section indeed


def test_an_mcap_without_a_summary_section_is_complete_not_cut(small_log, tmp_path, capsys) -> None:
    """It was reported as "incomplete (cut)": it is read through and said to be complete,
    with the same counts as the original; a cut copy of it is still cut."""
    path = tmp_path / "plain.mcap"
    _without_summary(small_log, path)
    original, plain = log_summary(small_log), log_summary(path)
    assert plain["complete"] and not plain["summary_section"] and original["summary_section"]
    for key in ("topics", "message_count", "start_time", "end_time", "metadata", "attachments"):
        assert plain[key] == original[key], key
    log, reference = read_log(path), read_log(small_log)
    assert log.complete
    assert (log.object["position"] == reference.object["position"]).all()
    assert main(["inspect", str(path)]) == 0
    out = capsys.readouterr().out
    assert "cut" not in out and "complete, without a summary section, run completed" in out

    cut = tmp_path / "cut.mcap"
    cut.write_bytes(path.read_bytes()[:-40])
    assert not log_summary(cut)["complete"] and not read_log(cut).complete


# --------------------------------------------------------------------------------------------
# B7: the Python API takes what a Python user passes


def test_read_log_takes_one_topic_as_a_string_and_refuses_other_types(small_log) -> None:
    """topics="/scene" decoded nothing (its characters were the topics)."""
    one = read_log(small_log, topics="/scene")
    assert len(one.extra["/scene"]) == len(read_log(small_log, topics=["/scene"]).extra["/scene"])
    assert len(one.extra["/scene"]) > 0
    assert {m[0] for m in messages(small_log, topics="/tf")} == {"/tf"}
    for bad in (3, [b"/scene"], [None]):
        with pytest.raises(TypeError, match="topics"):
            read_log(small_log, topics=bad)


# --------------------------------------------------------------------------------------------
# B1: output names that do not fit are shortened (default) or refused before the run (--out)


def test_a_long_scenario_file_name_gives_a_default_output_that_fits(
    tmp_path, capsys, monkeypatch
) -> None:
    """A 245-character scenario file name gave a default log name over 255 bytes: the whole
    run simulated, then failed with exit 1 and left the log at a hidden .partial name. The
    default name is shortened (a hash of the scenario name kept), and stays unique."""
    monkeypatch.chdir(tmp_path)
    names = ["a" * 245 + ".toml", "a" * 244 + "b.toml"]  # the same first 244 characters
    for name in names:
        (tmp_path / name).write_text("[sim]\nduration = 0.05\n")
    written = []
    for name in [names[0], names[0], names[1]]:
        assert main(["run", name, "-q"]) == 0, capsys.readouterr().err
        written.append(Path(capsys.readouterr().out.strip()))
    assert len(set(written)) == 3
    for path in written:
        assert path.parent == Path("runs") and len(os.fsencode(path.name)) <= 255
        assert read_log(path).complete
    assert sorted(p.name for p in (tmp_path / "runs").iterdir()) == sorted(p.name for p in written)


def test_an_output_name_over_255_bytes_is_refused_before_the_run(
    tmp_path, capsys, monkeypatch
) -> None:
    """--out with a 256-byte name simulated, then exited 1 ("unexpected OSError"): it is a
    usage error (exit 2, one line) before anything is simulated or written."""
    import coop_manip.runner.simulation as simulation

    def never(*args, **kwargs):
        raise AssertionError("simulated before the output was checked")

    monkeypatch.setattr(simulation, "simulate", never)
    monkeypatch.chdir(tmp_path)
    long = "c" * 251 + ".mcap"
    for argv in (
        ["run", "--set", "sim.duration=0.05", "--out", long],
        ["run", "--set", "sim.duration=0.05", "--out", f"{long}/x.mcap"],
        ["run", "--set", "sim.duration=0.05", "--out", "d/" * 2100 + "x.mcap"],
        ["render", "cb-ants", "--set", "sim.duration=0.05", "--out", "c" * 252 + ".mp4"],
    ):
        assert main(argv) == 2
        assert "too long" in one_error_line(capsys.readouterr().err)
    assert entries(tmp_path) == set()


# --------------------------------------------------------------------------------------------
# B3: the live server under malformed input, many clients, an address it cannot serve

TWIST = "geometry_msgs/msg/Twist"


def _until(condition, timeout: float = 10.0) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, "not reached in time"
        time.sleep(0.01)


@pytest.fixture
def server():
    from coop_manip.runner.live import LiveServer

    served = LiveServer(port=0)  # 127.0.0.1
    yield served
    served.stop()


def _client(url: str):
    import sys

    sys.path.insert(0, str(Path(__file__).parent))
    from foxglove_client import FoxgloveClient

    return FoxgloveClient(url)


def test_a_twist_too_large_or_too_deep_is_refused_and_counted(server, caplog) -> None:
    """A 400-digit integer (OverflowError) and 4000 nested [ (RecursionError) raised inside
    the server's callback ("Callback failed"), neither refused nor counted."""
    from coop_manip.runner.live import PUSH_TOPIC, decode_twist

    for payload in (b'{"linear": {"x": ' + b"9" * 400 + b"}}", b"[" * 4000):
        with pytest.raises(ValueError):
            decode_twist("json", payload)
    client = _client(server.url)
    try:
        client.advertise(1, PUSH_TOPIC, "json", TWIST)
        _until(lambda: server.counts["clients"] == 1)
        client.publish(1, b'{"linear": {"x": ' + b"9" * 400 + b"}}")
        client.publish(1, b"[" * 4000)
        _until(lambda: server.counts["refused"] >= 2)
    finally:
        client.close()
    assert server.refused == {"decode": 2}
    assert not [r for r in caplog.records if "Callback failed" in r.getMessage()]


class _Records(logging.Handler):
    def __init__(self) -> None:
        super().__init__(logging.DEBUG)
        self.records: list[logging.LogRecord] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.records.append(record)


def test_malformed_frames_are_said_once_and_counted_not_printed_each(server) -> None:
    """Frames on a channel never advertised and frames of an unknown opcode: the SDK logged
    each (50,000 messages, 50,000 stderr lines). They are refused, counted, said once."""
    root, seen = logging.getLogger(), _Records()
    level, root.level = root.level, logging.DEBUG
    root.addHandler(seen)
    client = _client(server.url)
    try:
        for _ in range(1500):
            client.publish(7, b"not advertised")
        for _ in range(500):
            client.ws.send(b"\x09opcode")
        _until(lambda: server.refused.get("protocol", 0) >= 2000)
    finally:
        client.close()
        root.removeHandler(seen)
        root.setLevel(level)
    assert server.refused == {"protocol": 2000}
    assert server.summary()["live_refused_protocol"] == "2000"
    assert not [r for r in seen.records if r.name.startswith("foxglove")]  # none to stderr
    said = [r.getMessage() for r in seen.records if r.name == "coop_manip.runner.live"]
    assert len(said) == 1 and "(protocol)" in said[0] and "more are only counted" in said[0]
    assert server.refused_note() == "refused 2000 client message(s) in all: protocol 2000"


def test_live_clients_counts_every_connection(server) -> None:
    """20 clients connected, 10 of them subscribing: live_clients said 10."""
    clients = [_client(server.url) for _ in range(20)]
    try:
        for client in clients[::2]:
            client.subscribe(["/object/state"])
        _until(lambda: server.summary()["live_clients"] == "20")
    finally:
        for client in clients:
            client.close()
    time.sleep(0.2)
    assert server.summary()["live_clients"] == "20"  # leaving counts nothing more


def test_the_command_line_says_malformed_input_once_then_the_count(
    tmp_path, capsys, monkeypatch
) -> None:
    """A live run flooded with malformed frames: one line on the first, one count at the
    end, not a line per frame."""
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    monkeypatch.chdir(tmp_path)
    done = threading.Event()

    def flood() -> None:
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline and not done.is_set():
            try:
                client = _client(f"ws://127.0.0.1:{port}")
            except OSError:
                time.sleep(0.05)
                continue
            try:  # the run may end, and its server close the socket, mid-flood
                with contextlib.suppress(OSError, ConnectionClosed):
                    for _ in range(3000):
                        client.publish(9, b"garbage")
            finally:
                client.close()
            return

    thread = threading.Thread(target=flood, daemon=True)
    thread.start()
    try:
        argv = ["run", "live-push", "--live", "--port", str(port), "--realtime", "2"]
        status = main([*argv, "--no-log", "--set", "sim.duration=6", "-q"])
    finally:
        done.set()
        thread.join(10)
    err = capsys.readouterr().err.splitlines()
    assert status == 0, err
    assert len(err) <= 4, err  # serving, the first refusal, the count (and a warning)
    assert sum("(protocol)" in line for line in err) == 1, err
    # as many of the 3000 frames as reached the server before the run ended (all of them on
    # an idle machine), counted once at the end: many frames, a few lines
    counted = re.fullmatch(
        r"coop-manip: live: refused (\d+) client message\(s\) in all: protocol (\d+)", err[-1]
    )
    assert counted and counted[1] == counted[2], err
    assert 100 <= int(counted[1]) <= 3000, err


@pytest.mark.parametrize("host", ["127.0.0.1", "256.0.0.1"])
def test_an_address_that_cannot_be_served_leaves_no_output_directory(
    tmp_path, capsys, host
) -> None:
    import socket

    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1] if host == "127.0.0.1" else 0
        out = tmp_path / "new" / "x.mcap"
        argv = ["run", "live-push", "--live", "--host", host, "--port", str(port)]
        assert main([*argv, "--out", str(out), "--set", "sim.duration=0.1"]) == 2
    assert f"cannot serve on {host}:{port}" in one_error_line(capsys.readouterr().err)
    assert entries(tmp_path) == set()


# --------------------------------------------------------------------------------------------
# B4: every numeric option of run, render, sweep, inspect and plot, at its edges and past them


@pytest.fixture
def watchdog():
    """A SIGALRM after `seconds`: a hang fails the test instead of stalling the suite."""
    import signal

    def expired(signum, frame):
        raise TimeoutError("the command did not end in time")

    previous = signal.signal(signal.SIGALRM, expired)

    def arm(seconds: float) -> None:
        signal.setitimer(signal.ITIMER_REAL, seconds)

    yield arm
    signal.setitimer(signal.ITIMER_REAL, 0)
    signal.signal(signal.SIGALRM, previous)


def _option_edges() -> dict[tuple[str, str], tuple[list[str], list[str], list[str]]]:
    """(command, option) -> (the command's other arguments, values that must run, values
    that must be refused): each range's edges and the first values past them (and the
    hostile round's values). Generated ranges: the documented constants."""
    from coop_manip.cli.main import MAX_REALTIME, MIN_REALTIME
    from coop_manip.cli.render import MAX_ARROW_SCALE, MIN_ARROW_SCALE
    from coop_manip.config.scenario import MAX_SEED
    from coop_manip.runner.sweep import MAX_WORKERS
    from coop_manip.view.render import MAX_FPS, MAX_FRAME_SIDE, MIN_FPS

    short = ["--set", "sim.duration=0.01"]
    live = ["run", "live-push", "--live", "--no-log", *short, "-q"]
    seeds = ([str(0), str(MAX_SEED)], ["-1", str(MAX_SEED + 1), "1e3", "x"])
    huge = ["1e300", "1e-300"]
    return {
        ("run", "--seed"): (["run", *short, "--out", "out.mcap", "-f", "-q"], *seeds),
        ("run", "--port"): ([*live, "--realtime", str(MAX_REALTIME)], ["0"], ["-1", "65536"]),
        ("run", "--realtime"): (
            [*live, "--port", "0"],
            [str(MIN_REALTIME), str(MAX_REALTIME)],
            [
                repr(MIN_REALTIME * 0.999),
                repr(MAX_REALTIME * 1.001),
                "0",
                "-1",
                "nan",
                "inf",
                *huge,
            ],
        ),
        ("render", "--fps"): (
            ["render", "small.mcap", "--out", "out.mp4", "-f", "--size", "16x16"],
            [str(MIN_FPS), str(MAX_FPS)],
            [repr(MIN_FPS * 0.999), repr(MAX_FPS * 1.001), "0", "-1", "nan", "inf", *huge, "1e9"],
        ),
        ("render", "--arrow-scale"): (
            ["render", "small.mcap", "--out", "out.mp4", "-f", "--size", "16x16", "--fps", "1"],
            [repr(MIN_ARROW_SCALE), repr(MAX_ARROW_SCALE)],
            [
                repr(MIN_ARROW_SCALE * 0.999),
                repr(MAX_ARROW_SCALE * 1.001),
                "0",
                "-1",
                "nan",
                "inf",
                *huge,
            ],
        ),
        ("render", "--size"): (
            ["render", "small.mcap", "--out", "frames", "-f", "--fps", str(MIN_FPS)],
            ["1x1", f"{MAX_FRAME_SIDE}x2"],
            ["0x1", "1x0", f"{MAX_FRAME_SIDE + 1}x2", "-1x2", "2x", "axb"],
        ),
        ("render", "--seed"): (
            ["render", "cb-ants", *short, "--out", "out.mp4", "-f", "--size", "16x16"],
            *seeds,
        ),
        ("sweep", "--workers"): (
            ["sweep", "spec.toml", "--out", "sw"],
            ["1", str(MAX_WORKERS)],
            ["0", "-1", str(MAX_WORKERS + 1), "1.5"],
        ),
    }


def _numeric_options(command: str) -> set[str]:
    """The options of `command` that take a number (or numbers), from its parser."""
    from coop_manip.cli.main import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command").choices[command]
    return {
        a.option_strings[-1]
        for a in sub._actions
        if a.option_strings and a.type is not None and a.type is not str
    }


def test_every_numeric_option_of_every_command_is_walked() -> None:
    walked = {option for _, option in _option_edges()}
    for command in ("run", "render", "sweep", "inspect", "plot"):
        expected = {o for c, o in _option_edges() if c == command}
        assert _numeric_options(command) == expected, command
    assert walked


@pytest.mark.parametrize("case", sorted(_option_edges()), ids=" ".join)
def test_numeric_options_at_their_edges_run_or_are_refused_in_one_line(
    case, small_log, tmp_path, capsys, monkeypatch, watchdog
) -> None:
    """--fps 1e300 was a ValueError (exit 1), 1e-300 an ffmpeg dump, 1e9 never ended: each
    value at an edge runs (exit 0), each past it is one line and exit 2, none leaves a
    file, a traceback or a hang."""
    import shutil

    monkeypatch.chdir(tmp_path)
    shutil.copy(small_log, "small.mcap")
    Path("spec.toml").write_text('base = "cb-ants"\nset = ["sim.duration=0.01"]\n')
    inputs = {"small.mcap", "spec.toml"}
    argv, good, bad = _option_edges()[case]
    option = case[1]
    for value, expected in [*((v, 0) for v in good), *((v, 2) for v in bad)]:
        watchdog(60)
        status = main([*argv, f"{option}={value}"])
        watchdog(0)
        captured = capsys.readouterr()
        assert status == expected, (value, captured.err)
        assert "Traceback" not in captured.err
        if expected == 2:
            one_error_line(captured.err)
            assert entries(tmp_path) == inputs, value  # nothing written
        for made in set(os.listdir(tmp_path)) - inputs:
            shutil.rmtree(made) if Path(made).is_dir() else Path(made).unlink()


def test_inspect_of_a_log_runs_clean(small_log, capsys) -> None:
    """inspect and plot have no numeric option (plot's --out is a directory, walked by the
    B2 tests): their one argument, a log, gives a clean run."""
    assert main(["inspect", str(small_log), "--json"]) == 0
    assert "Traceback" not in capsys.readouterr().err


# --------------------------------------------------------------------------------------------
# B5: a run writing the same --out now is not "a log cut earlier"


def test_a_run_writing_the_same_out_now_is_told_from_a_log_cut_earlier(tmp_path, capsys) -> None:
    """The second of two runs on one --out warned that the first one's partial log was "a
    log cut earlier". A writer's lock on its partial log tells a live run from a dead one."""
    out = tmp_path / "x.mcap"
    partial = tmp_path / ".x.mcap.4000001.partial"  # another process' partial log of out
    writing, release = threading.Event(), threading.Event()

    def progress(t: float, duration: float) -> None:
        writing.set()
        release.wait(30)

    scenario = load_scenario("cb-ants", ["sim.duration=3"])
    other = threading.Thread(
        target=simulate, args=(scenario,), kwargs={"out": partial, "progress": progress}
    )
    other.start()
    try:
        assert writing.wait(30)
        assert main(["run", "--set", "sim.duration=0.05", "--out", str(out), "-q"]) == 0
    finally:
        release.set()
        other.join(60)
    err = capsys.readouterr().err
    assert f"another run (pid 4000001) is writing {out} now" in err and "cut earlier" not in err
    assert main(["run", "--set", "sim.duration=0.05", "--out", str(out), "-q", "-f"]) == 0
    err = capsys.readouterr().err  # the other run is over, its partial log left behind
    assert f"a log cut earlier is at {partial}" in err and "is writing" not in err


# --------------------------------------------------------------------------------------------
# B7: the environments take numpy integers and one override as a string


def test_the_environments_take_a_numpy_integer_and_one_override_string() -> None:
    """action_repeat=np.int64(2) was refused as "not a whole number"; an override given as
    one string was parsed character by character ("expects key=value, got 'r'")."""
    import numpy as np

    from coop_manip.runner.env import LeaderEnv, TeamEnv

    env = LeaderEnv("cb-ants", "sim.duration=0.1", action_repeat=np.int64(2))
    assert env.scenario.sim.duration == 0.1 and env.action_repeat == 2
    assert type(env.action_repeat) is int
    env.reset()
    assert env.step(np.zeros(3)).reward is not None
    assert float(env.episode.data.time) == pytest.approx(2 * env.scenario.sim.timestep)
    team = TeamEnv("cb-ants", "robots.count=2", action_repeat=np.uint8(3))
    assert team.robot_count == 2 and team.action_repeat == 3
    for bad in (np.int64(0), 2.0, True, "2"):
        with pytest.raises(ValueError, match="action_repeat must be a whole number"):
            LeaderEnv("cb-ants", action_repeat=bad)
    for bad in ([b"robots.count=2"], [3], 3, b"robots.count=2"):
        with pytest.raises(TypeError, match="overrides must be KEY=VALUE strings"):
            LeaderEnv("cb-ants", bad)


def test_render_scenario_takes_one_override_string_as_one_override(tmp_path: Path) -> None:
    """render_scenario(overrides="k=v") split the string into its characters ("expects
    key=value, got 'r'"): one string is one override, refused (here) by its own key."""
    from coop_manip.config.scenario import ScenarioError
    from coop_manip.view.render import render_scenario

    with pytest.raises(ScenarioError, match=r"robots\.count"):
        render_scenario("cb-ants", tmp_path / "x.mp4", overrides="robots.count=1")
    assert not list(tmp_path.iterdir())


# --------------------------------------------------------------------------------------------
# B8: one sweep at a time in a directory


def test_a_second_sweep_into_a_directory_in_use_is_refused(tmp_path, capsys, monkeypatch) -> None:
    """Two different specs into one directory at once left a sweep.json and a results.csv
    that disagreed (sweep-plot: "nothing was swept"). While one sweep runs, another into
    its directory is refused in one line, before it writes anything."""
    import json

    import coop_manip.runner.sweep as sweeps

    first, second = tmp_path / "a.toml", tmp_path / "b.toml"
    first.write_text('set = ["sim.duration=0.05"]\n[grid]\n"robots.count" = [2, 4]\n')
    second.write_text('set = ["sim.duration=0.05"]\n[grid]\n"object.mass" = [1.0, 3.0]\n')
    out = tmp_path / "sw"
    running, release = threading.Event(), threading.Event()
    original = sweeps._run_local

    def held(*args, **kwargs):
        running.set()
        release.wait(30)
        return original(*args, **kwargs)

    monkeypatch.setattr(sweeps, "_run_local", held)
    outcome: list = []
    other = threading.Thread(
        target=lambda: outcome.append(sweeps.sweep(first, out_dir=out, workers=1))
    )
    other.start()
    try:
        assert running.wait(30)
        manifest = (out / "sweep.json").read_bytes()
        assert main(["sweep", str(second), "--out", str(out), "--workers", "1"]) == 2
        assert (out / "sweep.json").read_bytes() == manifest  # the second wrote nothing
    finally:
        release.set()
        other.join(60)
    assert "is in use by another sweep running now" in one_error_line(capsys.readouterr().err)
    assert outcome and outcome[0].failed == 0
    assert json.loads(manifest)["swept"] == ["robots.count"]
    assert "robots.count" in (out / "results.csv").read_text().splitlines()[0]
    assert main(["sweep-plot", str(out)]) == 0  # the table and the manifest agree
    assert main(["sweep", str(second), "--out", str(out), "--workers", "1"]) == 0  # once free
