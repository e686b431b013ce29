"""Rendering of run logs (coop_manip.view.render) and the Foxglove layout
(docs/foxglove-layout.json)."""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import imageio.v3 as imageio_v3
import numpy as np
import pytest
import sessions
from sessions import first_messages, layout_leaves, resolve

from coop_manip.cli import render as render_cli
from coop_manip.config.scenario import load_scenario
from coop_manip.record.log import read_log
from coop_manip.runner.simulation import simulate
from coop_manip.view import render

ROOT = Path(__file__).resolve().parent.parent
LAYOUT = ROOT / "docs" / "foxglove-layout.json"
W, H = 160, 120


def _backend_or_none() -> str | None:
    """The backend render.choose_gl_backend would pick (without setting MUJOCO_GL here)."""
    chosen = os.environ.get("MUJOCO_GL", "").strip().lower()
    if chosen:
        return chosen
    return next((b for b in render.BACKENDS if render._probe_backend(b)), None)


BACKEND = _backend_or_none()
needs_gl = pytest.mark.skipif(
    BACKEND is None, reason=f"no offscreen OpenGL: {render.NO_BACKEND_MESSAGE}"
)
needs_encoder = pytest.mark.skipif(
    render.mp4_encoder() is None, reason="no MP4 encoder (imageio-ffmpeg)"
)


pytestmark = pytest.mark.usefixtures("gl_environment_restored")


def read_png(path: Path) -> np.ndarray:
    """Decode a frame: an 8-bit RGB PNG."""
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    image = imageio_v3.imread(path)
    assert image.dtype == np.uint8 and image.ndim == 3 and image.shape[2] == 3
    return image


@pytest.fixture(scope="module")
def cb_log(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("render") / "cb-ants.mcap"
    simulate(load_scenario("cb-ants", ["sim.duration=1"]), out=path, analyse=False)
    return path


@pytest.fixture(scope="module")
def frames(cb_log, tmp_path_factory) -> Path:
    if BACKEND is None:
        pytest.skip(f"no offscreen OpenGL: {render.NO_BACKEND_MESSAGE}")
    out = tmp_path_factory.mktemp("frames") / "png"
    assert render.render_log(cb_log, out, width=W, height=H, fps=25) == out
    return out


def slab_mask(image: np.ndarray) -> np.ndarray:
    """Pixels of the slab's orange (rgba 0.85 0.6 0.3, lit): red > green > blue, warm."""
    r, g, b = (image[..., k].astype(int) for k in range(3))
    return (r > 150) & (r - g > 25) & (g - b > 40)


def leader_mask(image: np.ndarray) -> np.ndarray:
    """Pixels of the leader's red (chassis and arrow)."""
    r, g, b = (image[..., k].astype(int) for k in range(3))
    return (r > 120) & (g < 90) & (b < 90)


# --------------------------------------------------------------------------------------------
# Rendering


@needs_gl
def test_png_frames_show_the_scene(frames, cb_log):
    names = sorted(p.name for p in frames.iterdir())
    assert names == [f"frame_{k:05d}.png" for k in range(26)]  # 1 s at 25 fps, both ends
    for name in (names[0], names[-1]):
        image = read_png(frames / name)
        assert image.shape == (H, W, 3)
        assert len(np.unique(image.reshape(-1, 3), axis=0)) > 100
        centre = image[H // 3 : 2 * H // 3, W // 3 : 2 * W // 3]
        assert slab_mask(centre).mean() > 0.5  # the tracking camera looks at the slab
        floor = image[-10:]  # the bottom rows: floor only
        assert slab_mask(floor).mean() == 0.0
        assert leader_mask(image).sum() > 20  # the leader's chassis (and arrow)
        assert leader_mask(floor).sum() == 0


def test_write_png_is_lossless_and_refuses_other_shapes(tmp_path):
    image = np.random.default_rng(7).integers(0, 256, size=(24, 32, 3), dtype=np.uint8)
    write = render.write_png
    write(tmp_path / "a.png", image, level=3)
    np.testing.assert_array_equal(read_png(tmp_path / "a.png"), image)
    with pytest.raises(ValueError, match=r"\(H, W, 3\)"):
        write(tmp_path / "b.png", image[..., 0])


@needs_gl
def test_rerender_into_a_directory_removes_stale_frames(cb_log, tmp_path):
    out = tmp_path / "frames"
    out.mkdir()
    (out / "frame_00099.png").write_bytes(b"old")
    (out / "notes.txt").write_text("keep")
    render.render_log(cb_log, out, width=32, height=24, fps=2)
    assert sorted(p.name for p in out.iterdir()) == [
        "frame_00000.png",
        "frame_00001.png",
        "frame_00002.png",
        "notes.txt",
    ]


@needs_gl
def test_force_arrows_are_drawn(cb_log, tmp_path, monkeypatch):
    log = read_log(cb_log)
    t = float(log.robots["t"][-1])
    with_arrows = render.render_frame(log, t, width=2 * W, height=2 * H)
    monkeypatch.setattr(render, "MIN_ARROW", math.inf)  # no arrow is long enough
    without = render.render_frame(log, t, width=2 * W, height=2 * H)
    arrows = np.any(np.abs(with_arrows.astype(int) - without) > 30, axis=2)
    assert arrows.sum() > 40
    r, g, b = (with_arrows[..., k].astype(int) for k in range(3))
    assert (arrows & leader_mask(with_arrows)).sum() > 5  # the leader's arrow is red
    assert (arrows & (b > 150) & (r < 90) & (b - g > 60)).sum() > 15  # the followers' blue


@needs_gl
def test_a_small_fixed_view_frames_the_team_and_its_arrows(tmp_path, monkeypatch):
    """The fixed camera over the default 4 m line at 320 x 240: the view fits what is drawn
    (the slab's corners and the robots with their arrows), and each follower's arrow is at
    least ARROW_LENGTH_PIXELS long at the median force: at least that many pixels each
    (at 0.05 m per N they were 17 pixels for the three together)."""
    path = tmp_path / "line.mcap"
    simulate(load_scenario("cb-ants"), out=path, analyse=False)
    log = read_log(path)
    t = float(log.robots["t"][-1]) / 2
    with render.LogRenderer(log, width=320, height=240, camera="fixed") as fixed:
        drawn = fixed.render(t)
        footprint = fixed.replay.footprint(fixed.arrow_scale)
        assert fixed.arrow_scale > render.FORCE_ARROW_SCALE  # the small frame lengthened them
    span = footprint.max(axis=0) - footprint.min(axis=0)
    path_length = np.ptp(log.object["position"][:, 0])
    assert path_length + 1.0 <= span[0] < path_length + 1.0 + 2 * 0.72  # slab 1 m; team 0.72 m
    monkeypatch.setattr(render, "MIN_ARROW", math.inf)
    without = render.render_frame(log, t, width=320, height=240, camera="fixed")
    arrows = np.any(np.abs(drawn.astype(int) - without) > 30, axis=2)
    followers = len(log.robots["id"]) - 1
    assert arrows.sum() >= followers * render.ARROW_LENGTH_PIXELS


@needs_gl
@needs_encoder
def test_mp4(cb_log, tmp_path):
    imageio = pytest.importorskip("imageio.v2")
    out = tmp_path / "video" / "run.mp4"
    assert render.render_log(cb_log, out, width=W, height=H, fps=25) == out
    assert out.stat().st_size > 2000
    assert [p.name for p in out.parent.iterdir()] == ["run.mp4"]  # no partial file left
    with imageio.get_reader(out, format="FFMPEG") as reader:
        meta = reader.get_meta_data()
        assert meta["codec"] == "h264"
        assert tuple(meta["size"]) == (W, H)
        frame = reader.get_data(5)
        assert reader.count_frames() == 26
    assert frame.shape == (H, W, 3)
    assert slab_mask(frame[H // 3 : 2 * H // 3, W // 3 : 2 * W // 3]).mean() > 0.5


@needs_gl
def test_mp4_without_encoder_writes_frames_and_says_so(cb_log, tmp_path, monkeypatch):
    monkeypatch.setattr(render, "mp4_encoder", lambda: None)
    with pytest.warns(render.RenderWarning, match="no MP4 encoder"):
        out = render.render_log(cb_log, tmp_path / "run.mp4", width=32, height=24, fps=2)
    assert out == tmp_path / "run"
    assert len(list(out.glob("frame_*.png"))) == 3


def test_bad_outputs_and_options(cb_log, tmp_path):
    with pytest.raises(render.RenderInputError, match=r"FILE\.mp4 or a directory"):
        render.render_log(cb_log, tmp_path / "x.avi", width=W, height=H)
    with pytest.raises(render.RenderInputError, match="camera"):
        render.render_log(cb_log, tmp_path / "d", camera="orbit")
    with pytest.raises(render.RenderInputError, match="frame size"):
        render.render_log(cb_log, tmp_path / "d", width=0)
    with pytest.raises(render.RenderInputError, match="not an MCAP"):
        (tmp_path / "junk.mcap").write_bytes(b"junk")
        render.render_log(tmp_path / "junk.mcap", tmp_path / "d")


@needs_gl
@needs_encoder
def test_odd_size_mp4_is_refused(cb_log, tmp_path):
    with pytest.raises(render.RenderInputError, match="even width and height"):
        render.render_log(cb_log, tmp_path / "x.mp4", width=161, height=120)


def test_replayed_robots_are_where_the_log_says(cb_log):
    log = read_log(cb_log)
    replay = render.LogReplay(log)
    data = replay.data
    for k in (0, len(log.robots["t"]) // 2, len(log.robots["t"]) - 1):
        replay.set_time(float(log.robots["t"][k]))
        np.testing.assert_allclose(
            data.xpos[replay.robot_body, :2], log.robots["position"][k], atol=1e-6
        )
        np.testing.assert_allclose(
            data.qpos[replay.robot_qpos[:, 2]], log.robots["yaw"][k], atol=1e-9
        )
        np.testing.assert_allclose(
            data.xpos[replay.object_body, :2], log.object["position"][k], atol=1e-6
        )
        # the replayed wrists sit at the object's contact points (the welds held in the run)
        contacts = [replay.model.site(f"contact{i}").id for i in range(1, replay.robot_count + 1)]
        np.testing.assert_allclose(
            data.site_xpos[replay.attachment, :2], data.site_xpos[contacts, :2], atol=1e-3
        )


def test_replay_interpolates_between_ticks_and_samples_frames(cb_log):
    log = read_log(cb_log)
    replay = render.LogReplay(log)
    t, pos = log.robots["t"], log.robots["position"]
    mid = (t[10] + t[11]) / 2.0
    replay.set_time(mid)
    np.testing.assert_allclose(
        replay.data.xpos[replay.robot_body, :2], (pos[10] + pos[11]) / 2.0, atol=1e-6
    )
    np.testing.assert_allclose(replay.times(25), np.arange(26) / 25.0, atol=1e-12)
    assert len(replay.times(7)) == 8  # 0 .. 1 s every 1/7 s
    state = replay.set_time(0.5)
    assert state.leader.tolist() == [True, False, False, False]
    assert state.force.shape == (4, 2)


def test_replay_needs_the_model(cb_log):
    log = read_log(cb_log)
    log.model_xml = None
    with pytest.raises(render.RenderInputError, match=r"model\.xml"):
        render.LogReplay(log)


@needs_gl
def test_cameras(cb_log):
    log = read_log(cb_log)
    with render.LogRenderer(log, width=W, height=H, camera="fixed") as fixed:
        lookat = fixed.camera.lookat.copy()
        image = fixed.render(float(log.robots["t"][-1]))
        np.testing.assert_array_equal(fixed.camera.lookat, lookat)  # it does not move
        assert (fixed.camera.azimuth, fixed.camera.elevation) == (90.0, render.FIXED_ELEVATION)
    assert slab_mask(image).sum() > 50
    assert leader_mask(image).sum() > 5
    with render.LogRenderer(log, width=W, height=H, camera="track") as track:
        for t in (0.0, 1.0):
            track.render(t)
            centre = track.replay.data.xpos[track.replay.object_body]
            np.testing.assert_allclose(track.camera.lookat, centre)
        assert track.camera.distance == pytest.approx(render.TRACK_DISTANCE * 0.72)


@pytest.mark.parametrize(("azimuth", "elevation", "aspect"), [(90, -55, 4 / 3), (120, -35, 0.5)])
def test_fit_distance_just_fits_the_points(azimuth, elevation, aspect):
    rng = np.random.default_rng(1)
    points = rng.uniform(-1, 1, (40, 3)) * [3.0, 1.0, 0.1]
    half_fovy = math.radians(45) / 2
    distance = render._fit_distance(points, azimuth, elevation, half_fovy, aspect)
    a, e = math.radians(azimuth), math.radians(elevation)
    forward = np.array([math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), math.sin(e)])
    up = np.array([-math.sin(e) * math.cos(a), -math.sin(e) * math.sin(a), math.cos(e)])
    right = np.cross(forward, up)
    depth = points @ forward + distance
    x = points @ right / (depth * math.tan(half_fovy) * aspect)
    y = points @ up / (depth * math.tan(half_fovy))
    extreme = np.maximum(np.abs(x), np.abs(y))
    assert extreme.max() == pytest.approx(1.0)  # in view, and one point on the border


# --------------------------------------------------------------------------------------------
# OpenGL backend


@needs_gl
def test_choose_gl_backend_works_here():
    chosen = render.choose_gl_backend()
    assert chosen == BACKEND == os.environ["MUJOCO_GL"]
    assert render._probe_backend(chosen)  # a real offscreen context and MuJoCo GL context


def test_choose_gl_backend_probes_egl_first(monkeypatch):
    monkeypatch.delenv("MUJOCO_GL", raising=False)
    tried = []
    monkeypatch.setattr(render, "_probe_backend", lambda b: tried.append(b) or b == "osmesa")
    monkeypatch.setattr(render, "_sync_mujoco_gl", lambda b: None)
    assert render.choose_gl_backend() == "osmesa"
    assert tried == ["egl", "osmesa"]
    assert os.environ["MUJOCO_GL"] == "osmesa"


def test_choose_gl_backend_keeps_mujoco_gl(monkeypatch):
    monkeypatch.setenv("MUJOCO_GL", "osmesa")
    monkeypatch.setattr(render, "_probe_backend", lambda b: pytest.fail("probed"))
    monkeypatch.setattr(render, "_sync_mujoco_gl", lambda b: None)
    assert render.choose_gl_backend() == "osmesa"


def test_no_backend_is_one_clear_line(monkeypatch, cb_log, tmp_path, capsys):
    monkeypatch.delenv("MUJOCO_GL", raising=False)
    monkeypatch.setattr(render, "_probe_backend", lambda b: False)
    with pytest.raises(render.RenderError) as caught:
        render.choose_gl_backend()
    assert str(caught.value) == render.NO_BACKEND_MESSAGE
    assert render.NO_BACKEND_MESSAGE == (
        "no OpenGL backend for offscreen rendering (tried egl, osmesa): install Mesa's EGL "
        "(libegl1) or libosmesa6, or set MUJOCO_GL"
    )
    args = _parse(["render", str(cb_log), "--out", str(tmp_path / "x.mp4")])
    assert args.func(args) == 1
    out, err = capsys.readouterr()
    assert out == ""
    assert err == f"coop-manip: error: {render.NO_BACKEND_MESSAGE}\n"
    assert not (tmp_path / "x.mp4").exists()


@needs_gl
def test_probe_is_a_real_context():
    assert render._probe_backend(BACKEND)
    assert not render._probe_backend("no-such-backend")


@needs_gl
def test_backend_is_chosen_in_a_fresh_process(cb_log, tmp_path):
    """Without MUJOCO_GL, after MuJoCo was imported (it then picks glfw), rendering works."""
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
    code = (
        "import sys, mujoco\n"
        "from coop_manip.view import render\n"
        "image = render.render_frame(sys.argv[1], 0.5, width=64, height=48)\n"
        "print(render.os.environ['MUJOCO_GL'], image.shape, int(image.std() > 5))\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code, str(cb_log)],
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == [BACKEND, "(48,", "64,", "3)", "1"]


# --------------------------------------------------------------------------------------------
# Command line


def _parse(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="coop-manip")
    render_cli.add_parser(parser.add_subparsers(dest="command", required=True))
    return parser.parse_args(argv)


@needs_gl
def test_cli_renders_a_log(cb_log, tmp_path, capsys):
    out = tmp_path / "frames"
    args = _parse(["render", str(cb_log), "--out", str(out), "--fps", "5", "--size", "48x32"])
    assert args.func(args) == 0
    assert capsys.readouterr().out == f"{out}\n"
    assert len(list(out.glob("frame_*.png"))) == 6
    assert read_png(out / "frame_00000.png").shape == (32, 48, 3)
    # frames exist now: refused without --force, then overwritten with it
    assert args.func(args) == 2
    assert "refusing to overwrite" in capsys.readouterr().err
    args = _parse(["render", str(cb_log), "--out", str(out), "--fps", "2", "--size", "48x32", "-f"])
    assert args.func(args) == 0
    assert len(list(out.glob("frame_*.png"))) == 3


@needs_gl
def test_cli_renders_a_scenario(tmp_path, capsys):
    out = tmp_path / "p"
    argv = ["render", "p-ants", "--set", "sim.duration=0.2", "--out", str(out)]
    args = _parse([*argv, "--fps", "10", "--size", "32x24", "--camera", "fixed"])
    assert args.func(args) == 0
    assert capsys.readouterr().out == f"{out}\n"
    assert len(list(out.glob("frame_*.png"))) == 3


def test_cli_default_outputs(cb_log, tmp_path, monkeypatch):
    """Named as `run` names a log: a scenario's video `runs/NAME-DIGEST.mp4`, so that two
    scenarios of one name never collide; where it exists, the next free -2 (--force: the
    same name again); a log's video beside it."""
    args = _parse(["render", str(cb_log)])
    assert render_cli._default_out(args) == cb_log.with_suffix(".mp4")
    monkeypatch.chdir(tmp_path)
    args = _parse(["render", "p-ants", "--seed", "3"])
    scenario = load_scenario("p-ants", seed=3)
    first = Path(f"runs/p-ants-{scenario.digest()[:8]}.mp4")
    assert render_cli._default_out(args, scenario) == first
    other = load_scenario("p-ants", ["robots.count=6"], seed=3)
    assert render_cli._default_out(args, other) != first
    first.parent.mkdir()
    first.write_bytes(b"")
    assert render_cli._default_out(args, scenario) == first.with_name(first.stem + "-2.mp4")
    forced = _parse(["render", "p-ants", "--seed", "3", "--force"])
    assert render_cli._default_out(forced, scenario) == first
    assert (args.fps, args.size, args.camera, args.force) == (25.0, (640, 480), "track", False)
    assert args.arrow_scale is None


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["render", "missing.mcap"], "no such log: missing.mcap"),
        (["render", "nope"], "nope"),
        (["render", "cb-ants", "--set", "robots.count=zero"], "robots.count"),
        (["render", "LOG", "--set", "robots.count=3"], "--set and --seed apply to a scenario"),
        (["render", "LOG", "--out", "x.avi"], "FILE.mp4 or a directory"),
        (["render", "JUNK"], "not an MCAP file"),
    ],
)
def test_cli_bad_input_is_one_line_exit_2(argv, message, cb_log, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "junk.mcap").write_bytes(b"junk")
    argv = [{"LOG": str(cb_log), "JUNK": str(tmp_path / "junk.mcap")}.get(a, a) for a in argv]
    args = _parse(argv)
    assert args.func(args) == 2
    out, err = capsys.readouterr()
    assert out == ""
    assert err.startswith("coop-manip: error: ")
    assert err.count("\n") == 1
    assert message in err


@pytest.mark.parametrize("option", [["--size", "640"], ["--size", "0x10"], ["--fps", "0"]])
def test_cli_usage_errors(option, capsys):
    with pytest.raises(SystemExit) as caught:
        _parse(["render", "cb-ants", *option])
    assert caught.value.code == 2
    assert "coop-manip render: error: argument" in capsys.readouterr().err


# --------------------------------------------------------------------------------------------
# Foxglove layout


def test_foxglove_layout_references_exist_in_a_real_log(cb_log):
    layout = json.loads(LAYOUT.read_text())
    assert set(layout) >= {"configById", "layout", "globalVariables", "userNodes"}
    panels = layout["configById"]
    assert sorted(layout_leaves(layout["layout"])) == sorted(panels)
    messages = first_messages(cb_log)
    frames = {"world"} | {tf["child_frame_id"] for tf in messages["/tf"]["transforms"]}
    kinds = sorted(panel_id.split("!")[0] for panel_id in panels)
    assert kinds == ["3D", "Plot", "Plot", "Plot", "RawMessages"]
    plotted = []
    for panel_id, config in panels.items():
        kind = panel_id.split("!")[0]
        if kind == "3D":
            assert config["followTf"] == "object"
            assert config["followTf"] in frames
            assert config["topics"]["/scene"]["visible"] is True
            for topic in config["topics"]:
                assert topic in messages, topic
            for key in config["transforms"]:
                assert key.removeprefix("frame:") in frames, key
            for layer in config["layers"].values():
                assert layer.get("frameId", "world") in frames
        elif kind == "Plot":
            assert config["xAxisVal"] == "timestamp"
            for series in config["paths"]:
                value = resolve(series["value"], messages)
                assert isinstance(value, float | int) and not isinstance(value, bool)
                plotted.append(series["value"])
        elif kind == "RawMessages":
            assert config["topicPath"] == "/robots/state"
            assert isinstance(resolve(config["topicPath"], messages), dict)
    forces = {p for p in plotted if p.startswith("/robots/state.force_measured.")}
    assert {f"/robots/state.force_measured.x[{i}]" for i in range(4)} <= forces
    assert {
        "/object/state.velocity.x",
        "/object/state.velocity.y",
        "/leader/reference.velocity.x",
        "/leader/reference.velocity.y",
    } <= set(plotted)


def test_resolve_rejects_missing_paths(cb_log):
    messages = first_messages(cb_log)
    assert resolve("/robots/state.force_measured.x[3]", messages) == pytest.approx(
        messages["/robots/state"]["force_measured"]["x"][3]
    )
    for bad in ("/robots/state.force_measured.x[4]", "/robots/state.nope", "/nope.x"):
        with pytest.raises(AssertionError):
            resolve(bad, messages)


def test_a_backend_mujoco_cannot_load_is_one_line_exit_1(cb_log, tmp_path):
    env = dict(os.environ, MUJOCO_GL="no-such-backend")
    code = (
        "import sys, argparse\n"
        "from coop_manip.cli import render\n"
        "p = argparse.ArgumentParser(prog='coop-manip')\n"
        "render.add_parser(p.add_subparsers(dest='command'))\n"
        "args = p.parse_args(['render', sys.argv[1], '--out', sys.argv[2]])\n"
        "sys.exit(args.func(args))\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code, str(cb_log), str(tmp_path / "x")],
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert done.returncode == 1
    assert done.stdout == ""
    lines = done.stderr.splitlines()
    assert len(lines) == 1
    assert lines[0].startswith(
        "coop-manip: error: MuJoCo cannot load its OpenGL backend (MUJOCO_GL=no-such-backend)"
    )
    assert not (tmp_path / "x").exists()


@needs_gl
@needs_encoder
@pytest.mark.parametrize(
    ("signals", "status", "what"),
    [((signal.SIGTERM,), 143, "terminated"), ((signal.SIGINT, signal.SIGINT), 130, "interrupted")],
)
def test_render_under_signals_leaves_nothing(cb_log, tmp_path, signals, status, what):
    """SIGTERM, or Ctrl-C twice (to the whole process group, as a terminal sends it, ffmpeg
    included), while an MP4 is being encoded: one line, the signal's status, and nothing
    left: no partial video, no process."""
    out = tmp_path / "x.mp4"
    command = [sys.executable, "-m", "coop_manip", "render", str(cb_log), "--out", str(out)]
    process = sessions.start([*command, "--fps", "200", "--size", "320x240"])
    deadline = time.monotonic() + 120
    while not list(tmp_path.glob(".x.*.partial.mp4")) and time.monotonic() < deadline:
        if process.poll() is not None:
            pytest.fail(f"render ended before encoding: {process.communicate()}")
        time.sleep(0.01)
    time.sleep(0.2)  # well into the frames
    for number in signals:
        os.killpg(process.pid, number)
        time.sleep(0.01)
    err, left = sessions.finish(process)
    assert process.returncode == status, err
    assert err.strip().splitlines() == [f"coop-manip: {what}; no video written"], err
    assert list(tmp_path.iterdir()) == [] and left == []
