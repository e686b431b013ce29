"""The sweep's plots: each metric of a finished sweep's table against a swept key.

    written = plot_sweep("runs/sweeps/small", x="robots.count")   # DIR/plots/*.png

`coop-manip sweep-plot` (coop_manip.cli.sweep) calls it; the table is the sweep's
(`coop_manip.runner.sweep.read_results`), the figures' labels and units the summary's
(`coop_manip.evaluation.figures`), the targets the envelope's.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Sequence
from pathlib import Path

from coop_manip.config.scenario import SCHEMA
from coop_manip.runner.sweep import (
    _FIXED_COLUMNS,
    MANIFEST,
    PLOTS,
    RESULTS_CSV,
    SweepError,
    _refuse_irregular,
    _suggest,
    read_results,
)

__all__ = ["CRITERION_METRICS", "DEFAULT_METRICS", "log_axis", "plot_sweep"]


# sweep-plot's default: the figures the runs' criterion judges (the envelope's targets,
# docs/reading-the-summary.md), those the table has; else the last half's main errors
CRITERION_METRICS = (
    "settled_rmse",
    "yaw_drift_deg",
    "settled_internal_force",
    "steady_share_error",
    "steady_amplification_error",
    "stop_error",
    "rest_after_stop",
)
DEFAULT_METRICS = (
    "speed",
    "speed_error",
    "follower_force_error",
    "phi_error",
    "friction_error",
    "alignment_error_deg",
    "amplification_error",
    "resistance_error",
)


def _float(text: str) -> float | None:
    try:
        value = float(text)
    except (TypeError, ValueError):
        return None
    return value


def plot_sweep(
    out_dir: str | os.PathLike[str],
    *,
    x: str | None = None,
    metrics: Sequence[str] | None = None,
) -> list[Path]:
    """PNG plots of each metric against the swept key `x` (default: the first swept key):
    the mean over the other rows at each x (seeds, random samples) and their min..max band,
    one line per combination of the other grid keys. `metrics` default: the criterion's
    figures the table has (CRITERION_METRICS, beside their targets), else DEFAULT_METRICS.
    Each axis in the summary's units (coop_manip.evaluation.figures: the relative errors in
    %), the x axis logarithmic where the swept values span a decade or more. Written to
    DIR/plots; returns the paths."""
    out = Path(out_dir)
    columns, rows = read_results(out)
    _refuse_irregular(out / MANIFEST, "")
    try:
        manifest = json.loads((out / MANIFEST).read_text())
    except (OSError, ValueError):
        manifest = {}
    end = columns.index("seed") if "seed" in columns else 1
    swept = [key for key in manifest.get("swept", columns[1:end]) if key in columns]
    grid = [key for key in manifest.get("grid", swept) if key in swept]
    if x is None:
        if not swept:
            raise SweepError(f"{out}: nothing was swept; give --x (e.g. --x seed)")
        x = swept[0]
    if x not in columns:
        raise SweepError(f"--x: no column '{x}' in {out / RESULTS_CSV}{_suggest(x, columns)}")
    ok = [row for row in rows if row.get("status") == "ok"]
    if not ok:
        raise SweepError(f"{out}: no successful run to plot")
    metric_columns = [c for c in columns if c not in _FIXED_COLUMNS and c not in swept]
    if metrics:
        for name in metrics:
            if name not in metric_columns:
                raise SweepError(f"--metric: no metric '{name}'{_suggest(name, metric_columns)}")
        chosen = list(metrics)
    else:
        chosen = [m for m in CRITERION_METRICS if m in metric_columns and _finite_in(ok, m)]
        chosen = chosen or [m for m in DEFAULT_METRICS if m in metric_columns] or metric_columns
    chosen = [m for m in chosen if any(_float(row.get(m, "")) is not None for row in ok)]
    if not chosen:
        raise SweepError(f"{out}: no numeric metric to plot")

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    others = [key for key in grid if key != x]  # one line each; random keys are spread over
    numeric = all(_float(row[x]) is not None for row in ok)

    def x_value(row):
        return _float(row[x]) if numeric else row[x]

    xs = sorted({x_value(row) for row in ok}, key=lambda v: v if numeric else str(v))
    logarithmic = numeric and log_axis(xs)
    from coop_manip.evaluation.analysis import ENVELOPE_KEYS  # numpy: only when plotting
    from coop_manip.evaluation.envelope import targets_for
    from coop_manip.evaluation.figures import BY_KEY

    # metrics key -> the envelope's target (a small team's)
    targets = {ENVELOPE_KEYS[name]: target for name, target in targets_for(2).items()}
    series: dict[tuple, list[dict[str, str]]] = {}
    for row in ok:
        series.setdefault(tuple(row[k] for k in others), []).append(row)
    (out / PLOTS).mkdir(exist_ok=True)
    written = []
    for metric in chosen:
        defined = BY_KEY.get(metric)
        scale = defined.scale if defined is not None else 1.0
        figure, axes = plt.subplots(figsize=(6.4, 4.2), dpi=120)
        for label, members in series.items():
            points = []
            for value in xs:
                ys = [_float(r.get(metric, "")) for r in members if x_value(r) == value]
                ys = [scale * y for y in ys if y is not None and math.isfinite(y)]
                if ys:
                    points.append((value, sum(ys) / len(ys), min(ys), max(ys)))
            if not points:
                continue
            px = [p[0] for p in points] if numeric else [xs.index(p[0]) for p in points]
            name = ", ".join(f"{k}={v}" for k, v in zip(others, label, strict=True)) or "mean"
            (line,) = axes.plot(px, [p[1] for p in points], marker="o", label=name)
            axes.fill_between(
                px, [p[2] for p in points], [p[3] for p in points], color=line.get_color(),
                alpha=0.2, linewidth=0,
            )  # fmt: skip
        if not numeric:
            axes.set_xticks(range(len(xs)), [str(v) for v in xs])
        elif logarithmic:  # ticks at the swept values, as plain numbers
            from matplotlib.ticker import NullFormatter

            axes.set_xscale("log")
            axes.set_xticks(xs, [f"{v:g}" for v in xs])
            axes.xaxis.set_minor_formatter(NullFormatter())
        if metric in targets:
            axes.axhline(scale * targets[metric], color="0.4", linestyle="--", linewidth=1,
                         label="target")  # fmt: skip
        unit = SCHEMA[x].unit if x in SCHEMA else ""
        axes.set_xlabel(f"{x} ({unit})" if unit else x)
        label = defined.heading if defined is not None else metric
        axes.set_ylabel(f"{label}" + ("" if defined is None else f"  [{metric}]"), fontsize=8)
        spread = "min..max over seeds and samples"
        what = f"{defined.label}, {defined.window}" if defined is not None else metric
        axes.set_title(f"{what} vs {x}\n(mean, band {spread})", fontsize=9)
        axes.grid(True, alpha=0.3)
        if len(series) > 1 or others or metric in targets:
            axes.legend(fontsize=7)
        figure.tight_layout()
        path = out / PLOTS / f"{_safe(metric)}-vs-{_safe(x)}.png"
        figure.savefig(path)
        plt.close(figure)
        written.append(path)
    return written


def log_axis(values: Sequence[float]) -> bool:
    """Whether swept values want a log axis: all positive, spanning a decade or more."""
    values = [v for v in values if v is not None]
    return len(values) > 1 and min(values) > 0 and max(values) / min(values) >= 10.0


def _finite_in(rows: Sequence[dict[str, str]], metric: str) -> bool:
    """Whether some row has a finite value of `metric` (inf, a run never at rest, is not
    plotted)."""
    values = (_float(row.get(metric, "")) for row in rows)
    return any(v is not None and math.isfinite(v) for v in values)


def _safe(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in name)
