"""PROTOTYPE (numba-proto): timeit of `Team.control` on a running episode's state, per call,
for the python paths and (where numba imports) the compiled one; works on main's code too."""

from __future__ import annotations

import sys
import timeit

from coop_manip.config.scenario import load_scenario
from coop_manip.runner.episode import Episode
from coop_manip.world.scene import piano_for


def episode_at(count: int, seconds: float = 1.0) -> Episode:
    overrides = [f"robots.count={count}", "sim.duration=5"]
    if count > 16:
        overrides += piano_for(count, 0.02)
    episode = Episode(load_scenario("cb-ants", overrides))
    with episode.capturing_warnings():
        for _ in range(round(seconds / episode.timestep)):
            episode.advance(episode.control(episode.sense()))
    return episode


def per_call(f, number: int) -> float:
    return min(timeit.repeat(f, number=number, repeat=7)) / number * 1e6


if __name__ == "__main__":
    counts = [int(c) for c in (sys.argv[1] if len(sys.argv) > 1 else "4,16,64,1000").split(",")]
    for count in counts:
        episode = episode_at(count)
        team, t = episode.team, episode.data.time
        measured = episode.sense()
        number = 20000 if count <= 64 else 500
        paths = (
            {"python": False, "compiled": True} if hasattr(team, "_compiled") else {"main": None}
        )
        for name, compiled in paths.items():
            if compiled is not None:
                team._compiled = compiled
            us = per_call(lambda: team.control(t, measured), number)
            print(f"N={count:5d}  Team.control [{name:8s}] {us:8.2f} us", flush=True)
        if team.leader is not None:
            own = measured.row(0)
            from coop_manip.agents.team import ANGULAR_VELOCITY, ATTACHMENT_OMEGA, HEADING

            def lead():
                team.leader.command(t, contact_velocity=(own[6], own[7]),
                                    position=(own[12], own[13]), yaw=own[HEADING],
                                    angular_velocity=own[ANGULAR_VELOCITY],
                                    turn_rate=own[ATTACHMENT_OMEGA])  # fmt: skip

            print(f"N={count:5d}  Leader.command [python]   {per_call(lead, number):8.2f} us")
            kernel = getattr(team, "_leader_kernel", None)
            if kernel is not None:
                from coop_manip.agents import compiled as c

                block = measured.block

                def lead_kernel():
                    c.leader_kernel(kernel.state, kernel.constants, kernel.out, t, block[0],
                                    *kernel.references(t))  # fmt: skip

                print(
                    f"N={count:5d}  leader_kernel+references {per_call(lead_kernel, number):8.2f} us"
                )
                refs = kernel.references(t)
                print(
                    f"N={count:5d}  references alone          "
                    f"{per_call(lambda: kernel.references(t), number):8.2f} us"
                )
