"""PROTOTYPE (numba-proto): run episodes with the compiled team kernel, shadowed step by step
by the float/numpy path fed the same measurements; report the largest relative difference of
the commands, laws' forces and corrections, and whether a closed-loop run without the kernel
ends in the same state (bits)."""

from __future__ import annotations

import sys

import numpy as np

from coop_manip.agents import team as team_module
from coop_manip.config.scenario import load_scenario
from coop_manip.evaluation.envelope import cell_overrides
from coop_manip.runner.episode import Episode


def rel(a, b):
    a, b = np.asarray(a), np.asarray(b)
    scale = np.maximum(np.abs(b), 1e-300)
    d = np.abs(a - b)
    d = d / scale  # no absolute tolerance: 0 means the same bits (NaN == NaN)
    d = np.where(np.isnan(a) & np.isnan(b), 0.0, d)
    return float(np.max(d)) if d.size else 0.0


def shadowed(scheme, overrides, duration):
    scenario = load_scenario(scheme, [*overrides, f"sim.duration={duration}"])
    episode = Episode(scenario)
    team = episode.team
    assert team._compiled
    shadow = team_module.Team(scenario, episode.scene)
    shadow._compiled = False
    worst = {"command": 0.0, "force": 0.0, "torque": 0.0, "correction": 0.0}
    control, events = team.control, team.apply_events

    def both_events(t, data):
        shadow.apply_events(t, data)
        return events(t, data)

    def both(t, measured, velocity=None):
        got = control(t, measured, velocity)
        want = shadow.control(t, measured, velocity)
        worst["command"] = max(worst["command"], rel(got, want))
        worst["force"] = max(worst["force"], rel(team.force, shadow.force))
        worst["torque"] = max(worst["torque"], rel(team.torque, shadow.torque))
        worst["correction"] = max(worst["correction"], rel(team.correction, shadow.correction))
        return got

    team.control, team.apply_events = both, both_events
    with episode.capturing_warnings():
        while not episode.done:
            episode.advance(episode.control(episode.sense()))
    return worst, episode.data.qpos.copy()


def closed(scheme, overrides, duration, compiled):
    team_module.COMPILED = compiled
    try:
        scenario = load_scenario(scheme, [*overrides, f"sim.duration={duration}"])
        episode = Episode(scenario)
        with episode.capturing_warnings():
            while not episode.done:
                episode.advance(episode.control(episode.sense()))
        return episode.data.qpos.copy()
    finally:
        team_module.COMPILED = True


CASES = {
    "cb-ants (N=4)": ("cb-ants", []),
    "p-ants (N=4)": ("p-ants", []),
    "cb-ants handover+detach+stuck (N=6)": (
        "cb-ants",
        [
            "robots.count=6",
            "leader.handover=[{t=1.0, to=3}]",
            "faults.events=[{t=0.5, robot=5, kind='detach'}, {t=1.5, robot=2, kind='sensor-stuck'}]",
        ],
    ),
    "cell 20 piano square": ("cb-ants", cell_overrides(20, "piano", "square")),
    "cell 20 p-ants disc circle": ("p-ants", cell_overrides(20, "disc", "circle", scheme="p-ants")),
    "cb-ants human leader (N=4)": ("cb-ants", ["leader.kind=human"]),
    "comm baseline (N=4)": ("cb-ants", ["followers.law=comm"]),
    "cb-ants-com oracle (N=4)": ("cb-ants", ["followers.law=cb-ants-com"]),
    "paper law, fixed gains (N=4)": ("cb-ants", ["leader.law=paper", "leader.tuning=fixed"]),
    "yaw path, circle (N=8)": (
        "cb-ants",
        ["robots.count=8", "leader.yaw_mode=path", "leader.trajectory=circle"],
    ),
    "noise+latency+rate (N=4)": (
        "cb-ants",
        ["sensing.latency=0.01", "control.rate=100", "sensing.velocity_noise=0.01"],
    ),
    "cell 1000 rectangle line": ("cb-ants", cell_overrides(1000, "rectangle", "line")),
}

if __name__ == "__main__":
    duration = float(sys.argv[1]) if len(sys.argv) > 1 else 3.0
    for name, (scheme, overrides) in CASES.items():
        d = duration if "1000" not in name else min(duration, 1.0)
        worst, q_shadowed = shadowed(scheme, overrides, d)
        q_compiled = closed(scheme, overrides, d, True)
        q_python = closed(scheme, overrides, d, False)
        same = np.array_equal(q_compiled, q_python)
        print(
            f"{name:40s} {d:.1f}s  worst rel: "
            + " ".join(f"{k} {v:.1e}" for k, v in worst.items())
            + f"  closed-loop qpos identical: {same}"
            + ("" if same else f" (max |dq| {np.max(np.abs(q_compiled - q_python)):.1e})"),
            flush=True,
        )
