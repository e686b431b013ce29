"""The closed loop's end state, bit for bit: run a set of episodes (every leader and follower
law, events, a human leader, the radio baseline, the oracle, noise and latency, N = 4 to
1000) and print a digest of each one's final qpos and qvel. Run it on two versions of the
code (PYTHONPATH=other/checkout) to check that a change leaves the simulation's bits alone.

    python tools/qpos_digest.py [seconds]     # 3 s each by default (the 1000-robot one 1 s)
"""

from __future__ import annotations

import hashlib
import sys

from coop_manip.config.scenario import load_scenario
from coop_manip.evaluation.envelope import cell_overrides
from coop_manip.runner.episode import Episode

CASES = {
    "cb-ants (N=4)": ("cb-ants", []),
    "p-ants (N=4)": ("p-ants", []),
    "cb-ants hand-over, detach, stuck (N=6)": (
        "cb-ants",
        [
            "robots.count=6",
            "leader.handover=[{t=1.0, to=3}]",
            "faults.events=[{t=0.5, robot=5, kind='detach'}, {t=1.5, robot=2, kind='sensor-stuck'},"
            " {t=2.0, robot=4, kind='limp'}]",
        ],
    ),
    "cell 20 piano square": ("cb-ants", cell_overrides(20, "piano", "square")),
    "cell 20 p-ants disc circle": ("p-ants", cell_overrides(20, "disc", "circle", scheme="p-ants")),
    "human leader (N=4)": ("cb-ants", ["leader.kind=human"]),
    "radio baseline (N=4)": ("cb-ants", ["followers.law=comm"]),
    "cb-ants-com oracle (N=4)": ("cb-ants", ["followers.law=cb-ants-com"]),
    "paper law, fixed gains (N=4)": ("cb-ants", ["leader.law=paper", "leader.tuning=fixed"]),
    "yaw path, circle (N=8)": (
        "cb-ants",
        ["robots.count=8", "leader.yaw_mode=path", "leader.trajectory=circle"],
    ),
    "noise, latency, rate (N=4)": (
        "cb-ants",
        ["sensing.latency=0.01", "control.rate=100", "sensing.velocity_noise=0.01"],
    ),
    "cell 1000 rectangle line": ("cb-ants", cell_overrides(1000, "rectangle", "line")),
}


def digest(scheme: str, overrides: list[str], duration: float) -> str:
    scenario = load_scenario(scheme, [*overrides, f"sim.duration={duration}"])
    episode = Episode(scenario)
    with episode.capturing_warnings():
        while not episode.done:
            episode.advance(episode.control(episode.sense()))
    state = episode.data.qpos.tobytes() + episode.data.qvel.tobytes()
    return hashlib.sha256(state).hexdigest()[:16]


if __name__ == "__main__":
    seconds = float(sys.argv[1]) if len(sys.argv) > 1 else 3.0
    for name, (scheme, overrides) in CASES.items():
        duration = min(seconds, 1.0) if "1000" in name else seconds
        print(f"{name:40s} {duration:.1f} s  {digest(scheme, overrides, duration)}", flush=True)
