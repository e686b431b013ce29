"""What a log costs per tick: writing, bytes on disk, reading back (docs/log-format.md).

    python tools/log_cost.py                  # N = 4 and 1000, Foxglove channels on and off
    python tools/log_cost.py --counts 4,64 --ticks 500 --markdown

Synthetic smooth data (a team moving along a line with small oscillations), written through
`LogWriter` and read back through `read_log`, in this one process; best of --repeats. Not a
test: nothing is asserted.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from coop_manip.record.channels import VALUES
from coop_manip.record.log import LogSample, LogWriter, SceneGeometry, read_log


def samples(n: int, ticks: int, rate: float) -> list[LogSample]:
    """A smooth run: the object moves along x, every robot's readings oscillate slowly."""
    angles = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    ring = np.column_stack([np.cos(angles), np.sin(angles)])
    out = []
    for k in range(ticks):
        t = k / rate
        wobble = 0.01 * np.sin(t + angles)[:, None]
        named = dict(
            object_position=np.array([0.2 * t, 0.0]),
            object_yaw=0.01 * np.sin(t),
            object_velocity=np.array([0.2, 0.0]),
            object_omega=0.01 * np.cos(t),
            reference_position=np.array([0.2 * t, 0.0]),
            reference_velocity=np.array([0.2, 0.0]),
            force_command=np.array([1.45, 0.0]) + wobble,
            force_measured=np.array([1.44, 0.0]) + wobble,
            contact_velocity=np.array([0.2, 0.0]) + wobble,
            torque_command=np.r_[0.01 * np.sin(t), np.zeros(n - 1)],
            robot_position=ring + np.array([0.2 * t, 0.0]),
            robot_yaw=0.01 * np.sin(t) + np.zeros(n),
        )
        newer = {f.sample: np.zeros(f.shape(n)) for f in VALUES if f.sample not in named}
        roles = ["leader"] + ["follower"] * (n - 1)
        out.append(LogSample(t=t, roles=roles, **named, **newer))
    return out


def geometry(n: int) -> SceneGeometry:
    angles = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    return SceneGeometry(
        outline=np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]]),
        thickness=0.04,
        height=0.03,
        contact_points=np.column_stack([np.cos(angles), np.sin(angles)]),
        robot_radius=0.02,
        robot_ids=tuple(range(1, n + 1)),
    )


def measure(
    n: int,
    ticks: int,
    rate: float,
    foxglove: bool,
    repeats: int,
    path: Path,
    writer: type[LogWriter] = LogWriter,
) -> tuple[float, float, float]:
    """(write s, file bytes, read s) per tick, each the best of `repeats`, through `writer`."""
    data = samples(n, ticks, rate)
    g = geometry(n)
    write = read = float("inf")
    for _ in range(repeats):
        started = time.perf_counter()
        with writer(path, scenario={}, model_xml="<mujoco/>", geometry=g, foxglove=foxglove) as w:
            for sample in data:
                w.write(sample)
        write = min(write, time.perf_counter() - started)
        started = time.perf_counter()
        read_log(path)
        read = min(read, time.perf_counter() - started)
    return write / ticks, path.stat().st_size / ticks, read / ticks


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--counts", default="4,1000", help="robot counts, comma-separated")
    parser.add_argument("--ticks", type=int, default=200)
    parser.add_argument("--rate", type=float, default=50.0, help="ticks per simulated second")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--markdown", action="store_true")
    args = parser.parse_args()
    if args.markdown:
        print(
            f"{os.cpu_count()} cores, {args.ticks} ticks at {args.rate:g} Hz, best of "
            f"{args.repeats}; writing includes opening and finishing the file."
        )
        print()
        print("| N | Foxglove channels | write, per tick | file, per tick | `read_log`, per tick |")
        print("|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        for n in (int(c) for c in args.counts.split(",")):
            for foxglove in (True, False):
                write, size, read = measure(
                    n, args.ticks, args.rate, foxglove, args.repeats, Path(tmp) / "cost.mcap"
                )
                on = "on" if foxglove else "off"
                if args.markdown:
                    print(
                        f"| {n} | {on} | {write * 1e3:.3f} ms | {size / 1e3:.1f} kB | "
                        f"{read * 1e3:.3f} ms |",
                        flush=True,
                    )
                else:
                    print(
                        f"N={n:5d} foxglove={on:3s} write {write * 1e3:8.3f} ms/tick  "
                        f"file {size / 1e3:8.1f} kB/tick  read {read * 1e3:8.3f} ms/tick",
                        flush=True,
                    )


if __name__ == "__main__":
    main()
