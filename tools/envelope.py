"""The envelope table: N x path x shape, each cell one closed-loop run, one Markdown table.

    python tools/envelope.py                           # docs/envelope.md's grid (long: N = 1000)
    python tools/envelope.py --counts 2,8,20 --shapes rectangle --paths line,square
    python tools/envelope.py --set leader.tuning=fixed --set control.wrist_loop=false  # before

Each cell (`coop_manip.evaluation.envelope.cell_overrides`) runs the `cb-ants` scenario (and
`p-ants` with --schemes) at the default 2 ms step and prints the figures of
`coop_manip.evaluation.envelope.envelope_figures` with the wall time: the tracking RMSE and
largest error, the yaw drift and the internal force's mean and peak over every tick after
settling (corners and stops included), the shares and the P-ANTS amplification on steady legs,
the stop. Then the worst cell of each figure, then one summary table per scheme (N x shape
rows, a column per path) whose cells say `met` or which targets
(`coop_manip.evaluation.envelope.TARGETS`) they missed and by how much. An empty table cell
is a figure that does not apply to the cell; `nan`, one that applies with no tick to measure
it on, and `inf`, a stop never at rest: both are misses (`missed_targets`).
Cells run in --workers processes. Not a test: nothing is asserted (tests/test_envelope.py
asserts the targets on the small cells).
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

from coop_manip.config.scenario import load_scenario
from coop_manip.evaluation.envelope import (
    PATHS,
    SHAPES,
    cell_overrides,
    envelope_figures,
    missed_targets,
)
from coop_manip.evaluation.loads import (
    add_braking,
    braking_only,
    cell_load_overrides,
    load_cells,
    read_rows,
)
from coop_manip.record.log import read_log
from coop_manip.runner.episode import bound_warnings
from coop_manip.runner.pool import in_order
from coop_manip.runner.simulation import Diverged, simulate
from coop_manip.world.scene import build_scene

# key: (the table's header, the summary's label and unit, scale, format); every tick after
# settling but for the shares and the amplification (steady legs)
COLUMNS = {
    "tracking_rmse": ("RMSE (cm)", "RMSE", "cm", 100.0, "{:.2f}"),
    "tracking_max": ("largest error (cm)", "largest error", "cm", 100.0, "{:.2f}"),
    "share_error": (
        "worst share error on steady legs (%)",
        "share error on steady legs",
        "%",
        100.0,
        "{:.2f}",
    ),
    "yaw_drift_deg": ("yaw drift (deg)", "yaw drift", "deg", 1.0, "{:.2f}"),
    "internal_force": (
        "internal force, mean (% mu_k M g)",
        "internal force (mean)",
        "%",
        100.0,
        "{:.2f}",
    ),
    "internal_force_peak": (
        "internal force, peak (% mu_k M g)",
        "internal force (peak)",
        "%",
        100.0,
        "{:.2f}",
    ),
    "final_error": ("stop error (cm)", "stop error", "cm", 100.0, "{:.2f}"),
    "rest_after_s": ("at rest after (s)", "at rest after", "s", 1.0, "{:.2f}"),
    "amplification_error": (
        "P-ANTS amplification error along the motion on steady legs (%)",
        "amplification error on steady legs",
        "%",
        100.0,
        "{:+.2f}",
    ),
}


def shown(key: str, value: float) -> str:
    """A figure as its column shows it: scaled and formatted, `inf` or `nan`."""
    _, _, _, scale, fmt = COLUMNS[key]
    if math.isfinite(value):
        return fmt.format(value * scale)
    return "inf" if value == math.inf else "nan"


def run_overrides(scheme: str, overrides: list[str]) -> dict:
    """One run of `scheme` with `overrides`: its figures (`envelope_figures`), status, wall
    time and the pre-run warnings (`bound_warnings`)."""
    scenario = load_scenario(scheme, overrides)
    try:
        build_scene(scenario)
    except ValueError as error:  # a layout the builder refuses: a row that says why
        return {"status": f"refused: {error}", "wall": 0.0, "warnings": []}
    with tempfile.TemporaryDirectory() as folder:
        out = Path(folder) / "cell.mcap"
        started = time.perf_counter()
        try:
            simulate(scenario, out=out, analyse=False)
            status = "ok"
        except Diverged as error:
            status = f"diverged at {error.t:.2f} s"
        wall = time.perf_counter() - started
        log = read_log(out)
        figures = envelope_figures(log)
    return {"status": status, "wall": wall, "warnings": bound_warnings(scenario), **figures}


def run_cell(cell: tuple[str, int, str, str, tuple[str, ...]], com_offset: float = 0.0) -> dict:
    """One envelope cell's run (`run_overrides`)."""
    scheme, count, shape, path, extra = cell
    overrides = cell_overrides(count, shape, path, scheme=scheme, com_offset=com_offset)
    return {"cell": cell, **run_overrides(scheme, overrides + list(extra))}


def run_load_cell(cell: tuple, limit_factor: float = 1.0, extra: tuple[str, ...] = ()) -> dict:
    """One load cell's run (`loads.cell_load_overrides`, `run_overrides`)."""
    overrides = cell_load_overrides(cell, limit_factor) + list(extra)
    return {"cell": cell, **run_overrides(cell[0], overrides)}


def verdict(row: dict) -> str:
    """`met`, or what the cell missed (a summary table's cell)."""
    if row["status"].startswith("refused"):
        return "refused (layout)"
    if row["status"] != "ok":
        return row["status"]
    missed = missed_targets(row, row["cell"][1])
    if not missed:
        return "met"
    parts = []
    for key, value in missed.items():
        _, label, unit, _, _ = COLUMNS[key]
        parts.append(f"{label} {shown(key, value)}" + (f" {unit}" if math.isfinite(value) else ""))
    return ", ".join(parts)


def main() -> None:
    """Run the cells the arguments name and print the table, the worst cells, the verdicts."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--counts", default=None, help="default 2,4,8,20,50,100,1000")
    parser.add_argument("--paths", default=",".join(PATHS))
    parser.add_argument("--shapes", default=",".join(SHAPES))
    parser.add_argument("--schemes", default="cb-ants", help="cb-ants and/or p-ants")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    parser.add_argument(
        "--com-offset",
        type=float,
        default=0.0,
        metavar="FRACTION",
        help="the centre of mass off the centroid by this fraction of the object's length "
        "(the robots' grips r_i, measured from the centroid, then wrong by it)",
    )
    parser.add_argument(
        "--loads",
        action="store_true",
        help="the load table (coop_manip.evaluation.loads) instead: --counts (default "
        "4,20,100,1000), --limit-factor, --set and --json apply",
    )
    parser.add_argument(
        "--limit-factor",
        type=float,
        default=1.0,
        help="the load table's force limits times this (>= 1; no gain may follow a limit)",
    )
    parser.add_argument("--json", type=Path, help="the load table's rows, for tools/load_figure.py")
    parser.add_argument(
        "--from-json", type=Path, help="the load table's report from --json's rows, without runs"
    )
    args = parser.parse_args()
    if args.loads:
        main_loads(args)
        return
    args.counts = args.counts or "2,4,8,20,50,100,1000"
    cells = [
        (scheme, int(n), shape, path, tuple(args.set))
        for scheme in args.schemes.split(",")
        for n in args.counts.split(",")
        for shape in args.shapes.split(",")
        for path in args.paths.split(",")
    ]
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, {platform.python_version()}")
    print("overrides:", " ".join(args.set) or "none")
    if args.com_offset:
        print(f"centre of mass off the centroid by {args.com_offset:g} of the object's length")
    header = ["scheme", "N", "shape", "path", *(c[0] for c in COLUMNS.values()), "wall (s)"]
    header.append("status")
    print("| " + " | ".join(header) + " |")
    print("|" + "---|" * len(header))
    rows = []
    work = functools.partial(run_cell, com_offset=args.com_offset)
    for row in in_order(work, cells, workers=args.workers):  # the one engine, runner.pool
        rows.append(row)
        scheme, count, shape, path, _ = row["cell"]
        values = [shown(key, row[key]) if key in row else "" for key in COLUMNS]
        cells_text = [scheme, str(count), shape, path, *values, f"{row['wall']:.1f}"]
        print("| " + " | ".join([*cells_text, row["status"]]) + " |", flush=True)
    print()
    for key, (_, label, unit, _, _) in COLUMNS.items():
        known = [r for r in rows if key in r and not math.isnan(r[key])]
        unmeasured = sum(1 for r in rows if key in r and math.isnan(r[key]))
        if known:
            worst = max(known, key=lambda r: abs(r[key]))
            scheme, count, shape, path, _ = worst["cell"]
            value = shown(key, worst[key]) + (f" {unit}" if math.isfinite(worst[key]) else "")
            print(f"worst {label}: {value} ({scheme}, N = {count}, {shape}, {path})")
        if unmeasured:
            print(f"{label}: no tick to measure it on in {unmeasured} cell(s), a miss")
    for scheme in dict.fromkeys(r["cell"][0] for r in rows):
        table = {r["cell"][1:4]: verdict(r) for r in rows if r["cell"][0] == scheme}
        paths = list(dict.fromkeys(r["cell"][3] for r in rows if r["cell"][0] == scheme))
        print(f"\n{scheme}:\n\n| N | shape | " + " | ".join(paths) + " |")
        print("|---|---|" + "---|" * len(paths))
        for count, shape in dict.fromkeys(
            (r["cell"][1], r["cell"][2]) for r in rows if r["cell"][0] == scheme
        ):
            cells_text = [table.get((count, shape, path), "") for path in paths]
            print(f"| {count} | {shape} | " + " | ".join(cells_text) + " |")


def load_label(cell: tuple) -> str:
    """A load cell's name: scheme, N, shape, mass ratio and its other axes."""
    scheme, count, shape, ratio, axis, speed = cell
    second = f"mu_k {axis:g}, {speed:g} m/s" if scheme == "cb-ants" else f"M/mu_v {axis:g} s"
    return f"{scheme}, N = {count}, {shape}, M = {ratio:g} x team, {second}"


def main_loads(args: argparse.Namespace) -> None:
    """The load table: run its cells (or read them back, --from-json), then `report_loads`."""
    if args.from_json:
        report_loads(read_rows(args.from_json), args)
        return
    counts = tuple(int(n) for n in (args.counts or "4,20,100,1000").split(","))
    cells = load_cells(counts=counts, platform_counts=tuple(n for n in counts if n < 1000))
    rows = []
    run = functools.partial(run_load_cell, limit_factor=args.limit_factor, extra=tuple(args.set))
    for row in in_order(run, cells, workers=args.workers):  # the one engine, runner.pool
        row["verdict"] = verdict(row)
        rows.append(row)
        print(f"{load_label(row['cell'])}: {row['verdict']}", file=sys.stderr, flush=True)
        if args.json:  # every row as it comes: nothing computed is lost to a later crash
            args.json.write_text(json.dumps(rows, indent=1, default=str) + "\n")
    report_loads(rows, args)


def braked(row: dict) -> str:
    """A row's verdict with, where it misses the internal force's target by no more than the
    path's own braking forces (`loads.path_braking`: CB-ANTS' followers push their boost
    whatever the path does), that floor named."""
    floor = row.get("braking", math.nan)
    if row["verdict"] == "met" or not math.isfinite(floor) or floor <= 0.0:
        return row["verdict"]
    missed = missed_targets(row, row["cell"][1])
    if "internal_force" not in missed:
        return row["verdict"]
    note = f"the path's braking forces {100 * floor:.2f} %"
    if braking_only(row):
        return f"internal force {100 * row['internal_force']:.2f} %: {note}"
    return f"{row['verdict']} ({note})"


def report_loads(rows: list[dict], args: argparse.Namespace) -> None:
    """Each cell's figures and verdict, the count met, the worst cell of each figure, the
    pre-run warnings, and one grid per scheme, N and shape (mass ratio rows)."""
    add_braking(rows, tuple(args.set))
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, {platform.python_version()}")
    print(f"load table: {len(rows)} cells; force limits x {args.limit_factor:g}")
    print("overrides:", " ".join(args.set) or "none")
    header = ["scheme", "N", "shape", "M / team", "mu_k or M/mu_v (s)", "speed (m/s)"]
    header += [*(c[0] for c in COLUMNS.values()), "the path's braking (% mu_k M g)"]
    header += ["wall (s)", "status", "verdict"]
    print("| " + " | ".join(header) + " |")
    print("|" + "---|" * len(header))
    for row in rows:
        values = [shown(key, row[key]) if key in row else "" for key in COLUMNS]
        floor = row.get("braking", math.nan)
        values.append(f"{100 * floor:.2f}" if math.isfinite(floor) else "")
        text = [f"{v:g}" if isinstance(v, float) else str(v) for v in row["cell"]]
        text += [*values, f"{row['wall']:.1f}", row["status"], braked(row)]
        print("| " + " | ".join(text) + " |")
    print()
    met = sum(1 for r in rows if r["verdict"] == "met")
    braking = sum(1 for r in rows if braking_only(r))
    print(f"{met} of {len(rows)} cells met every target; {braking} more miss only the internal")
    print("force, by no more than the path's own braking forces")
    for key, (_, label, unit, _, _) in COLUMNS.items():
        known = [r for r in rows if key in r and not math.isnan(r[key])]
        if known:
            worst = max(known, key=lambda r: abs(r[key]))
            value = shown(key, worst[key]) + (f" {unit}" if math.isfinite(worst[key]) else "")
            print(f"worst {label}: {value} ({load_label(worst['cell'])})")
    kinds: dict[str, int] = {}
    for row in rows:
        for warning in row["warnings"]:
            kind = warning.split(":", 1)[0]
            kinds[kind] = kinds.get(kind, 0) + 1
    for kind, count in kinds.items():
        print(f"warned before the run in {count} cell(s): {kind}")
    for key in dict.fromkeys(r["cell"][:3] for r in rows):
        scheme, count, shape = key
        mine = [r for r in rows if r["cell"][:3] == key]
        columns = list(dict.fromkeys(r["cell"][4:6] for r in mine))
        names = [
            f"mu_k {a:g}, {v:g} m/s" if scheme == "cb-ants" else f"{a:g} s" for a, v in columns
        ]
        print(f"\n{scheme}, N = {count}, {shape}:\n\n| M / team | " + " | ".join(names) + " |")
        print("|---|" + "---|" * len(columns))
        for ratio in dict.fromkeys(r["cell"][3] for r in mine):
            by = {r["cell"][4:6]: braked(r) for r in mine if r["cell"][3] == ratio}
            print(f"| {ratio:g} | " + " | ".join(by.get(c, "") for c in columns) + " |")


if __name__ == "__main__":
    main()
