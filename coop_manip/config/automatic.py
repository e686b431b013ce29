"""The scenario's `auto` values that need nothing but the scenario: the robots' masses and the
floor's static friction. The scene builder, the physics hooks and the resolver
(`coop_manip.agents.resolve`, which decides every other `auto`) read them here.

    robot_mass(scenario.robots)      # each robot base, kg (robots.mass)
    leader_mass(scenario)            # robot 1's base, kg (leader.mass)
    team_robot_mass(scenario)        # all N bases, kg
    static_friction(scenario)        # object.mu_s
    sticks(scenario)                 # static friction above kinetic
"""

from __future__ import annotations

import math

from coop_manip.config.scenario import RobotsConfig, Scenario

AUTO = "auto"  # the value of a key that is decided from the others
# robots.mass = "auto": a robot base is a cylinder of radius r and height 0.8 r of this density
# (3 kg at r = 0.1 m, about a plastic-bodied robot's), so mass and size scale together.
ROBOT_DENSITY = 3.0 / (math.pi * 0.1**2 * 0.08)  # kg/m^3
CHASSIS_HALF_HEIGHT = 0.4  # the chassis' half-height over its radius


def robot_mass(robots: RobotsConfig) -> float:
    """Each robot base's mass: robots.mass, or for "auto" the ROBOT_DENSITY cylinder."""
    if robots.mass != AUTO:
        return float(robots.mass)
    r = robots.radius
    return ROBOT_DENSITY * math.pi * r**2 * (2.0 * CHASSIS_HALF_HEIGHT * r)


def leader_mass(scenario: Scenario) -> float:
    """Robot 1's base mass: leader.mass, or for "auto" the robots' (`robot_mass`)."""
    mass = scenario.leader.mass
    return robot_mass(scenario.robots) if mass == AUTO else float(mass)


def team_robot_mass(scenario: Scenario) -> float:
    """The team's robot bases, kg: the leader's (`leader_mass`) and N - 1 of the robots'
    (`robot_mass`)."""
    return leader_mass(scenario) + (scenario.robots.count - 1) * robot_mass(scenario.robots)


def static_friction(scenario: Scenario) -> float:
    """object.mu_s, or for "auto" object.mu_k (MuJoCo's Coulomb friction has one)."""
    mu_s = scenario.object.mu_s
    return scenario.object.mu_k if mu_s == AUTO else float(mu_s)


def sticks(scenario: Scenario) -> bool:
    """Whether the object has static friction above kinetic (on the floor, mu_s > mu_k): the
    physics then holds it with a brake that switches the model's joint damping while it runs
    (`world.physics.Stiction`), so its model is its run's own."""
    return scenario.object.support == "floor" and static_friction(scenario) > scenario.object.mu_k


def is_auto(value: object) -> bool:
    """Whether a key's value is `auto` (to be decided from the others)."""
    return value == AUTO
