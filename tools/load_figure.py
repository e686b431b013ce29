"""The load table as one picture: a small heat map per scheme, team size and shape, a cell per
load, coloured by its worst figure against its target and labelled with it.

    python tools/envelope.py --loads --json runs/loads.json > docs/loads-table.md
    python tools/load_figure.py runs/loads.json docs/images/load-table.png

Each cell's number is its worst figure over its target (`evaluation.envelope.targets_for`):
at most 1 meets every target. Green cells meet them; orange ones miss only the internal
force, by no more than the path's own braking forces (`loads.braking_internal_force`, the
law's: the cell's own excess within the target); red ones miss, `x` a run that diverged.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
from matplotlib.colors import ListedColormap

from coop_manip.config.laws import CB_ANTS
from coop_manip.evaluation.envelope import targets_for
from coop_manip.evaluation.loads import add_braking, braking_only, read_rows

MET, BRAKING, MISSED, DIVERGED = 0, 1, 2, 3
COLOURS = ListedColormap(["#7bc47f", "#f2b35b", "#e4675f", "#8c3a3a"])


def worst_ratio(row: dict) -> float:
    """A row's worst figure over its target (inf for a figure that is not finite)."""
    ratios = []
    for name, target in targets_for(row["cell"][1]).items():
        if name in row:
            value = row[name]
            ratios.append(abs(value) / target if math.isfinite(value) else math.inf)
    return max(ratios, default=math.nan)


def verdict_code(row: dict) -> int:
    """MET, BRAKING, MISSED or DIVERGED."""
    if row["status"] != "ok":
        return DIVERGED
    if row["verdict"] == "met":
        return MET
    return BRAKING if braking_only(row) else MISSED


def draw(rows: list[dict], out: Path) -> None:
    """One panel per (scheme, N, shape): mass ratio rows, the other axes as columns."""
    panels = list(dict.fromkeys(tuple(r["cell"][:3]) for r in rows))
    columns = 4
    lines = math.ceil(len(panels) / columns)
    figure, axes = plt.subplots(lines, columns, figsize=(4.6 * columns, 3.1 * lines))
    for ax in axes.flat[len(panels) :]:
        ax.axis("off")
    for ax, (scheme, count, shape) in zip(axes.flat, panels, strict=False):
        mine = [r for r in rows if tuple(r["cell"][:3]) == (scheme, count, shape)]
        ratios = sorted({r["cell"][3] for r in mine})
        others = list(dict.fromkeys(tuple(r["cell"][4:6]) for r in mine))
        grid = [[math.nan] * len(others) for _ in ratios]
        for row in mine:
            i, j = ratios.index(row["cell"][3]), others.index(tuple(row["cell"][4:6]))
            grid[i][j] = verdict_code(row)
            worst = worst_ratio(row)
            text = "x" if row["status"] != "ok" else (f"{worst:.2g}" if worst < 100 else ">99")
            ax.text(j, i, text, ha="center", va="center", fontsize=7)
        ax.imshow(grid, cmap=COLOURS, vmin=-0.5, vmax=3.5, aspect="auto")
        if scheme == CB_ANTS.name:
            labels = [f"{a:g}\n{v:g}" for a, v in others]
            ax.set_xlabel("mu_k / speed (m/s)", fontsize=7)
        else:
            labels = [f"{a:g}" for a, _ in others]
            ax.set_xlabel("M/mu_v (s)", fontsize=7)
        ax.set_xticks(range(len(others)), labels, fontsize=6)
        ax.set_yticks(range(len(ratios)), [f"{r:g}" for r in ratios], fontsize=7)
        ax.set_ylabel("M / team's mass", fontsize=7)
        met = sum(1 for r in mine if verdict_code(r) == MET)
        ax.set_title(f"{scheme}, N = {count}, {shape}: {met}/{len(mine)} met", fontsize=8)
    figure.suptitle(
        "Load table: worst figure / its target per cell (green met, orange only the path's "
        "own braking, red missed, dark a divergence)",
        fontsize=10,
    )
    figure.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(out, dpi=110)
    plt.close(figure)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("rows", type=Path, help="tools/envelope.py --loads --json's file")
    parser.add_argument("out", type=Path, help="the PNG to write")
    args = parser.parse_args()
    rows = read_rows(args.rows)
    add_braking(rows)
    draw(rows, args.out)
    print(args.out)


if __name__ == "__main__":
    main()
