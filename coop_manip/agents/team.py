"""The team: who leads, who follows, who has failed, and each one's command.

    team = Team(scenario, scene)
    team.apply_events(t, data)                     # hand-overs and faults due by time t
    command = team.control(t, measured)            # (N, 6) motor commands
    team.force, team.torque                        # (N, 2), (N,) the laws' wrist wrench

Each robot's command is made of its own readings alone: its law's force and torque for the
object, its rotation damping (asked of its yaw motor's velocity servo), and, with
`control.wrist_loop`, the wrist loop that makes its wrist deliver the law's force whatever its
own base does (`compiled.wrist_correction`). The laws' arithmetic is compiled
(`coop_manip.agents.compiled`); this class keeps the roles, the events and the state.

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
from collections.abc import Sequence

import mujoco
import numpy as np

from coop_manip.agents import compiled
from coop_manip.agents.comm import CommChannel
from coop_manip.agents.controllers import HumanLeader, Leader, cb_ants_com, rotation_lever
from coop_manip.agents.live import LivePush
from coop_manip.agents.resolve import LEADER_GAINS, TeamSetup, resolve
from coop_manip.agents.sensing import (
    ANGULAR_VELOCITY,
    ATTACHMENT_OMEGA,
    ATTACHMENT_VELOCITY,
    CONTACT_VELOCITY,
    HEADING,
    POSITION,
    Measurements,
)
from coop_manip.agents.trajectory import leader_trajectory
from coop_manip.config.laws import LAWS
from coop_manip.config.scenario import Scenario
from coop_manip.world.scene import Scene

ROLES = ("leader", "human", "follower", "detached", "failed", "stuck")
PUSHING = ("follower", "stuck")  # roles that apply the follower law
VELOCITY_X, POSITION_X = CONTACT_VELOCITY.start, POSITION.start  # in a robot's row of floats
HELD_X = ATTACHMENT_VELOCITY.start  # the object's velocity at the grip


class Team:
    """The controllers of all N robots, their roles, and the scheduled events."""

    def __init__(self, scenario: Scenario, scene: Scene, setup: TeamSetup | None = None) -> None:
        self.scenario = scenario
        self.scene = scene
        # every `auto` decided once (`resolve.resolve`); the kernels' constants packed from it
        self.setup = setup = resolve(scenario, scene) if setup is None else setup
        self.constants = setup.constants
        count = scene.robot_count
        lead, followers = scenario.leader, setup.followers
        self.trajectory = leader_trajectory(lead)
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
        self.law = LAWS[followers.law]  # its entry in the table of laws
        self.speed_epsilon = followers.speed_epsilon
        # the local laws run in the kernel; the radio baseline and the oracle set forces
        self._law_code = self.law.code
        self.channel = (
            CommChannel(
                latency=scenario.comm.latency,
                loss=scenario.comm.loss,
                rate=scenario.comm.rate,
                seed=scenario.seed,
            )
            if self.law.radio
            else None
        )
        events = [(h.t, "handover", h.to) for h in lead.handover]
        events += [(e.t, e.kind, e.robot) for e in scenario.faults.events]
        self.events = sorted(events, key=lambda e: e[0])  # stable: hand-overs first at a tie
        # One row per robot of what `control` makes (`compiled.team_kernel` writes it),
        # views of one array: the motor commands (fx, fy, torque, the dampings of the x, y
        # and yaw servos), the laws' wrist forces (world frame) and torques.
        self._made = np.zeros((count, 9))
        self.command = self._made[:, :6]
        self.force = self._made[:, 6:8]
        self.torque = self._made[:, 8]
        robots = setup.robots
        self.wrist_loop = robots.wrist_loop
        self.max_force, self.max_torque = robots.max_force, robots.max_torque
        self.period = robots.control_period  # s between two updates
        self.wrist_gain = robots.wrist_gain
        self.push_gain = followers.push_gain  # P-ANTS's K
        self.follower_damping = followers.rotation_damping
        # The followers' yaw hold (`compiled.hold_force`): each robot's lever is a function
        # of its own grip r_i and the shared constants alone (`rotation_lever`), set robot
        # by robot; it counts the turn from the heading it started with (with the yaw held).
        self.levers = (
            np.array([rotation_lever(grip, self.constants) for grip in scene.contact_points])
            if followers.rotation_hold > 0
            else None
        )
        self.hold_stiffness, self.hold_damping = followers.hold_stiffness, followers.hold_damping

        # The rows the radio baseline or the oracle set: a slice while the team is intact.
        self._pushing: slice | np.ndarray = slice(1, count)
        self._intact = True
        self.stuck_rows: list[int] = []  # for the sensor pipeline

        # Each robot's own state, one float64 row (`compiled.STATE_WIDTH`): its account of
        # the object's turn since the start (its attachment gyro integrated: a light base's
        # heading twists on its weld, the object's does not) and its heading then (taken at
        # the first update), its lever, its wrist-loop correction and its role's code.
        self._state = np.zeros((count, compiled.STATE_WIDTH))
        if self.levers is not None:
            self._state[:, [compiled.LEVER_X, compiled.LEVER_Y]] = self.levers
        self._state[:, [compiled.GRIP_X, compiled.GRIP_Y]] = scene.contact_points
        self._state[:, compiled.ROLE] = compiled.role_codes(self.roles)
        self._started = False
        self._kernel_constants = compiled.pack(compiled.TEAM_LAYOUT, setup)

    @property
    def gains(self) -> dict[str, float]:
        """The leader's gains, by `leader.*` key name."""
        return {name: getattr(self.setup.leader, name) for name in LEADER_GAINS}

    @property
    def oracle(self) -> bool:
        """Whether the followers need the object's true velocity (the eq. 9 oracle)."""
        return self.law.oracle

    def _make_leader(self, index: int) -> Leader:
        """The resolved team's leader (`setup.leader`) on robot `index`: its own grip, base
        centre and base yaw inertia."""
        scene, setup = self.scene, self.setup
        lead, robots = setup.leader, setup.robots
        return Leader(
            law=lead.law,
            **self.gains,
            mass=setup.constants.mass,
            count=setup.constants.robot_count,
            base_inertia=float(scene.model.body_inertia[scene.indices.robot_body[index], 2]),
            feedforward=lead.feedforward,
            servo_damping=lead.servo_damping,
            arrival_tolerance=lead.arrival_tolerance,
            share=lead.share,
            resistance=lead.resistance,
            speed_epsilon=lead.speed_epsilon,
            trajectory=self.trajectory,
            attachment=scene.contact_points[index],
            base=scene.base_points[index],
            yaw_reference=lead.yaw_reference,
            yaw_mode=lead.yaw_mode,
            max_force=robots.max_force,
            max_torque=robots.max_torque,
            timestep=robots.timestep,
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
            self._state[:, compiled.ROLE] = compiled.role_codes(self.roles)
        return happened

    # ---------------------------------------------------------------------------- control

    def control(
        self, t: float, measured: Measurements, object_velocity: np.ndarray | None = None
    ) -> np.ndarray:
        """Motor commands (N, 6) from the measurements at time t: force x, y, torque, and
        the dampings asked of the x, y and yaw velocity servos.

        `self.force` (N, 2) and `self.torque` (N,) then hold the laws' wrist force and torque
        (what the object should receive). `object_velocity` (ground truth) is used only by
        the `cb-ants-com` oracle. Every robot's command is made in one compiled pass
        (`compiled.team_kernel`, robot by robot, each from its own row of the sensor block):
        a follower's law, its yaw hold and rotation damping, the leader's command and servos,
        every robot's wrist loop and motor limits; a `Leader`'s law runs in the same call
        (`compiled.team_step`). The human leader, the radio baseline's channel and the
        oracle's forces are Python (the kernel then reads their forces)."""
        block = measured.as_block()
        state = self._state
        lead, leading, leader_row = self.leading_rows()
        holding = self.levers is not None
        period = self.period
        if not self._started:  # the first update: nothing has turned yet
            period = 0.0
            self._started = True
            state[:, compiled.TURNED] = state[:, compiled.HELD] = 0.0
            state[:, compiled.START] = block[:, HEADING]
        leader, law = self.leader, self._law_code
        if leader is not None and law != compiled.LAW_PRESET:
            compiled.team_step(
                block, state, self._made, self._kernel_constants, law, holding,
                self.wrist_loop, period, lead, leading, leader_row,
                leader.state, leader.constants, leader.out, t, *leader.references(t),
            )  # fmt: skip
            return self.command
        if leader is None:
            command = self.human.command(t)
        else:  # the leader's own row of measurements
            own = block[lead].tolist()
            command = leader.command(
                t,
                contact_velocity=(own[VELOCITY_X], own[VELOCITY_X + 1]),
                position=(own[POSITION_X], own[POSITION_X + 1]),
                yaw=own[HEADING],
                angular_velocity=own[ANGULAR_VELOCITY],
                turn_rate=own[ATTACHMENT_OMEGA],
                attachment_velocity=(own[HELD_X], own[HELD_X + 1]),
            )
        if law == compiled.LAW_PRESET:  # the radio baseline or the oracle: forces set here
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
        compiled.team_kernel(
            block, state, self._made, self._kernel_constants, law, holding,
            self.wrist_loop, period, lead, leading, leader_row, *values,
        )  # fmt: skip
        return self.command

    def leading_rows(self) -> tuple[int, bool, int]:
        """(the leader's row, whether its command applies, its row if its role is `leader`
        (its servos) else -1), as the kernels take them."""
        lead, roles = self.leader_index, self.roles
        leading = self._intact or roles[lead] in ("leader", "human")
        return lead, leading, lead if leading and roles[lead] == "leader" else -1

    @property
    def compiled_step(self) -> bool:
        """Whether the next update is the kernels' alone (`compiled.team_step`): a robot
        leader, a local law, and the first update (which takes the headings) made."""
        return self.leader is not None and self._started and self._law_code != compiled.LAW_PRESET

    def adopt(self, state: np.ndarray, made: np.ndarray, constants: np.ndarray) -> None:
        """Keep the team's state, outputs and kernel constants in the given arrays (a
        batch's rows, `runner.batch`): their values copied there, the team's arrays then
        views of them."""
        state[:] = self._state
        made[:] = self._made
        constants[:] = self._kernel_constants
        self._state, self._made, self._kernel_constants = state, made, constants
        self.command, self.force, self.torque = made[:, :6], made[:, 6:8], made[:, 8]

    @property
    def correction(self) -> np.ndarray:
        """Each robot's wrist-loop correction (N, 3): force x, y and torque."""
        return self._state[:, compiled.CORR_X : compiled.CORR_T + 1].copy()

    def role_list(self) -> Sequence[str]:
        return list(self.roles)
