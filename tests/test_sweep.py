"""Sweeps (coop_manip.runner.sweep, coop_manip.runner.lockstep): expansion, validation, the
local lockstep backend against `simulate`, Ray, resuming, failed runs, plots."""

from __future__ import annotations

import csv
import io
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import sessions
from sessions import same_metrics

from coop_manip.cli import sweep as sweep_cli
from coop_manip.config.scenario import load_scenario
from coop_manip.record.log import read_log
from coop_manip.runner import sweep as sw
from coop_manip.runner.lockstep import run_lockstep, run_one
from coop_manip.runner.simulation import simulate
from coop_manip.view import sweep_plots

PREFIX = "coop-manip: error:"

SMALL = """\
base = "cb-ants"
set = ["sim.duration=1.5", "log.foxglove=false"]
seeds = [0, 1]
[grid]
"robots.count" = [2, 4, 6]
"""

# A light robot pushed by a huge gain with a 20 ms step blows up (as in test_robustness);
# with the default mass and gain the same step is stable.
FAILING = """\
base = "cb-ants"
# the runaway check off: these cells blow up in MuJoCo (its own cause ends them)
set = ["sim.duration=1", "sim.timestep=0.02", "robots.max_force=1000000", "log.rate=10",
       "sim.runaway_distance=0", "sim.runaway_angle=0"]
[grid]
"robots.count" = [4, 200]
"robots.mass" = [3.0, 0.001]
"leader.gain" = [30.0, 100000.0]
"""


def write(tmp_path: Path, text: str, name: str = "spec.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def rows_of(directory: Path) -> list[dict[str, str]]:
    with open(directory / "results.csv", newline="") as f:
        return list(csv.DictReader(f))


def without(rows: list[dict[str, str]], *columns: str) -> list[dict[str, str]]:
    return [{k: v for k, v in row.items() if k not in columns} for row in rows]


def reference_metrics(scenario, tmp_path: Path) -> dict[str, float]:
    """The metrics of `simulate` run alone, from its own MCAP log."""
    out = tmp_path / f"reference-{sw.run_id(scenario)}.mcap"
    return simulate(scenario, out=out).metrics


@pytest.fixture(scope="module")
def small(tmp_path_factory) -> tuple[Path, Path]:
    """The 6-run sweep on the local backend, 2 workers: (spec, results directory)."""
    root = tmp_path_factory.mktemp("small")
    spec = write(root, SMALL)
    out = sw.run_sweep(spec, workers=2, out_dir=root / "out")
    return spec, out


# --------------------------------------------------------------------------------------------
# Expansion and validation


def test_expand_counts_grid_random_seeds_with_stable_ids(tmp_path: Path) -> None:
    spec = {
        "base": "cb-ants",
        "set": ["sim.duration=1"],
        "seeds": [0, 1],
        "grid": {"robots.count": [2, 4, 8], "object.mass": [1.0, 2.0]},
        "random": {"n": 4, "spec_seed": 7, "object.mu_k": [0.3, 0.8], "robots.mass": [1, 5]},
    }
    runs = sw.expand(spec)
    assert len(runs) == 3 * 2 * 4 * 2
    assert [r.index for r in runs] == list(range(len(runs)))
    assert len({r.run_id for r in runs}) == len(runs)
    assert [r.run_id for r in sw.expand(spec)] == [r.run_id for r in runs]  # stable
    first = runs[0]
    assert list(first.overrides) == ["robots.count", "object.mass", "object.mu_k", "robots.mass"]
    assert first.seed == 0 and runs[1].seed == 1 and first.scenario.seed == 0
    assert first.scenario.sim.duration == 1.0
    draws = {(r.overrides["object.mu_k"], r.overrides["robots.mass"]) for r in runs}
    assert len(draws) == 4
    assert all(0.3 <= mu <= 0.8 and 1.0 <= m <= 5.0 for mu, m in draws)
    other = sw.expand({**spec, "random": {**spec["random"], "spec_seed": 8}})
    assert {r.run_id for r in other} != {r.run_id for r in runs}
    # the id is the resolved scenario's: the same run spelled differently has the same id
    spelled = sw.expand({"base": "cb-ants", "set": ["sim.duration=1.0", "robots.count=2"]})
    plain = sw.expand({"base": "cb-ants", "grid": {"sim.duration": [1.0], "robots.count": [2]}})
    assert spelled[0].run_id == plain[0].run_id
    # repeats = 3 means seeds 0, 1, 2; a base file is found next to the spec
    write(tmp_path, 'base = "p-ants"\n[sim]\nduration = 2.0\n', "mine.toml")
    path = write(tmp_path, 'base = "mine.toml"\nrepeats = 3\n')
    assert [(r.seed, r.scenario.sim.duration) for r in sw.expand(path)] == [
        (0, 2.0),
        (1, 2.0),
        (2, 2.0),
    ]


BAD_SPECS = [
    ('base = "cb-ants"\ngrids = {}\n', "unknown spec key 'grids' (did you mean 'grid'?)"),
    ('[grid]\n"robots.cout" = [2, 4]\n', "unknown scenario key 'robots.cout'"),
    ('[grid]\n"robots.count" = [2, 1]\n', "grid.robots.count[1]: robots.count: must be >= 2"),
    ('[grid]\n"robots.count" = []\n', "grid.robots.count: expected a non-empty list"),
    ('base = "nope"\n', "base/set: no scenario 'nope'"),
    ('set = ["object.mas=2"]\n', "unknown key 'object.mas'"),
    ("seeds = [0]\nrepeats = 2\n", "either seeds or repeats"),
    ("seeds = [0, 0]\n", "repeated seed"),
    ('[random]\nn = 2\n"object.mu_k" = [0.8, 0.3]\n', "lo must be <= hi"),
    ('[random]\n"object.mu_k" = [0.3, 0.8]\n', "n (the number of samples) is missing"),
    ('[random]\nn = 2\n"object.shape" = [0, 1]\n', "only int and float keys"),
    ('[random]\nn = 2\n"object.mu_k" = [0.3, 9.0]\n', "object.mu_k: must be <= 5"),
    ("[output]\nmcapp = true\n", "unknown output key 'mcapp'"),
    ('[grid]\n"seed" = [1, 2]\n', "sweep seeds with `seeds`"),
    ('set = ["robots.count=4"]\n[grid]\n"robots.count" = [2]\n', "also fixed in set"),
    ('[grid]\n"sim.duration" = [1.0]\n"log.rate" = [1000.0]\n', "log.rate: must be <="),
    ("base = \n", "invalid TOML"),
]


@pytest.mark.parametrize(("text", "message"), BAD_SPECS)
def test_bad_spec_is_one_line_error(tmp_path: Path, text: str, message: str) -> None:
    path = write(tmp_path, text)
    with pytest.raises(sw.SweepError) as caught:
        sw.expand(path)
    text_of = str(caught.value)
    assert "\n" not in text_of and message in text_of and text_of.startswith(str(path))


def test_bad_spec_exits_2_before_running(tmp_path: Path, capsys) -> None:
    path = write(tmp_path, SMALL + '"object.mas" = [1.0]\n')
    out = tmp_path / "out"
    assert sweep_cli.main(["sweep", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith(PREFIX) and "object.mas" in err[0]
    assert not out.exists()  # nothing ran, nothing written


# --------------------------------------------------------------------------------------------
# The local backend: lockstep, identical to simulate


def test_local_sweep_table_matches_simulate_alone(small, tmp_path: Path) -> None:
    spec, out = small
    rows = rows_of(out)
    runs = sw.expand(spec)
    assert [r["run_id"] for r in rows] == [r.run_id for r in runs]  # in expansion order
    assert list(rows[0])[:5] == ["run_id", "robots.count", "seed", "status", "wall_time"]
    assert [(r["robots.count"], r["seed"]) for r in rows] == [
        (n, s) for n in ("2", "4", "6") for s in ("0", "1")
    ]
    assert all(r["status"] == "ok" for r in rows)
    modes = {json.loads((out / "runs" / f"{r.run_id}.json").read_text())["mode"] for r in runs}
    assert all(mode.startswith("lockstep:") for mode in modes)
    for row, run in zip(rows, runs, strict=True):
        expected = reference_metrics(run.scenario, tmp_path)
        assert expected, "simulate gave no metrics"
        for name, value in expected.items():
            assert row[name] == repr(value), (run.overrides, name)  # to the last digit


def test_lockstep_with_per_simulation_models_equals_simulate(tmp_path: Path) -> None:
    """Parameters that live in the model (mass, friction, damping) differ within one batch
    (Batch.set_models); mixed laws, durations, control and log rates, a structure of its own,
    the oracle."""
    cb = load_scenario("cb-ants", ["sim.duration=1", "log.foxglove=false"])
    pa = load_scenario("p-ants", ["sim.duration=1", "log.foxglove=false"])
    scenarios = [
        cb,
        cb.with_overrides({"object.mass": 3.5, "object.mu_k": 0.3, "robots.mass": 2.0}),
        cb.with_overrides({"sim.duration": 0.7, "leader.law": "paper"}),
        cb.with_overrides({"followers.law": "cb-ants-com", "object.com_offset": [0.1, 0.05]}),
        cb.with_overrides({"robots.count": 6}),
        cb.with_overrides({"control.rate": 100.0, "log.rate": 30.0}),
        pa,
        pa.with_overrides({"object.mu_v": 35.0, "followers.gain": 2.0}),
    ]
    outcomes = run_lockstep(scenarios)
    modes = [o.mode for o in outcomes]
    assert all(mode.startswith("lockstep:") for mode in modes), modes
    assert modes[0] == modes[1] == modes[2] == modes[5] and int(modes[0].split(":")[1]) >= 4
    assert modes[4] == "lockstep:1" and modes[6] == modes[7] == "lockstep:2"
    for scenario, outcome in zip(scenarios, outcomes, strict=True):
        assert outcome.status == "ok"
        reference = simulate(scenario, out=tmp_path / "ref.mcap")
        assert same_metrics(outcome.metrics, reference.metrics), scenario.flat()
        assert (outcome.steps, outcome.sim_time) == (reference.steps, reference.sim_time)


def test_lockstep_mcap_reads_back_the_same(tmp_path: Path) -> None:
    scenarios = [
        load_scenario("cb-ants", ["sim.duration=0.6", f"object.mass={m}"]) for m in (1.0, 2.0)
    ]
    paths = [tmp_path / "a.mcap", tmp_path / "b.mcap"]
    outcomes = run_lockstep(scenarios, mcap_paths=paths)
    for path, outcome, scenario in zip(paths, outcomes, scenarios, strict=True):
        log = read_log(path)
        assert log.complete and log.metadata["summary"]["status"] == "completed"
        from coop_manip.evaluation import analysis

        assert same_metrics(analysis.metrics(log), outcome.metrics)
        assert same_metrics(run_one(scenario).metrics, outcome.metrics)


def test_what_a_batch_cannot_hold_runs_alone_with_simulate() -> None:
    """Static friction (it switches the model's joint damping) and obstacles (counted from
    MjData.contact) run alone; noise, a human leader and the rest run in lockstep."""
    plain = load_scenario("cb-ants", ["sim.duration=0.5"])
    sticking = plain.with_overrides({"object.mu_s": 0.8})
    corridor = load_scenario("corridor", ["sim.duration=0.5"])
    noisy = plain.with_overrides({"sensing.velocity_noise": 0.01, "seed": 3})
    outcomes = run_lockstep([sticking, plain, corridor, noisy])
    assert [o.mode for o in outcomes] == [
        "single: static friction (object.mu_s > mu_k) switches the model's joint damping",
        "lockstep:2",
        "single: obstacle contacts are counted from MjData.contact",
        "lockstep:2",
    ]
    for scenario, outcome in zip([sticking, plain, corridor, noisy], outcomes, strict=True):
        assert outcome.status == "ok"
        assert same_metrics(outcome.metrics, run_one(scenario).metrics)


# --------------------------------------------------------------------------------------------
# Ray


def test_ray_backend_gives_the_same_table(small, tmp_path: Path) -> None:
    pytest.importorskip("ray", reason="ray is not installed (pip install 'coop-manip[ray]')")
    spec, out = small
    ray_out = sw.run_sweep(spec, workers=2, backend="ray", out_dir=tmp_path / "ray")
    same = ("wall_time", "mode")
    assert without(rows_of(ray_out), *same) == without(rows_of(out), *same)
    modes = {row["mode"] for row in rows_of(ray_out)}
    assert modes == {"ray: one task per run"}  # each run a Ray task through simulate


def test_parquet_table_when_pyarrow_is_installed(small) -> None:
    pq = pytest.importorskip("pyarrow.parquet", reason="pyarrow is not installed (optional)")
    _, out = small
    table = pq.read_table(out / "results.parquet").to_pylist()
    rows = rows_of(out)
    assert [r["run_id"] for r in table] == [r["run_id"] for r in rows]
    assert [r["robots.count"] for r in table] == [2, 2, 4, 4, 6, 6]
    assert all(repr(t["speed"]) == r["speed"] for t, r in zip(table, rows, strict=True))


def test_ray_missing_is_one_line_error(small, monkeypatch, capsys) -> None:
    import builtins

    real_import = builtins.__import__

    def no_ray(name, *args, **kwargs):
        if name == "ray" or name.startswith("ray."):
            raise ImportError("No module named 'ray'")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_ray)
    spec, _ = small
    assert sweep_cli.main(["sweep", str(spec), "--backend", "ray"]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith(PREFIX) and "pip install" in err[0]


# --------------------------------------------------------------------------------------------
# Resuming, failures, progress


def test_resume_runs_only_what_is_missing(small, tmp_path: Path, capsys) -> None:
    spec, finished = small
    out = tmp_path / "resumed"
    shutil.copytree(finished, out)
    jsons = sorted((out / "runs").glob("*.json"))
    assert len(jsons) == 6
    removed = jsons[3]
    removed.unlink()
    kept = {p.name: p.stat().st_mtime_ns for p in jsons if p != removed}
    (out / "results.csv").unlink()
    summary = sw.sweep(spec, workers=2, out_dir=out)
    assert (summary.ran, summary.skipped, summary.failed) == (1, 5, 0)
    assert removed.exists()
    assert {p.name: p.stat().st_mtime_ns for p in jsons if p != removed} == kept
    assert without(rows_of(out), "wall_time", "mode") == without(
        rows_of(finished), "wall_time", "mode"
    )
    # all done: the command runs nothing and rebuilds the same table
    assert sweep_cli.main(["sweep", str(spec), "--out", str(out)]) == 0
    assert "6 runs: 6 ok, 0 failed, 6 already done (0 run" in capsys.readouterr().out
    assert without(rows_of(out), "wall_time", "mode") == without(
        rows_of(finished), "wall_time", "mode"
    )


def test_failed_runs_are_rows_and_the_others_complete(tmp_path: Path, capsys) -> None:
    spec = write(tmp_path, FAILING)
    out = tmp_path / "out"
    assert sweep_cli.main(["sweep", str(spec), "--workers", "2", "--out", str(out)]) == 0
    captured = capsys.readouterr()
    assert "8 runs: 2 ok, 6 failed" in captured.out
    assert "6 of 8 runs failed" in captured.err
    rows = {(r["robots.count"], r["robots.mass"], r["leader.gain"]): r for r in rows_of(out)}
    assert len(rows) == 8
    for (count, _, _), row in rows.items():
        if count == "200":  # 200 robots of 0.1 m do not fit around the 1 x 0.6 m slab
            assert row["status"].startswith("error: scenario cannot be built: robots 1 and 2")
            assert row["speed"] == ""  # no metrics: empty cells
    stable = rows[("4", "3.0", "30.0")]
    assert stable["status"] == "ok"
    # 1 g robots no longer blow up at the 20 ms step: their servos take the leader's K_p
    assert rows[("4", "0.001", "30.0")]["status"] == "ok"
    for key in [("4", "3.0", "100000.0"), ("4", "0.001", "100000.0")]:
        assert rows[key]["status"].startswith("diverged: simulation diverged at t=")
        # the likely cause: MuJoCo's own warning (its state reset) or the wrist forces
        assert "QACC" in rows[key]["status"] or "exploding wrist forces" in rows[key]["status"]
        assert rows[key]["mode"] == "single: failed in a batch, rerun alone for its own message"
    assert stable["mode"].startswith("lockstep:")
    # the stable run shared its batch with runs that blew up: still exactly simulate's figures
    run = next(r for r in sw.expand(spec) if r.run_id == stable["run_id"])
    for name, value in reference_metrics(run.scenario, tmp_path).items():
        assert stable[name] == repr(value)
    # and a diverged run's message is exactly simulate's own
    diverged = next(
        r
        for r in sw.expand(spec)
        if r.overrides["robots.mass"] == 0.001 and r.overrides["leader.gain"] == 100000.0
        and r.overrides["robots.count"] == 4
    )  # fmt: skip
    assert rows[("4", "0.001", "100000.0")]["status"] == run_one(diverged.scenario).status


def test_progress_line_on_a_terminal() -> None:
    class Terminal(io.StringIO):
        def isatty(self) -> bool:
            return True

    stream = Terminal()
    meter = sw.Progress(stream, total=3, done=1)
    meter({"status": "ok"})
    meter({"status": "error: x"})
    meter.clear()
    text = stream.getvalue()
    assert "\r" in text and "2/3 runs" in text and "3/3 runs, 1 failed" in text
    assert "ETA" in text
    quiet = io.StringIO()
    sw.Progress(quiet, total=2, done=0)({"status": "ok"})
    assert quiet.getvalue() == ""


def test_mcap_output_keeps_one_log_per_run(tmp_path: Path) -> None:
    spec = write(
        tmp_path,
        'set = ["sim.duration=0.5"]\n[grid]\n"object.mass" = [1.0, 2.0]\n[output]\nmcap = true\n',
    )
    out = sw.run_sweep(spec, out_dir=tmp_path / "out")
    for row in rows_of(out):
        log = read_log(out / "mcap" / f"{row['run_id']}.mcap")
        from coop_manip.evaluation import analysis

        assert {k: repr(v) for k, v in analysis.metrics(log).items()}.items() <= row.items()


# --------------------------------------------------------------------------------------------
# Plots


def test_sweep_plot_writes_pngs(small, capsys) -> None:
    _, out = small
    assert sweep_cli.main(["sweep-plot", str(out), "--metric", "follower_force_error"]) == 0
    printed = capsys.readouterr().out.split()
    assert printed == [str(out / "plots" / "follower_force_error-vs-robots.count.png")]
    written = sweep_plots.plot_sweep(out)
    assert written and all(p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for p in written)
    assert sweep_cli.main(["sweep-plot", str(out), "--x", "robots.cont"]) == 2
    assert "did you mean 'robots.count'" in capsys.readouterr().err


def test_an_unreachable_ray_address_is_one_line_exit_2_and_writes_nothing(
    tmp_path: Path, capsys
) -> None:
    # Ray retries an address where nothing listens forever; the sweep gives up within
    # RAY_CONNECT_TIMEOUT (here at once: the port refuses) and writes nothing.
    pytest.importorskip("ray")
    spec = write(tmp_path, FAILING)
    out = tmp_path / "out"
    args = ["sweep", str(spec), "--backend", "ray", "--address", "127.0.0.1:1", "--out", str(out)]
    assert sweep_cli.main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "cannot reach Ray at 127.0.0.1:1 within 10 s" in err[0], err
    assert not out.exists()


LONG = """\
base = "cb-ants"
set = ["sim.duration=30", "log.foxglove=false"]
[grid]
"robots.count" = [4, 6, 8, 10]
"object.mass" = [2.0, 3.0]
"""


@pytest.mark.parametrize(
    ("how", "status", "what"),
    [("SIGTERM", 143, "terminated"), ("Ctrl-C twice", 130, "interrupted"),
     ("Ctrl-C twice, 0.1 s apart", 130, "interrupted")],
)  # fmt: skip
def test_a_signalled_sweep_ends_with_its_workers_and_keeps_the_finished_rows(
    tmp_path: Path, how: str, status: int, what: str
) -> None:
    # During a 2-worker sweep: SIGTERM (what a scheduler or `kill` sends), or Ctrl-C twice
    # in quick succession (a terminal signals the sweep and its workers together): exit 143
    # or 130 with one line, no worker left in the sweep's session, and the runs finished so
    # far in results.csv (a resume then redoes none of them). (SIGTERM used to leave both
    # workers running and no table; Ctrl-C twice to block for ever on the workers.)
    spec = write(tmp_path, LONG)
    out = tmp_path / "out"
    command = [sys.executable, "-m", "coop_manip", "sweep", str(spec), "--workers", "2"]
    process = sessions.start([*command, "--out", str(out)])
    deadline = time.monotonic() + 120
    while not list((out / "runs").glob("*.json")) and time.monotonic() < deadline:
        time.sleep(0.05)
    if how == "SIGTERM":
        os.kill(process.pid, signal.SIGTERM)
    else:
        os.killpg(process.pid, signal.SIGINT)
        time.sleep(0.1 if how.endswith("apart") else 0.0)
        os.killpg(process.pid, signal.SIGINT)
    err, left = sessions.finish(process)
    assert process.returncode == status, err
    assert err.strip().splitlines() == [
        f"coop-manip: {what} (finished runs are kept; run again to resume)"
    ], err
    assert left == []
    finished = {p.stem for p in (out / "runs").glob("*.json")}
    assert finished and {row["run_id"] for row in rows_of(out)} >= finished


# Long enough runs that the sweep (about 4.7 s on this project's machine, most of it the
# simulation) outlasts the latest signal (2.5 s), so that most rounds are interrupted: at
# 6 s a run, once the team's commands got cheaper, the sweep took 2.4 s and half the rounds
# finished first.
SOAK = """\
base = "cb-ants"
set = ["sim.duration=20", "log.foxglove=false"]
[grid]
"robots.count" = [4, 6]
"object.mass" = [2.0, 2.5, 3.0, 3.5, 4.0, 4.5, 5.0, 5.5]
"""
SOAK_ROUNDS = 20
SOAK_SIGNALS = ("SIGINT", "SIGINT twice", "SIGTERM", "SIGKILL")


def test_soak_a_sweep_interrupted_every_way_and_resumed(tmp_path: Path) -> None:
    # 20 rounds: the sweep is (re)started on its directory and, at a moment drawn from a
    # fixed seed, stopped by Ctrl-C (to its process group, as a terminal sends it), Ctrl-C
    # twice, SIGTERM or kill -9. After every round no process of its session runs on. Once
    # a resume completes it, and at the end, results.csv holds every run once, equal to an
    # uninterrupted sweep's but for the wall times and modes (the batches a resume makes)
    # (and a new sweep starts afresh).
    rng = random.Random(2026)
    spec = write(tmp_path, SOAK)
    reference, out = tmp_path / "reference", tmp_path / "out"
    command = [sys.executable, "-m", "coop_manip", "sweep", str(spec), "--workers", "2"]
    done = subprocess.run([*command, "--out", str(reference)], capture_output=True, timeout=120)
    assert done.returncode == 0, done.stderr
    key = lambda row: row["run_id"]  # noqa: E731
    expected = sorted(without(rows_of(reference), "wall_time", "mode"), key=key)

    def check_complete() -> None:
        rows = rows_of(out)
        assert len({row["run_id"] for row in rows}) == len(rows) == len(expected)
        assert sorted(without(rows, "wall_time", "mode"), key=key) == expected

    started, interrupted, completed = time.monotonic(), 0, 0
    for round_ in range(SOAK_ROUNDS):
        how = SOAK_SIGNALS[round_ % len(SOAK_SIGNALS)]
        process = sessions.start([*command, "--out", str(out)], stdout=subprocess.DEVNULL)
        time.sleep(rng.uniform(0.3, 2.5))
        try:
            if how.startswith("SIGINT"):
                os.killpg(process.pid, signal.SIGINT)
                if how.endswith("twice"):
                    time.sleep(0.01)
                    os.killpg(process.pid, signal.SIGINT)
            else:
                os.kill(process.pid, getattr(signal, how))
        except ProcessLookupError:
            pass  # it had finished
        err, left = sessions.finish(process)
        assert left == [], (round_, how, err)
        assert "Traceback" not in err, (round_, how, err)
        assert process.returncode in (0, 130, 143, -9), (round_, how, process.returncode, err)
        interrupted += process.returncode != 0
        if process.returncode == 0:  # it completed before the signal: check it, start afresh
            check_complete()
            completed += 1
            shutil.rmtree(out)
    done = subprocess.run([*command, "--out", str(out)], capture_output=True, timeout=120)
    assert done.returncode == 0, done.stderr
    check_complete()
    assert interrupted >= SOAK_ROUNDS // 2, (interrupted, completed)
    assert time.monotonic() - started < 240  # the rounds' bound
