"""Every `auto` decided once: a run's team, typed and frozen, before its first step.

    setup = resolve(scenario, scene)           # a TeamSetup
    setup.leader.gain, setup.followers.boost, setup.robots.wrist_gain
    setup.flat()                               # {"leader.gain": "48.0", ...}: the log's
                                               # "setup" metadata (`runner.simulation.RunLog`)
    TeamSetup.from_flat(log.metadata["setup"]) # read back, every value to the bit

A `TeamSetup` has four parts, each made from what its robots know
(`coop_manip.agents.knowledge`):

- `constants`: Assumption 1's M, mu_k, mu_v, g and N, and the object's yaw inertia J;
- `robots`: each robot's own design (its base's mass, its motors' limits, its control period
  and its wrist loop), the same for every robot but the leader's base;
- `followers`: what every follower is given before the run, a function of the constants and
  the followers' own settings alone (`follower_setup`: its signature shows it);
- `leader`: the leader's gains (each `leader.*` gain as set, or from `leader.tuning`) and its
  feedforwards.

What is each robot's own (its grip, and the lever of its yaw hold made from it) is not here:
`agents.team.Team` makes it robot by robot. The compiled kernels' constants are packed from a
setup by field name (`compiled.TEAM_LAYOUT`, `compiled.pack`), and the analysis reads the
setup back from the log (`coop_manip.evaluation.analysis.team_setup`).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from coop_manip.agents.controllers import (
    FIXED_GAINS,
    SharedConstants,
    follower_damping,
    leader_gains,
    rotation_hold_gains,
    wrist_loop_gain,
)
from coop_manip.config import automatic, theory
from coop_manip.config.laws import LAWS
from coop_manip.config.scenario import FollowersConfig, Scenario
from coop_manip.world.scene import Scene

LEADER_GAINS = ("gain", "integral_gain", "position_gain", "yaw_gain", "omega_gain")


@dataclass(frozen=True)
class RobotSetup:
    """Each robot's own design, every `auto` decided."""

    mass: float  # kg, each robot base (robots.mass)
    leader_mass: float  # kg, robot 1's base (leader.mass)
    max_force: float  # N, each motor axis
    max_torque: float  # N m
    timestep: float  # s, the physics step
    control_steps: int  # physics steps between two controller updates (control.rate)
    control_period: float  # s between two controller updates
    wrist_loop: bool  # its wrist loop carries its own base (control.wrist_loop)
    wrist_gain: float  # its wrist loop's gain per update (`controllers.wrist_loop_gain`)


@dataclass(frozen=True)
class FollowerSetup:
    """What every follower is given before the run (the same for each)."""

    law: str  # followers.law, a row of the table of laws
    boost: float  # N, mu_k*M*g/N (eq. 9, 16)
    push_gain: float  # N s/m, P-ANTS's K (followers.gain)
    speed_epsilon: float  # m/s, below which the boost ramps to zero
    rotation_damping: float  # N m s/rad (followers.omega_gain)
    rotation_hold: float  # rad/s, the yaw hold's bandwidth (0: none)
    hold_stiffness: float  # N m/rad, each follower's share of the hold (0 unless yaw held)
    hold_damping: float  # N m s/rad
    heading_blend: float  # s, the gyro-encoder blend's time constant (0: the gyro alone)
    centre: bool  # it pushes along its estimate of the centre's motion (followers.motion)


@dataclass(frozen=True)
class LeaderSetup:
    """The leader's law and gains, every `auto` decided."""

    kind: str  # robot | human (leader.kind)
    law: str  # paper | pi (leader.law)
    tuning: str  # auto | fixed (leader.tuning)
    gain: float  # K_p, N s/m
    integral_gain: float  # K_i, N/m
    position_gain: float  # k_pos, 1/s
    yaw_gain: float  # K_yaw, N m/rad
    omega_gain: float  # K_omega, N m s/rad
    feedforward: bool  # M a_ref and its share along v_ref (automatic tuning, law pi)
    servo_damping: bool  # its damping asked of its motors' velocity servos (automatic tuning)
    share: float  # N, its share mu_k*M*g/N of the friction (0 off the floor)
    resistance: float  # N s/m, the platform's resistance its followers leave it
    arrival_tolerance: float  # m
    speed_epsilon: float  # m/s, whether the object moves
    yaw_mode: str  # hold | path
    yaw_reference: float  # rad, the heading it holds (`hold`)
    trajectory: str  # the path's kind (leader.trajectory)
    speed: float  # m/s, the path's cruise speed (leader.speed)


@dataclass(frozen=True)
class TeamSetup:
    """A run's team, every `auto` decided (`resolve`)."""

    constants: SharedConstants
    static_friction: float  # object.mu_s
    robots: RobotSetup
    followers: FollowerSetup
    leader: LeaderSetup
    automatic: tuple[str, ...]  # the scenario's keys that were `auto`, decided here

    def flat(self) -> dict[str, str]:
        """Every field as a dotted key and a string ("leader.gain": "48.0"; floats by
        repr, so `from_flat` gives them back to the bit): the log's "setup" metadata."""
        out: dict[str, str] = {}
        for part in dataclasses.fields(self):
            value = getattr(self, part.name)
            if part.name == "automatic":
                out[part.name] = ",".join(value)
            elif dataclasses.is_dataclass(value):
                for field in dataclasses.fields(value):
                    out[f"{part.name}.{field.name}"] = _text(getattr(value, field.name))
            else:
                out[part.name] = _text(value)
        return out

    @classmethod
    def from_flat(cls, flat: dict[str, str]) -> TeamSetup:
        """The setup `flat()` wrote. Raises ValueError naming a key that is missing or does
        not parse (a log of another version)."""

        def build(kind: type, prefix: str):
            values = {}
            for field in dataclasses.fields(kind):
                key = f"{prefix}.{field.name}"
                if key not in flat:
                    raise ValueError(f"the setup has no {key!r}")
                values[field.name] = _parse(field.type, flat[key], key)
            return kind(**values)

        if "static_friction" not in flat:
            raise ValueError("the setup has no 'static_friction'")
        return cls(
            constants=build(SharedConstants, "constants"),
            static_friction=_parse("float", flat["static_friction"], "static_friction"),
            robots=build(RobotSetup, "robots"),
            followers=build(FollowerSetup, "followers"),
            leader=build(LeaderSetup, "leader"),
            automatic=tuple(k for k in flat.get("automatic", "").split(",") if k),
        )


def _text(value: object) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    return repr(value) if isinstance(value, float) else str(value)


def _parse(kind: str, text: str, key: str) -> object:
    try:
        if kind == "float":
            return float(text)
        if kind == "int":
            return int(text)
        if kind == "bool":
            if text not in ("true", "false"):
                raise ValueError(text)
            return text == "true"
        return text
    except ValueError:
        raise ValueError(f"the setup's {key!r} is not a {kind}: {text!r}") from None


def shared_constants(scenario: Scenario, inertia: float = 0.0) -> SharedConstants:
    """The constants of Assumption 1 for this scenario (and the object's yaw inertia J,
    `Scene.inertia`, when given)."""
    return SharedConstants(
        mass=scenario.object.mass,
        mu_k=scenario.object.mu_k,
        mu_v=scenario.object.mu_v,
        gravity=scenario.sim.gravity,
        robot_count=scenario.robots.count,
        inertia=inertia,
    )


def robot_setup(scenario: Scenario) -> RobotSetup:
    """Each robot's design: its masses, limits, control period and wrist loop."""
    dt, rate = scenario.sim.timestep, scenario.control.rate
    steps = max(round(1.0 / (rate * dt)), 1) if rate > 0 else 1
    period = steps * dt
    return RobotSetup(
        mass=automatic.robot_mass(scenario.robots),
        leader_mass=automatic.leader_mass(scenario),
        max_force=scenario.robots.max_force,
        max_torque=scenario.robots.max_torque,
        timestep=dt,
        control_steps=steps,
        control_period=period,
        wrist_loop=scenario.control.wrist_loop,
        wrist_gain=wrist_loop_gain(
            latency=scenario.sensing.latency, control_period=period, timestep=dt
        ),
    )


def follower_setup(
    constants: SharedConstants, followers: FollowersConfig, *, yaw_held: bool
) -> FollowerSetup:
    """What every follower is given: from Assumption 1's constants and the followers' own
    settings alone, and whether the task holds the object's yaw (`leader.yaw_mode = hold`,
    told before the run as the scheme is)."""
    law = LAWS[followers.law]
    omega = followers.omega_gain
    damping = (
        follower_damping(constants, law, followers.gain)
        if automatic.is_auto(omega)
        else float(omega)
    )
    bandwidth = followers.rotation_hold if law.rotation_hold else 0.0
    stiffness, hold_damping = rotation_hold_gains(constants, bandwidth)
    return FollowerSetup(
        law=law.name,
        boost=constants.boost,
        push_gain=followers.gain,
        speed_epsilon=followers.speed_epsilon,
        rotation_damping=damping,
        rotation_hold=bandwidth,
        hold_stiffness=stiffness if yaw_held else 0.0,
        hold_damping=hold_damping,
        heading_blend=followers.heading_blend,
        centre=followers.motion == "centre",
    )


def platform_resistance(scenario: Scenario, constants: SharedConstants) -> float:
    """The viscous resistance a rolling platform's P-ANTS team leaves its leader, N s/m:
    mu_v - (N-1)K (0 on the floor, for other laws, and past the bound, where there is no
    steady state to feed forward). K is the followers' gain, a constant of the identical
    robots' controller, as N is."""
    if scenario.object.support != "platform" or not LAWS[scenario.followers.law].gain:
        return 0.0
    left = theory.resistance_left(constants.mu_v, scenario.followers.gain, constants.robot_count)
    return max(left, 0.0)


def leader_setup(scenario: Scenario, constants: SharedConstants, robots: RobotSetup) -> LeaderSetup:
    """The leader's gains: each `leader.*` gain key as set, or for `auto` from
    `leader.tuning` (`controllers.leader_gains`, or `controllers.FIXED_GAINS`)."""
    lead = scenario.leader
    automatic_tuning = automatic.is_auto(lead.tuning)
    if automatic_tuning:
        delay = scenario.sensing.latency + robots.control_period / 2.0
        carried = automatic.team_robot_mass(scenario) if robots.wrist_loop else 0.0
        derived = leader_gains(constants, delay, carried=carried, period=robots.control_period)
    else:
        derived = dict(FIXED_GAINS)
    gains = {
        name: derived[name] if automatic.is_auto(getattr(lead, name))
        else float(getattr(lead, name))
        for name in LEADER_GAINS
    }  # fmt: skip
    return LeaderSetup(
        kind=lead.kind,
        law=lead.law,
        tuning=lead.tuning,
        **gains,
        feedforward=automatic_tuning and lead.law == "pi",
        servo_damping=automatic_tuning,
        share=constants.boost if scenario.object.support == "floor" else 0.0,
        resistance=platform_resistance(scenario, constants),
        arrival_tolerance=lead.arrival_tolerance,
        speed_epsilon=scenario.followers.speed_epsilon,
        yaw_mode=lead.yaw_mode,
        yaw_reference=math.radians(scenario.object.yaw),
        trajectory=lead.trajectory,
        speed=lead.speed,
    )


def automatic_keys(scenario: Scenario) -> tuple[str, ...]:
    """The scenario's keys whose value is `auto`, in the order of its flat keys."""
    return tuple(key for key, value in scenario.flat().items() if automatic.is_auto(value))


def resolve(scenario: Scenario, scene: Scene) -> TeamSetup:
    """The team `scenario` runs with on `scene` (whose object's yaw inertia J it takes):
    every `auto` decided, every derived gain named."""
    constants = shared_constants(scenario, scene.inertia)
    robots = robot_setup(scenario)
    return TeamSetup(
        constants=constants,
        static_friction=automatic.static_friction(scenario),
        robots=robots,
        followers=follower_setup(
            constants, scenario.followers, yaw_held=scenario.leader.yaw_mode == "hold"
        ),
        leader=leader_setup(scenario, constants, robots),
        automatic=automatic_keys(scenario),
    )
