"""A leader that learns: PPO (stable-baselines3) on coop_manip/Leader-v0, against the built-in one.

    pip install -e ".[learn]"          # stable-baselines3 and its torch: not in make test
    .venv/bin/python examples/learn_leader.py [--steps 150000] [--out runs/learn_leader]

The agent trains on small CB-ANTS cells (3 and 4 robots, a 2 kg slab, the straight path at
0.2 m/s, 6 s episodes, force limit 20 N), then leads each cell once, deterministically, with
its log written by LeaderEnv; the built-in leader (leader.law, here `pi`) runs the same cells
with `simulate`. Both logs go through `coop_manip.evaluation.analysis.metrics`: tracking RMSE
(the object's centre against the path, the whole run), follower share error (the worst
follower's force against mu_k*M*g/N, the last half) and internal force (the mean squeeze or
tension, the whole run). It prints a table and writes it to OUT/results.json.

Training reward: 1 - d / sim.runaway_distance, where d is the environment's distance to the
reference (its reward is -d): positive while the object is on the path, so that ending the
episode early (the runaway check) never pays. The observation is the environment's,
normalised by stable-baselines3's VecNormalize.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import gymnasium
import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

from coop_manip.config.scenario import load_scenario
from coop_manip.evaluation.analysis import metrics
from coop_manip.learning.gym_env import LeaderGymEnv
from coop_manip.record.log import read_log
from coop_manip.runner.simulation import simulate

COMMON = [
    "sim.duration=6",
    "robots.max_force=20",
    "sim.runaway_distance=0.3",
    "log.foxglove=false",
]
CELLS = {"N=3": ["robots.count=3"], "N=4": ["robots.count=4"]}
FIGURES = {  # metrics key: what the table calls it
    "tracking_rmse": "tracking RMSE (m)",
    "follower_force_error": "follower share error",
    "internal_force_mean": "internal force, mean (N)",
}


class OnThePath(gymnasium.RewardWrapper):
    """The training reward: 1 - d / sim.runaway_distance (the env's reward is -d)."""

    def __init__(self, env: LeaderGymEnv) -> None:
        super().__init__(env)
        self.reach = env.scenario.sim.runaway_distance

    def reward(self, reward: float) -> float:
        return 1.0 + reward / self.reach


def training_envs() -> VecNormalize:
    """Two environments per cell, observations and rewards normalised."""
    makers = [
        (lambda cell=cell: OnThePath(LeaderGymEnv("cb-ants", [*COMMON, *cell])))
        for cell in CELLS.values()
        for _ in range(2)
    ]
    return VecNormalize(DummyVecEnv(makers), gamma=0.99)


def learned_figures(model: PPO, normaliser: VecNormalize, cell: list[str], log: Path) -> dict:
    """The trained leader's episode on `cell`, deterministic, logged to `log`, measured."""
    env = LeaderGymEnv("cb-ants", [*COMMON, *cell], log=log)
    observation, _ = env.reset(seed=0)
    terminated = truncated = False
    steps = 0
    while not (terminated or truncated):
        action, _ = model.predict(normaliser.normalize_obs(observation), deterministic=True)
        observation, _, terminated, truncated, _ = env.step(action)
        steps += 1
    env.close()
    figures = {key: metrics(read_log(log)).get(key, math.nan) for key in FIGURES}
    figures["ended"] = "ran away" if terminated else "completed"
    figures["agent_steps"] = steps
    return figures


def builtin_figures(cell: list[str], log: Path) -> dict:
    """The built-in leader (the scenario's leader.law) on `cell`, measured."""
    scenario = load_scenario("cb-ants", [*COMMON, *cell])
    result = simulate(scenario, out=log)
    figures = {key: result.metrics.get(key, math.nan) for key in FIGURES}
    figures["ended"] = "completed"
    figures["leader_law"] = scenario.leader.law
    return figures


def main(argv: list[str] | None = None) -> dict:
    """Train, compare, print and save; returns the results."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=150_000, help="agent steps of training")
    parser.add_argument("--out", type=Path, default=Path("runs/learn_leader"))
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(1)  # a small network: one thread is faster than contention
    normaliser = training_envs()
    model = PPO(
        "MlpPolicy",
        normaliser,
        n_steps=512,
        batch_size=256,
        n_epochs=10,
        learning_rate=3e-4,
        gamma=0.99,
        policy_kwargs={"net_arch": [64, 64], "log_std_init": -1.5},
        seed=args.seed,
        device="cpu",
        verbose=0,
    )
    started = time.perf_counter()
    model.learn(total_timesteps=args.steps)
    trained = time.perf_counter() - started
    normaliser.training = False
    model.save(args.out / "ppo_leader")
    normaliser.save(args.out / "vecnormalize.pkl")
    results = {
        "training": {
            "agent_steps": args.steps,
            "wall_time_s": round(trained, 1),
            "simulated_s": round(args.steps * 0.02, 1),
            "cells": list(CELLS),
            "common": COMMON,
        }
    }
    for name, cell in CELLS.items():
        results[name] = {
            "learned": learned_figures(model, normaliser, cell, args.out / f"learned-{name}.mcap"),
            "built-in": builtin_figures(cell, args.out / f"builtin-{name}.mcap"),
        }
    print(f"trained {args.steps} agent steps ({args.steps * 0.02:.0f} s simulated) in "
          f"{trained:.0f} s wall")  # fmt: skip
    print(f"{'cell':6} {'leader':9} " + " ".join(f"{label:>26}" for label in FIGURES.values()))
    for name in CELLS:
        for who in ("learned", "built-in"):
            row = results[name][who]
            values = " ".join(f"{row[key]:>26.4g}" for key in FIGURES)
            print(f"{name:6} {who:9} {values}  {row['ended']}")
    (args.out / "results.json").write_text(json.dumps(results, indent=2, default=float))
    return results


if __name__ == "__main__":
    np.set_printoptions(precision=4)
    main()
