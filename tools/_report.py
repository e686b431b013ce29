"""Shared helpers of the report scripts (tools/report_*.py): run a batch of scenarios in a
small process pool, format a Markdown table, save a figure.

    jobs = [Job(key=("comm", 0.1), scenario="comm", overrides=("comm.latency=0.1",))]
    results = run_jobs(jobs, workers=2)          # {key: JobResult}, in the jobs' order
    print(markdown_table(["a", "b"], [[1, 2.5]]))

A job runs `simulate` into a temporary MCAP file (Foxglove channels off: the reports need only
the state channels) and returns the run's metrics; a job's `post(log, scene, scenario)` (a
module-level function, so that it pickles) may compute more figures from the log in the
worker, while the log still exists.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
IMAGES = ROOT / "docs" / "images"


@dataclass(frozen=True)
class Job:
    """One run: a scenario (built-in name or TOML path) with `--set`-style overrides."""

    key: Any
    scenario: str
    overrides: tuple[str, ...] = ()
    post: Callable[..., dict[str, Any]] | None = None


@dataclass
class JobResult:
    key: Any
    metrics: dict[str, float]
    extra: dict[str, Any] = field(default_factory=dict)
    wall_time: float = 0.0


def run_job(job: Job) -> JobResult:
    """Run one job (in a worker process): simulate, read the metrics, apply `post`."""
    # Imported here so that the parent process stays light and the workers pay the import.
    from coop_manip.config.scenario import load_scenario
    from coop_manip.record.log import read_log
    from coop_manip.runner.simulation import simulate
    from coop_manip.world.scene import build_scene

    started = time.perf_counter()
    scenario = load_scenario(job.scenario, [*job.overrides, "log.foxglove=false"])
    scene = build_scene(scenario)
    with tempfile.TemporaryDirectory(prefix="coop_manip_report_") as tmp:
        path = Path(tmp) / "run.mcap"
        result = simulate(scenario, out=path, scene=scene)
        extra = job.post(read_log(path), scene, scenario) if job.post is not None else {}
    return JobResult(job.key, result.metrics, extra, time.perf_counter() - started)


def run_jobs(jobs: Sequence[Job], *, workers: int = 2, label: str = "runs") -> dict[Any, JobResult]:
    """Run every job, `workers` at a time; a progress line per finished run on stderr."""
    from coop_manip.runner.pool import in_order  # the one engine for many runs

    started = time.perf_counter()
    results: dict[Any, JobResult] = {}
    for count, outcome in enumerate(in_order(run_job, jobs, workers=workers), start=1):
        results[outcome.key] = outcome
        print(
            f"  [{label} {count}/{len(jobs)}] {outcome.key}: {outcome.wall_time:.1f} s",
            file=sys.stderr,
        )
    print(f"  {label}: {len(jobs)} runs in {time.perf_counter() - started:.1f} s", file=sys.stderr)
    return results


def parse_args(description: str, argv: Sequence[str] | None = None) -> argparse.Namespace:
    """The report scripts' common options: --quick, --workers, --out (the PNG)."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--quick", action="store_true", help="a small grid, for a smoke run")
    parser.add_argument(
        "--workers",
        type=int,
        default=min(2, os.cpu_count() or 1),
        help="worker processes (default: 2, or 1 on a single core)",
    )
    parser.add_argument("--out", type=Path, default=None, help="where to write the PNG")
    return parser.parse_args(argv)


def fmt(value: Any, digits: int = 3) -> str:
    """A table cell: numbers to `digits` decimals, None / NaN as an em dash."""
    if value is None:
        return "—"
    if isinstance(value, str):
        return value
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int):
        return str(value)
    if not math.isfinite(value):
        return "—"
    return f"{value:.{digits}f}"


def markdown_table(headers: Sequence[str], rows: Iterable[Sequence[Any]]) -> str:
    """A GitHub Markdown table; cells that are not strings go through `fmt`."""
    lines = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    for row in rows:
        lines.append("| " + " | ".join(fmt(cell) for cell in row) + " |")
    return "\n".join(lines)


def save_figure(fig: Any, path: Path) -> Path:
    """Save a matplotlib figure as PNG and close it; the path goes to stderr."""
    import matplotlib.pyplot as plt

    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)
    shown = path.relative_to(ROOT) if path.is_relative_to(ROOT) else path
    print(f"  figure: {shown}", file=sys.stderr)
    return path


def pyplot() -> Any:
    """matplotlib.pyplot on the headless Agg backend."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt
