"""The team: who leads, who follows, who has failed, and each one's command.

    team = Team(scenario, scene)
    team.apply_events(t, data)                     # hand-overs and faults due by time t
    command = team.control(t, measured)            # (N, 6) motor commands
    team.force, team.torque                        # (N, 2), (N,) the laws' wrist wrench

Each robot's command is made of its own readings alone: its law's force and torque for the
object, its rotation damping (asked of its yaw motor's velocity servo), and, with
`control.wrist_loop`, the wrist loop that makes its wrist deliver the law's force whatever its
own base does (`controllers.wrist_loop`).

Roles, one per robot and logged every tick: `leader` (tracks the path; by Assumption 2 it
also knows the object's angular velocity), `human` (robot 1's place taken by a person pushing
at the handle), `follower`, `detached` (weld released), `failed` (attached but limp), `stuck`
(a follower whose sensors froze; it keeps applying its law to the frozen readings).

Locality: every follower law is applied to the rows of the robots whose role is `follower`
or `stuck`, from their own measurements alone. A hand-over passes no message: the new
leader starts its own tracking from its own measurements and the shared path; the old
leader simply starts following. The `comm` baseline is the one law that is told something:
the leader's last broadcast force, over `CommChannel`.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence

import mujoco
import numpy as np

from coop_manip.agents.comm import CommChannel

try:  # PROTOTYPE (numba-proto): the compiled laws, where numba is installed
    from coop_manip.agents import compiled as _compiled
except ImportError:  # pragma: no cover
    _compiled = None
from coop_manip.agents.controllers import (
    FEW_ROWS,
    HumanLeader,
    Leader,
    LeaderCommand,
    SharedConstants,
    balanced_levers,
    cb_ants_com,
    follower_damping,
    follower_law,
    leader_gains,
    rotation_hold,
    rotation_hold_gains,
    rotation_levers,
    wrist_loop,
    wrist_loop_gain,
)
from coop_manip.agents.live import LivePush
from coop_manip.agents.sensing import (
    ANGULAR_VELOCITY,
    ATTACHMENT_OMEGA,
    CONTACT_VELOCITY,
    HEADING,
    POSITION,
    Measurements,
    world_force,
)
from coop_manip.agents.trajectory import make_trajectory
from coop_manip.config.scenario import Scenario
from coop_manip.world.scene import Scene

ROLES = ("leader", "human", "follower", "detached", "failed", "stuck")
PUSHING = ("follower", "stuck")  # roles that apply the follower law
VELOCITY_X, POSITION_X = CONTACT_VELOCITY.start, POSITION.start  # in a robot's row of floats
# PROTOTYPE: the compiled kernel for every N where numba imports (COOP_MANIP_COMPILED=0: off)
COMPILED = _compiled is not None and os.environ.get("COOP_MANIP_COMPILED", "1") != "0"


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


def platform_resistance(scenario: Scenario, constants: SharedConstants) -> float:
    """The viscous resistance a rolling platform's P-ANTS team leaves its leader, N s/m:
    mu_v - (N-1)K (0 on the floor, for other laws, and past the bound, where there is no
    steady state to feed forward). K is the followers' gain, a constant of the identical
    robots' controller, as N is."""
    if scenario.object.support != "platform" or scenario.followers.law != "p-ants":
        return 0.0
    return max(constants.mu_v - (constants.robot_count - 1) * scenario.followers.gain, 0.0)


def control_steps(scenario: Scenario) -> int:
    """Physics steps between two controller updates (control.rate 0: every step); the
    commands are held in between."""
    dt, rate = scenario.sim.timestep, scenario.control.rate
    return max(round(1.0 / (rate * dt)), 1) if rate > 0 else 1


def control_period(scenario: Scenario) -> float:
    """Seconds between two controller updates (`control_steps` physics steps)."""
    return control_steps(scenario) * scenario.sim.timestep


def resolved_gains(scenario: Scenario, constants: SharedConstants) -> dict[str, float]:
    """The leader's gains: each `leader.*` gain key as set, or for `auto` from
    `controllers.leader_gains` (leader.tuning)."""
    period = control_period(scenario)
    delay = scenario.sensing.latency + period / 2.0
    derived = leader_gains(constants, scenario.leader.tuning, delay)
    return {
        name: derived[name] if getattr(scenario.leader, name) == "auto"
        else float(getattr(scenario.leader, name))
        for name in derived
    }  # fmt: skip


class Team:
    """The controllers of all N robots, their roles, and the scheduled events."""

    def __init__(self, scenario: Scenario, scene: Scene) -> None:
        self.scenario = scenario
        self.scene = scene
        self.constants = shared_constants(scenario, scene.inertia)
        self.gains = resolved_gains(scenario, self.constants)
        count = scene.robot_count
        lead, followers = scenario.leader, scenario.followers
        self.trajectory = make_trajectory(
            lead.trajectory,
            speed=lead.speed,
            heading=math.radians(lead.heading),
            radius=lead.radius,
            waypoints=lead.waypoints,
            acceleration=lead.acceleration,
        )
        self.human = (
            HumanLeader(
                lead.force_profile,
                force=lead.force,
                torque=lead.torque,
                heading=math.radians(lead.heading),
                duration=scenario.sim.duration,
                live=LivePush.of(lead),
            )
            if lead.kind == "human"
            else None
        )
        self.roles = ["human" if self.human else "leader"] + ["follower"] * (count - 1)
        self.leader_index = 0
        self.leader = None if self.human else self._make_leader(0)
        self.law = followers.law
        self.speed_epsilon = followers.speed_epsilon
        self.follower_law = (
            follower_law(
                followers.law,
                self.constants,
                gain=followers.gain,
                speed_epsilon=followers.speed_epsilon,
            )
            if followers.law in ("cb-ants", "p-ants")
            else None
        )
        self.channel = (
            CommChannel(
                latency=scenario.comm.latency,
                loss=scenario.comm.loss,
                rate=scenario.comm.rate,
                seed=scenario.seed,
            )
            if followers.law == "comm"
            else None
        )
        events = [(h.t, "handover", h.to) for h in lead.handover]
        events += [(e.t, e.kind, e.robot) for e in scenario.faults.events]
        self.events = sorted(events, key=lambda e: e[0])  # stable: hand-overs first at a tie
        # One row per robot of what `control` makes, views of one array (`_control_few`
        # writes a step's in one assignment): the motor commands (fx, fy, torque, the
        # dampings of the x, y and yaw servos), the laws' wrist forces (world frame) and
        # torques.
        self._made = np.zeros((count, 9))
        self.command = self._made[:, :6]
        self.force = self._made[:, 6:8]
        self.torque = self._made[:, 8]
        self.wrist_loop = scenario.control.wrist_loop
        self.max_force, self.max_torque = scenario.robots.max_force, scenario.robots.max_torque
        self.period = control_period(scenario)  # s between two updates
        self.wrist_gain = wrist_loop_gain(
            latency=scenario.sensing.latency,
            control_period=self.period,
            timestep=scenario.sim.timestep,
        )
        # each robot's wrist-loop correction (`correction`): floats up to FEW_ROWS robots
        self._few = count <= FEW_ROWS
        self._correction = np.zeros((count, 3))
        self._correction_rows = self._correction.tolist()
        self.push_gain = followers.gain  # P-ANTS's K
        self.wrist = np.zeros((count, 3))  # each robot's wrist reading, world frame
        omega = followers.omega_gain
        self.follower_damping = (
            follower_damping(self.constants, followers.law, followers.gain)
            if omega == "auto"
            else float(omega)
        )
        # The followers' yaw hold (rotation_hold): each knows its own grip r_i (as the
        # leader knows r_1) and the heading it started with (with the yaw held).
        bandwidth = followers.rotation_hold if followers.law in ("cb-ants", "p-ants") else 0.0
        self.levers = (
            balanced_levers(rotation_levers(scene.contact_points), slice(1, count))
            if bandwidth > 0
            else None
        )
        self._lever_rows = self.levers.tolist() if self.levers is not None else []
        self.hold_stiffness, self.hold_damping = rotation_hold_gains(self.constants, bandwidth)
        if lead.yaw_mode != "hold":
            self.hold_stiffness = 0.0
        # each follower's own account of the object's turn since the start: its attachment
        # gyro integrated (a light base's heading twists on its weld, the object's does not),
        # and its heading then (the object frame's); taken at the first update, in plain
        # floats up to FEW_ROWS robots, else arrays
        self.turned: list[float] | np.ndarray | None = None
        self.start_heading: list[float] | np.ndarray | None = None

        # Rows that apply the follower law: a slice while the team is intact (cheaper), whose
        # forces the law then writes in place.
        self._pushing: slice | np.ndarray = slice(1, count)
        self._intact = True
        self._follower_force = self.force[1:]  # a view of the followers' rows of `force`
        self.stuck_rows: list[int] = []  # for the sensor pipeline

        # PROTOTYPE: the compiled path (`compiled.team_kernel`): every robot's own state in
        # one float64 row, the team's constants in one array
        self._compiled = COMPILED
        if self._compiled:
            c = _compiled
            self._state = np.zeros((count, c.STATE_WIDTH))
            if self.levers is not None:
                self._state[:, [c.LEVER_X, c.LEVER_Y]] = self.levers
            self._state[:, c.ROLE] = c.role_codes(self.roles)
            self._started = False
            self._law_code = {"cb-ants": c.LAW_CB_ANTS, "p-ants": c.LAW_P_ANTS}.get(
                self.law, c.LAW_PRESET
            )
            k = np.zeros(c.CONSTANTS_WIDTH)
            k[c.K_BOOST] = self.constants.boost
            k[c.K_PUSH_GAIN] = self.push_gain
            k[c.K_EPSILON] = self.speed_epsilon
            k[c.K_FOLLOWER_DAMPING] = self.follower_damping
            k[c.K_WRIST_GAIN] = self.wrist_gain
            k[c.K_MAX_FORCE] = self.max_force
            k[c.K_MAX_TORQUE] = self.max_torque
            k[c.K_STIFFNESS] = self.hold_stiffness
            k[c.K_DAMPING] = self.hold_damping
            self._kernel_constants = k
        self._leader_kernel = (
            _compiled.CompiledLeader(self.leader) if self._compiled and self.leader else None
        )

    @property
    def oracle(self) -> bool:
        """Whether the followers need the object's true velocity (the eq. 9 oracle)."""
        return self.law == "cb-ants-com"

    def _make_leader(self, index: int) -> Leader:
        lead, scenario = self.scenario.leader, self.scenario
        automatic = lead.tuning == "auto"
        return Leader(
            **self.gains,
            law=lead.law,
            mass=self.constants.mass,
            count=self.constants.robot_count,
            base_inertia=float(
                self.scene.model.body_inertia[self.scene.indices.robot_body[index], 2]
            ),
            feedforward=automatic,
            servo_damping=automatic,
            arrival_tolerance=lead.arrival_tolerance,
            share=self.constants.boost if scenario.object.support == "floor" else 0.0,
            resistance=platform_resistance(scenario, self.constants),
            speed_epsilon=scenario.followers.speed_epsilon,
            trajectory=self.trajectory,
            attachment=self.scene.contact_points[index],
            base=self.scene.base_points[index],
            yaw_reference=math.radians(scenario.object.yaw),
            yaw_mode=lead.yaw_mode,
            max_force=scenario.robots.max_force,
            max_torque=scenario.robots.max_torque,
            timestep=scenario.sim.timestep,
        )

    # ---------------------------------------------------------------------------- events

    def apply_events(self, t: float, data: mujoco.MjData) -> list[str]:
        """Carry out the hand-overs and faults due by time t; returns what happened."""
        happened = []
        while self.events and self.events[0][0] <= t + 1e-12:
            _, kind, robot = self.events.pop(0)
            row = robot - 1
            weld = self.scene.indices.weld[row]
            if kind == "handover":
                if self.roles[row] in ("detached", "failed"):
                    happened.append(f"hand-over to robot {robot} refused: it is {self.roles[row]}")
                    continue
                self.roles[self.leader_index] = "follower"
                self.leader_index = row
                self.roles[row] = "leader"
                self.leader = self._make_leader(row)
                if self._compiled:
                    self._leader_kernel = _compiled.CompiledLeader(self.leader)
            elif kind == "detach":
                data.eq_active[weld] = 0
                self.roles[row] = "detached"
            elif kind == "attach":
                data.eq_active[weld] = 1
                self.roles[row] = (
                    "leader"
                    if row == self.leader_index and self.leader
                    else ("human" if row == 0 and self.human else "follower")
                )
            elif kind == "limp":
                self.roles[row] = "failed"
            elif kind == "sensor-stuck":
                self.roles[row] = "stuck"
                self.stuck_rows.append(row)
            happened.append(f"t={t:.3f} s: robot {robot} {kind}")
            self._pushing = np.array([i for i, r in enumerate(self.roles) if r in PUSHING], int)
            self._intact = False
            if self._compiled:
                self._state[:, _compiled.ROLE] = _compiled.role_codes(self.roles)
        return happened

    # ---------------------------------------------------------------------------- control

    def control(
        self, t: float, measured: Measurements, object_velocity: np.ndarray | None = None
    ) -> np.ndarray:
        """Motor commands (N, 6) from the measurements at time t: force x, y, torque, and
        the dampings asked of the x, y and yaw velocity servos.

        `self.force` (N, 2) and `self.torque` (N,) then hold the laws' wrist force and torque
        (what the object should receive). `object_velocity` (ground truth) is used only by
        the `cb-ants-com` oracle. Up to FEW_ROWS robots the work runs robot by robot on
        plain floats (`_control_few`; numpy's per-call overhead would dominate), beyond in
        numpy: the same operations, row by row."""
        if self._compiled:  # PROTOTYPE: numba
            return self._control_compiled(t, measured, object_velocity)
        lead = self.leader_index
        rows = measured.rows() if self._few else None
        if self.human is not None:
            command = self.human.command(t)
        else:  # the leader's own row of measurements, as plain floats
            own = rows[lead] if rows is not None else measured.row(lead)
            command = self.leader.command(
                t,
                contact_velocity=(own[VELOCITY_X], own[VELOCITY_X + 1]),
                position=(own[POSITION_X], own[POSITION_X + 1]),
                yaw=own[HEADING],
                angular_velocity=own[ANGULAR_VELOCITY],
                turn_rate=own[ATTACHMENT_OMEGA],
            )
        leading = self._intact or self.roles[lead] in ("leader", "human")
        if rows is not None and self.follower_law is not None:
            return self._control_few(rows, measured, command if leading else None, law=self.law)
        force = self.force
        if not self._intact:
            force[:] = 0.0
            self.torque[:] = 0.0
        if leading:
            fx, fy = command.force
            force[lead, 0] = fx
            force[lead, 1] = fy
            self.torque[lead] = command.torque
        pushing = self._pushing
        if self._intact or len(pushing):
            if self.follower_law is not None:
                # Each follower sees its own row of measurements, nothing else.
                velocity = measured.attachment_velocity[pushing]
                if self._intact:
                    self.follower_law(velocity, self._follower_force)
                else:
                    force[pushing] = self.follower_law(velocity)
                if self.levers is not None:
                    self._hold(measured, pushing)
            elif self.channel is not None:
                self.channel.send(t, self.force[lead])
                self.force[pushing] = self.channel.receive(t)
            else:
                self.force[pushing] = cb_ants_com(
                    object_velocity,
                    len(self.force[pushing]),
                    self.constants,
                    speed_epsilon=self.speed_epsilon,
                )
        if rows is not None:  # the radio baseline or the oracle: their forces are set
            return self._control_few(rows, measured, command if leading else None, law=None)
        return self._motors_many(measured, command if leading else None)

    def _hold(self, measured: Measurements, rows: slice | np.ndarray) -> None:
        """Add each pushing follower's yaw-hold force (`controllers.rotation_hold`) to its
        row of `self.force`, after counting the object's turn from its own attachment gyro
        (`turned`, from its heading at the first update, `start_heading`)."""
        omega = measured.attachment_omega
        period = self.period
        if self.turned is None:  # the first update: nothing has turned yet
            period = 0.0
            self.turned = np.zeros(len(omega))
            self.start_heading = measured.yaw.copy()
        self.turned += period * omega
        turned = self.turned[rows]
        self.force[rows] += rotation_hold(
            self.levers[rows],
            self.start_heading[rows] + turned,
            turned,
            omega[rows],
            stiffness=self.hold_stiffness,
            damping=self.hold_damping,
        )

    def _control_few(
        self,
        rows: list[list[float]],
        measured: Measurements,
        leading: LeaderCommand | None,
        *,
        law: str | None,
    ) -> np.ndarray:
        """`control` for up to FEW_ROWS robots, robot by robot on plain floats: row i is
        made of robot i's own readings `rows[i]` (`Measurements.rows`) alone. A follower's
        law (`law`: cb-ants or p-ants; None: the forces already in `self.force`), its yaw
        hold and rotation damping; the leader's command and servos; then every robot's
        wrist loop and motor limits. The same IEEE operations as the numpy path
        (`follower_law`, `rotation_hold`, `_motors_many`), the clamps written as
        conditionals (what min(max(x, low), high) gives, cheaper)."""
        lead = self.leader_index
        leader_row = lead if leading is not None and self.roles[lead] == "leader" else -1
        looped = ("leader", "follower", "stuck") if self.wrist_loop else ()
        gain, limit, most = self.wrist_gain, self.max_force, self.max_torque
        deadbeat, follower_damping = gain >= 1.0, self.follower_damping
        boost, push_gain, epsilon = self.constants.boost, self.push_gain, self.speed_epsilon
        holding, period = self.levers is not None, self.period
        if holding and self.turned is None:  # the first update: nothing has turned yet
            period = 0.0
            self.turned = [0.0] * len(rows)
            self.start_heading = [row[HEADING] for row in rows]
        turned, start, levers = self.turned, self.start_heading, self._lever_rows
        stiffness, damping = self.hold_stiffness, self.hold_damping
        speeds = self._speeds(measured) if law == "cb-ants" else ()
        preset = self._made[:, 6:].tolist() if law is None else ()  # the set force, torque
        correction = self._correction_rows
        cos, sin, isfinite, inf = math.cos, math.sin, math.isfinite, math.inf
        made = []
        for i, (row, role) in enumerate(zip(rows, self.roles, strict=True)):
            # robot i's own readings, unpacked by position (the order of `sensing.COLUMNS`;
            # tests/test_controllers.py checks it)
            (sx, sy, _, _, _, wrist_torque, vx, vy, _, _, _, omega, _, _, _, yaw, mx, my, mt,
             ax, ay, _, _, _, spin) = row  # fmt: skip
            fx = fy = torque = servo = yaw_damping = 0.0
            if holding:  # its own count of the object's turn, from its attachment gyro
                turned[i] += period * spin
            if i == lead and leading is not None:
                fx, fy = leading.force
                torque = leading.torque
            elif role in PUSHING:
                yaw_damping = follower_damping
                if law is None:
                    fx, fy, torque = preset[i]
                elif law == "cb-ants":  # the law on its own attachment velocity
                    v = speeds[i]
                    if v < inf:  # else a broken sensor (inf or NaN): no push
                        scale = boost / (v if v > epsilon else epsilon)
                        fx, fy = ax * scale, ay * scale
                else:
                    fx, fy = push_gain * ax, push_gain * ay
                    if not (isfinite(fx) and isfinite(fy)):
                        fx = fy = 0.0
                if holding:  # its share of the yaw hold, at its own grip
                    moment = -damping * spin - stiffness * turned[i]
                    heading = start[i] + turned[i]
                    c, s = cos(heading), sin(heading)
                    lx, ly = levers[i]
                    fx += moment * (c * lx - s * ly)
                    fy += moment * (s * lx + c * ly)
            law_fx, law_fy, law_torque = fx, fy, torque
            if i == leader_row:
                servo, yaw_damping = leading.servo, leading.damping
                fx += leading.servo_bias[0]
                fy += leading.servo_bias[1]
            if role in looped:  # the wrist loop: carry its own base
                c, s = cos(yaw), sin(yaw)
                kept = correction[i]
                took_x = mx - (c * sx - s * sy)  # what the base took: motor - wrist
                took_y = my - (s * sx + c * sy)
                took_t = mt - wrist_torque
                if deadbeat:
                    kept[0], kept[1], kept[2] = took_x, took_y, took_t
                else:
                    kept[0] += gain * (took_x - kept[0])
                    kept[1] += gain * (took_y - kept[1])
                    kept[2] += gain * (took_t - kept[2])
                fx, fy, torque = fx + kept[0], fy + kept[1], torque + kept[2]
            low, high = servo * vx - limit, servo * vx + limit
            fx = low if fx < low else (high if fx > high else fx)
            low, high = servo * vy - limit, servo * vy + limit
            fy = low if fy < low else (high if fy > high else fy)
            brake = yaw_damping * omega
            low, high = brake - most, brake + most
            torque = low if torque < low else (high if torque > high else torque)
            made.append((fx, fy, torque, servo, servo, yaw_damping, law_fx, law_fy, law_torque))
        self._made[:] = made
        return self.command

    def _control_compiled(
        self, t: float, measured: Measurements, object_velocity: np.ndarray | None
    ) -> np.ndarray:
        """PROTOTYPE: `control` with the laws compiled (`compiled.team_step`: the leader's
        law and every robot's, one call), for any N. The human leader, the radio baseline's
        channel and the oracle's forces stay Python (their forces then read by the kernel)."""
        c = _compiled
        block = measured.as_block()
        lead, roles, state = self.leader_index, self.roles, self._state
        leading = self._intact or roles[lead] in ("leader", "human")
        leader_row = lead if leading and roles[lead] == "leader" else -1
        holding = self.levers is not None
        period = self.period
        if holding and not self._started:  # the first update: nothing has turned yet
            period = 0.0
            self._started = True
            state[:, c.TURNED] = 0.0
            state[:, c.START] = block[:, HEADING]
        leader = self._leader_kernel
        if leader is not None and self.follower_law is not None:
            c.team_step(
                block, state, self._made, self._kernel_constants, self._law_code, holding,
                self.wrist_loop, period, lead, leading, leader_row,
                leader.state, leader.constants, leader.out, t, *leader.references(t),
            )  # fmt: skip
            return self.command
        if leader is None:
            command = self.human.command(t)
        else:
            c.leader_kernel(
                leader.state, leader.constants, leader.out, t, block[lead],
                *leader.references(t),
            )  # fmt: skip
            o = leader.out.tolist()
            command = LeaderCommand(
                (o[c.O_FX], o[c.O_FY]),
                o[c.O_TORQUE],
                (o[c.O_DX], o[c.O_DY]),
                o[c.O_DAMPING],
                o[c.O_SERVO],
                (o[c.O_BIAS_X], o[c.O_BIAS_Y]),
            )
        if self.follower_law is None:  # the radio baseline or the oracle: forces set here
            force = self.force
            if not self._intact:
                force[:] = 0.0
                self.torque[:] = 0.0
            if leading:
                force[lead, 0], force[lead, 1] = command.force
                self.torque[lead] = command.torque
            pushing = self._pushing
            if self._intact or len(pushing):
                if self.channel is not None:
                    self.channel.send(t, force[lead])
                    force[pushing] = self.channel.receive(t)
                else:
                    force[pushing] = cb_ants_com(
                        object_velocity, len(force[pushing]), self.constants,
                        speed_epsilon=self.speed_epsilon,
                    )  # fmt: skip
        if leading:
            fx, fy = command.force
            bx, by = command.servo_bias
            values = (fx, fy, command.torque, command.servo, command.damping, bx, by)
        else:
            values = (0.0,) * 7
        c.team_kernel(
            block, state, self._made, self._kernel_constants, self._law_code, holding,
            self.wrist_loop, period, lead, leading, leader_row, *values,
        )  # fmt: skip
        return self.command

    @staticmethod
    def _speeds(measured: Measurements) -> list[float]:
        """|v_i| of each robot's attachment velocity, by numpy's hypot (the bits the numpy
        path's law gives)."""
        velocity = measured.attachment_velocity
        return np.hypot(velocity[:, 0], velocity[:, 1]).tolist()

    @property
    def correction(self) -> np.ndarray:
        """Each robot's wrist-loop correction (N, 3): force x, y and torque."""
        if self._compiled:
            return self._state[:, _compiled.CORR_X : _compiled.CORR_T + 1].copy()
        if self._few:
            return np.array(self._correction_rows, dtype=float)
        return self._correction

    def _motors_many(self, measured: Measurements, leading: LeaderCommand | None) -> np.ndarray:
        """`_motors` in numpy, all robots at once (rows never mixed)."""
        motors = self.command
        motors[:, :2] = self.force
        motors[:, 2] = self.torque
        motors[:, 3:] = 0.0
        lead, rows = self.leader_index, self._pushing
        motors[rows, 5] = self.follower_damping
        if leading is not None and self.roles[lead] == "leader":
            motors[lead, 3:5] = leading.servo
            motors[lead, 5] = leading.damping
            bias_x, bias_y = leading.servo_bias
            motors[lead, 0] += bias_x
            motors[lead, 1] += bias_y
        if self.wrist_loop:
            looped = (
                np.array([r in ("leader", "follower", "stuck") for r in self.roles], dtype=bool)
                if not self._intact
                else slice(0 if self.human is None else 1, None)
            )
            wrist = self.wrist  # (N, 3): each wrist's force (world frame) and torque
            wrist[:, :2] = world_force(measured.force_site, measured.yaw)
            wrist[:, 2] = measured.torque
            correction = self._correction[looped]  # a copy where `looped` is a mask
            motors[looped, :3] = wrist_loop(
                motors[looped, :3],
                wrist[looped],
                measured.motor[looped],
                correction,
                gain=self.wrist_gain,
            )
            self._correction[looped] = correction
        return self._limited(motors, measured)

    def _limited(self, motors: np.ndarray, measured: Measurements) -> np.ndarray:
        """Keep what each robot's motor and servo apply together within its limits, from its
        own readings: |ctrl - servo v| <= max_force per axis and |ctrl - c omega| <=
        max_torque (a servo's damping is balanced by the command at the desired velocity, so
        the command alone may exceed the limit; clamping the damping instead would leave a
        fast-turning team's leader no torque to hold its yaw)."""
        force, torque = self.max_force, self.max_torque
        servo = motors[:, 3:5] * measured.contact_velocity  # the servos' damping, balanced
        np.clip(motors[:, :2], servo - force, servo + force, out=motors[:, :2])
        brake = motors[:, 5] * measured.angular_velocity  # the yaw servo's, balanced
        np.clip(motors[:, 2], brake - torque, brake + torque, out=motors[:, 2])
        return motors

    def role_list(self) -> Sequence[str]:
        return list(self.roles)
