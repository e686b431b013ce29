"""Regenerate the README / docs/figures.md figures into docs/images/ (paths on stdout).

    python tools/make_figures.py [--out docs/images]

Runs the stock scenarios into a temporary directory and plots each log with
``coop_manip.evaluation.plots.plot_log``; every figure is saved as ``<run>_<figure>.png`` (P-ANTS's
``p_ants_forces.png`` as ``p-ants_amplification.png``):

- ``cb-ants``: the default CB-ANTS scenario with 8 robots (``robots.count=8``),
- ``cb-ants-circle``: the same along the ``circle`` trajectory (only forces and top view),
- ``p-ants``: the default P-ANTS scenario (4 robots).

Takes about 10 s. The runs are deterministic, so the figures change only with the code.
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import time
from pathlib import Path

from coop_manip.config.scenario import load_scenario
from coop_manip.evaluation.plots import plot_log
from coop_manip.runner.simulation import simulate

ROOT = Path(__file__).resolve().parent.parent

RENAMED = {"p_ants_forces": "amplification"}

# run name -> (scenario, overrides, figures kept (None: all))
RUNS: dict[str, tuple[str, list[str], tuple[str, ...] | None]] = {
    "cb-ants": ("cb-ants", ["robots.count=8"], None),
    "cb-ants-circle": (
        "cb-ants",
        ["robots.count=8", "leader.trajectory=circle"],
        ("forces", "top_view"),
    ),
    "p-ants": ("p-ants", [], None),
}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "images")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="coop_manip_figures_") as tmp:
        for run, (scenario, overrides, keep) in RUNS.items():
            start = time.perf_counter()
            log = Path(tmp) / f"{run}.mcap"
            simulate(load_scenario(scenario, overrides), out=log, analyse=False)
            simulated = time.perf_counter() - start
            for figure in plot_log(log, Path(tmp) / run):
                if keep is None or figure.stem in keep:
                    target = args.out / f"{run}_{RENAMED.get(figure.stem, figure.stem)}.png"
                    shutil.copyfile(figure, target)
                    print(target.relative_to(ROOT) if target.is_relative_to(ROOT) else target)
            print(
                f"  {run}: simulated in {simulated:.1f} s, plotted in "
                f"{time.perf_counter() - start - simulated:.1f} s",
                file=sys.stderr,
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
