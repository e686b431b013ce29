"""A scripted agent leads the CB-ANTS team through coop_manip.runner.env for a whole episode.

    .venv/bin/python examples/scripted_leader.py [--out runs/scripted_leader.mcap]

The agent sees only what the leader's own sensors give (coop_manip.runner.env.LeaderEnv's
observation) and the shared constants of Assumption 1 (M, mu_k, g, N). Its law: its friction
share mu_k*M*g/N along the reference velocity (all of mu_k*M*g until the object moves: the
followers push nothing at rest), plus a PD on the position and velocity of its attachment
point against the reference's, holding the yaw with a PD on its heading. The followers keep
their local CB-ANTS law. The run is logged to MCAP like any other (`coop-manip inspect`).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from coop_manip.runner.env import LeaderEnv

POSITION_GAIN = 60.0  # N/m
VELOCITY_GAIN = 40.0  # N s/m
YAW_GAIN, YAW_DAMPING = 20.0, 5.0  # N m/rad, N m s/rad
AT_REST = 0.01  # m/s: below this the followers push nothing


def scripted_action(observation: dict[str, np.ndarray], env: LeaderEnv, start: np.ndarray):
    """[fx, fy, torque] from the leader's own observation (the attachment's offset from the
    centre is constant under a held yaw, so the attachment tracks reference + offset)."""
    scenario = env.scenario
    friction = scenario.object.mu_k * scenario.object.mass * scenario.sim.gravity
    share = friction / scenario.robots.count
    target = observation["reference_position"] + start
    velocity = observation["contact_velocity"]
    reference = observation["reference_velocity"]
    speed = float(np.hypot(*reference))
    push = share if np.hypot(*velocity) > AT_REST else friction
    along = reference / speed if speed > 0 else np.zeros(2)
    force = (
        push * along
        + POSITION_GAIN * (target - observation["position"])
        + VELOCITY_GAIN * (reference - velocity)
    )
    torque = -YAW_GAIN * math.remainder(float(observation["heading"][0]), 2 * math.pi)
    torque -= YAW_DAMPING * float(observation["angular_velocity"][0])
    return np.array([force[0], force[1], torque])


def main(argv: list[str] | None = None) -> float:
    """Run one episode; returns the mean distance (m) of the centre from the reference."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("runs/scripted_leader.mcap"))
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    args = parser.parse_args(argv)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    env = LeaderEnv("cb-ants", ["log.foxglove=false", *args.set], log=args.out)
    timestep = env.reset()
    start = timestep.observation["position"] - timestep.observation["reference_position"]
    errors = []
    while not timestep.last():
        timestep = env.step(scripted_action(timestep.observation, env, start))
        errors.append(-timestep.reward)
    env.close()
    mean = float(np.mean(errors))
    print(f"{len(errors)} agent steps; mean distance to the reference {100 * mean:.2f} cm")
    print(f"log: {args.out}")
    return mean


if __name__ == "__main__":
    main()
