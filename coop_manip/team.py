"""The team: who leads, who follows, who has failed, and each one's command.

    team = Team(scenario, scene)
    team.apply_events(t, data)                     # hand-overs and faults due by time t
    force, torque = team.control(t, measured)      # (N, 2), (N,) commands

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

from coop_manip.comm import CommChannel
from coop_manip.controllers import (
    HumanLeader,
    Leader,
    SharedConstants,
    cb_ants_com,
    follower_law,
)
from coop_manip.scenario import Scenario
from coop_manip.scene import Scene
from coop_manip.sensing import Measurements
from coop_manip.trajectory import make_trajectory

ROLES = ("leader", "human", "follower", "detached", "failed", "stuck")
PUSHING = ("follower", "stuck")  # roles that apply the follower law


def shared_constants(scenario: Scenario) -> SharedConstants:
    """The constants of Assumption 1 for this scenario."""
    return SharedConstants(
        mass=scenario.object.mass,
        mu_k=scenario.object.mu_k,
        mu_v=scenario.object.mu_v,
        gravity=scenario.sim.gravity,
        robot_count=scenario.robots.count,
    )


class Team:
    """The controllers of all N robots, their roles, and the scheduled events."""

    def __init__(self, scenario: Scenario, scene: Scene) -> None:
        self.scenario = scenario
        self.scene = scene
        self.constants = shared_constants(scenario)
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
        self.force = np.zeros((count, 2))
        self.torque = np.zeros(count)
        # Rows that apply the follower law: a slice while the team is intact (cheaper), whose
        # forces the law then writes in place.
        self._pushing: slice | np.ndarray = slice(1, count)
        self._intact = True
        self._follower_force = self.force[1:]  # a view of the followers' rows of `force`
        self.stuck_rows: list[int] = []  # for the sensor pipeline

    @property
    def oracle(self) -> bool:
        """Whether the followers need the object's true velocity (the eq. 9 oracle)."""
        return self.law == "cb-ants-com"

    def _make_leader(self, index: int) -> Leader:
        lead, scenario = self.scenario.leader, self.scenario
        return Leader(
            law=lead.law,
            gain=lead.gain,
            integral_gain=lead.integral_gain,
            position_gain=lead.position_gain,
            yaw_gain=lead.yaw_gain,
            omega_gain=lead.omega_gain,
            arrival_tolerance=lead.arrival_tolerance,
            share=self.constants.boost if scenario.object.support == "floor" else 0.0,
            speed_epsilon=scenario.followers.speed_epsilon,
            trajectory=self.trajectory,
            attachment=self.scene.contact_points[index],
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
        return happened

    # ---------------------------------------------------------------------------- control

    def control(
        self, t: float, measured: Measurements, object_velocity: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Commands (N, 2) forces and (N,) torques from the measurements at time t.

        `object_velocity` (ground truth) is used only by the `cb-ants-com` oracle."""
        lead = self.leader_index
        force, intact = self.force, self._intact
        if self.human is not None:
            command = self.human.command(t)
        else:  # the leader's own row of measurements, as plain floats
            velocity, position = measured.contact_velocity, measured.position
            command = self.leader.command(
                t,
                contact_velocity=(velocity.item(lead, 0), velocity.item(lead, 1)),
                position=(position.item(lead, 0), position.item(lead, 1)),
                yaw=measured.yaw.item(lead),
                angular_velocity=measured.angular_velocity.item(lead),
            )
        if not intact:
            force[:] = 0.0
            self.torque[:] = 0.0
        if intact or self.roles[lead] in ("leader", "human"):
            fx, fy = command.force
            force[lead, 0] = fx
            force[lead, 1] = fy
            self.torque[lead] = command.torque
        rows = self._pushing
        if intact or len(rows):
            if self.follower_law is not None:
                # Each follower sees its own row of measurements, nothing else.
                if intact:
                    self.follower_law(measured.contact_velocity[rows], self._follower_force)
                else:
                    force[rows] = self.follower_law(measured.contact_velocity[rows])
            elif self.channel is not None:
                self.channel.send(t, self.force[lead])
                self.force[rows] = self.channel.receive(t)
            else:
                self.force[rows] = cb_ants_com(
                    object_velocity,
                    len(self.force[rows]),
                    self.constants,
                    speed_epsilon=self.speed_epsilon,
                )
        return self.force, self.torque

    def role_list(self) -> Sequence[str]:
        return list(self.roles)
