"""Parameter sweeps: many runs of one base scenario, one results table.

    coop-manip sweep examples/sweep-small.toml [--workers 2] [--backend local|ray] [--out DIR]
    coop-manip sweep-plot DIR [--x robots.count] [--metric follower_force_error]...

In Python::

    from coop_manip.runner.sweep import expand, load_spec, run_sweep

    runs = expand("examples/sweep-small.toml")    # list[RunSpec]: run_id, overrides, seed
    results = run_sweep("examples/sweep-small.toml", workers=2, out_dir="runs/sweeps/small")
    # results / "results.csv": one row per run, in the order of expansion

A spec (TOML) names a base scenario, fixed overrides, a grid and/or seeded random samples over
dotted scenario keys, and the seeds each point is repeated with (see docs/sweeps.md)::

    base = "cb-ants"                 # built-in name or a scenario .toml (relative to the spec)
    set = ["sim.duration=10"]        # fixed overrides, as `coop-manip run --set`
    seeds = [0, 1, 2]                # or: repeats = 3 (seeds 0, 1, 2)
    [grid]
    "robots.count" = [2, 4, 8]
    [random]                         # n samples, uniform in [lo, hi], drawn from spec_seed
    n = 4
    spec_seed = 0
    "object.mu_k" = [0.3, 0.8]
    [output]
    mcap = false                     # also keep one MCAP log per run (DIR/mcap/<run_id>.mcap)

The whole spec is checked before anything runs: unknown spec keys, unknown scenario keys, bad
values and every run's resolved scenario (`load_scenario` rules); a problem is one line
(`SweepError`, exit status 2). Runs are the grid's product x the random samples x the seeds;
each has an id, a hash of its fully resolved scenario, so the same spec always gives the same
ids. A finished run is written to DIR/runs/<run_id>.json at once (atomically); running the same
command again skips the runs that have one, so an interrupted sweep resumes. DIR/results.csv
(and results.parquet when pyarrow is installed) is rebuilt from those files at the end.

Backends: `local` runs the sweep on this machine in `--workers` processes; inside a process,
runs whose models share a structure are stepped together in lockstep (`coop_manip.runner.lockstep`,
one `mujoco.batch.Batch`), with results identical to `simulate` run alone. `ray` sends each run
to a Ray cluster as a task (`--address`, else a local cluster of `--workers` CPUs).
"""

from __future__ import annotations

import contextlib
import csv
import io
import itertools
import json
import math
import os
import socket
import sys
import time
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from coop_manip.common import (
    ProgressLine,
    clock,
    describe,
)
from coop_manip.config.scenario import (
    DEFAULT_SCENARIO,
    SCHEMA,
    Scenario,
    ScenarioError,
    load_scenario,
    parse_toml,
)

__all__ = [
    "BACKENDS",
    "RunSpec",
    "SweepError",
    "SweepSpec",
    "SweepSummary",
    "expand",
    "load_spec",
    "read_results",
    "run_id",
    "run_sweep",
    "sweep",
]

BACKENDS = ("local", "ray")
MAX_WORKERS = 256  # --workers: processes (local) or CPUs of a local Ray cluster
DEFAULT_OUT = Path("runs") / "sweeps"
RUNS = "runs"  # DIR/runs/<run_id>.json
RESULTS_CSV = "results.csv"
RESULTS_PARQUET = "results.parquet"
MANIFEST = "sweep.json"
PLOTS = "plots"
MCAP_DIR = "mcap"
# At most this many runs share one lockstep batch: results are saved per chunk, and chunks
# spread the work over the workers.
CHUNK = 32
# A lockstep batch keeps its runs' log samples in memory: at most about this much per task.
TASK_MEMORY = 1e9  # bytes
# Keys that change a model's structure (the sizes of MjData): runs are sent to a worker in
# chunks that agree on these, so that the worker can step them in one batch. The worker
# checks the compiled models themselves (`lockstep.structure_key`).
STRUCTURE_KEYS = tuple(
    key
    for key in (
        "robots.count",
        "robots.placement",
        "object.shape",
        "object.size",
        "object.sides",
        "object.vertices",
        "object.support",
        "scene.obstacles",
        "sim.timestep",
    )
    if key in SCHEMA
)
_SPEC_KEYS = ("base", "description", "set", "seeds", "repeats", "grid", "random", "output")
_OUTPUT_KEYS = ("mcap",)
_ID_LENGTH = 12
_FIXED_COLUMNS = ("run_id", "seed", "status", "wall_time", "mode", "criterion")


class SweepError(ValueError):
    """A problem with a sweep spec, its scenarios or its output; the message is one line."""

    def __init__(self, message: object) -> None:
        super().__init__(" ".join(str(message).split()))


# --------------------------------------------------------------------------------------------
# Spec


@dataclass(frozen=True)
class RunSpec:
    """One run of a sweep: its id, the swept keys' values, the seed, the resolved scenario."""

    run_id: str
    index: int  # position in the expansion
    overrides: dict[str, Any]  # swept key -> value (grid, then random keys)
    seed: int
    scenario: Scenario = field(repr=False, compare=False)


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep spec (`load_spec`); `runs` is its expansion."""

    path: Path | None
    base: str  # built-in name or absolute path of the base scenario
    fixed: tuple[str, ...]  # the `set` overrides
    seeds: tuple[int, ...]
    grid: dict[str, list[Any]]
    random: dict[str, tuple[float, float]]
    samples: int  # random.n
    spec_seed: int
    mcap: bool
    description: str
    runs: tuple[RunSpec, ...] = field(repr=False)

    @property
    def swept(self) -> list[str]:
        """The swept keys, as the table's columns: grid keys, then random keys."""
        return [*self.grid, *self.random]


def _suggest(name: str, known: Iterable[str]) -> str:
    import difflib

    close = difflib.get_close_matches(name, list(known), n=1, cutoff=0.6)
    return f" (did you mean '{close[0]}'?)" if close else ""


def _show(value: Any) -> str:
    try:
        text = json.dumps(value) if not isinstance(value, str) else repr(value)
    except (TypeError, ValueError):
        text = str(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _flat_table(label: str, table: Any) -> dict[str, Any]:
    """A TOML table of dotted keys; `robots.count = [...]` unquoted nests, so flatten it."""
    if not isinstance(table, Mapping):
        raise SweepError(f"{label}: expected a table, got {_show(table)}")
    out: dict[str, Any] = {}
    for name, value in table.items():
        if isinstance(value, Mapping) and f"{name}" not in SCHEMA:
            for key, inner in _flat_table(f"{label}.{name}", value).items():
                out[f"{name}.{key}"] = inner
        else:
            out[str(name)] = value
    return out


def _scenario_key(label: str, key: str) -> None:
    if key == "seed":
        raise SweepError(f"{label}: sweep seeds with `seeds` or `repeats`, not as a key")
    if key not in SCHEMA:
        raise SweepError(f"{label}: unknown scenario key '{key}'{_suggest(key, SCHEMA)}")


def _integer(label: str, value: Any, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise SweepError(f"{label}: expected an integer, got {_show(value)}")
    if value < minimum:
        raise SweepError(f"{label}: must be >= {minimum}, got {value}")
    return value


def _number(label: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise SweepError(f"{label}: expected a finite number, got {_show(value)}")
    return float(value)


def _refuse_irregular(path: Path, what: str) -> None:
    """A SweepError for a file to read that is there but not a regular file (a FIFO would
    block the read for ever)."""
    from coop_manip.record.log import not_regular

    kind = not_regular(path)
    if kind is not None:
        raise SweepError(
            f"cannot read {what}{' ' if what else ''}{path}: {kind}, not a regular file"
        )


def _read_spec(path: Path) -> dict[str, Any]:
    _refuse_irregular(path, "spec")
    try:
        raw = path.read_bytes()
    except OSError as error:
        raise SweepError(f"cannot read spec {path}: {error.strerror or error}") from None
    try:
        return parse_toml(str(path), raw)
    except ScenarioError as error:
        raise SweepError(str(error)) from None


def _base_source(base: Any, root: Path) -> str:
    if not isinstance(base, str) or not base:
        raise SweepError(f"base: expected a built-in scenario name or a .toml path, got {base!r}")
    candidate = root / base
    if base.lower().endswith(".toml") or candidate.is_file():
        _refuse_irregular(candidate, "base scenario")
        return str(candidate.resolve())
    return base


def load_spec(source: str | os.PathLike[str] | Mapping[str, Any], *, root=None) -> SweepSpec:
    """Read and validate a spec (a TOML path, or its parsed mapping with paths relative to
    `root`, default the current directory) and expand it; raises SweepError."""
    if isinstance(source, Mapping):
        path, data = None, dict(source)
        root = Path(root) if root is not None else Path.cwd()
        label = "spec"
    else:
        path = Path(source)
        data = _read_spec(path)
        root = path.resolve().parent
        label = str(path)
    try:
        return _validate(path, data, root)
    except SweepError as error:
        raise SweepError(f"{label}: {error}") from None


def _validate(path: Path | None, data: dict[str, Any], root: Path) -> SweepSpec:
    for key in data:
        if key not in _SPEC_KEYS:
            raise SweepError(f"unknown spec key '{key}'{_suggest(key, _SPEC_KEYS)}")
    base = _base_source(data.get("base", DEFAULT_SCENARIO), root)
    description = data.get("description", "")
    if not isinstance(description, str):
        raise SweepError(f"description: expected a string, got {_show(description)}")
    fixed = data.get("set", [])
    if isinstance(fixed, str):
        fixed = [fixed]
    if not isinstance(fixed, list) or not all(isinstance(s, str) for s in fixed):
        raise SweepError(f"set: expected a list of 'key=value' strings, got {_show(fixed)}")
    try:
        scenario = load_scenario(base, fixed)
    except ScenarioError as error:
        raise SweepError(f"base/set: {error}") from None
    fixed_keys = {text.partition("=")[0].strip() for text in fixed}
    if "seed" in fixed_keys:
        raise SweepError("set: sweep seeds with `seeds` or `repeats`, not with set")

    if "seeds" in data and "repeats" in data:
        raise SweepError("give either seeds or repeats, not both")
    if "seeds" in data:
        seeds = data["seeds"]
        if not isinstance(seeds, list) or not seeds:
            raise SweepError(f"seeds: expected a non-empty list of integers, got {_show(seeds)}")
        seeds = [_integer(f"seeds[{i}]", s, 0) for i, s in enumerate(seeds)]
        if len(set(seeds)) != len(seeds):
            raise SweepError(f"seeds: repeated seed in {_show(seeds)}")
    elif "repeats" in data:
        seeds = list(range(_integer("repeats", data["repeats"], 1)))
    else:
        seeds = [scenario.seed]

    grid = _flat_table("grid", data.get("grid", {}))
    for key, values in grid.items():
        _scenario_key(f"grid.{key}", key)
        if key in fixed_keys:
            raise SweepError(f"grid.{key}: the key is also fixed in set")
        if not isinstance(values, list) or not values:
            raise SweepError(
                f"grid.{key}: expected a non-empty list of values, got {_show(values)}"
            )
        for i, value in enumerate(values):
            try:
                scenario.with_overrides({key: value})
            except ScenarioError as error:
                raise SweepError(f"grid.{key}[{i}]: {error}") from None
        if len({json.dumps(v, sort_keys=True) for v in values}) != len(values):
            raise SweepError(f"grid.{key}: repeated value in {_show(values)}")

    if not isinstance(data.get("random", {}), Mapping):
        raise SweepError(f"random: expected a table, got {_show(data['random'])}")
    table = dict(data.get("random", {}))
    samples = table.pop("n", None)
    spec_seed = table.pop("spec_seed", 0)
    ranges: dict[str, tuple[float, float]] = {}
    for key, bounds in _flat_table("random", table).items():
        _scenario_key(f"random.{key}", key)
        if key in fixed_keys or key in grid:
            where = "set" if key in fixed_keys else "grid"
            raise SweepError(f"random.{key}: the key is also in {where}")
        if SCHEMA[key].type not in ("int", "float", "float or auto"):
            raise SweepError(f"random.{key}: only int and float keys can be drawn at random")
        if not isinstance(bounds, list) or len(bounds) != 2:
            raise SweepError(f"random.{key}: expected [lo, hi], got {_show(bounds)}")
        lo, hi = (_number(f"random.{key}", b) for b in bounds)
        if lo > hi:
            raise SweepError(f"random.{key}: lo must be <= hi, got [{lo!r}, {hi!r}]")
        if SCHEMA[key].type == "int" and not (lo.is_integer() and hi.is_integer()):
            raise SweepError(f"random.{key}: an int key takes integer bounds, got {_show(bounds)}")
        for bound in (lo, hi):  # the bounds themselves must be valid values of the key
            try:
                scenario.with_overrides({key: int(bound) if SCHEMA[key].type == "int" else bound})
            except ScenarioError as error:
                raise SweepError(f"random.{key}: {error}") from None
        ranges[key] = (lo, hi)
    if ranges and samples is None:
        raise SweepError("random: n (the number of samples) is missing")
    if samples is not None and not ranges:
        raise SweepError("random: n is given but no key to draw")
    samples = _integer("random.n", samples, 1) if samples is not None else 0
    spec_seed = _integer("random.spec_seed", spec_seed, 0)

    output = data.get("output", {})
    if not isinstance(output, Mapping):
        raise SweepError(f"output: expected a table, got {_show(output)}")
    for key in output:
        if key not in _OUTPUT_KEYS:
            raise SweepError(f"unknown output key '{key}'{_suggest(key, _OUTPUT_KEYS)}")
    mcap = output.get("mcap", False)
    if not isinstance(mcap, bool):
        raise SweepError(f"output.mcap: expected true or false, got {_show(mcap)}")

    runs = _expand(scenario, grid, ranges, samples, spec_seed, seeds)
    return SweepSpec(
        path=path,
        base=base,
        fixed=tuple(fixed),
        seeds=tuple(seeds),
        grid=grid,
        random=ranges,
        samples=samples,
        spec_seed=spec_seed,
        mcap=mcap,
        description=description,
        runs=tuple(runs),
    )


def _draws(ranges: dict[str, tuple[float, float]], samples: int, spec_seed: int):
    """The random samples: a dict per sample, each key drawn uniformly in [lo, hi] (ints
    inclusive), key by key in the spec's order, from numpy's default_rng(spec_seed)."""
    if not ranges:
        return [{}]
    import numpy as np

    rng = np.random.default_rng(spec_seed)
    columns = {}
    for key, (lo, hi) in ranges.items():
        if SCHEMA[key].type == "int":
            columns[key] = [
                int(v) for v in rng.integers(int(lo), int(hi), size=samples, endpoint=True)
            ]
        else:
            columns[key] = [float(v) for v in rng.uniform(lo, hi, size=samples)]
    return [{key: columns[key][i] for key in ranges} for i in range(samples)]


def run_id(scenario: Scenario) -> str:
    """A run's id: the digest of its fully resolved scenario (every key, the seed included)."""
    return scenario.digest()[:_ID_LENGTH]


def _expand(base: Scenario, grid, ranges, samples, spec_seed, seeds) -> list[RunSpec]:
    runs: list[RunSpec] = []
    seen: dict[str, int] = {}
    points = list(itertools.product(*grid.values())) if grid else [()]
    for point in points:
        chosen = dict(zip(grid, point, strict=True))
        for draw in _draws(ranges, samples, spec_seed):
            overrides = {**chosen, **draw}
            for seed in seeds:
                label = ", ".join(f"{k}={_show(v)}" for k, v in overrides.items())
                try:
                    scenario = base.with_overrides({**overrides, "seed": seed})
                except ScenarioError as error:
                    where = f"run {len(runs)} ({label}, seed={seed})" if label else f"seed {seed}"
                    raise SweepError(f"{where}: {error}") from None
                rid = run_id(scenario)
                if rid in seen:
                    raise SweepError(
                        f"runs {seen[rid]} and {len(runs)} resolve to the same scenario "
                        f"({label or 'no swept key'}, seed={seed})"
                    )
                seen[rid] = len(runs)
                runs.append(RunSpec(rid, len(runs), overrides, seed, scenario))
    return runs


def expand(spec: SweepSpec | str | os.PathLike[str] | Mapping[str, Any]) -> list[RunSpec]:
    """The runs of a spec (a SweepSpec, a TOML path or a parsed mapping), in table order."""
    if not isinstance(spec, SweepSpec):
        spec = load_spec(spec)
    return list(spec.runs)


# --------------------------------------------------------------------------------------------
# Rows: one JSON file per finished run, the table rebuilt from them


def _row(run: RunSpec, outcome: Any) -> dict[str, Any]:
    flat = run.scenario.flat()
    return {
        "run_id": run.run_id,
        "index": run.index,
        "overrides": {key: flat[key] for key in run.overrides},
        "seed": run.seed,
        "status": outcome.status,
        "wall_time": outcome.wall_time,
        "steps": outcome.steps,
        "sim_time": outcome.sim_time,
        "mode": outcome.mode,
        "metrics": dict(outcome.metrics),
        # the run's own criterion (`analysis.criterion`): {"text", "passed"}, or None
        "criterion": None
        if getattr(outcome, "verdict", None) is None
        else {"text": outcome.verdict[0], "passed": outcome.verdict[1]},
    }


def judged(row: dict[str, Any]) -> str:
    """A row's criterion column: "passed", "FAILED", "not judged" (too short, or a run
    with no verdict of its own: the text says which), "" where the row has none (a failed
    run, or a row saved before the column existed)."""
    criterion = row.get("criterion")
    if not isinstance(criterion, dict):
        return ""
    passed = criterion.get("passed")
    return "passed" if passed is True else "FAILED" if passed is False else "not judged"


def _write_atomic(path: Path, text: str | bytes) -> None:
    partial = path.with_name(f".{path.name}.{os.getpid()}.partial")
    data = text.encode() if isinstance(text, str) else text
    with open(partial, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(partial, path)


def _save_row(out_dir: Path, row: dict[str, Any]) -> None:
    _write_atomic(out_dir / RUNS / f"{row['run_id']}.json", json.dumps(row, indent=1) + "\n")


def _load_row(path: Path, run_id: str) -> dict[str, Any] | None:
    from coop_manip.record.log import not_regular

    if not_regular(path) is not None:
        return None  # not a saved row (a FIFO would block): run it again
    try:
        row = json.loads(path.read_text())
    except (OSError, ValueError):
        return None  # unreadable: run it again
    if not isinstance(row, dict) or row.get("run_id") != run_id or "status" not in row:
        return None
    return row


def _cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value)
    return str(value)


def table(spec: SweepSpec, rows: Sequence[dict[str, Any]]) -> tuple[list[str], list[list[Any]]]:
    """Columns and rows of the results table (missing metrics are None)."""
    metric_names: dict[str, None] = {}
    for row in rows:
        for name in row.get("metrics", {}):
            metric_names.setdefault(name, None)
    columns = ["run_id", *spec.swept, "seed", "status", "wall_time", "mode", "criterion"]
    columns += list(metric_names)
    body = []
    for row in rows:
        overrides, metrics = row.get("overrides", {}), row.get("metrics", {})
        body.append(
            [
                row["run_id"],
                *(overrides.get(key) for key in spec.swept),
                row.get("seed"),
                row.get("status"),
                row.get("wall_time"),
                row.get("mode"),
                judged(row),
                *(metrics.get(name) for name in metric_names),
            ]
        )
    return columns, body


def _write_tables(out_dir: Path, spec: SweepSpec, rows: Sequence[dict[str, Any]]) -> list[Path]:
    columns, body = table(spec, rows)
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(columns)
    for values in body:
        writer.writerow([_cell(v) for v in values])
    written = [out_dir / RESULTS_CSV]
    _write_atomic(written[0], buffer.getvalue())
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return written
    arrays = {}
    for j, name in enumerate(columns):
        values = [row[j] for row in body]
        if name in spec.swept:
            values = [_typed(v) for v in values]
            if len({type(v) for v in values if v is not None}) > 1:
                values = [None if v is None else str(v) for v in values]
        arrays[name] = values
    sink = io.BytesIO()
    pq.write_table(pa.table(arrays), sink)
    written.append(out_dir / RESULTS_PARQUET)
    _write_atomic(written[1], sink.getvalue())
    return written


def _typed(text: Any) -> Any:
    """A swept value as written in the table ('4', '2.0', 'disc') back to a number if it is one."""
    if not isinstance(text, str):
        return text
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def read_results(out_dir: str | os.PathLike[str]) -> tuple[list[str], list[dict[str, str]]]:
    """The columns and rows (dicts of strings) of DIR/results.csv."""
    path = Path(out_dir) / RESULTS_CSV
    _refuse_irregular(path, "")
    try:
        with open(path, newline="", encoding="utf-8") as f:
            reader = csv.DictReader(f)
            rows = list(reader)
            return list(reader.fieldnames or []), rows
    except OSError as error:
        raise SweepError(f"cannot read {path}: {error.strerror or error}") from None
    except UnicodeDecodeError as error:
        raise SweepError(f"cannot read {path}: not UTF-8 (byte {error.start})") from None
    except csv.Error as error:
        raise SweepError(f"cannot read {path}: not a CSV table ({error})") from None


# --------------------------------------------------------------------------------------------
# Running


class Progress:
    """One updating line on a terminal: done/total, failures, ETA; nothing elsewhere."""

    def __init__(self, stream: IO[str], total: int, done: int) -> None:
        self.line = ProgressLine(stream)
        self.total, self.done, self.failed = total, done, 0
        self.first = done
        self.started = time.perf_counter()

    def __call__(self, row: dict[str, Any]) -> None:
        self.done += 1
        self.failed += row["status"] != "ok"
        if not self.line.enabled:
            return
        elapsed = time.perf_counter() - self.started
        ran = self.done - self.first
        left = self.total - self.done
        eta = clock(elapsed / ran * left) if ran else "?"
        text = f"sweep: {self.done}/{self.total} runs"
        text += f", {self.failed} failed" if self.failed else ""
        text += f", ETA {eta}" if left else ""
        self.line.show(text)

    def clear(self) -> None:
        self.line.clear()


@dataclass
class SweepSummary:
    """What `run_sweep` did: where, how many runs, how many failed or were skipped."""

    out_dir: Path
    total: int
    ran: int
    skipped: int
    failed: int
    wall_time: float
    tables: list[Path]
    # run ids by their criterion column (`judged`): "FAILED", "not judged", ""
    missed: list[str] = field(default_factory=list)
    unjudged: list[str] = field(default_factory=list)
    met: int = 0  # runs whose criterion column says "passed"


# A task: runs for one worker, (run, MCAP path or None) pairs.
_Task = list[tuple[RunSpec, str | None]]


def _run_task(task: _Task) -> list[dict[str, Any]]:
    """Run a task's runs (lockstep where their models share a structure); their rows."""
    from coop_manip.runner.lockstep import Outcome, run_lockstep

    scenarios = [run.scenario for run, _ in task]
    try:
        outcomes = run_lockstep(scenarios, mcap_paths=[p for _, p in task])
    except KeyboardInterrupt:
        raise
    except Exception as error:  # a bug in the loop itself: every run of the task failed
        status = f"error: lockstep failed: {describe(error)}"
        outcomes = [Outcome(status=status) for _ in task]
    return [_row(run, outcome) for (run, _), outcome in zip(task, outcomes, strict=True)]


def _tasks(runs: Sequence[RunSpec], paths: dict[str, str | None], workers: int) -> list[_Task]:
    """Chunks of runs that agree on the structure keys, at most CHUNK each, and small enough
    that every worker gets some."""
    groups: dict[tuple, list[RunSpec]] = {}
    for run in runs:
        flat = run.scenario.flat()
        groups.setdefault(tuple(flat[k] for k in STRUCTURE_KEYS), []).append(run)
    tasks: list[_Task] = []
    size = max(1, min(CHUNK, math.ceil(len(runs) / (2 * workers))))
    for members in groups.values():
        biggest = max(_sample_bytes(run.scenario) for run in members)
        chunk = max(1, min(size, int(TASK_MEMORY // biggest)))
        for start in range(0, len(members), chunk):
            tasks.append([(run, paths[run.run_id]) for run in members[start : start + chunk]])
    # the biggest first: the workers finish together
    tasks.sort(key=lambda t: -sum(r.scenario.sim.duration * r.scenario.robots.count for r, _ in t))
    return tasks


def _sample_bytes(scenario: Scenario) -> float:
    """About the memory a run's in-memory log samples take (10 floats per robot and tick)."""
    ticks = scenario.sim.duration * min(scenario.log.rate, 1.0 / scenario.sim.timestep) + 1
    return ticks * (10 * scenario.robots.count + 10) * 8.0


def _run_local(tasks: list[_Task], workers: int, done: Callable[[dict], None]) -> None:
    """Every task on up to `workers` processes (`runner.pool`), each row to `done` as its
    task finishes; a task whose worker failed gives its runs failed rows."""
    from coop_manip.runner.pool import WorkerFailed, each

    for index, rows in each(_run_task, tasks, workers=workers):
        if isinstance(rows, WorkerFailed):
            rows = [_row(run, _failed(f"error: worker failed: {rows}")) for run, _ in tasks[index]]
        for row in rows:
            done(row)


def _failed(status: str):
    from coop_manip.runner.lockstep import Outcome

    return Outcome(status=status)


def _ray_run(run: RunSpec, mcap: str | None) -> dict[str, Any]:
    """One run on a Ray worker: build and `simulate` (the reference loop), its row."""
    from coop_manip.runner.lockstep import run_one

    outcome = run_one(run.scenario, mcap=mcap)
    outcome.mode = "ray: one task per run"
    return _row(run, outcome)


def _import_ray():
    try:
        import ray
    except ImportError:
        raise SweepError(
            "the ray backend needs Ray: pip install 'coop-manip[ray]' (or ray[default])"
        ) from None
    return ray


RAY_CONNECT_TIMEOUT = 10.0  # s: how long `--address` may take to accept a connection


def _check_reachable(address: str) -> None:
    """A SweepError unless something accepts a TCP connection at a `host:port` Ray address
    within RAY_CONNECT_TIMEOUT (Ray itself retries an unreachable address forever). Other
    forms (`auto`, a bare host) are left to Ray."""
    text = address.split("://", 1)[-1]
    host, _, port = text.rpartition(":")
    if not host or not port.isdigit():
        return
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=RAY_CONNECT_TIMEOUT).close()
    except OSError as error:
        reason = "timed out" if isinstance(error, TimeoutError) else (error.strerror or str(error))
        raise SweepError(
            f"cannot reach Ray at {address} within {RAY_CONNECT_TIMEOUT:g} s: {reason}"
        ) from None


def _run_ray(
    runs: Sequence[RunSpec],
    paths: dict[str, str | None],
    workers: int,
    address: str | None,
    done: Callable[[dict], None],
) -> None:
    ray = _import_ray()
    started = False
    if not ray.is_initialized():
        options: dict[str, Any] = {"logging_level": "ERROR", "log_to_driver": False}
        try:
            if address:
                ray.init(address=address, **options)
            else:
                ray.init(num_cpus=workers, include_dashboard=False, **options)
        except Exception as error:
            where = f"at {address}" if address else "locally"
            raise SweepError(f"cannot start Ray {where}: {' '.join(str(error).split())}") from None
        started = True
    try:
        task = ray.remote(num_cpus=1, max_retries=1)(_ray_run)
        pending = {task.remote(run, paths[run.run_id]): run for run in runs}
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            for ref in ready:
                run = pending.pop(ref)
                try:
                    row = ray.get(ref)
                except Exception as error:
                    reason = describe(error)[:500]
                    row = _row(run, _failed(f"error: ray task failed: {reason}"))
                done(row)
    except BaseException:
        for ref in list(locals().get("pending", {})):
            ray.cancel(ref, force=True)
        raise
    finally:
        if started:
            ray.shutdown()


def run_sweep(spec_path: str | os.PathLike[str] | SweepSpec, **options: Any) -> Path:
    """Run every run of the spec that has no result yet; returns the results directory.

    The options are `sweep`'s (workers, backend, address, out_dir, retry_failed, progress).
    `out_dir` defaults to runs/sweeps/<spec stem>. Raises SweepError for a bad spec, backend
    or output directory; a run that fails is a row with its error, never an exception."""
    return sweep(spec_path, **options).out_dir


def sweep(
    spec_path: str | os.PathLike[str] | SweepSpec,
    *,
    workers: int = 1,
    backend: str = "local",
    address: str | None = None,
    out_dir: str | os.PathLike[str] | None = None,
    retry_failed: bool = False,
    progress: IO[str] | None = None,
) -> SweepSummary:
    """`run_sweep`, returning a SweepSummary (what ran, what failed, what was skipped)."""
    spec = spec_path if isinstance(spec_path, SweepSpec) else load_spec(spec_path)
    if backend not in BACKENDS:
        raise SweepError(f"unknown backend '{backend}' (choose from {', '.join(BACKENDS)})")
    if isinstance(workers, bool) or not isinstance(workers, int) or not 1 <= workers <= MAX_WORKERS:
        raise SweepError(
            f"--workers must be a whole number from 1 to {MAX_WORKERS}, got {workers!r}"
        )
    if address and backend != "ray":
        raise SweepError("--address applies to the ray backend only")
    if backend == "ray":
        _import_ray()
        if address:
            _check_reachable(address)  # before anything is written
    if out_dir is None:
        stem = spec.path.stem if spec.path is not None else "sweep"
        out_dir = DEFAULT_OUT / stem
    out = Path(out_dir)
    try:
        (out / RUNS).mkdir(parents=True, exist_ok=True)
        if spec.mcap:
            (out / MCAP_DIR).mkdir(exist_ok=True)
    except OSError as error:
        raise SweepError(f"cannot create {out}: {error.strerror or error}") from None
    if not os.access(out, os.W_OK | os.X_OK):
        raise SweepError(f"cannot write to {out}: permission denied")
    with _directory_lock(out):
        return _sweep(spec, out, workers, backend, address, retry_failed, progress)


@contextlib.contextmanager
def _directory_lock(out: Path) -> Iterator[None]:
    """One sweep at a time in a directory: an exclusive flock on the directory itself (no
    file is added; the system drops it when the sweep ends or dies). Two sweeps at once,
    of different specs, left a sweep.json and a results.csv that disagreed; the second is
    refused (SweepError) before it writes anything."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - no flock on this system: not checked
        yield
        return
    fd = os.open(out, os.O_RDONLY)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise SweepError(
                f"{out} is in use by another sweep running now (one sweep per directory at "
                "a time: wait for it, or give another --out)"
            ) from None
        except OSError:  # a file system without flock: not checked
            pass
        yield
    finally:
        os.close(fd)


def _sweep(
    spec: SweepSpec,
    out: Path,
    workers: int,
    backend: str,
    address: str | None,
    retry_failed: bool,
    progress: IO[str] | None,
) -> SweepSummary:
    started = time.perf_counter()
    manifest = {
        "spec": str(spec.path.resolve()) if spec.path else None,
        "base": spec.base,
        "set": list(spec.fixed),
        "swept": spec.swept,
        "grid": list(spec.grid),
        "random": list(spec.random),
        "seeds": list(spec.seeds),
        "runs": [run.run_id for run in spec.runs],
    }
    _write_atomic(out / MANIFEST, json.dumps(manifest, indent=1) + "\n")

    rows: dict[str, dict[str, Any]] = {}
    for run in spec.runs:
        row = _load_row(out / RUNS / f"{run.run_id}.json", run.run_id)
        if row is not None and (row["status"] == "ok" or not retry_failed):
            rows[run.run_id] = row
    todo = [run for run in spec.runs if run.run_id not in rows]
    paths = {
        run.run_id: str(out / MCAP_DIR / f"{run.run_id}.mcap") if spec.mcap else None
        for run in todo
    }
    meter = Progress(progress if progress is not None else sys.stderr, len(spec.runs), len(rows))

    def done(row: dict[str, Any]) -> None:
        _save_row(out, row)
        rows[row["run_id"]] = row
        meter(row)

    try:
        if todo and backend == "local":
            _run_local(_tasks(todo, paths, workers), workers, done)
        elif todo:
            _run_ray(todo, paths, workers, address, done)
    finally:
        meter.clear()
        ordered = [rows[run.run_id] for run in spec.runs if run.run_id in rows]
        tables = _write_tables(out, spec, ordered)
    failed = sum(row["status"] != "ok" for row in ordered)
    verdicts = {row["run_id"]: judged(row) for row in ordered if row["status"] == "ok"}
    return SweepSummary(
        missed=[run for run, verdict in verdicts.items() if verdict == "FAILED"],
        unjudged=[run for run, verdict in verdicts.items() if verdict in ("", "not judged")],
        met=sum(verdict == "passed" for verdict in verdicts.values()),
        out_dir=out,
        total=len(spec.runs),
        ran=len(todo),
        skipped=len(spec.runs) - len(todo),
        failed=failed,
        wall_time=time.perf_counter() - started,
        tables=tables,
    )
