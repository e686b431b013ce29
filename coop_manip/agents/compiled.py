"""PROTOTYPE (branch numba-proto): the team's per-step laws compiled with numba.

    from coop_manip.agents.compiled import team_kernel, leader_kernel

`team_kernel` is `Team._control_few` (and `_motors_many` / `_limited` with the follower
laws and the yaw hold) as one compiled loop over the robots, for any N: row i of the output
is made of row i of the sensor block, robot i's own state row and shared constants alone.
The same IEEE operations in the same order as the float path (hypot, cos, sin from the C
library, as numpy's), so the results agree to rounding (tests/test_compiled.py).

State per robot, one float64 row of `state` (N, STATE_WIDTH):
    TURNED, START: the yaw hold's count of the object's turn and its heading at the start
    LEVER_X, LEVER_Y: its balanced lever (rotation_hold)
    CORR_X, CORR_Y, CORR_T: its wrist-loop correction
    ROLE: its role's code (ROLE_CODES)
"""

from __future__ import annotations

import math

import numba
import numpy as np

ROLE_CODES = {"leader": 0, "human": 1, "follower": 2, "detached": 3, "failed": 4, "stuck": 5}
TURNED, START, LEVER_X, LEVER_Y, CORR_X, CORR_Y, CORR_T, ROLE = range(8)
STATE_WIDTH = 8
LAW_PRESET, LAW_CB_ANTS, LAW_P_ANTS = 0, 1, 2
# the team's constants, one float64 array (`team_kernel`'s `constants`)
(
    K_BOOST,
    K_PUSH_GAIN,
    K_EPSILON,
    K_FOLLOWER_DAMPING,
    K_WRIST_GAIN,
    K_MAX_FORCE,
    K_MAX_TORQUE,
    K_STIFFNESS,
    K_DAMPING,
) = range(9)
CONSTANTS_WIDTH = 9

# sensor block columns (sensing.COLUMNS)
_SX, _SY, _WT, _VX, _VY, _OMEGA, _YAW, _MX, _MY, _MT, _AX, _AY, _SPIN = (
    0, 1, 5, 6, 7, 11, 15, 16, 17, 18, 19, 20, 24,
)  # fmt: skip


@numba.njit(cache=True, nogil=True)
def team_kernel(
    block,  # (N, 25) sensor block
    state,  # (N, STATE_WIDTH) each robot's own state, updated in place
    made,  # (N, 9) out: motor commands (6), the laws' force x, y and torque; law 0 reads 6:9
    constants,  # (CONSTANTS_WIDTH,)
    law,  # LAW_*
    holding,  # the yaw hold on
    looping,  # the wrist loop on
    period,  # s since the last update (0 at the first)
    lead,  # the leader's row
    leading,  # whether the leader's command applies (it is leading)
    leader_row,  # lead if its role is "leader" (servos), else -1
    lfx, lfy, ltorque, lservo, ldamping, lbias_x, lbias_y,  # the leader's command
):  # fmt: skip
    boost = constants[K_BOOST]
    push_gain = constants[K_PUSH_GAIN]
    epsilon = constants[K_EPSILON]
    follower_damping = constants[K_FOLLOWER_DAMPING]
    gain = constants[K_WRIST_GAIN]
    limit = constants[K_MAX_FORCE]
    most = constants[K_MAX_TORQUE]
    stiffness = constants[K_STIFFNESS]
    damping = constants[K_DAMPING]
    deadbeat = gain >= 1.0
    for i in range(block.shape[0]):
        row = block[i]
        own = state[i]
        role = int(own[ROLE])
        spin = row[_SPIN]
        fx = 0.0
        fy = 0.0
        torque = 0.0
        servo = 0.0
        yaw_damping = 0.0
        if holding:
            own[TURNED] += period * spin
        if i == lead and leading:
            fx, fy, torque = lfx, lfy, ltorque
        elif role == 2 or role == 5:  # follower, stuck
            yaw_damping = follower_damping
            if law == LAW_PRESET:
                fx, fy, torque = made[i, 6], made[i, 7], made[i, 8]
            elif law == LAW_CB_ANTS:
                ax, ay = row[_AX], row[_AY]
                v = math.hypot(ax, ay)
                if v < math.inf:  # else a broken sensor (inf or NaN): no push
                    scale = boost / (v if v > epsilon else epsilon)
                    fx, fy = ax * scale, ay * scale
            else:
                fx, fy = push_gain * row[_AX], push_gain * row[_AY]
                if not (math.isfinite(fx) and math.isfinite(fy)):
                    fx = fy = 0.0
            if holding:
                moment = -damping * spin - stiffness * own[TURNED]
                heading = own[START] + own[TURNED]
                c, s = math.cos(heading), math.sin(heading)
                lx, ly = own[LEVER_X], own[LEVER_Y]
                fx += moment * (c * lx - s * ly)
                fy += moment * (s * lx + c * ly)
        law_fx, law_fy, law_torque = fx, fy, torque
        if i == leader_row:
            servo, yaw_damping = lservo, ldamping
            fx += lbias_x
            fy += lbias_y
        if looping and (role == 0 or role == 2 or role == 5):  # leader, follower, stuck
            yaw = row[_YAW]
            c, s = math.cos(yaw), math.sin(yaw)
            sx, sy = row[_SX], row[_SY]
            took_x = row[_MX] - (c * sx - s * sy)
            took_y = row[_MY] - (s * sx + c * sy)
            took_t = row[_MT] - row[_WT]
            if deadbeat:
                own[CORR_X], own[CORR_Y], own[CORR_T] = took_x, took_y, took_t
            else:
                own[CORR_X] += gain * (took_x - own[CORR_X])
                own[CORR_Y] += gain * (took_y - own[CORR_Y])
                own[CORR_T] += gain * (took_t - own[CORR_T])
            fx, fy, torque = fx + own[CORR_X], fy + own[CORR_Y], torque + own[CORR_T]
        vx = servo * row[_VX]
        low, high = vx - limit, vx + limit
        fx = low if fx < low else (high if fx > high else fx)
        vy = servo * row[_VY]
        low, high = vy - limit, vy + limit
        fy = low if fy < low else (high if fy > high else fy)
        brake = yaw_damping * row[_OMEGA]
        low, high = brake - most, brake + most
        torque = low if torque < low else (high if torque > high else torque)
        out = made[i]
        out[0], out[1], out[2] = fx, fy, torque
        out[3], out[4], out[5] = servo, servo, yaw_damping
        out[6], out[7], out[8] = law_fx, law_fy, law_torque


def role_codes(roles) -> np.ndarray:
    return np.array([ROLE_CODES[r] for r in roles], dtype=float)
