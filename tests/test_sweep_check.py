"""`sweep --check` and sweep-plot's defaults (issue 29): a sweep whose runs miss their
criterion exits 4 with --check (0 without), the criterion column says which; sweep-plot
draws the criterion's figures by default, in the summary's units, on a log axis where the
swept values span decades."""

from __future__ import annotations

import csv
from pathlib import Path

from coop_manip.cli import sweep as sweep_cli
from coop_manip.cli.console import EXIT_MISSED
from coop_manip.view import sweep_plots

SPEC = """\
base = "l-shape"
set = ["sim.duration=6", "log.foxglove=false"]
[grid]
"object.mass" = {masses}
"""


def _sweep(tmp_path: Path, masses: str, *extra: str) -> tuple[int, Path]:
    spec = tmp_path / "spec.toml"
    spec.write_text(SPEC.format(masses=masses))
    out = tmp_path / "out"
    status = sweep_cli.main(["sweep", str(spec), "--workers", "1", "--out", str(out), *extra])
    return status, out


def _rows(out: Path) -> list[dict[str, str]]:
    with open(out / "results.csv", newline="") as f:
        return list(csv.DictReader(f))


def test_sweep_check_passes_a_sweep_that_meets_its_criteria(tmp_path, capsys) -> None:
    status, out = _sweep(tmp_path, "[2.0]", "--check")
    assert status == 0, capsys.readouterr().err
    assert [row["criterion"] for row in _rows(out)] == ["passed"]


def test_sweep_check_exits_4_when_a_run_misses(tmp_path, capsys) -> None:
    status, out = _sweep(tmp_path, "[2.0, 50.0]")
    assert status == 0  # without --check: the table was written
    rows = _rows(out)
    assert [row["criterion"] for row in rows] == ["passed", "FAILED"]
    printed = capsys.readouterr().out
    assert f"1 missed their criterion (the criterion column): {rows[1]['run_id']}" in printed
    assert "2 runs: 2 ok, 0 failed" in printed
    assert "; 1 met their criterion, 1 missed it, 0 not judged" in printed  # the closing line
    status, _ = _sweep(tmp_path, "[2.0, 50.0]", "--check")  # resumed: nothing runs again
    assert status == EXIT_MISSED == 4
    assert "check: FAILED: 1 runs missed their criterion, 0 failed" in capsys.readouterr().err

    # sweep-plot: the criterion's figures by default, each a PNG
    written = sweep_plots.plot_sweep(out)
    names = {path.name for path in written}
    assert "settled_rmse-vs-object.mass.png" in names
    assert "steady_share_error-vs-object.mass.png" in names
    assert "speed-vs-object.mass.png" not in names


def test_a_log_axis_where_the_swept_values_span_decades() -> None:
    assert sweep_plots.log_axis([10.0, 100.0, 1000.0]) and sweep_plots.log_axis([2.0, 50.0])
    assert not sweep_plots.log_axis([2.0, 4.0, 8.0]) and not sweep_plots.log_axis([0.0, 100.0])
    assert not sweep_plots.log_axis([5.0])
