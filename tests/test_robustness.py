"""Robustness: divergence ends cleanly, signals and kill -9 keep what was computed.

Where each hostile case (the robustness issue's numbered items) is kept fixed (here unless
another file is named):
 1 two runs, one --out: test_two_runs_with_the_same_out_lose_no_log
 2 sweep, Ctrl-C twice: test_sweep.py, test_a_signalled_sweep_ends_with_its_workers_...
 3 sweep, SIGTERM: the same test
 4 Ray, nothing listening: test_sweep.py, test_an_unreachable_ray_address_is_one_line_...
 5 a storm of signals: test_cli.py, test_a_storm_of_signals_loses_nothing
 6 Ctrl-C during start-up: test_cli.py, test_ctrl_c_during_start_up_is_one_line_and_status_130
 7 a 3000-level TOML: test_a_deeply_nested_toml_is_a_one_line_error
 8 a 250-byte output name: test_a_250_byte_output_name_gets_a_temporary_name_that_fits
 9 inspect of a diverged log: test_inspect_heads_a_diverged_log_with_its_status_and_cause
10 a chunk failing its CRC: test_log.py, test_a_chunk_that_fails_its_crc_is_skipped_and_named
11 render's output and size: test_render_refuses_an_unwritable_output_and_a_huge_frame_...
12 render under signals: test_render.py, test_render_under_signals_leaves_nothing
13 results.csv not UTF-8: test_sweep_plot_of_a_results_file_that_is_not_utf8
14 object.vertices unbounded: test_object_vertices_are_bounded
15 the flaky suite: conftest.py (Hypothesis derandomized) and the outline examples
The smaller ones: test_a_fifo_is_neither_read_by_inspect_nor_replaced_by_run,
test_a_run_of_more_than_1e9_steps_is_refused, test_the_disk_space_estimate_covers_a_1000_...,
test_run_into_proc_names_the_real_reason, test_run_mentions_a_log_cut_earlier, and in
test_cli.py test_inspect_of_a_log_cut_before_its_first_chunk_is_one_line_exit_2. The soaks:
test_sweep.py, test_soak_a_sweep_interrupted_every_way_and_resumed, and
test_soak_a_run_stopped_every_way_keeps_its_log_to_the_second below.

Second round (part A), the scenario values and ranges, all in test_ranges.py:
A1 1e-300 s steps, the settling unbounded: test_a_timestep_of_1e300_is_refused_at_once,
   test_the_settling_costs_at_most_3000_steps_whatever_the_timestep
A2 values that crashed: test_values_that_crashed_are_refused_in_one_line; 10000 robots
   not built: test_more_than_1000_robots_get_an_arena_that_fits
A3 mu_k = 0, p-ants mu_v = 0 "run failed":
   test_a_run_without_friction_or_resistance_is_reported_with_n_a
A4 a bad force profile CSV: test_a_force_profile_is_checked_at_load
A5 U+2028, VT, U+0085 in a description: test_a_description_breaks_no_line_by_any_rule
A6 a divergence while building: test_a_divergence_while_settling_is_named_and_leaves_no_file
A7 waypoints at +-1e308: test_waypoints_far_away_are_refused_not_warned
A8 every range true, derived quantities at load: test_every_key_has_ends,
   test_held_readings_and_messages_are_bounded_at_load, and the walk (A9):
A9 test_an_allowed_value_runs_or_is_refused_in_one_line, test_a_value_past_an_edge_is_refused

Second round (part B), files, IO, the live server and the Python API, all in test_files.py:
B1 a 245-character scenario name, a 256-byte --out:
   test_a_long_scenario_file_name_gives_a_default_output_that_fits,
   test_an_output_name_over_255_bytes_is_refused_before_the_run
B2 FIFOs, directories, devices read: test_read_log_and_log_summary_refuse_what_is_not_a_...,
   test_every_command_refuses_a_log_that_is_not_a_regular_file,
   test_a_scenario_or_spec_file_that_is_a_fifo_is_refused,
   test_sweep_files_that_are_fifos_are_refused_or_redone
B3 live: a 400-digit number, 4000 [: test_a_twist_too_large_or_too_deep_is_refused_and_counted;
   50,000 malformed frames: test_malformed_frames_are_said_once_and_counted_not_printed_each,
   test_the_command_line_says_malformed_input_once_then_the_count; live_clients:
   test_live_clients_counts_every_connection; an address that cannot be served:
   test_an_address_that_cannot_be_served_leaves_no_output_directory
B4 render --fps 1e300, 1e-300, 1e9, every numeric option's edges:
   test_numeric_options_at_their_edges_run_or_are_refused_in_one_line,
   test_every_numeric_option_of_every_command_is_walked, test_inspect_of_a_log_runs_clean
B5 two runs on one --out at once: test_a_run_writing_the_same_out_now_is_told_from_a_log_cut_...
B6 an MCAP without a summary section: test_an_mcap_without_a_summary_section_is_complete_not_cut
B7 np.int64, one override string: test_the_environments_take_a_numpy_integer_and_one_override_...;
   read_log of a directory: the B2 tests; topics="/scene":
   test_read_log_takes_one_topic_as_a_string_and_refuses_other_types
B8 two sweeps into one directory: test_a_second_sweep_into_a_directory_in_use_is_refused
A 6000 s run under 1 GB, "not a readable log (MemoryError)": test_memory.py, test_a_long_run_...
"""

from __future__ import annotations

import math
import os
import random
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from coop_manip.cli.main import EXIT_DIVERGED, EXIT_TERMINATED, main
from coop_manip.config.scenario import load_scenario
from coop_manip.geometry import shapes
from coop_manip.record.log import log_summary, read_log
from coop_manip.runner.simulation import Diverged, bound_warnings, simulate

# A light robot pushed by a huge gain with a 20 ms step: MuJoCo's acceleration blows up.
UNSTABLE = [  # the runaway check off: MuJoCo's own cause ends it
    "sim.runaway_distance=0",
    "sim.runaway_angle=0",
    "sim.duration=5",
    "sim.timestep=0.02",
    "robots.mass=0.001",
    "leader.gain=100000",
    "robots.max_force=1000000",
    "log.rate=10",
]


def test_divergence_stops_the_run_and_is_logged(tmp_path: Path) -> None:
    path = tmp_path / "diverged.mcap"
    with pytest.raises(Diverged) as caught:
        simulate(load_scenario("cb-ants", UNSTABLE), out=path)
    assert 0 < caught.value.t < 1.0
    summary = read_log(path).metadata["summary"]
    assert summary["status"] == "diverged"
    assert float(summary["diverged_at"]) == pytest.approx(caught.value.t)
    assert "QACC" in summary["cause"]  # MuJoCo's own warning names the blow-up
    assert log_summary(path)["complete"]


def test_divergence_exits_3_with_one_error_line(tmp_path: Path, capsys) -> None:
    out = tmp_path / "d.mcap"
    sets = [arg for setting in UNSTABLE for arg in ("--set", setting)]
    status = main(["run", *sets, "--out", str(out), "-q"])
    assert status == EXIT_DIVERGED
    errors = [line for line in capsys.readouterr().err.splitlines() if "error:" in line]
    assert len(errors) == 1 and "diverged at t=" in errors[0] and "Traceback" not in errors[0]
    assert read_log(out).metadata["summary"]["status"] == "diverged"


def test_bounds_are_warned_before_starting() -> None:
    assert bound_warnings(load_scenario("cb-ants")) == []
    assert bound_warnings(load_scenario("p-ants")) == []
    unstable = bound_warnings(load_scenario("p-ants", ["followers.gain=7"]))
    assert any("(N-1)*K = 21" in w and "mu_v = 20" in w for w in unstable)
    coarse = load_scenario("cb-ants", ["sim.timestep=0.1", "robots.count=2", "log.rate=10"])
    assert any("Theorem 1" in w for w in bound_warnings(coarse))


def _child(tmp_path: Path, body: str) -> subprocess.Popen:
    script = tmp_path / "child.py"
    script.write_text(textwrap.dedent(body))
    env = os.environ | {"PYTHONUNBUFFERED": "1"}
    return subprocess.Popen(
        [sys.executable, str(script)], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE
    )


def test_kill_9_loses_at_most_a_second(tmp_path: Path) -> None:
    """SIGKILL at t = 10 s: the log was flushed every simulated second, so read_log gets
    everything up to at least t = 9 s from the cut file and says it is incomplete."""
    path = tmp_path / "killed.mcap"
    child = _child(
        tmp_path,
        f"""
        import os, signal
        from coop_manip.config.scenario import load_scenario
        from coop_manip.runner.simulation import simulate

        def progress(t, duration):
            if t >= 10.0:
                os.kill(os.getpid(), signal.SIGKILL)

        simulate(load_scenario("cb-ants", ["sim.duration=30"]), out={str(path)!r},
                 progress=progress)
        """,
    )
    child.wait(timeout=120)
    assert child.returncode == -signal.SIGKILL
    log = read_log(path)
    assert not log.complete
    assert 9.0 <= log.object["t"][-1] <= 10.0 + 1e-9
    assert log.scenario["robots.count"] == "4" and log.model_xml


def test_sigterm_finishes_the_log_and_exits_143(tmp_path: Path) -> None:
    out = tmp_path / "term.mcap"
    child = subprocess.Popen(
        [sys.executable, "-m", "coop_manip", "run", "--set", "sim.duration=600", "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    # The partial log opens with its header, metadata and model (about 20 kB, before any
    # tick): wait until 20 kB of ticks have followed them.
    deadline = time.monotonic() + 60
    opened = None
    while time.monotonic() < deadline:
        partials = list(tmp_path.glob(".term.mcap.*.partial"))
        size = partials[0].stat().st_size if partials else None
        if size is not None and opened is None:
            opened = size
        if size is not None and size > opened + 20_000:
            break
        time.sleep(0.1)
    child.send_signal(signal.SIGTERM)
    _, err = child.communicate(timeout=60)
    assert child.returncode == EXIT_TERMINATED
    assert "terminated at t=" in err and "Traceback" not in err
    log = read_log(out)
    assert log.complete and log.metadata["summary"]["status"] == "interrupted"
    assert len(log.object["t"]) > 10


def test_same_seed_gives_identical_bytes_across_processes(tmp_path: Path) -> None:
    """Two separate processes, same scenario and seed: byte-identical logs (no wall-clock
    time anywhere in the file); and the log records the seed and the versions."""
    paths = [tmp_path / f"run{i}.mcap" for i in range(2)]
    for path in paths:
        subprocess.run(
            [sys.executable, "-m", "coop_manip", "run", "p-ants", "--set", "sim.duration=2",
             "--seed", "7", "--out", str(path), "-q"],
            check=True,
            capture_output=True,
        )  # fmt: skip
    assert paths[0].read_bytes() == paths[1].read_bytes()
    log = read_log(paths[0])
    assert log.scenario["seed"] == "7"
    assert {"mujoco", "numpy", "coop_manip", "format_version"} <= set(log.versions)


def test_absurd_sizes_are_refused_up_front(tmp_path: Path, capsys) -> None:
    """A log that would not fit on the disk, or more robots than the schema allows: one
    line naming the number, exit 2, nothing written."""
    out = tmp_path / "huge.mcap"
    # 5e8 ticks of 10^4 robots: about 700 TB, more than any disk CI will have.
    status = main(["run", "--set", "sim.duration=1000000", "--set", "log.rate=500",
                   "--set", "robots.count=10000", "--out", str(out)])  # fmt: skip
    err = capsys.readouterr().err
    assert status == 2 and "the log would need about" in err and "GB free" in err
    assert len(err.strip().splitlines()) == 1 and not out.exists()
    assert main(["run", "--set", "robots.count=100000", "--out", str(out)]) == 2
    assert "robots.count: must be <= 10000, got 100000" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_a_deeply_nested_toml_is_a_one_line_error(tmp_path) -> None:
    """3000 nested tables exhaust tomllib's recursion: a ScenarioError, not a RecursionError."""
    from coop_manip.config.scenario import ScenarioError, load_scenario

    path = tmp_path / "deep.toml"
    path.write_text("a = " + "[" * 3000 + "]" * 3000 + "\n")
    with pytest.raises(ScenarioError, match="nested too deeply") as caught:
        load_scenario(str(path))
    assert "\n" not in str(caught.value)


def test_object_vertices_are_bounded() -> None:
    from coop_manip.config.scenario import MAX_VERTICES, ScenarioError, load_scenario

    ring = [[math.cos(k), math.sin(k)] for k in range(MAX_VERTICES + 1)]
    with pytest.raises(ScenarioError, match=f"at most {MAX_VERTICES} points"):
        load_scenario("cb-ants", [f"object.vertices={ring}"])


def test_sweep_plot_of_a_results_file_that_is_not_utf8(tmp_path, capsys) -> None:
    from coop_manip.cli import sweep

    (tmp_path / "results.csv").write_bytes(b"run_id,speed\n\xff\xfe,1\n")
    assert sweep.main(["sweep-plot", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "not UTF-8" in err and len(err.strip().splitlines()) == 1


def test_a_fifo_is_neither_read_by_inspect_nor_replaced_by_run(tmp_path, capsys) -> None:
    """`inspect` of a FIFO would block on it, and `run --force` onto one would replace it:
    both refuse it in one line with exit 2."""
    fifo = tmp_path / "pipe.mcap"
    os.mkfifo(fifo)
    assert main(["inspect", str(fifo)]) == 2
    assert "not a regular file" in capsys.readouterr().err
    assert (
        main(["run", "cb-ants", "--out", str(fifo), "--force", "--set", "sim.duration=0.01"]) == 2
    )
    assert "not a regular file" in capsys.readouterr().err
    assert fifo.exists() and not fifo.is_file()  # still the FIFO


def test_a_run_of_more_than_1e9_steps_is_refused() -> None:
    from coop_manip.config.scenario import ScenarioError

    with pytest.raises(ScenarioError, match="physics steps, more than 1e"):
        load_scenario("cb-ants", ["sim.timestep=1e-9"])


def test_inspect_heads_a_diverged_log_with_its_status_and_cause(tmp_path: Path, capsys) -> None:
    """A diverged run's log is a complete file: `inspect` and `inspect --json` must say first
    that the run diverged, when, and why."""
    import json

    out = tmp_path / "d.mcap"
    sets = [arg for setting in UNSTABLE for arg in ("--set", setting)]
    assert main(["run", *sets, "--out", str(out), "-q"]) == EXIT_DIVERGED
    capsys.readouterr()
    assert main(["inspect", str(out)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[1].startswith("  the run diverged at t=") and "QACC" in lines[1]
    assert any("status" in line and "run diverged" in line for line in lines)
    assert main(["inspect", str(out), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert list(data)[:4] == ["path", "run_status", "cause", "diverged_at"]
    assert data["run_status"] == "diverged" and "QACC" in data["cause"]
    assert 0 < data["diverged_at"] < 1.0


def test_two_runs_with_the_same_out_lose_no_log(tmp_path: Path, capsys, monkeypatch) -> None:
    """The overwrite check runs at the start; a second run that finishes after the first
    one wrote the same --out must not replace it: exit 2, its log kept under a printed name."""
    import coop_manip.runner.simulation as simulation

    out = tmp_path / "same.mcap"
    original = simulation.simulate

    def meanwhile(*args, **kwargs):  # another run writes `out` while this one runs
        result = original(*args, **kwargs)
        out.write_bytes(b"the other run's log")
        return result

    monkeypatch.setattr(simulation, "simulate", meanwhile)
    status = main(["run", "cb-ants", "--set", "sim.duration=0.1", "--out", str(out), "-q"])
    assert status == 2
    err = capsys.readouterr().err
    assert "refusing to overwrite" in err and "log kept at" in err
    assert out.read_bytes() == b"the other run's log"  # the other run's log is intact
    kept = Path(err.rsplit("log kept at ", 1)[1].strip())
    assert kept.exists() and kept != out and read_log(kept).complete


def test_a_250_byte_output_name_gets_a_temporary_name_that_fits(tmp_path: Path, capsys) -> None:
    out = tmp_path / ("r" * 245 + ".mcap")  # 250 bytes: legal
    status = main(["run", "cb-ants", "--set", "sim.duration=0.05", "--out", str(out), "-q"])
    assert status == 0, capsys.readouterr().err
    assert read_log(out).complete
    assert [p.name for p in tmp_path.iterdir()] == [out.name]  # no temporary file left


@pytest.mark.parametrize(
    ("options", "reason"),
    [
        (["--out", "/proc/x.mp4"], "cannot write in /proc"),
        (["--size", "100000x100000"], "larger than the renderer's limit"),
    ],
)
def test_render_refuses_an_unwritable_output_and_a_huge_frame_up_front(
    tmp_path: Path, capsys, options: list[str], reason: str
) -> None:
    """Before anything is simulated or rendered: one line, exit 2 (not ffmpeg's lines, not
    advice to install OpenGL libraries)."""
    out = ["--out", str(tmp_path / "r.mp4")] if "--out" not in options else []
    status = main(["render", "cb-ants", "--set", "sim.duration=0.1", *out, *options])
    assert status == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and reason in err[0]


def test_run_into_proc_names_the_real_reason(capsys) -> None:
    """/proc has 0 bytes free, but the reason the run cannot write there is not the space."""
    assert main(["run", "cb-ants", "--out", "/proc/x.mcap", "-q"]) == 2
    err = capsys.readouterr().err
    assert "cannot write in /proc" in err and "GB" not in err


def test_run_mentions_a_log_cut_earlier(tmp_path: Path, capsys) -> None:
    """A run killed with SIGKILL leaves its hidden partial log: the next run names it."""
    out = tmp_path / "x.mcap"
    stale = tmp_path / ".x.mcap.999.partial"
    stale.write_bytes(b"")
    assert main(["run", "cb-ants", "--set", "sim.duration=0.05", "--out", str(out), "-q"]) == 0
    assert f"a log cut earlier is at {stale}" in capsys.readouterr().err


def test_the_disk_space_estimate_covers_a_1000_sided_outline(tmp_path: Path) -> None:
    """Its outline is written once in model.xml and on every /scene tick: the estimate the
    run checks the free space with must cover it (it undershot by a quarter)."""
    from coop_manip.record.log import estimated_log_bytes

    overrides = ["object.shape=polygon", "object.sides=1000", "sim.duration=4"]
    out = tmp_path / "poly.mcap"
    assert (
        main(
            [
                "run",
                "cb-ants",
                *[a for o in overrides for a in ("--set", o)],
                "--out",
                str(out),
                "-q",
            ]
        )
        == 0
    )
    ticks = int(4.0 * 50.0) + 1
    assert estimated_log_bytes(4, ticks, outline_vertices=1000) >= out.stat().st_size


SOAK_RUN_SIGNALS = ("SIGINT", "SIGTERM", "SIGKILL")


@pytest.mark.parametrize("round_", range(6))
def test_soak_a_run_stopped_every_way_keeps_its_log_to_the_second(
    tmp_path: Path, round_: int
) -> None:
    """`coop-manip run` signalled at a simulated time drawn from a fixed seed, by Ctrl-C,
    SIGTERM or kill -9: the log left behind reads back to within 1 simulated second of the
    signal, at the path printed (Ctrl-C, SIGTERM: the final name, finished) or, after kill
    -9, at the hidden `.NAME.PID.partial` beside it (the next run names it)."""
    how = SOAK_RUN_SIGNALS[round_ % len(SOAK_RUN_SIGNALS)]
    at = random.Random(round_).uniform(1.0, 8.0)
    out = tmp_path / "x.mcap"
    child = _child(
        tmp_path,
        f"""
        import os, signal, sys
        from coop_manip.cli import main as cli

        sent = []
        show = cli.Progress.__call__

        def progress(self, t, duration):  # about once a simulated second
            if t >= {at!r} and not sent:
                sent.append(t)
                print(f"signal at {{t!r}}", flush=True)
                os.kill(os.getpid(), signal.{how})
            show(self, t, duration)

        cli.Progress.__call__ = progress
        sys.exit(cli.main(["run", "--set", "sim.duration=10", "--out", {str(out)!r}]))
        """,
    )
    stdout, stderr = child.communicate(timeout=120)
    signalled = float(stdout.decode().split("signal at ")[1].split()[0])
    err = stderr.decode()
    assert "Traceback" not in err, err
    if how == "SIGKILL":
        assert child.returncode == -signal.SIGKILL
        (partial,) = tmp_path.glob(".x.mcap.*.partial")
        log = read_log(partial)
        assert not log.complete
    else:
        assert child.returncode == (EXIT_TERMINATED if how == "SIGTERM" else 130), err
        assert f"log kept at {out}" in err
        log = read_log(out)
        assert log.complete and log.metadata["summary"]["status"] == "interrupted"
    assert signalled - 1.0 <= log.object["t"][-1] <= signalled + 1e-9


def test_a_run_that_physics_forbids_is_said_before_it_starts(capsys, tmp_path: Path) -> None:
    """From rest the leader alone must break the object away, and a CB-ANTS follower must
    reach its share: limits that cannot are one line each, naming the key and a value that
    works (the 427 kg piano at the default 100 N went ahead without a word and ended 1.5 m
    off its path)."""
    piano = load_scenario("swarm-piano", ["robots.max_force=100"])
    braking = "leader.acceleration 0.2 m/s^2 slows the object"  # its 1000 robots' stops
    warning, slows = bound_warnings(piano)
    assert slows.startswith(braking)
    friction = piano.object.mu_k * piano.object.mass * piano.sim.gravity
    assert "cannot break the object away" in warning and f"{friction:.4g} N" in warning
    # its path sets off diagonally: the two motor axes pull sqrt(2) times their limit
    assert "its motors give 141.4 N along it" in warning
    works = float(warning.rsplit("robots.max_force=", 1)[1].split()[0])
    assert friction / math.sqrt(2) <= works <= 1.01 * friction / math.sqrt(2)
    (left,) = bound_warnings(load_scenario("swarm-piano", [f"robots.max_force={works}"]))
    assert left.startswith(braking)
    # a static friction above the kinetic: the break-away needs mu_s*M*g
    sticky = load_scenario("cb-ants", ["object.mu_s=1.2", "robots.max_force=15"])
    assert any("mu_s*M*g = 23.54 N" in w for w in bound_warnings(sticky))
    # each follower's share (289 N of 1158 N among 4) above its motors' 200 N: then the
    # leader cannot break it away either; 6 robots would share it within 200 N
    heavy = load_scenario("cb-ants", ["object.mass=200", "robots.max_force=200"])
    breakaway, share = bound_warnings(heavy)
    assert "cannot break the object away" in breakaway
    assert "share mu_k*M*g/N = 289.4 N exceeds robots.max_force 200 N" in share
    assert "robots.count=6" in share
    # the CLI says it on stderr before the run
    out = str(tmp_path / "heavy.mcap")
    assert main(["run", "cb-ants", "--out", out, "-q", "--set", "sim.duration=0.01",
                 "--set", "object.mass=200", "--set", "robots.max_force=200"]) == 0  # fmt: skip
    assert "exceeds robots.max_force" in capsys.readouterr().err


def test_the_break_away_warning_is_the_physics(tmp_path: Path) -> None:
    """The 20 kg slab on its line along x: its leader's x motor alone must break it away
    (115.8 N of static friction; the followers push nothing at rest). At the default 100 N
    the warning says so and the slab creeps millimetres in 4 s (the followers' ramp below
    speed_epsilon the only help); at the value the warning names it follows its path."""
    overrides = ["object.mass=20", "sim.duration=4", "log.foxglove=false"]
    (warning,) = bound_warnings(load_scenario("cb-ants", overrides))
    assert "mu_s*M*g = 115.8 N" in warning and "its motors give 100 N along it" in warning
    works = warning.rsplit("robots.max_force=", 1)[1].split()[0]
    assert works == "116"
    for limit, moved in (("100", (0.0, 0.01)), (works, (0.69, 0.71))):
        scenario = load_scenario("cb-ants", [*overrides, f"robots.max_force={limit}"])
        assert (bound_warnings(scenario) == []) == (limit == works)
        simulate(scenario, out=tmp_path / f"{limit}.mcap", analyse=False)
        travelled = read_log(tmp_path / f"{limit}.mcap").object["position"][-1, 0]
        assert moved[0] <= travelled <= moved[1], (limit, travelled)  # the path: 0.7 m by 4 s


def test_a_yaw_motor_below_the_spin_friction_is_said_before_the_run(tmp_path: Path) -> None:
    """With leader.yaw_mode = path the leader alone turns the object at a corner of its
    waypoints, from rest, against static friction's moment mu_s*M*g*r (r the footprint's mean
    distance from its centre: the 1 x 0.6 m rectangle's in closed form). Below it the object
    creeps round in MuJoCo's soft friction, slower the weaker the motor (measured: 29
    degrees of the 90 in the 6 s after the corner at 20 N m, 48 at the 36.2 N m the warning
    names, 76 at 60 N m); a path that holds the yaw, or that does not turn, asks nothing."""
    turn = ["object.mass=20", "robots.max_force=200", "leader.yaw_mode=path",
            "leader.trajectory=waypoints", "leader.waypoints=[[1, 0], [1, 0.001]]"]  # fmt: skip
    (warning,) = bound_warnings(load_scenario("cb-ants", turn))
    moment = 0.59 * 20 * 9.81 * shapes.rectangle_mean_distance(1.0, 0.6)
    assert f"mu_s*M*g*r = {moment:.4g} N m" in warning and "robots.max_torque 20 N m" in warning
    works = warning.rsplit("robots.max_torque=", 1)[1].split()[0]
    assert moment <= float(works) <= 1.01 * moment
    assert bound_warnings(load_scenario("cb-ants", [*turn, f"robots.max_torque={works}"])) == []
    for quiet in (["leader.yaw_mode=hold"], ["leader.waypoints=[[1, 0], [2, 0]]"]):
        assert bound_warnings(load_scenario("cb-ants", [*turn, *quiet])) == []
    turned = []
    for limit in ("20", works, "60"):
        scenario = load_scenario(
            "cb-ants",
            [*turn, f"robots.max_torque={limit}", "sim.duration=12", "log.foxglove=false"],
        )
        simulate(scenario, out=tmp_path / f"{limit}.mcap", analyse=False)
        turned.append(math.degrees(read_log(tmp_path / f"{limit}.mcap").object["yaw"][-1]))
    assert turned[0] < turned[1] < turned[2] < 90.0, turned  # slower the weaker the motor


def test_a_run_away_object_ends_the_run_as_diverged(tmp_path: Path, capsys) -> None:
    """A 20 g slab under 20 robots with 40 kN motors spun through 10^5 degrees and ended
    hundreds of metres off while the run said nothing: now, once it has turned more than
    sim.runaway_angle with its yaw held (or its centre is more than sim.runaway_distance
    from the path), the run ends as diverged with the reason, exit 3, its log kept."""
    out = tmp_path / "away.mcap"
    spin = ["object.mass=0.02", "robots.max_force=40000", "sim.duration=5"]
    argv = ["run", "paper-square", "--out", str(out), "-q"]
    assert main([*argv, *(a for kv in spin for a in ("--set", kv))]) == EXIT_DIVERGED
    err = capsys.readouterr().err
    assert "the object ran away: its centre is" in err and "sim.runaway_distance = 5 m" in err
    summary = read_log(out).metadata["summary"]
    assert summary["status"] == "diverged" and "ran away" in summary["cause"]
    # the angle: with the distance check off, its spin ends it
    far = ["sim.runaway_distance=0", *spin]
    assert main([*argv, "-f", *(a for kv in far for a in ("--set", kv))]) == EXIT_DIVERGED
    err = capsys.readouterr().err
    assert "the object ran away: it has turned" in err and "sim.runaway_angle = 180" in err
    # the distance: the default slab on its line, held to a millimetre of the path
    with pytest.raises(Diverged, match=r"from the path \(sim.runaway_distance = 0.0001 m\)"):
        simulate(load_scenario("cb-ants", ["sim.runaway_distance=0.0001", "sim.duration=2"]))
    # off (0), or generous, the same runs complete
    simulate(load_scenario("cb-ants", ["sim.runaway_distance=0", "sim.duration=0.5"]))
    off = ["sim.runaway_angle=0", "sim.runaway_distance=0", "sim.duration=2"]
    simulate(load_scenario("paper-square", [*spin[:2], *off]))
