"""`coop-manip sweep` and `coop-manip sweep-plot`: arguments, messages and exit statuses."""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence
from typing import Any

from coop_manip.cli.console import (
    EXIT_INTERRUPTED,
    EXIT_MISSED,
    EXIT_OK,
    EXIT_TERMINATED,
    PROG,
)
from coop_manip.cli.console import error as _error
from coop_manip.common import Terminated, interrupts_once
from coop_manip.runner.sweep import (
    BACKENDS,
    DEFAULT_OUT,
    MAX_WORKERS,
    SweepError,
    sweep,
)
from coop_manip.view.sweep_plots import plot_sweep

# --------------------------------------------------------------------------------------------
# Command line


def add_parser(subparsers: Any) -> None:
    """Add the `sweep` and `sweep-plot` subcommands (calling `run` / `run_plot`)."""
    parser = subparsers.add_parser(
        "sweep",
        help="run a parameter sweep into a results table",
        description="Run every run of a sweep spec (grid x random samples x seeds over a base "
        "scenario) and write DIR/results.csv, one row per run. Finished runs are kept in "
        "DIR/runs/<run_id>.json: running the same command again resumes. See docs/sweeps.md.",
        allow_abbrev=False,
    )
    parser.add_argument("spec", metavar="SPEC.toml", help="the sweep spec")
    parser.add_argument(
        "--workers", type=int, default=min(os.cpu_count() or 1, MAX_WORKERS), metavar="K",
        help=f"worker processes (local) or CPUs of a local Ray cluster, 1 to {MAX_WORKERS} "
        f"(default: all CPUs, at most {MAX_WORKERS})",
    )  # fmt: skip
    parser.add_argument(
        "--backend", choices=BACKENDS, default="local", help="where the runs run (default: local)"
    )
    parser.add_argument("--address", metavar="A", help="Ray cluster address (backend ray)")
    parser.add_argument(
        "--out", metavar="DIR", help=f"results directory (default: {DEFAULT_OUT}/<spec stem>)"
    )
    parser.add_argument(
        "--retry-failed", action="store_true", help="run again the runs whose row is an error"
    )
    parser.add_argument(
        "--check",
        action="store_true",
        help=f"exit with status {EXIT_MISSED} when a run missed its own criterion (the "
        "criterion column) or failed",
    )
    parser.set_defaults(func=run)

    plot = subparsers.add_parser(
        "sweep-plot",
        help="plot a sweep's metrics against a swept key",
        description="PNG plots of each metric of DIR/results.csv against a swept key: mean "
        "over seeds and random samples, with their min..max band. Written to DIR/plots.",
        allow_abbrev=False,
    )
    plot.add_argument("dir", metavar="DIR", help="a sweep's results directory")
    plot.add_argument("--x", metavar="KEY", help="the swept key on the x axis (default: first)")
    plot.add_argument(
        "--metric", action="append", metavar="NAME",
        help="a metric to plot (repeatable; default: the criterion's figures, those the "
        "results have: settled_rmse, yaw_drift_deg, steady_share_error, ...)",
    )  # fmt: skip
    plot.set_defaults(func=run_plot)


def run(args: argparse.Namespace) -> int:
    """The `sweep` subcommand: 0 when the table is written (failed runs are rows; their count
    is printed), 4 with --check when a run missed its criterion or failed, 2 for a bad spec
    or option, 130 on Ctrl-C and 143 on SIGTERM (finished
    runs are kept: the same command resumes)."""
    try:
        with interrupts_once():
            summary = sweep(
                args.spec,
                workers=args.workers,
                backend=args.backend,
                address=args.address,
                out_dir=args.out,
                retry_failed=args.retry_failed,
            )
    except SweepError as error:
        return _error(error)
    except Terminated:
        print(f"{PROG}: terminated (finished runs are kept; run again to resume)", file=sys.stderr)
        return EXIT_TERMINATED
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted (finished runs are kept; run again to resume)", file=sys.stderr)
        return EXIT_INTERRUPTED
    print(summary.out_dir)
    for path in summary.tables:
        print(f"  {path}")
    ok = summary.total - summary.failed
    note = f", {summary.skipped} already done" if summary.skipped else ""
    print(
        f"  {summary.total} runs: {ok} ok, {summary.failed} failed{note} "
        f"({summary.ran} run in {summary.wall_time:.1f} s); {summary.met} met their "
        f"criterion, {len(summary.missed)} missed it, {len(summary.unjudged)} not judged"
    )
    if summary.failed:
        print(
            f"{PROG}: warning: {summary.failed} of {summary.total} runs failed (see the status "
            "column)",
            file=sys.stderr,
        )
    if summary.missed:
        shown = ", ".join(summary.missed[:5]) + (", ..." if len(summary.missed) > 5 else "")
        print(f"  {len(summary.missed)} missed their criterion (the criterion column): {shown}")
    if not args.check:
        return EXIT_OK
    if summary.unjudged:
        print(
            f"{PROG}: warning: --check: {len(summary.unjudged)} runs have no verdict (too "
            "short to judge, or no criterion of their own)",
            file=sys.stderr,
        )
    if summary.missed or summary.failed:
        print(
            f"{PROG}: check: FAILED: {len(summary.missed)} runs missed their criterion, "
            f"{summary.failed} failed",
            file=sys.stderr,
        )
        return EXIT_MISSED
    return EXIT_OK


def run_plot(args: argparse.Namespace) -> int:
    """The `sweep-plot` subcommand: prints each PNG written, 0; one error line, 2."""
    try:
        written = plot_sweep(args.dir, x=args.x, metrics=args.metric)
    except SweepError as error:
        return _error(error)
    except OSError as error:
        return _error(f"cannot write plots in {args.dir}: {error.strerror or error}")
    for path in written:
        print(path)
    return EXIT_OK


def main(argv: Sequence[str] | None = None) -> int:
    """`sweep` and `sweep-plot` alone: `python -m coop_manip.cli.sweep {sweep,sweep-plot} ...`."""
    parser = argparse.ArgumentParser(prog=f"{PROG}", allow_abbrev=False)
    add_parser(parser.add_subparsers(dest="command", metavar="COMMAND", required=True))
    args = parser.parse_args(None if argv is None else list(argv))
    try:
        return args.func(args)
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted (finished runs are kept; run again to resume)", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
