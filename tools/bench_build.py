"""How long each way of composing an N-robot scene takes (scene text + compiled model).

    python tools/bench_build.py --counts 50,100,200,1000 --timeout 60

Three ways to put N copies of models/robot/holonomic_robot.xml into models/cb_ants/scene.xml,
each welded to a contact site on the slab, then get the scene's XML and a compiled MjModel:
  text     what coop_manip.world.scene does: ElementTree copies of the robot's MJCF, compiled with
           MjModel.from_xml_string (the whole build_scene, object shaping included);
  mjspec   MjSpec.attach of the robot spec once per robot, MjSpec.compile and MjSpec.to_xml;
  pymjcf   dm_control's PyMJCF: RootElement.attach of a fresh robot element per robot,
           to_xml_string and MjModel.from_xml_string.
Each method runs in a subprocess with a time limit; a method that exceeds it at some N is not
tried at larger N. Prints seconds per method and N.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

MODELS = Path(__file__).resolve().parent.parent / "models"


def build_text(count: int) -> float:
    from coop_manip.config.scenario import load_scenario
    from coop_manip.world.scene import build_scene, piano_for

    scenario = load_scenario("cb-ants", piano_for(count, 0.01))
    start = time.perf_counter()
    build_scene(scenario)
    return time.perf_counter() - start


def build_mjspec(count: int) -> float:
    import mujoco

    start = time.perf_counter()
    spec = mujoco.MjSpec.from_file(str(MODELS / "cb_ants" / "scene.xml"))
    robot = mujoco.MjSpec.from_file(str(MODELS / "robot" / "holonomic_robot.xml"))
    spec.copy_during_attach = True
    body = spec.body("object")
    for i in range(count):
        frame = spec.worldbody.add_frame(pos=[0.6 + 0.01 * i, 0.0, 0.03])
        spec.attach(robot, prefix=f"robot{i}/", frame=frame)
        body.add_site(name=f"contact{i}", pos=[0.5, 0.0, 0.0])
        spec.add_equality(
            type=mujoco.mjtEq.mjEQ_WELD,
            objtype=mujoco.mjtObj.mjOBJ_SITE,
            name1=f"robot{i}/attachment",
            name2=f"contact{i}",
        )
    spec.compile()
    spec.to_xml()
    return time.perf_counter() - start


def build_pymjcf(count: int) -> float:
    import mujoco
    from dm_control import mjcf

    start = time.perf_counter()
    root = mjcf.from_path(str(MODELS / "cb_ants" / "scene.xml"))
    body = root.find("body", "object")
    for i in range(count):
        robot = mjcf.from_path(str(MODELS / "robot" / "holonomic_robot.xml"))
        robot.model = f"robot{i}"
        frame = root.attach(robot)
        frame.pos = [0.6 + 0.01 * i, 0.0, 0.03]
        contact = body.add("site", name=f"contact{i}", pos=[0.5, 0.0, 0.0])
        root.equality.add("weld", site1=robot.find("site", "attachment"), site2=contact)
    xml = root.to_xml_string()
    mujoco.MjModel.from_xml_string(xml, root.get_assets())
    return time.perf_counter() - start


METHODS = {"text": build_text, "mjspec": build_mjspec, "pymjcf": build_pymjcf}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--counts", default="50,100,200,1000")
    parser.add_argument("--timeout", type=float, default=60.0, help="seconds per build")
    parser.add_argument("--method", help=argparse.SUPPRESS)
    parser.add_argument("--count", type=int, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.method:  # child process: one build
        print(METHODS[args.method](args.count))
        return
    counts = [int(c) for c in args.counts.split(",")]
    print(f"{'N':>6} " + " ".join(f"{m:>10}" for m in METHODS))
    gave_up: set[str] = set()
    for count in counts:
        cells = []
        for method in METHODS:
            if method in gave_up:
                cells.append(f"{'-':>10}")
                continue
            try:
                done = subprocess.run(
                    [sys.executable, __file__, "--method", method, "--count", str(count)],
                    capture_output=True,
                    text=True,
                    timeout=args.timeout,
                    check=True,
                )
                cells.append(f"{float(done.stdout.split()[-1]):9.2f}s")
            except subprocess.TimeoutExpired:
                cells.append(f">{args.timeout:8.0f}s")
                gave_up.add(method)
            except subprocess.CalledProcessError as error:
                cells.append(f"{'error':>10}")
                gave_up.add(method)
                print(f"{method} failed: {error.stderr.strip().splitlines()[-1]}", file=sys.stderr)
        print(f"{count:6d} " + " ".join(cells), flush=True)


if __name__ == "__main__":
    main()
