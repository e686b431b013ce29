"""Test support: a plain-Python reference of the team's compiled kernel, with leaks to plant.

    team = ReferenceTeam(scenario, scene)                    # a Team whose kernel is Python
    team = ReferenceTeam(scenario, scene, leak="leader_command")   # ... with one leak planted

`team_kernel` and `team_step` are `compiled.team_kernel` and `compiled.team_step` written out
again in plain Python (floats, the math module; |v| as numpy's hypot, the C library's, which
numba's math.hypot calls too). The leader's own law stays `compiled.leader_kernel`, called as
`team_step` calls it. `ReferenceTeam` is `team.Team` with `compiled.team_step` and
`compiled.team_kernel` swapped for these during each `control` call: its roles, events,
constants and glue are the Team's own. Unless told to keep the Team's levers it sets each
robot's yaw-hold lever itself, z x r_i / |r_i|^2 from its own grip alone, so that the
unmutated reference is local whatever `controllers` does with the levers.

tests/test_locality.py shows this reference equal to the compiled kernel bit for bit, then
plants each of LEAKS in it, one at a time, to show that its locality checks fail on every one.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from coop_manip.agents import compiled
from coop_manip.agents.compiled import (
    CORR_T,
    CORR_X,
    CORR_Y,
    GRIP_X,
    GRIP_Y,
    HELD,
    K_BOOST,
    K_CENTRE,
    K_DAMPING,
    K_EPSILON,
    K_FOLLOWER_DAMPING,
    K_MAX_FORCE,
    K_MAX_TORQUE,
    K_PUSH_GAIN,
    K_STIFFNESS,
    K_WRIST_GAIN,
    LAW_CB_ANTS,
    LAW_PRESET,
    LEVER_X,
    LEVER_Y,
    O_BIAS_X,
    O_BIAS_Y,
    O_DAMPING,
    O_FX,
    O_FY,
    O_SERVO,
    O_TORQUE,
    ROLE,
    ROLE_FOLLOWER,
    ROLE_LEADER,
    ROLE_STUCK,
    START,
    TURNED,
)
from coop_manip.agents.sensing import COLUMNS
from coop_manip.agents.team import Team

_SX = COLUMNS["force_site"].start
_WT = COLUMNS["torque"]
_VX = COLUMNS["contact_velocity"].start
_OMEGA = COLUMNS["angular_velocity"]
_PX = COLUMNS["position"].start
_YAW = COLUMNS["yaw"]
_MX = COLUMNS["motor"].start
_AX = COLUMNS["attachment_velocity"].start
_SPIN = COLUMNS["attachment_omega"]

# The leaks that can be planted, each a way a follower could come to depend on another
# robot: at run time (what its kernel row reads) or at setup (its lever).
RUN_TIME_LEAKS = (
    "leader_velocity",  # (a) a follower adds the leader's attachment velocity to its push
    "leader_command",  # (b) a follower adds the leader's command to its push
    "neighbour_turn",  # (c) its count of the turn (TURNED) integrates a neighbour's gyro
    "neighbour_velocity",  # (d) its law reads a neighbour's attachment velocity too
    "neighbour_hold_gyro",  # (e) its yaw hold's damping reads a neighbour's gyro
)
SETUP_LEAKS = (
    "mean_grip_lever",  # (f) its lever from its grip less the team's mean grip
    "leader_grip_lever",  # (g) its lever from its grip less the leader's, set at hand-overs
)
LEAKS = RUN_TIME_LEAKS + SETUP_LEAKS
SMALL = 1e-6  # how much of the leaked quantity the additive leaks add: far below any tolerance


# ------------------------------------------------------------- the per-robot functions


def _hypot(x: float, y: float) -> float:
    return float(np.hypot(x, y))  # the C library's hypot, as numba's math.hypot


def _cos_sin(x: float) -> tuple[float, float]:
    if not math.isfinite(x):  # the C library's cos and sin give NaN where Python's raise
        return math.nan, math.nan
    return math.cos(x), math.sin(x)


def cb_ants_force(vx: float, vy: float, boost: float, epsilon: float) -> tuple[float, float]:
    v = _hypot(vx, vy)
    if not v < math.inf:
        return 0.0, 0.0
    scale = boost / (v if v > epsilon else epsilon)
    return vx * scale, vy * scale


def p_ants_force(vx: float, vy: float, gain: float) -> tuple[float, float]:
    fx, fy = gain * vx, gain * vy
    if not (math.isfinite(fx) and math.isfinite(fy)):
        return 0.0, 0.0
    return fx, fy


def hold_force(lx, ly, heading, turned, omega, stiffness, damping) -> tuple[float, float]:
    moment = -damping * omega - stiffness * turned
    c, s = _cos_sin(heading)
    return moment * (c * lx - s * ly), moment * (s * lx + c * ly)


def wrist_correction(kept: float, took: float, gain: float) -> float:
    if gain >= 1.0:
        return took
    return kept + gain * (took - kept)


def _clamp(x: float, low: float, high: float) -> float:
    return low if x < low else (high if x > high else x)


# ---------------------------------------------------------------------------- the team


def team_kernel(
    block, state, made, constants, law, holding, looping, period, lead, leading, leader_row,
    lfx, lfy, ltorque, lservo, ldamping, lbias_x, lbias_y, *, leak: str | None = None,
):  # fmt: skip
    """`compiled.team_kernel` in plain Python (same arguments, same writes), with `leak`
    (one of RUN_TIME_LEAKS) planted in it when given. A robot's neighbour is row i + 1."""
    boost = float(constants[K_BOOST])
    push_gain = float(constants[K_PUSH_GAIN])
    epsilon = float(constants[K_EPSILON])
    follower_damping = float(constants[K_FOLLOWER_DAMPING])
    gain = float(constants[K_WRIST_GAIN])
    limit = float(constants[K_MAX_FORCE])
    most = float(constants[K_MAX_TORQUE])
    stiffness = float(constants[K_STIFFNESS])
    damping = float(constants[K_DAMPING])
    blend = float(constants[compiled.K_BLEND])  # followers.heading_blend
    decay = math.exp(-period / blend) if blend > 0.0 else 1.0
    centre = float(constants[K_CENTRE]) != 0.0
    rows = block.tolist()
    n = len(rows)
    for i in range(n):
        row = rows[i]
        other = rows[(i + 1) % n]  # what a leak reads of its neighbour
        own = state[i].tolist()
        role = int(own[ROLE])
        spin = row[_SPIN]
        fx = fy = torque = servo = yaw_damping = 0.0
        if holding or centre:
            gyro = other[_SPIN] if leak == "neighbour_turn" else spin
            own[TURNED] += period * gyro
            held = own[HELD] + period * gyro
            if decay < 1.0:
                held = decay * held + (1.0 - decay) * (row[_YAW] - own[START])
            own[HELD] = held
        if i == lead and leading:
            fx, fy, torque = lfx, lfy, ltorque
        elif role in (ROLE_FOLLOWER, ROLE_STUCK):
            yaw_damping = follower_damping
            vx, vy = row[_AX], row[_AX + 1]
            if centre:  # v_i - omega x r_i, its own grip turned by its count of the turn
                c, s = _cos_sin(own[START] + own[TURNED])
                gx, gy = own[GRIP_X], own[GRIP_Y]
                vx += spin * (s * gx + c * gy)
                vy -= spin * (c * gx - s * gy)
            if leak == "neighbour_velocity":
                vx, vy = vx + SMALL * other[_AX], vy + SMALL * other[_AX + 1]
            if law == LAW_PRESET:
                fx, fy, torque = float(made[i, 6]), float(made[i, 7]), float(made[i, 8])
            elif law == LAW_CB_ANTS:
                fx, fy = cb_ants_force(vx, vy, boost, epsilon)
            else:
                fx, fy = p_ants_force(vx, vy, push_gain)
            if leak == "leader_velocity":
                fx, fy = fx + SMALL * rows[lead][_AX], fy + SMALL * rows[lead][_AX + 1]
            elif leak == "leader_command":
                fx, fy = fx + SMALL * lfx, fy + SMALL * lfy
            if holding:
                gyro = other[_SPIN] if leak == "neighbour_hold_gyro" else spin
                hx, hy = hold_force(
                    own[LEVER_X], own[LEVER_Y], own[START] + own[TURNED], own[HELD], gyro,
                    stiffness, damping,
                )  # fmt: skip
                fx += hx
                fy += hy
        law_fx, law_fy, law_torque = fx, fy, torque
        if i == leader_row:
            servo, yaw_damping = lservo, ldamping
            fx += lbias_x
            fy += lbias_y
        if looping and role in (ROLE_LEADER, ROLE_FOLLOWER, ROLE_STUCK):
            c, s = _cos_sin(row[_YAW])
            sx, sy = row[_SX], row[_SX + 1]
            own[CORR_X] = wrist_correction(own[CORR_X], row[_MX] - (c * sx - s * sy), gain)
            own[CORR_Y] = wrist_correction(own[CORR_Y], row[_MX + 1] - (s * sx + c * sy), gain)
            own[CORR_T] = wrist_correction(own[CORR_T], row[_MX + 2] - row[_WT], gain)
            fx, fy, torque = fx + own[CORR_X], fy + own[CORR_Y], torque + own[CORR_T]
        vx = servo * row[_VX]
        fx = _clamp(fx, vx - limit, vx + limit)
        vy = servo * row[_VX + 1]
        fy = _clamp(fy, vy - limit, vy + limit)
        brake = yaw_damping * row[_OMEGA]
        torque = _clamp(torque, brake - most, brake + most)
        state[i] = own
        made[i] = (fx, fy, torque, servo, servo, yaw_damping, law_fx, law_fy, law_torque)


def team_step(
    block, state, made, constants, law, holding, looping, period, lead, leading, leader_row,
    leader_state, leader_constants, leader_out,
    t, px, py, pvx, pvy, qvx, qvy, yaw_reference, next_heading, *, leak: str | None = None,
):  # fmt: skip
    """`compiled.team_step`: the leader's law (`compiled.leader_kernel`, the compiled one) on
    its own row, then the reference `team_kernel`."""
    row = block[lead].tolist()
    compiled.leader_kernel(
        leader_state, leader_constants, leader_out, t, row[_VX], row[_VX + 1], row[_AX],
        row[_AX + 1], row[_PX], row[_PX + 1], row[_YAW], row[_OMEGA], row[_SPIN], True,
        px, py, pvx, pvy, qvx, qvy, yaw_reference, next_heading,
    )  # fmt: skip
    o = leader_out.tolist()
    team_kernel(
        block, state, made, constants, law, holding, looping, period, lead, leading,
        leader_row, o[O_FX], o[O_FY], o[O_TORQUE], o[O_SERVO], o[O_DAMPING], o[O_BIAS_X],
        o[O_BIAS_Y], leak=leak,
    )  # fmt: skip


# ---------------------------------------------------------------------------- the levers


def own_lever(grip: np.ndarray) -> tuple[float, float]:
    """z x r / |r|^2 of one grip r alone (a local lever; 0 at the centroid)."""
    x, y = float(grip[0]), float(grip[1])
    squared = x * x + y * y
    return (-y / squared, x / squared) if squared > 0.0 else (0.0, 0.0)


def reference_levers(grips: np.ndarray, lead: int, leak: str | None) -> np.ndarray:
    """Each robot's lever (N, 2): `own_lever` of its own grip, or, with a setup leak, of
    its grip less the team's mean grip (`mean_grip_lever`) or less the leader's grip
    (`leader_grip_lever`)."""
    grips = np.asarray(grips, dtype=float)
    if leak == "mean_grip_lever":
        grips = grips - grips.mean(axis=0)
    elif leak == "leader_grip_lever":
        grips = grips - grips[lead]
    return np.array([own_lever(r) for r in grips])


class ReferenceTeam(Team):
    """`Team` whose kernel is the plain-Python reference (`team_step`, `team_kernel`), with
    `leak` (one of LEAKS) planted when given; its levers `reference_levers` of its grips,
    or the Team's own with `keep_levers`."""

    def __init__(self, scenario, scene, *, leak: str | None = None, keep_levers: bool = False):
        if leak is not None and leak not in LEAKS:
            raise ValueError(f"unknown leak {leak!r}")
        super().__init__(scenario, scene)
        self.leak = leak
        self.keep_levers = keep_levers
        self._set_levers()

    def _set_levers(self) -> None:
        if self.keep_levers or self.levers is None:
            return
        levers = reference_levers(self.scene.contact_points, self.leader_index, self.leak)
        self._state[:, [LEVER_X, LEVER_Y]] = levers

    def apply_events(self, t, data):
        happened = super().apply_events(t, data)
        if happened and self.leak == "leader_grip_lever":
            self._set_levers()  # the planted leak: every lever set again for the new leader
        return happened

    def control(self, t, measured, object_velocity=None):
        saved = compiled.team_step, compiled.team_kernel
        leak = self.leak if self.leak in RUN_TIME_LEAKS else None
        compiled.team_step = _with(team_step, leak)
        compiled.team_kernel = _with(team_kernel, leak)
        try:
            return super().control(t, measured, object_velocity)
        finally:
            compiled.team_step, compiled.team_kernel = saved


def _with(kernel: Callable, leak: str | None) -> Callable:
    def call(*args):
        return kernel(*args, leak=leak)

    return call
