"""Force-ANTS controllers: the followers' local laws and the leader's tracking law.

    constants = SharedConstants(mass=2.0, mu_k=0.59, mu_v=0.0, gravity=9.81, robot_count=4)
    forces = cb_ants_com(object_velocity, 3, constants, speed_epsilon=0.01)   # (3, 2)
    leader = Leader(scenario.leader, constants, trajectory, attachment=r_1, ...)
    force, torque = leader.command(t, leader_measurement)

Locality: a follower law is a pure function from *that follower's own* measurements (one row
per follower, rows never mixed), its own grip and the shared constants (Assumption 1 and the
declared extensions of `coop_manip.agents.knowledge`) to its force command. The
arithmetic of every law lives once, in `coop_manip.agents.compiled` (numba kernels, robot by
robot): `Team.control` applies it to every robot in one compiled loop, `Leader` holds the
leader's parameters and state and runs its law there; this module holds the laws' parameters
(the table of laws: `coop_manip.config.laws`). Row i of the output depends on row i of the
input alone (tests/test_locality.py checks it, and that the check fails on planted leaks).
`cb_ants_com` is the exception by design: an oracle that is handed the object's
centre-of-mass velocity (eq. 9), kept for comparison with the local law (eq. 16).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from coop_manip.agents import compiled
from coop_manip.agents.trajectory import Trajectory, leader_references
from coop_manip.config import laws, theory
from coop_manip.config.laws import Law

if TYPE_CHECKING:
    from coop_manip.agents.live import LivePush


@dataclass(frozen=True)
class SharedConstants:
    """Assumption 1: every robot knows M, mu_k, mu_v, g and N (and nothing else shared)."""

    mass: float  # M, kg
    mu_k: float  # kinetic friction coefficient
    mu_v: float  # viscous resistance, N s/m
    gravity: float  # g, m/s^2
    robot_count: int  # N, leader included
    # J, kg m^2: the object's yaw inertia about its centre of mass. Eq. 4-6 give the object
    # J; like M, every robot is told it (an extension of Assumption 1, used only to size the
    # leader's yaw gains and the followers' rotation damping).
    inertia: float = 0.0

    @property
    def boost(self) -> float:
        """Each follower's constant boost mu_k*M*g/N (eq. 9 and 16), N."""
        return theory.boost(self.mu_k, self.mass, self.gravity, self.robot_count)

    @property
    def phi(self) -> float:
        """The boost consensus (N-1)*mu_k*M*g/N of Theorem 1 (eq. 14), N."""
        return theory.phi(self.mu_k, self.mass, self.gravity, self.robot_count)


def cb_ants_com(
    object_velocity: np.ndarray,
    follower_count: int,
    constants: SharedConstants,
    *,
    speed_epsilon: float,
) -> np.ndarray:
    """CB-ANTS with the centre-of-mass velocity (eq. 9): an oracle, not a local law. Every
    follower gets eq. 16's force (`compiled.cb_ants_force`) on the object's velocity."""
    vx, vy = (float(v) for v in object_velocity)
    force = compiled.cb_ants_force(vx, vy, constants.boost, speed_epsilon)
    return np.tile(np.array(force, dtype=float), (follower_count, 1))


# `auto` rotation damping of a CB-ANTS follower: its push b along its own motion v_i feeds a
# turn with about b |r_i|^2 / |v_i| (eq. 16-17); b J/M / OMEGA_SPEED cancels that feed for a
# grip on a disc's rim (|r_i|^2 = 2 J/M) at speeds down to 2 OMEGA_SPEED = 0.1 m/s.
OMEGA_SPEED = 0.06  # m/s


def follower_damping(constants: SharedConstants, law: Law, gain: float) -> float:
    """The `auto` rotation damping of each follower (N m s/rad), from the shared constants,
    by what the law's damping is sized from (`Law.damping`):

    - its boost (CB-ANTS): b (J/M) / OMEGA_SPEED, b = mu_k*M*g/N: each follower cancels
      about the turn feed of its own push (eq. 16-17), b |r_i|^2/|v_i|, with |r_i|^2 taken
      as 2 J/M (a disc's rim) at speeds down to 2 OMEGA_SPEED.
    - its gain (P-ANTS): K J/M, the feed of its own push K v_i for the same grip.
    - nothing (the oracle, the radio baseline): 0.
    """
    rho_squared = constants.inertia / constants.mass
    if law.damping == laws.BOOST_DAMPING:
        return constants.boost * rho_squared / OMEGA_SPEED
    if law.damping == laws.GAIN_DAMPING:
        return gain * rho_squared
    return 0.0


def rotation_hold_gains(constants: SharedConstants, bandwidth: float) -> tuple[float, float]:
    """Each robot's share (N m/rad, N m s/rad) of a PD on the object's yaw whose poles are
    both at -`bandwidth` on J: (bandwidth^2 J/N, 2 bandwidth J/N)."""
    share = constants.inertia / constants.robot_count
    return bandwidth**2 * share, 2.0 * bandwidth * share


def rotation_lever(grip: np.ndarray, constants: SharedConstants) -> tuple[float, float]:
    """One robot's yaw-hold lever from its own grip and the shared constants alone:
    z x r_i / rho^2, with r_i its attachment point from the centroid (object frame, its own
    estimate) and rho^2 = 2 J/M (a disc rim's |r|^2; `SharedConstants`).

    A moment share tau delivered at r_i as the force tau R(heading) (z x r_i)/rho^2 has the
    moment tau |r_i|^2/rho^2 about the centroid and nothing along r_i. The followers' forces
    then sum to tau z x (sum r_i)/rho^2: nothing when their grips balance about the centre
    (Assumption 3), whatever the others' grips are, which no robot knows. Their moments sum
    to tau sum |r_i|^2/rho^2: the hold's gain is off by the grips' mean |r_i|^2 against
    2 J/M (1 on a disc's rim and a square's; docs/control.md gives the envelope's)."""
    rx, ry = float(grip[0]), float(grip[1])
    if rx == 0.0 and ry == 0.0:
        raise ValueError("an attachment point at the centroid has no lever for a moment")
    rho_squared = 2.0 * constants.inertia / constants.mass
    if not rho_squared > 0.0:
        raise ValueError(f"the yaw hold needs the object's inertia J > 0, got {constants.inertia}")
    return -ry / rho_squared, rx / rho_squared


def wrist_loop_gain(*, latency: float, control_period: float, timestep: float) -> float:
    """The gain of a robot's wrist loop per controller update, from its own sensors'
    latency and its controller's period: 1 (deadbeat) when it reads fresh values every
    physics step; with a delay D = latency + the hold (control_period - timestep), the
    correction is smoothed over 2 D so that the loop stays stable on stale readings."""
    delay = latency + max(control_period - timestep, 0.0)
    return min(1.0, control_period / (control_period + 2.0 * delay))


@dataclass(slots=True)
class LeaderCommand:
    """A leader's command (made every physics step: slots, built positionally)."""

    force: tuple[float, float]  # N, world frame
    torque: float  # N m
    desired_velocity: tuple[float, float]  # v_d, m/s
    damping: float = 0.0  # N m s/rad asked of the yaw motor's velocity servo
    servo: float = 0.0  # N s/m asked of the x and y motors' velocity servos
    # what the motors add to `force` so that, with the servos' damping (-servo v_base),
    # the object receives `force`: servo * v_base, N
    servo_bias: tuple[float, float] = (0.0, 0.0)


# `leader.tuning = "auto"`: the closed loops' bandwidths (docs/control.md). The speed loop is a
# PI on the object's mass M, critically damped; the yaw loop a PD on its inertia J.
SPEED_BANDWIDTH = 4.0  # rad/s
YAW_BANDWIDTH = 24.0  # rad/s
# The leader cancels the moment of its own steady force about the centre with at most this
# share of its torque limit (the rest holds the yaw), and at most MOMENT_BASE I / dt^2 (I its
# own base's yaw inertia): a larger torque twists its light base against its weld (1000
# robots of 20 g diverged with 0.25 of a 4.2 kN m limit).
MOMENT_SHARE = 0.25
MOMENT_BASE = 0.1
# The leader's estimate of the object's angular velocity takes its base's twist on the weld
# (`compiled.leader_kernel`) below this, rad/s: twice the yaw loop's bandwidth (measured: 30
# to 100 hold both the floor's 100-robot piano and the platform's 100-robot L; 10 left the L
# ringing for 3.4 s, 300 spun the piano).
TWIST_CUTOFF = 2.0 * YAW_BANDWIDTH
# `leader.tuning = "fixed"`: the first release's gains, tuned for 4 robots and a 2 kg slab.
FIXED_GAINS = {
    "gain": 30.0,
    "integral_gain": 20.0,
    "position_gain": 1.0,
    "yaw_gain": 20.0,
    "omega_gain": 5.0,
}


def carried_lag(mass: float, carried: float, period: float) -> float:
    """The lag (s) with which an object of `mass` follows a force when the robots' bases of
    `carried` kg in all are carried by their wrist loops one controller update (`period`, s)
    late: the correction each loop adds is its base's inertial force of the update before,
    so (M + m) a_k = F + m a_(k-1), a first-order lag of time constant
    period / ln(1 + M/m) (period m/M for bases far heavier than the object; 0 with
    nothing carried). The same holds for the yaw with J and the bases' m rho^2."""
    if carried <= 0.0:
        return 0.0
    return period / math.log1p(mass / carried)


def leader_gains(
    constants: SharedConstants,
    delay: float = 0.0,
    *,
    carried: float = 0.0,
    period: float = 0.0,
) -> dict[str, float]:
    """The leader's automatic gains (`leader.tuning = auto`) from what it knows (Assumption
    1: M, and J; docs/control.md). With every robot carrying its own base (the wrist loop),
    the leader drives the object alone: mass M, yaw inertia J, whatever N and the scheme. The
    speed PI K_p = 2 lambda M, K_i = lambda^2 M puts both poles at -lambda; the path gain
    lambda/3 keeps the outer loop three times slower; the yaw PD K_yaw = lambda_y^2 J,
    K_omega = 2 lambda_y J is critically damped at lambda_y. Each bandwidth is capped at
    1/(4 `delay`), the leader's own loop delay (its sensors' latency plus half its control
    period), for a phase margin of about 60 degrees; and where the robots' wrist loops carry
    their bases (`carried`, kg in all: the leader's own and N - 1 of the robots' model, known
    as K and N are), at 1/tau of their lag (`carried_lag`): the speed loop's on M, the yaw
    loop's on J against the bases' yaw inertia m rho^2 (rho^2 = 2 J/M, the grips' rim, as
    `rotation_lever` takes it). On a plant M s^2 (1 + tau s) both loops are stable only for
    lambda tau < 2 (Routh: tau s^3 + s^2 + 2 lambda s + lambda^2); the followers' rotation
    damping adds to the yaw loop's. A 0.6 kg slab carried by 20 robots of 3 kg lags 0.2 s
    in its speed and 0.4 s in its yaw: at 24 rad/s its yaw loop spun it through 26 degrees,
    at 2.6 rad/s it holds it within 0.5 degrees. (`leader.tuning = fixed`: FIXED_GAINS.)
    """
    mass, inertia = constants.mass, constants.inertia
    cap = 1.0 / (4.0 * delay) if delay > 0.0 else math.inf
    speed_lag = carried_lag(mass, carried, period)
    yaw_lag = carried_lag(mass, 2.0 * carried, period)  # J against m 2J/M: M against 2m
    speed = min(SPEED_BANDWIDTH, cap, 1.0 / speed_lag if speed_lag > 0.0 else math.inf)
    yaw = min(YAW_BANDWIDTH, cap, 1.0 / yaw_lag if yaw_lag > 0.0 else math.inf)
    return {
        "gain": 2.0 * speed * mass,
        "integral_gain": speed**2 * mass,
        "position_gain": speed / 3.0,
        "yaw_gain": yaw**2 * inertia,
        "omega_gain": 2.0 * yaw * inertia,
    }


class Leader:
    """Robot 1: tracks the trajectory with the paper's speed law and holds the object's yaw.

    The leader knows the path, its own attachment point r_1 in the object frame, and (by
    Assumption 2) the object's angular velocity omega, measured by its own gyro where it
    holds the object (`turn_rate`: the object's side of its mount). From its own
    measurements it estimates the object's centre, p_c = p_1 - R(psi) r_1 and
    v_c = v_1 - omega x R(psi) r_1, with p_1, v_1 its wrist's position and velocity and psi
    the object's heading: its base's heading at the start, then omega integrated. Its base
    twists on its weld under its own torque (0.3 degrees on a 1.2 t L-shaped platform, whose
    r_1 of 2.2 m turned that into an 11 mm error of the centre at each stop, and its twist
    rate into a speed error that rang for 3 s); the object does not. It commands:

    - desired velocity v_d = v_ref(t) + k_pos (p_ref(t) - p_c)  (path correction);
    - `law = "paper"`: eq. 10, F_1 = K_p max(|v_d| - |v_1|, 0) v_d/|v_d|;
    - `law = "pi"`: F_1 = K_p (v_d - v_c) + K_i * integral(v_d - v_c), with conditional
      integration while saturated (the integral supplies the leader's share of the friction,
      so the steady speed is the desired one);
    - torque T_1 = K_yaw (yaw_ref - yaw) - K_omega omega (Assumption 2), yaw_ref the initial
      yaw (`hold`) or the path's direction (`path`);
    - with `feedforward` (automatic tuning, law pi), F_1 also carries M a_ref (the
      reference's acceleration) and, on the floor, its share mu_k*M*g/N along v_ref, on a
      rolling platform the part of its viscous resistance that the followers leave
      (`resistance`, mu_v - (N-1)K for P-ANTS) times v_ref: the integral then corrects only
      what the model misses (on a circle it would otherwise lag while turning the share
      around);
    - with `feedforward`, T_1 also cancels the moment r_1 x F_f about the centre of its
      feedforward F_f, up to MOMENT_SHARE of its torque limit and MOMENT_BASE I_base / dt^2,
      so that carrying its share does not turn the object. The feedback's part (the PI
      terms) is left to the yaw loop: inside the cancellation, under its limit, it made a
      relay (a limit cycle at 26 rad/s after the 1000-robot disc's stop, and 57 rad/s on
      the 1000-robot rectangle's line, whose leader's wrist swung +-160 N about its 2.8 N
      share);
    - with `servo_damping`, the -K_omega omega part of T_1 is asked of the yaw motor's
      velocity servo (`LeaderCommand.damping`) instead of computed from the last reading,
      and, for law pi, the -K_p v part of F_1 of the x and y servos (`LeaderCommand.servo`,
      on the base's own velocity v_1 - omega x (r_1 - b_1), b_1 its base centre): a light
      base on its stiff weld then takes any K_p a heavy object needs;
    - at break-away on the floor (the object starts to move) the integral is capped at the
      leader's share mu_k*M*g/N of the friction (Assumption 1), which the followers cannot
      supply at rest (a rolling platform has no friction to break away from: there the cap
      cleared the integral each time the speed crossed speed_epsilon near a stop, a limit
      cycle);
    - on the floor, once a path with an end (`waypoints`) has ended and the centre is
      within `arrival_tolerance` of it, no force and the integral cleared (otherwise the
      integral winds up against static friction and the object hunts around the goal); on
      a rolling platform nothing holds the object but the leader, whose loop goes on holding
      the end (released, a heavy platform coasts: 300 kg at 50 robots took more than 3 s).

    This object holds the law's parameters and state; its arithmetic is
    `compiled.leader_kernel` (`command`, and `Team.control` in one compiled step).
    """

    def __init__(
        self,
        *,
        law: str,
        gain: float,
        integral_gain: float,
        position_gain: float,
        yaw_gain: float,
        omega_gain: float,
        arrival_tolerance: float = 0.02,
        share: float = 0.0,
        resistance: float = 0.0,
        speed_epsilon: float = 0.01,
        trajectory: Trajectory,
        attachment: np.ndarray,
        base: np.ndarray | None = None,
        yaw_reference: float,
        yaw_mode: str = "hold",
        max_force: float,
        max_torque: float,
        timestep: float,
        mass: float = 0.0,
        count: int = 1,
        base_inertia: float = math.inf,
        feedforward: bool = False,
        servo_damping: bool = False,
    ) -> None:
        if law not in ("paper", "pi"):
            raise ValueError(f"unknown leader law {law!r}")
        self.law = law
        self.gain = gain
        self.integral_gain = integral_gain
        self.position_gain = position_gain
        self.yaw_gain = yaw_gain
        self.omega_gain = omega_gain
        self.arrival_tolerance = arrival_tolerance
        self.end_time = trajectory.duration()
        self.share = share
        self.resistance = resistance
        self.speed_epsilon = speed_epsilon
        self.trajectory = trajectory
        self.attachment = (float(attachment[0]), float(attachment[1]))
        centre = self.attachment if base is None else (float(base[0]), float(base[1]))
        self.wrist_offset = (self.attachment[0] - centre[0], self.attachment[1] - centre[1])
        self.yaw_reference = yaw_reference
        self.yaw_mode = yaw_mode
        self.max_force = max_force
        self.max_torque = max_torque
        self.timestep = timestep
        self._references = np.zeros(8)  # the path's values the law reads (`references`)
        self.mass = mass
        self.count = count
        self.moment_limit = min(MOMENT_SHARE * max_torque, MOMENT_BASE * base_inertia / timestep**2)
        self.feedforward = feedforward and law == "pi"
        self.servo_damping = servo_damping
        # The law's state and constants, in the float64 arrays `compiled.leader_kernel`
        # reads (its constants taken here, once): the state (compiled.L_*) is whether it
        # holds the object's heading yet, the time, heading and smoothed twist rate at the
        # last update, an update period and its low-pass factor, the PI's integral and
        # whether the object was moving.
        self.state = np.zeros(compiled.LEADER_STATE_WIDTH)
        self.state[compiled.L_STEP] = math.nan
        self.constants = self._constants()
        self.out = np.zeros(compiled.LEADER_OUT_WIDTH)  # the last command (compiled.O_*)

    def _constants(self) -> np.ndarray:
        return compiled.pack(compiled.LEADER_LAYOUT, self)

    # the attributes `compiled.LEADER_LAYOUT` packs that are parts of others
    attachment_x = property(lambda self: self.attachment[0])
    attachment_y = property(lambda self: self.attachment[1])
    wrist_offset_x = property(lambda self: self.wrist_offset[0])
    wrist_offset_y = property(lambda self: self.wrist_offset[1])
    pi = property(lambda self: self.law == "pi")
    path_yaw = property(lambda self: self.yaw_mode == "path")
    twist_cutoff = TWIST_CUTOFF

    def adopt(self, state: np.ndarray, constants: np.ndarray, out: np.ndarray) -> None:
        """Keep the law's state, constants and command in the given arrays (a batch's rows):
        their values copied there, the leader's arrays then views of them."""
        state[:], constants[:], out[:] = self.state, self.constants, self.out
        self.state, self.constants, self.out = state, constants, out

    @property
    def integral(self) -> tuple[float, float]:
        """The PI's integral of the velocity error, m."""
        return float(self.state[compiled.L_IX]), float(self.state[compiled.L_IY])

    @integral.setter
    def integral(self, value: tuple[float, float]) -> None:
        self.state[compiled.L_IX], self.state[compiled.L_IY] = value

    @property
    def moving(self) -> bool:
        """Whether the object's centre moved faster than speed_epsilon at the last update."""
        return bool(self.state[compiled.L_MOVING])

    def references(self, t: float) -> tuple[float, ...]:
        """The path's values at t that the law reads (`compiled.leader_kernel`): its
        position and velocity, its velocity at t + dt (with feedforward, else 0), the
        heading to hold and the path's heading at t + dt (`path` mode with the servo
        damping, else 0); `trajectory.leader_references`, compiled."""
        trajectory, out = self.trajectory, self._references
        leader_references(
            trajectory.path, trajectory.legs, t, self.timestep, self.feedforward,
            self.yaw_mode == "path", self.servo_damping, self.yaw_reference, out,
        )  # fmt: skip
        return tuple(out.tolist())

    def command(
        self,
        t: float,
        *,
        contact_velocity: tuple[float, float],
        position: tuple[float, float],
        yaw: float,
        angular_velocity: float,
        turn_rate: float | None = None,
        attachment_velocity: tuple[float, float] | None = None,
    ) -> LeaderCommand:
        """The leader's force and torque from its own measurements at time t: its wrist's
        velocity, position and angular velocity, its base's heading (`yaw`, for its own yaw
        loop), the object's turn rate where it holds it (`turn_rate`; None: taken as its
        wrist's `angular_velocity`) and the object's velocity there (`attachment_velocity`,
        whether the object moves; None: taken as `contact_velocity`). A broken sensor (a
        reading not finite) gives no force and no torque. `compiled.leader_kernel` computes
        it (`Team.control` calls that kernel directly, `compiled.team_step`)."""
        c, gyro = compiled, turn_rate is not None
        held = contact_velocity if attachment_velocity is None else attachment_velocity
        c.leader_kernel(
            self.state, self.constants, self.out, float(t), float(contact_velocity[0]),
            float(contact_velocity[1]), float(held[0]), float(held[1]), float(position[0]),
            float(position[1]), float(yaw), float(angular_velocity),
            float(turn_rate) if gyro else 0.0, gyro, *self.references(t),
        )  # fmt: skip
        o = self.out.tolist()
        return LeaderCommand(
            (o[c.O_FX], o[c.O_FY]),
            o[c.O_TORQUE],
            (o[c.O_DX], o[c.O_DY]),
            o[c.O_DAMPING],
            o[c.O_SERVO],
            (o[c.O_BIAS_X], o[c.O_BIAS_Y]),
        )


class HumanLeader:
    """A person leading: a force and torque at the handle (robot 1's attachment point).

    The person knows nothing of the followers' laws; their push comes from a profile:
    `push` (`force` along `heading` throughout), `turn` (the push plus `torque` during the
    middle third of the run), `stop` (the push for the first half, then nothing), or rows
    (t, fx, fy, tau) from a CSV file, interpolated linearly and held after the last row;
    or, given `live` (`coop_manip.agents.live.LivePush`), whatever the person publishes now.
    """

    def __init__(
        self,
        profile: str,
        *,
        force: float,
        torque: float,
        heading: float,
        duration: float,
        live: LivePush | None = None,
    ) -> None:
        self.live = live
        self.profile = profile
        self.force = force
        self.torque = torque
        self.direction = (math.cos(heading), math.sin(heading))
        self.duration = duration
        self.table = load_force_profile(profile) if profile.lower().endswith(".csv") else None

    def command(self, t: float) -> LeaderCommand:
        """The person's force (2,) and torque at time t."""
        if self.live is not None:
            fx, fy, tau = self.live.wrench()
            return LeaderCommand(force=(fx, fy), torque=tau, desired_velocity=(0.0, 0.0))
        if self.table is not None:
            times, values = self.table
            fx, fy, tau = (float(np.interp(t, times, values[:, k])) for k in range(3))
            return LeaderCommand(force=(fx, fy), torque=tau, desired_velocity=(0.0, 0.0))
        push = self.force
        tau = 0.0
        if self.profile == "stop" and t >= self.duration / 2.0:
            push = 0.0
        if self.profile == "turn" and self.duration / 3.0 <= t < 2.0 * self.duration / 3.0:
            tau = self.torque
        force = (push * self.direction[0], push * self.direction[1])
        return LeaderCommand(force=force, torque=tau, desired_velocity=(0.0, 0.0))


def load_force_profile(path: str) -> tuple[np.ndarray, np.ndarray]:
    """Read a CSV of t, fx, fy, tau rows (a header line is allowed): times (K,), values (K, 3).

    The content is checked as the scenario checks it at load time
    (`scenario.read_force_profile`: UTF-8 text, 4 finite numbers a row within the leader's
    ranges, times increasing); a ValueError (a one-line ScenarioError) otherwise.
    """
    from coop_manip.config.scenario import read_force_profile

    table = np.array(read_force_profile(path), dtype=float)
    return table[:, 0], table[:, 1:]
