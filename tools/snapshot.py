"""Render one frame of a scenario mid-run to a PNG (the README's picture).

    MUJOCO_GL=egl python tools/snapshot.py cb-ants docs/images/cb-ants.png --set robots.count=8

Runs the scenario's closed loop up to `--at` seconds, then renders the scene with MuJoCo's
offscreen renderer from a camera that looks at the object (PNG written by
coop_manip.view.render.write_png).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import mujoco

from coop_manip.agents.sensing import sense
from coop_manip.agents.team import Team
from coop_manip.config.scenario import load_scenario
from coop_manip.runner.simulation import actuate
from coop_manip.view.render import write_png
from coop_manip.world.scene import build_scene


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenario")
    parser.add_argument("out", type=Path)
    parser.add_argument("--at", type=float, default=6.0, help="simulated time of the frame, s")
    parser.add_argument("--set", action="append", default=[], dest="overrides")
    parser.add_argument("--size", default="800x480", help="WIDTHxHEIGHT")
    args = parser.parse_args()
    scenario = load_scenario(args.scenario, args.overrides)
    scene = build_scene(scenario)
    model, data = scene.model, mujoco.MjData(scene.model)
    scene.reset(data)
    controllers = Team(scenario, scene)
    while data.time < args.at:
        actuate(scene, data, controllers.control(data.time, sense(scene, data)))
        mujoco.mj_step(model, data)
    width, height = (int(v) for v in args.size.split("x"))
    camera = mujoco.MjvCamera()
    camera.lookat[:] = [*data.qpos[scene.indices.object_qpos[:2]], 0.0]
    camera.distance, camera.azimuth, camera.elevation = 2.4, 125.0, -32.0
    textured = mujoco.MjModel.from_xml_string(scene.xml)  # Scene.model has no textures
    with mujoco.Renderer(textured, height, width) as renderer:
        renderer.update_scene(data, camera)
        image = renderer.render()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_png(args.out, image)
    print(args.out)


if __name__ == "__main__":
    main()
