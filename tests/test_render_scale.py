"""Videos that read at any scale (issue 29): force arrows scaled to the object (or as
--arrow-scale gives), the simulated time on each frame, `render`'s --arrow-scale option.
Small frames, short runs: tests/test_render.py's way."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from coop_manip.cli import render as render_cli
from coop_manip.config.scenario import load_scenario
from coop_manip.record.log import read_log
from coop_manip.runner.simulation import simulate
from coop_manip.view import render


def _backend() -> str | None:
    chosen = os.environ.get("MUJOCO_GL", "").strip().lower()
    return chosen or next((b for b in render.BACKENDS if render._probe_backend(b)), None)


needs_gl = pytest.mark.skipif(_backend() is None, reason="no offscreen OpenGL")


pytestmark = pytest.mark.usefixtures("gl_environment_restored")


@pytest.fixture(scope="module")
def heavy_log(tmp_path_factory):
    """The L-shape at 50 kg: ~50 N shares, which 0.05 m per N drew 2.4 m long."""
    path = tmp_path_factory.mktemp("scale") / "l50.mcap"
    scenario = load_scenario("l-shape", ["object.mass=50", "sim.duration=1"])
    simulate(scenario, out=path, analyse=False)
    return read_log(path)


def test_the_largest_force_is_half_the_objects_radius(heavy_log) -> None:
    replay = render.LogReplay(heavy_log)
    scale = replay.object_arrow_scale()
    largest = float(np.percentile(replay.force_magnitudes, 99))
    assert scale * largest == pytest.approx(render.ARROW_OBJECT_FRACTION * replay.object_radius)
    assert scale * largest < 1.0 and scale < render.FORCE_ARROW_SCALE


@needs_gl
def test_the_arrows_follow_the_object_or_the_given_scale(heavy_log) -> None:
    with render.LogRenderer(heavy_log, width=320, height=240) as scaled:
        replay = scaled.replay
        largest = float(np.percentile(replay.force_magnitudes, 99))
        base = replay.object_arrow_scale()
        # lengthened for the small frame's sake, the largest never past the object's radius
        assert base <= scaled.arrow_scale <= base / render.ARROW_OBJECT_FRACTION * (1 + 1e-12)
        assert scaled.arrow_scale * largest <= replay.object_radius * (1 + 1e-12)
    with render.LogRenderer(heavy_log, width=64, height=48, arrow_scale=0.001) as given:
        assert given.arrow_scale == 0.001  # kept as given, even where it is a pixel long
    with pytest.raises(render.RenderInputError, match="positive"):
        render.LogRenderer(heavy_log, width=64, height=48, arrow_scale=-1.0)


@needs_gl
def test_each_frame_shows_its_time(heavy_log) -> None:
    t = 0.5
    shown = render.render_frame(heavy_log, t, width=160, height=120)
    plain = render.render_frame(heavy_log, t, width=160, height=120, overlay=False)
    differ = np.any(shown != plain, axis=2)
    rows, cols = np.nonzero(differ)
    assert differ.sum() > 50  # the text and its box
    assert rows.max() < 30 and cols.max() < 100  # in the top left corner only
    assert (shown[0:2, 0:8] == 20).all()  # the dark box


def test_render_takes_an_arrow_scale(capsys) -> None:
    import argparse

    parser = argparse.ArgumentParser()
    render_cli.add_parser(parser.add_subparsers())
    args = parser.parse_args(["render", "cb-ants", "--arrow-scale", "0.02"])
    assert args.arrow_scale == 0.02
    with pytest.raises(SystemExit):
        parser.parse_args(["render", "cb-ants", "--arrow-scale", "0"])
    assert "expected m per N within [1e-09, 1000]" in capsys.readouterr().err


@pytest.mark.parametrize("scenario", ["cb-ants", "l-shape"])
def test_the_arrows_ride_just_above_the_slab_whatever_its_mesh_frame(
    tmp_path: Path, scenario: str
) -> None:
    """The slab's half thickness is its vertical extent, not its bounding box's z in its own
    frame: MuJoCo turns a mesh (the L-shape) to its principal axes, where that z lay in the
    floor's plane and the L's arrows floated 0.78 m above the floor."""
    from coop_manip.view.render import ARROW_LIFT, LogRenderer

    out = tmp_path / "run.mcap"
    simulate(load_scenario(scenario, ["sim.duration=0.1"]), out=out)
    log = read_log(out)
    replay = LogRenderer(log, width=32, height=24).replay
    half = float(log.scenario["object.thickness"]) / 2.0
    assert replay.slab_half_thickness == pytest.approx(half, rel=1e-6)
    assert replay.arrow_height <= replay.object_height + max(half, 0.04) + ARROW_LIFT + 1e-9


def test_a_signal_inside_a_ctypes_call_still_ends_render_as_terminated(
    tmp_path: Path, capsys, monkeypatch
) -> None:
    """SIGTERM's exception raised inside a ctypes call comes out as ctypes.ArgumentError
    ("argument 3: Terminated: 15"): render still ends as terminated (143, one line), not
    as a failure (exit 1)."""
    import ctypes
    import signal

    from coop_manip import common

    monkeypatch.setattr(common, "_RECEIVED", [])
    handlers = {n: signal.getsignal(n) for n in (signal.SIGINT, signal.SIGTERM)}

    def stopped(args, progress):
        try:
            common._interrupted_once(signal.SIGTERM, None)  # the handler, as a signal calls it
        except common.Terminated as error:
            raise ctypes.ArgumentError(f"argument 3: Terminated: {error}") from None

    monkeypatch.setattr(render_cli, "_run", stopped)
    try:
        from coop_manip.cli.main import main

        status = main(["render", "cb-ants", "--out", str(tmp_path / "x.mp4")])
    finally:
        for number, handler in handlers.items():
            signal.signal(number, handler)
    assert status == 143
    assert capsys.readouterr().err.strip().endswith("terminated; no video written")
