"""Tests of the figures (coop_manip.evaluation.plots): PNGs that decode and show data, cut and
bad logs, the exponential fit, and the ``plot`` subcommand."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pytest
from matplotlib.image import imread

from coop_manip.cli import plot as plot_cli
from coop_manip.config.scenario import load_scenario
from coop_manip.evaluation import plots
from coop_manip.evaluation.plots import fit_exponential_rate, plot_log
from coop_manip.record.channels import VALUES
from coop_manip.record.log import LogError, LogSample, LogWriter, SceneGeometry, read_log
from coop_manip.runner.simulation import simulate

COMMON = ["forces.png", "velocity.png", "top_view.png", "consensus.png"]


@pytest.fixture(scope="module")
def logs(tmp_path_factory) -> dict[str, Path]:
    """Short CB-ANTS and P-ANTS runs (4 s: the team is moving and the followers converge)."""
    root = tmp_path_factory.mktemp("plot_logs")
    out = {}
    for name in ("cb-ants", "p-ants"):
        out[name] = root / f"{name}.mcap"
        simulate(load_scenario(name, ["sim.duration=4"]), out=out[name], analyse=False)
    return out


def pixels(path: Path) -> np.ndarray:
    image = imread(path)
    assert image.ndim == 3 and image.shape[0] > 100 and image.shape[1] > 100, image.shape
    return image[..., :3]


def share(image: np.ndarray, colour: str) -> float:
    """Fraction of pixels close to the leader's red or the followers' blue."""
    r, g, b = image[..., 0], image[..., 1], image[..., 2]
    if colour == "red":
        mask = (r > 0.7) & (g < 0.3) & (b < 0.3)
    else:
        mask = (b > 0.6) & (r < 0.3) & (g > 0.25) & (g < 0.5)
    return float(mask.mean())


def check_figure(path: Path, colour: str = "red") -> None:
    image = pixels(path)
    assert np.ptp(image.reshape(-1, 3), axis=0).max() > 0.5, f"{path.name} is blank"
    assert share(image, colour) > 1e-4, f"{path.name}: no {colour} data pixels"


def test_cb_ants_figures(logs, tmp_path):
    written = plot_log(logs["cb-ants"], tmp_path / "figs")
    assert [p.name for p in written] == COMMON
    for path in written:
        assert path.parent == tmp_path / "figs"
        check_figure(path, "blue" if path.name == "consensus.png" else "red")


def test_p_ants_figures(logs, tmp_path):
    written = plot_log(logs["p-ants"], tmp_path)
    assert [p.name for p in written] == [*COMMON, "p_ants_forces.png"]
    for path in written:
        check_figure(path, "blue" if path.name == "consensus.png" else "red")


def test_cut_log_is_plotted_as_far_as_it_goes(logs, tmp_path):
    data = logs["cb-ants"].read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(0.6 * len(data))])
    log = read_log(cut)
    assert not log.complete and len(log.robots["t"]) >= 2
    written = plot_log(cut, tmp_path / "figs")
    assert [p.name for p in written] == COMMON
    for path in written:
        pixels(path)
    title = plots._prepare(log, cut.name).title("x")
    assert f"(log cut at t = {log.robots['t'][-1]:.2f} s)" in title


@pytest.mark.parametrize("content", [b"", b"not an mcap file at all", b"\x89MCAP0\r\n" + b"\0" * 9])
def test_garbage_file_is_a_log_error(tmp_path, content):
    path = tmp_path / "bad.mcap"
    path.write_bytes(content)
    with pytest.raises(LogError) as info:
        plot_log(path, tmp_path / "figs")
    assert "\n" not in str(info.value)
    assert not (tmp_path / "figs").exists()


def geometry(n: int) -> SceneGeometry:
    return SceneGeometry(
        outline=np.array([[-0.5, -0.3], [0.5, -0.3], [0.5, 0.3], [-0.5, 0.3]]),
        thickness=0.04,
        height=0.03,
        contact_points=np.array([[0.6, 0.0], [-0.6, 0.0]])[:n],
        robot_radius=0.1,
        robot_ids=tuple(range(1, n + 1)),
    )


def sample(k: int, rng: np.random.Generator, n: int = 2) -> LogSample:
    named = dict(
        object_position=rng.normal(size=2),
        object_yaw=float(rng.normal()),
        object_velocity=rng.normal(size=2),
        object_omega=0.0,
        reference_position=rng.normal(size=2),
        reference_velocity=rng.normal(size=2),
        force_command=rng.normal(size=(n, 2)),
        force_measured=rng.normal(size=(n, 2)),
        contact_velocity=rng.normal(size=(n, 2)),
        torque_command=np.zeros(n),
        robot_position=rng.normal(size=(n, 2)),
        robot_yaw=np.zeros(n),
    )
    newer = {f.sample: np.zeros(f.shape(n)) for f in VALUES if f.sample not in named}  # 0
    return LogSample(t=0.02 * k, roles=["leader"] + ["follower"] * (n - 1), **named, **newer)


def write(path: Path, ticks: int, scenario: dict[str, str] | None = None) -> Path:
    rng = np.random.default_rng(0)
    with LogWriter(
        path, scenario=scenario or {}, model_xml="<mujoco/>", geometry=geometry(2)
    ) as writer:
        for k in range(ticks):
            writer.write(sample(k, rng))
    return path


@pytest.mark.parametrize("ticks", [0, 1])
def test_log_without_samples_is_a_value_error(tmp_path, ticks):
    path = write(tmp_path / "short.mcap", ticks)
    with pytest.raises(ValueError, match="log has no samples to plot"):
        plot_log(path, tmp_path / "figs")
    assert not (tmp_path / "figs").exists()


def test_one_tick_run_is_a_value_error(tmp_path):
    path = tmp_path / "one.mcap"
    simulate(load_scenario("cb-ants", ["sim.duration=0.01"]), out=path, analyse=False)
    assert len(read_log(path).robots["t"]) == 1
    with pytest.raises(ValueError, match="no samples"):
        plot_log(path, tmp_path / "figs")


def test_log_of_unknown_scenario_is_plotted_without_predictions(tmp_path):
    """A log without scenario metadata (another tool's) still plots, just without theory."""
    path = write(tmp_path / "foreign.mcap", 50)
    written = plot_log(path, tmp_path / "figs")
    assert [p.name for p in written] == COMMON
    for path in written:
        pixels(path)


# --- the exponential fit --------------------------------------------------------------------


def test_fit_recovers_the_rate_of_a_noisy_decay():
    rng = np.random.default_rng(1)
    t = np.linspace(0.0, 10.0, 501)
    error = np.exp(-2.0 * t) * (1.0 + 0.05 * rng.normal(size=t.size)) + 1e-5 * np.abs(
        rng.normal(size=t.size)
    )
    rate = fit_exponential_rate(t, error)
    assert rate is not None and rate == pytest.approx(2.0, rel=0.05)


def test_fit_follows_the_envelope_of_an_oscillating_decay():
    t = np.linspace(0.0, 15.0, 751)
    error = np.exp(-0.8 * t) * np.abs(np.cos(2.0 * t)) + 1e-9
    rate = fit_exponential_rate(t, error)
    assert rate is not None and rate == pytest.approx(0.8, rel=0.1)


@pytest.mark.parametrize(
    "error",
    [
        np.abs(np.random.default_rng(2).normal(size=500)),  # flat noise
        np.full(500, 0.3),  # constant
        np.exp(0.5 * np.linspace(0.0, 10.0, 500)),  # growing
        np.where(np.arange(500) < 100, 180.0, 1e-9),  # a switch, not a decay
        np.full(500, np.nan),
    ],
)
def test_fit_returns_none_without_a_clean_decay(error):
    assert fit_exponential_rate(np.linspace(0.0, 10.0, 500), error) is None


def test_fit_needs_a_few_samples():
    assert fit_exponential_rate(np.array([0.0, 1.0]), np.array([1.0, 0.1])) is None


def test_long_series_are_decimated():
    index = plots._every(100_000)
    assert len(index) <= plots.MAX_POINTS + 1
    assert index[0] == 0 and index[-1] == 99_999


# --- the plot subcommand --------------------------------------------------------------------


def parse(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="coop-manip")
    plot_cli.add_parser(parser.add_subparsers(dest="command"))
    return parser.parse_args(["plot", *argv])


def test_plot_command_prints_the_files_written(logs, tmp_path, capsys):
    source = tmp_path / "run.mcap"
    source.write_bytes(logs["p-ants"].read_bytes())
    args = parse(str(source))
    assert args.func(args) == 0
    out = capsys.readouterr().out.splitlines()
    folder = tmp_path / "run_figures"  # default: next to the log
    assert out == [str(folder / name) for name in [*COMMON, "p_ants_forces.png"]]
    assert all(Path(line).is_file() for line in out)


def test_plot_command_out_option(logs, tmp_path, capsys):
    args = parse(str(logs["cb-ants"]), "--out", str(tmp_path / "here"))
    assert plot_cli.run(args) == 0
    assert len(capsys.readouterr().out.splitlines()) == 4
    assert sorted(p.name for p in (tmp_path / "here").iterdir()) == sorted(COMMON)


@pytest.mark.parametrize("content", [None, b"", b"garbage", "short"])
def test_plot_command_errors_are_one_line(tmp_path, capsys, content):
    path = tmp_path / "bad.mcap"
    if content == "short":
        write(path, 1)
    elif content is not None:
        path.write_bytes(content)
    assert plot_cli.run(parse(str(path))) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    lines = captured.err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("coop-manip: error: "), captured.err
    assert str(path) in lines[0] or "bad.mcap" in lines[0]
