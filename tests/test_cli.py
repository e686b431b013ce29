"""Tests of the command line (coop_manip.cli.main): run, scenarios, inspect, errors, Ctrl-C."""

from __future__ import annotations

import io
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import Writer

from coop_manip.cli import main as cli
from coop_manip.cli.main import main
from coop_manip.config.scenario import load_scenario
from coop_manip.record.log import read_log
from coop_manip.world.scene import build_scene

SHORT = ["--set", "sim.duration=1"]
PREFIX = "coop-manip: error:"


def files(root: Path) -> set[str]:
    return {str(p.relative_to(root)) for p in root.rglob("*")}


def one_error_line(err: str) -> str:
    """The single stderr line of a failed command (checked), without the prefix."""
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(PREFIX), err
    assert "Traceback" not in err
    return lines[0][len(PREFIX) :].strip()


def run_ok(capsys, *args: str) -> str:
    code = main(["run", *args])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    return captured.out


@pytest.fixture(scope="module")
def logs(tmp_path_factory) -> dict[str, Path]:
    """One short CB-ANTS and one short P-ANTS log, shared by the inspect tests."""
    root = tmp_path_factory.mktemp("logs")
    out = {}
    for name in ("cb-ants", "p-ants"):
        out[name] = root / f"{name}.mcap"
        assert main(["run", name, *SHORT, "--out", str(out[name]), "--quiet"]) == 0
    return out


# --- run -----------------------------------------------------------------------------------


def test_run_writes_a_readable_log_and_prints_the_summary(tmp_path, capsys):
    out = tmp_path / "sub" / "x.mcap"
    text = run_ok(capsys, *SHORT, "--out", str(out))
    assert text.splitlines()[0] == str(out)
    assert "500 steps" in text and "1.000 s simulated" in text and "real time" in text
    assert (
        "measured" in text
        and "predicted" in text
        and "follower force, mean (N)" in text
        and "follower force, worst (N)" in text
    )
    with open(out, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        assert reader.get_summary() is not None
        assert sum(1 for _ in reader.iter_messages()) > 0
    log = read_log(out)
    assert log.complete and len(log.robots["t"]) == 51
    assert log.scenario["sim.duration"] == "1.0"
    assert files(tmp_path) == {"sub", "sub/x.mcap"}  # no partial file left behind


def test_run_default_output_and_quiet(tmp_path, capsys, monkeypatch):
    # The default name is the scenario's plus a digest of its resolved keys: another seed or
    # key gives another log; rerunning the same command writes the next free name.
    monkeypatch.chdir(tmp_path)
    first = run_ok(capsys, "p-ants", *SHORT, "--seed", "3", "--quiet").strip()
    assert re.fullmatch(r"runs/p-ants-[0-9a-f]{8}\.mcap", first), first
    assert read_log(tmp_path / first).scenario["seed"] == "3"
    other = run_ok(capsys, "p-ants", *SHORT, "--seed", "4", "--quiet").strip()
    again = run_ok(capsys, "p-ants", *SHORT, "--seed", "3", "--quiet").strip()
    assert other != first and again == first.replace(".mcap", "-2.mcap")
    assert (tmp_path / first).exists() and (tmp_path / again).exists()
    forced = run_ok(capsys, "p-ants", *SHORT, "--seed", "3", "--force", "--quiet").strip()
    assert forced == first
    (tmp_path / "mine.toml").write_text('base = "cb-ants"\n[robots]\ncount = 6\n')
    mine = run_ok(capsys, "mine.toml", *SHORT, "-q").strip()
    assert re.fullmatch(r"runs/mine-[0-9a-f]{8}\.mcap", mine), mine
    assert read_log(tmp_path / mine).scenario["robots.count"] == "6"


def test_same_seed_gives_identical_bytes(tmp_path, capsys):
    a, b = tmp_path / "a.mcap", tmp_path / "b.mcap"
    for out in (a, b):
        run_ok(capsys, *SHORT, "--seed", "7", "--out", str(out), "-q")
    assert a.read_bytes() == b.read_bytes()


BAD_RUNS = {
    "unknown key": (["--set", "robots.cont=4"], "did you mean 'robots.count'"),
    "wrong type": (["--set", "robots.count=four"], "expected an integer"),
    "out of range": (["--set", "robots.count=1"], "must be >= 2"),
    "nan": (["--set", "object.mass=nan"], "must be finite"),
    "unknown scenario": (["nope"], "no scenario 'nope'"),
    "missing toml": (["missing.toml"], "cannot read 'missing.toml'"),
    "invalid toml": (["bad.toml"], "invalid TOML"),
    "malformed --set": (["--set", "robots.count"], "--set expects key=value"),
    "negative seed": (["--seed", "-1"], "seed: must be >= 0"),
    "unbuildable scene": (["--set", "robots.count=200"], "robots 1 and 2 overlap"),
    "directory under a file": (["--out", "afile/x.mcap"], "cannot create directory afile"),
    "output is a directory": (["--out", "adir"], "adir is a directory"),
}


@pytest.mark.parametrize("case", list(BAD_RUNS))
def test_bad_input_is_one_line_exit_2_and_writes_nothing(case, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "bad.toml").write_text("[robots\ncount = 4\n")
    (tmp_path / "afile").write_text("")
    (tmp_path / "adir").mkdir()
    before = files(tmp_path)
    args, expected = BAD_RUNS[case]
    assert main(["run", *args, *SHORT]) == 2
    captured = capsys.readouterr()
    assert expected in one_error_line(captured.err)
    assert captured.out == ""
    assert files(tmp_path) == before  # not even runs/


def test_an_odd_team_is_placed_balanced_and_told_so(tmp_path, capsys):
    # Centrosymmetric pairs (the default placement) need an even count on a rectangle: five
    # robots are placed balanced instead (the followers' sum r_i = 0), with one line on
    # stderr, and the run goes on.
    out = tmp_path / "five.mcap"
    assert main(["run", *SHORT, "--set", "robots.count=5", "--out", str(out), "-q"]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "placed balanced instead" in err[0], err
    points = build_scene(load_scenario("cb-ants", ["robots.count=5"])).contact_points
    assert np.linalg.norm(np.sum(points[1:], axis=0)) < 1e-9


def test_existing_output_needs_force(tmp_path, capsys):
    out = tmp_path / "x.mcap"
    out.write_bytes(b"old")
    assert main(["run", *SHORT, "--out", str(out)]) == 2
    message = one_error_line(capsys.readouterr().err)
    assert message == f"refusing to overwrite {out} (use --force)"
    assert out.read_bytes() == b"old" and files(tmp_path) == {"x.mcap"}
    run_ok(capsys, *SHORT, "--out", str(out), "--force", "-q")
    assert read_log(out).complete and files(tmp_path) == {"x.mcap"}


@pytest.mark.parametrize(
    "argv", [["run", "--seed", "x"], ["run", "--bogus"], [], ["frobnicate"], ["inspect"]]
)
def test_usage_errors_exit_2(argv, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "error:" in err and "Traceback" not in err


def test_help_and_version(capsys):
    assert main(["--help"]) == 0
    assert "run" in capsys.readouterr().out
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.startswith("coop-manip ")


def _failing_simulate(monkeypatch, exc: BaseException) -> None:
    """Make simulate raise `exc` from its progress callback at t >= 1 s (after logging)."""
    import coop_manip.runner.simulation as simulation

    real = simulation.simulate

    def simulate(scenario, *, out=None, progress=None, scene=None, stop=None):
        def boom(t: float, duration: float) -> None:
            if t >= 1.0:
                raise exc

        return real(scenario, out=out, progress=boom, scene=scene, stop=stop)

    monkeypatch.setattr(simulation, "simulate", simulate)


def test_run_failure_keeps_the_partial_log(tmp_path, capsys, monkeypatch):
    _failing_simulate(monkeypatch, RuntimeError("boom\nsecond line"))
    out = tmp_path / "x.mcap"
    assert main(["run", "--set", "sim.duration=2", "--out", str(out)]) == 1
    message = one_error_line(capsys.readouterr().err)
    assert message.startswith("run failed at t=1.00 s: RuntimeError: boom second line")
    assert message.endswith(f"log kept at {out}")
    log = read_log(out)
    assert log.complete and 0 < len(log.robots["t"]) < 101
    assert files(tmp_path) == {"x.mcap"}


def test_interrupt_keeps_the_partial_log_in_process(tmp_path, capsys, monkeypatch):
    _failing_simulate(monkeypatch, KeyboardInterrupt())
    out = tmp_path / "x.mcap"
    assert main(["run", "--set", "sim.duration=2", "--out", str(out)]) == 130
    captured = capsys.readouterr()
    assert captured.err == f"coop-manip: interrupted at t=1.00 s; log kept at {out}\n"
    assert read_log(out).robots["t"][-1] == pytest.approx(1.0)
    assert files(tmp_path) == {"x.mcap"}


def test_sigint_keeps_the_log(tmp_path):
    out = tmp_path / "x.mcap"
    cmd = [sys.executable, "-m", "coop_manip", "run", "--set", "sim.duration=60", "--out", str(out)]
    # A shell's background job ignores SIGINT and its children inherit that (then Python never
    # raises KeyboardInterrupt): give the child the default disposition.
    previous = signal.getsignal(signal.SIGINT)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        proc = subprocess.Popen(
            cmd, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
        )
    finally:
        signal.signal(signal.SIGINT, previous)
    try:
        partial = tmp_path / f".x.mcap.{proc.pid}.partial"
        deadline = time.monotonic() + 30
        first = None
        while time.monotonic() < deadline and proc.poll() is None:
            if partial.exists():
                size = partial.stat().st_size
                first = size if first is None else first
                if size > first + 16_000:  # more than the records written at open: a chunk
                    break
            time.sleep(0.02)
        else:
            pytest.fail(f"partial log never grew (exit {proc.poll()})")
        proc.send_signal(signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr
    assert stderr.startswith("coop-manip: interrupted at t=") and f"log kept at {out}" in stderr
    assert stdout == ""
    log = read_log(out)
    assert len(log.robots["t"]) > 0 and log.robots["t"][-1] < 60
    assert not partial.exists()


# --- progress -------------------------------------------------------------------------------


class FakeTTY(io.StringIO):
    def isatty(self) -> bool:
        return True


FAST = ["--set", "sim.timestep=0.01", "--out"]  # 100 steps per simulated second


@pytest.mark.parametrize(("duration", "quiet", "tty", "shown"), [
    (5, False, True, True),
    (2, False, True, False),  # short run
    (5, True, True, False),  # --quiet
    (5, False, False, False),  # not a terminal (CI logs)
])  # fmt: skip
def test_progress_line(duration, quiet, tty, shown, tmp_path, capsys, monkeypatch):
    stream = FakeTTY() if tty else io.StringIO()
    monkeypatch.setattr(sys, "stderr", stream)
    argv = ["run", "--set", f"sim.duration={duration}", *FAST, str(tmp_path / "x.mcap")]
    assert main(argv + (["-q"] if quiet else [])) == 0
    text = stream.getvalue()
    if shown:
        assert "\r100.0%  t = 5.0 / 5 s  ETA" in text and "\r  0.0%" in text
        assert text.endswith("\r") and text.rsplit("\r", 2)[1].strip() == ""  # cleared
    else:
        assert text == ""


def test_progress_eta_and_clock():
    stream = FakeTTY()
    p = cli.Progress(stream)
    p(0.0, 10.0)
    p(5.0, 10.0)
    assert "50.0%  t = 5.0 / 10 s  ETA 0 s" in stream.getvalue()
    p.clear()
    assert stream.getvalue().endswith("\r")
    assert cli._clock(42) == "42 s" and cli._clock(185) == "3 min 05 s"
    assert cli._clock(3725) == "1 h 02 min"


# --- scenarios -----------------------------------------------------------------------------


def test_scenarios_lists_the_builtins_aligned(capsys):
    assert main(["scenarios"]) == 0
    lines = capsys.readouterr().out.splitlines()
    names = [line.split()[0] for line in lines]
    assert "cb-ants" in names and "p-ants" in names
    columns = {len(line) - len(line.split(None, 1)[1]) for line in lines}
    assert len(columns) == 1  # descriptions start in one column


def test_console_script_and_module(tmp_path):
    script = Path(sys.executable).with_name("coop-manip")
    exe = str(script) if script.exists() else shutil.which("coop-manip")
    if exe is None:
        pytest.skip("console script coop-manip not installed")
    done = subprocess.run([exe, "scenarios"], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0 and "cb-ants" in done.stdout
    done = subprocess.run(
        [sys.executable, "-m", "coop_manip", "run", "nope"],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=tmp_path,
    )
    assert done.returncode == 2 and one_error_line(done.stderr).startswith("no scenario")


# --- inspect -------------------------------------------------------------------------------


def test_inspect_text(logs, capsys):
    assert main(["inspect", str(logs["cb-ants"])]) == 0
    text = capsys.readouterr().out
    for expected in (
        "complete",
        "version 2",
        "/robots/state",
        "coop_manip/msg/RobotsState",
        "model.xml",
        "robots.count",
        "object.support",
        "follower force, mean (N)",
        "follower force, worst (N)",
        "resolved: what the run used",
        "leader.gain",
        "led by             robot 1, leader.law pi",
        "followers' sum (N)",
        "speed (m/s)",
    ):
        assert expected in text, expected
    assert "incomplete" not in text
    assert main(["inspect", str(logs["p-ants"])]) == 0
    assert "amplification" in capsys.readouterr().out


def test_inspect_json(logs, capsys):
    assert main(["inspect", str(logs["p-ants"]), "--json"]) == 0
    captured = capsys.readouterr()
    data = json.loads(captured.out)
    assert captured.err == ""
    assert data["path"] == str(logs["p-ants"]) and data["complete"] is True
    assert data["channels"]["/robots/state"] == {
        "schema": "coop_manip/msg/RobotsState",
        "count": 51,
    }
    assert all(c["count"] > 0 for c in data["channels"].values())
    assert data["duration"] == pytest.approx(1.0)
    assert data["versions"]["format_version"] == "2"
    assert data["scenario"]["robots.count"] == "4"
    assert data["metrics"]["speed"] > 0 and "amplification" in data["metrics"]


def test_inspect_json_non_finite_is_null(logs, capsys, monkeypatch):
    import coop_manip.evaluation.analysis as analysis

    monkeypatch.setattr(analysis, "metrics", lambda log: {"speed": float("nan"), "x": 1e400})
    assert main(["inspect", str(logs["cb-ants"]), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["metrics"] == {"speed": None, "x": None}


def test_inspect_cut_file(tmp_path, capsys):
    # 3 s of log: a chunk per simulated second, so a cut at 60 % keeps whole chunks
    full = tmp_path / "full.mcap"
    assert main(["run", "cb-ants", "--set", "sim.duration=3", "--out", str(full), "--quiet"]) == 0
    data = full.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) * 6 // 10])
    assert main(["inspect", str(cut)]) == 0
    text = capsys.readouterr().out
    assert "log is incomplete (cut): read " in text and " messages from its complete chunks" in text
    assert "/robots/state" in text and "robots.count" in text
    assert main(["inspect", str(cut), "--json"]) == 0
    captured = capsys.readouterr()
    result = json.loads(captured.out)
    assert result["complete"] is False and result["channels"]["/robots/state"]["count"] > 0
    assert "incomplete" in captured.err


@pytest.mark.parametrize("kind", ["random", "missing", "empty", "directory", "text"])
def test_inspect_bad_file_is_one_line_exit_2(kind, tmp_path, capsys):
    path = tmp_path / "f.mcap"
    if kind == "random":
        path.write_bytes(bytes(range(256)) * 8)
    elif kind == "empty":
        path.write_bytes(b"")
    elif kind == "directory":
        path.mkdir()
    elif kind == "text":
        path.write_text("hello\n")
    assert main(["inspect", str(path)]) == 2
    captured = capsys.readouterr()
    assert str(path) in one_error_line(captured.err) and captured.out == ""


def test_inspect_foreign_mcap(tmp_path, capsys):
    path = tmp_path / "other.mcap"
    with open(path, "wb") as f:
        w = Writer(f)
        w.start()
        schema = w.register_schema(name="S", encoding="jsonschema", data=b"{}")
        channel = w.register_channel(topic="/x", message_encoding="json", schema_id=schema)
        w.add_message(channel, log_time=0, publish_time=0, data=b"{}")
        w.finish()
    assert main(["inspect", str(path)]) == 0
    text = capsys.readouterr().out
    assert "/x" in text and "not a coop_manip run log" in text


def test_unexpected_error_is_one_line_exit_1_unless_debug(logs, capsys, monkeypatch):
    def broken(path):
        raise RuntimeError("kaput")

    monkeypatch.setattr(cli, "_inspect_data", broken)
    assert main(["inspect", str(logs["cb-ants"])]) == 1
    assert "RuntimeError: kaput" in one_error_line(capsys.readouterr().err)
    monkeypatch.setenv("COOP_MANIP_DEBUG", "1")
    with pytest.raises(RuntimeError, match="kaput"):
        main(["inspect", str(logs["cb-ants"])])


def test_log_is_kept_at_the_partial_name_if_it_cannot_be_moved(tmp_path, capsys, monkeypatch):
    import os

    def refuse(src, dst):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(os, "replace", refuse)
    monkeypatch.setattr(os, "link", refuse)  # without --force the move is a link
    out = tmp_path / "x.mcap"
    assert main(["run", *SHORT, "--out", str(out)]) == 1
    message = one_error_line(capsys.readouterr().err)
    (partial,) = tmp_path.glob(".x.mcap.*.partial")
    assert message == f"cannot move the finished log to {out}; log kept at {partial}"
    assert read_log(partial).complete and not out.exists()


@pytest.mark.parametrize(
    ("delay", "number", "status", "what"),
    [
        (0.2, signal.SIGINT, 130, "interrupted"),
        (0.4, signal.SIGINT, 130, "interrupted"),
        (0.8, signal.SIGINT, 130, "interrupted"),
        (0.2, signal.SIGTERM, 143, "terminated"),
    ],
)
def test_a_signal_during_start_up_is_one_line_and_its_status(
    tmp_path, delay, number, status, what
) -> None:
    # Importing numpy, MuJoCo and numba takes about half a second; an interrupt there ends
    # the command with one line and status 130 (coop_manip._start), a SIGTERM with 143, as
    # one later in the run does.
    command = [sys.executable, "-m", "coop_manip", "run", "--set", "sim.duration=100"]
    process = subprocess.Popen(
        [*command, "--out", str(tmp_path / "x.mcap")],
        cwd=tmp_path,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    time.sleep(delay)
    process.send_signal(number)
    _, err = process.communicate(timeout=120)
    assert process.returncode == status, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and what in lines[0] and "Traceback" not in err, err


def test_sigterm_keeps_the_start_up_handler_until_the_command_takes_it(monkeypatch) -> None:
    # Between the start-up imports and the command's own handling (the parser built, the
    # sweep's spec read) a SIGTERM must end the command with 143, not the process by
    # signal (-15, which a sweep stopped at 0.8 s once gave): when the command begins, SIGTERM
    # is still the start-up handler's.
    from coop_manip import _start

    seen = {}

    def command() -> int:
        seen["term"] = signal.getsignal(signal.SIGTERM)
        return 0

    monkeypatch.setattr(cli, "main", command)
    monkeypatch.setattr(sys, "argv", ["coop-manip", "scenarios"])
    before = {n: signal.getsignal(n) for n in (signal.SIGINT, signal.SIGTERM)}
    try:
        assert _start.main() == 0
    finally:
        for number, handler in before.items():
            signal.signal(number, handler)
    assert seen["term"] is _start._interrupted


def test_a_run_starts_without_a_gl_backend(tmp_path) -> None:
    # MuJoCo's import loads GLFW unless MUJOCO_GL says otherwise, and GLFW's library search
    # runs Python subprocesses, whose tracebacks an interrupt at start-up let out on the
    # command's stderr. A command that does not render imports MuJoCo without a backend, and
    # leaves MUJOCO_GL as it found it.
    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}
    command = [sys.executable, "-X", "importtime", "-m", "coop_manip", "run"]
    done = subprocess.run(
        [*command, "--set", "sim.duration=0.01", "--out", str(tmp_path / "x.mcap")],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "mujoco" in done.stderr and "glfw" not in done.stderr


@pytest.mark.parametrize(
    ("number", "status", "what"),
    [(signal.SIGTERM, 143, "terminated"), (signal.SIGINT, 130, "interrupted")],
)
def test_a_storm_of_signals_loses_nothing(tmp_path, number, status, what):
    # A signal every 0.5 ms from the moment the log opens until the run ends: it ends with
    # its log at the final name (finished, or cut at a step boundary), says where in one
    # line, and leaves no hidden temporary file and no traceback.
    out = tmp_path / "x.mcap"
    cmd = [sys.executable, "-m", "coop_manip", "run", "--set", "sim.duration=3", "--out", str(out)]
    previous = signal.getsignal(signal.SIGINT)  # a background job's children ignore SIGINT
    signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    finally:
        signal.signal(signal.SIGINT, previous)
    try:
        partial = tmp_path / f".x.mcap.{proc.pid}.partial"
        deadline = time.monotonic() + 60
        while not partial.exists() and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.001)
        while proc.poll() is None and time.monotonic() < deadline:
            try:
                proc.send_signal(number)
            except ProcessLookupError:
                break
            time.sleep(0.0005)
        _, stderr = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode in (0, status), stderr
    assert "Traceback" not in stderr and "Exception ignored" not in stderr, stderr
    assert files(tmp_path) == {"x.mcap"}
    if proc.returncode == status:
        assert stderr.startswith(f"coop-manip: {what} at t=") and f"log kept at {out}" in stderr
    assert len(read_log(out).robots["t"]) > 0


def test_inspect_of_a_log_cut_before_its_first_chunk_is_one_line_exit_2(tmp_path, capsys):
    # docs/cli.md: a file cut before its first complete chunk holds nothing to read.
    out = tmp_path / "x.mcap"
    run_ok(capsys, *SHORT, "--out", str(out), "-q")
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(out.read_bytes()[:3000])
    assert main(["inspect", str(cut)]) == 2
    message = one_error_line(capsys.readouterr().err)
    assert message == f"{cut} was cut before its first complete chunk (3000 bytes): nothing to read"


def test_inspect_says_what_a_run_changed_from_its_built_in(tmp_path, capsys):
    # `run cb-ants --set robots.count=6` carries cb-ants' description ("4 robots ..."):
    # inspect names the built-in and every key the run changed, in text and in --json.
    out = tmp_path / "six.mcap"
    run_ok(capsys, *SHORT, "--set", "robots.count=6", "--out", str(out), "-q")
    assert main(["inspect", str(out)]) == 0
    text = capsys.readouterr().out
    assert "  as changed from the built-in cb-ants:" in text
    assert re.search(r"robots\.count\s+6\s+\(was 4\)", text)
    assert re.search(r"sim\.duration\s+1\.0\s+\(was 20\.0\)", text)
    assert main(["inspect", str(out), "--json"]) == 0
    changed = json.loads(capsys.readouterr().out)["changed_from"]
    assert changed == {
        "built_in": "cb-ants",
        "keys": {"robots.count": ["4", "6"], "sim.duration": ["20.0", "1.0"]},
    }


def test_the_one_progress_line_redraws_pads_throttles_and_clears(monkeypatch):
    """common.ProgressLine draws every command's progress (run, sweep, render): nothing off a
    terminal; a shorter line pads over the longer one; with an interval it redraws at most
    that often but always on the final update."""
    from coop_manip.common import ProgressLine

    quiet = io.StringIO()
    ProgressLine(quiet).show("nothing")
    assert quiet.getvalue() == ""
    stream = FakeTTY()
    now = [100.0]
    monkeypatch.setattr("coop_manip.common.time.monotonic", lambda: now[0])
    line = ProgressLine(stream, interval=0.2)
    line.show("frame 1 / 3")
    now[0] += 0.1
    line.show("frame 2 / 3")  # too soon: skipped
    line.show("frame 3", final=True)
    line.clear()
    # (the padding already blanked the longer line's tail: clearing covers the last text)
    assert stream.getvalue() == "\rframe 1 / 3\rframe 3    \r       \r"


def test_a_signal_racing_the_switch_to_ignore_prints_no_traceback(monkeypatch, capsys):
    """In a storm of signals CPython may find a signal tripped whose handler has just become
    SIG_IGN, and report it as an unraisable OSError (a traceback on stderr, seen once in CI):
    once the commands handle signals, that report is dropped and every other one kept."""
    import types

    from coop_manip.common import signals_held

    reported = []
    monkeypatch.setattr(sys, "unraisablehook", reported.append)
    with signals_held():
        pass
    race = OSError("Signal 2 ignored due to race condition")
    other = RuntimeError("something else")
    for error in (race, other):
        sys.unraisablehook(types.SimpleNamespace(exc_value=error, exc_type=type(error)))
    assert [u.exc_value for u in reported] == [other]


_BLAS_CHECK = """
import sys
from coop_manip import _start
_start._load_cython_blas()
import numpy as np
from coop_manip.agents.trajectory import path_reference, make_trajectory
import numba

@numba.njit
def dot(a, b):
    return np.dot(a, b)

assert "scipy.linalg" not in sys.modules, "the package scipy.linalg was imported"
assert dot(np.arange(3.0), np.arange(3.0)) == 5.0
assert "scipy.linalg" not in sys.modules
import importlib.util
assert importlib.util.find_spec("scipy.linalg") is not None  # a probe, not the import
import scipy.linalg
assert scipy.linalg.solve(np.eye(2), np.ones(2)).tolist() == [1.0, 1.0]
assert scipy.linalg.cython_blas is sys.modules["scipy.linalg.cython_blas"]
print("ok")
"""


def test_the_command_line_loads_scipys_blas_alone_and_numba_still_has_it() -> None:
    """The command line's process loads scipy.linalg.cython_blas without the rest of
    scipy.linalg (numba's target would import the whole package only to find a BLAS): a
    kernel's np.dot still runs on it, and a later `import scipy.linalg` is the whole
    package, its cython_blas that module."""
    done = subprocess.run(
        [sys.executable, "-c", _BLAS_CHECK], capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0 and done.stdout.strip() == "ok", done.stderr[-2000:]


_IN_PROCESS = """
import gc, sys
import coop_manip.cli.main
from coop_manip import _start
sys.argv = ["coop-manip", "scenarios"]
status = _start.main()
assert status == 0, status
assert gc.isenabled() and gc.get_freeze_count() == 0, gc.get_freeze_count()
assert not any(type(f).__name__ == "_LinalgFinder" for f in sys.meta_path)
print("ok")
"""


def test_main_in_a_callers_process_leaves_its_collector_alone() -> None:
    """The start-up's collector hold and freeze, and the BLAS loader, are the process's
    start's: `main` called where the command line is already imported leaves the caller's
    garbage collector enabled and unfrozen, and its import system as it was."""
    done = subprocess.run(
        [sys.executable, "-c", _IN_PROCESS], capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0 and done.stdout.strip().endswith("ok"), done.stderr[-2000:]
