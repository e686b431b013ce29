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


# ------------------------------------------------------------------------------ the leader
# `controllers.Leader.command` as a kernel: its state in one float64 array (L_*), its
# constants in another (C_*), its command written to `out` (O_*). The path's references are
# the caller's (the trajectory stays Python): at t, at t + dt (feedforward) and its headings.
(L_HAS_OBJECT, L_SINCE, L_HEADING, L_KEPT, L_STEP, L_SMOOTH, L_IX, L_IY, L_MOVING) = range(9)
LEADER_STATE_WIDTH = 9
(
    C_GAIN, C_INTEGRAL_GAIN, C_POSITION_GAIN, C_YAW_GAIN, C_OMEGA_GAIN, C_ARRIVAL, C_END,
    C_SHARE, C_RESISTANCE, C_EPSILON, C_AX, C_AY, C_OX, C_OY, C_MAX_FORCE, C_MAX_TORQUE,
    C_TIMESTEP, C_MASS, C_COUNT, C_MOMENT_LIMIT, C_FEEDFORWARD, C_SERVO_DAMPING, C_PI,
    C_PATH_YAW, C_CUTOFF, C_MOMENT_GAIN,
) = range(26)  # fmt: skip
LEADER_CONSTANTS_WIDTH = 26
O_FX, O_FY, O_TORQUE, O_SERVO, O_DAMPING, O_BIAS_X, O_BIAS_Y, O_DX, O_DY = range(9)
_TWO_PI = 2.0 * math.pi


@numba.njit(cache=True, nogil=True)
def _remainder(x, y):
    """math.remainder(x, y) for finite x and y > 0 (CPython's m_remainder: exact)."""
    absx, absy = math.fabs(x), math.fabs(y)
    m = absx % absy
    c = absy - m
    if m < c:
        r = m
    elif m > c:
        r = -c
    else:
        r = m - 2.0 * ((0.5 * (absx - m)) % absy)
    return math.copysign(1.0, x) * r


@numba.njit(cache=True, nogil=True)
def _two_product(x, y):
    """x*y as hi + lo exactly (Dekker, with Veltkamp's splitting: what fma(x, y, -x*y)
    gives, for the products of numbers below 1 in magnitude that `_py_hypot` takes)."""
    z = x * y
    t = x * 134217729.0
    xh = t - (t - x)
    xl = x - xh
    t = y * 134217729.0
    yh = t - (t - y)
    yl = y - yh
    return z, ((xh * yh - z) + xh * yl + xl * yh) + xl * yl


@numba.njit(cache=True, nogil=True)
def _py_hypot(a, b):
    """CPython's math.hypot (Modules/mathmodule.c vector_norm: scaled exact squares, a
    compensated sum, one differential correction), not the C library's hypot that numba's
    math.hypot and numpy's np.hypot call: the two differ by an ulp in about 0.6% of cases,
    and the leader's law (`controllers.Leader`) uses Python's."""
    x0, x1 = math.fabs(a), math.fabs(b)
    big = 0.0
    if x0 > big:
        big = x0
    if x1 > big:
        big = x1
    if math.isinf(big):
        return big
    if math.isnan(x0) or math.isnan(x1):
        return math.nan
    if big == 0.0:
        return big
    _, e = math.frexp(big)
    if e < -1023:  # pragma: no cover (subnormals: ldexp(1, -e) would overflow)
        least = 2.2250738585072014e-308
        return least * _py_hypot(x0 / least, x1 / least)
    scale = math.ldexp(1.0, -e)
    csum, frac1, frac2 = 1.0, 0.0, 0.0
    for x in (x0, x1):
        x *= scale
        hi, lo = _two_product(x, x)
        total = csum + hi
        frac2 += (csum - total) + hi
        csum = total
        frac1 += lo
    h = math.sqrt(csum - 1.0 + (frac1 + frac2))
    hi, lo = _two_product(-h, h)
    total = csum + hi
    frac2 += (csum - total) + hi
    csum = total
    frac1 += lo
    x = csum - 1.0 + (frac1 + frac2)
    h += x / (2.0 * h)
    return h / scale


@numba.njit(cache=True, nogil=True)
def leader_kernel(st, k, out, t, row, px, py, pvx, pvy, qvx, qvy, yaw_reference, next_heading):
    """`Leader.command(t, ...)` from the leader's own sensor row `row` (the turn rate read:
    its attachment gyro). (px, py, pvx, pvy): the path at t; (qvx, qvy) its velocity at
    t + dt (feedforward); yaw_reference: the heading held (the path's at t in `path` mode);
    next_heading: the path's heading at t + dt (`path` mode with the servo damping)."""
    vx, vy = row[_VX], row[_VY]
    posx, posy = row[12], row[13]
    yaw, angular_velocity, turn_rate = row[_YAW], row[_OMEGA], row[_SPIN]
    if not math.isfinite(vx + vy + posx + posy + yaw + angular_velocity + turn_rate):
        for j in range(out.shape[0]):
            out[j] = 0.0
        return
    # _object_motion
    twist = turn_rate - angular_velocity
    if st[L_HAS_OBJECT] == 0.0:
        heading, kept = yaw, twist
    else:
        heading, kept = st[L_HEADING], st[L_KEPT]
        step = t - st[L_SINCE]
        if step != st[L_STEP]:
            st[L_STEP] = step
            st[L_SMOOTH] = 1.0 - math.exp(-step * k[C_CUTOFF])
        heading += step * turn_rate
        kept += st[L_SMOOTH] * (twist - kept)
    st[L_HAS_OBJECT], st[L_SINCE], st[L_HEADING], st[L_KEPT] = 1.0, t, heading, kept
    spin = angular_velocity + kept
    c, s = math.cos(heading), math.sin(heading)
    ax, ay = k[C_AX], k[C_AY]
    rx, ry = c * ax - s * ay, s * ax + c * ay
    cx, cy = posx - rx, posy - ry
    cvx, cvy = vx + spin * ry, vy - spin * rx
    dx = pvx + k[C_POSITION_GAIN] * (px - cx)
    dy = pvy + k[C_POSITION_GAIN] * (py - cy)
    limit = k[C_MAX_FORCE]
    gain, integral_gain, share, epsilon = k[C_GAIN], k[C_INTEGRAL_GAIN], k[C_SHARE], k[C_EPSILON]
    steady = False
    steady_x = steady_y = 0.0
    fx = fy = 0.0
    if share > 0.0 and t >= k[C_END] and _py_hypot(px - cx, py - cy) < k[C_ARRIVAL]:
        st[L_IX] = st[L_IY] = 0.0
    elif k[C_PI] == 0.0:  # the paper's law
        desired_speed = _py_hypot(dx, dy)
        x = desired_speed - _py_hypot(vx, vy)
        magnitude = gain * (0.0 if x < 0.0 else x)
        scale = magnitude / desired_speed if desired_speed > 0.0 else 0.0
        if scale < math.inf:
            fx, fy = scale * dx, scale * dy
        else:
            fx = math.copysign(limit, dx) if dx else 0.0
            fy = math.copysign(limit, dy) if dy else 0.0
    else:
        ex, ey = dx - cvx, dy - cvy
        speed = _py_hypot(cvx, cvy)
        moving = speed > epsilon
        if moving and st[L_MOVING] == 0.0 and integral_gain > 0.0 and share > 0.0:
            ix, iy = st[L_IX], st[L_IY]  # _break_away
            magnitude = _py_hypot(ix, iy) * integral_gain
            if magnitude > share:
                scale = share / magnitude
                st[L_IX], st[L_IY] = ix * scale, iy * scale
        st[L_MOVING] = 1.0 if moving else 0.0
        ix, iy = st[L_IX], st[L_IY]
        fx = gain * ex + integral_gain * ix
        fy = gain * ey + integral_gain * iy
        if k[C_FEEDFORWARD] != 0.0:  # _feedforward
            inertia = k[C_MASS] / k[C_TIMESTEP]
            fx += inertia * (qvx - pvx)
            fy += inertia * (qvy - pvy)
            reference = _py_hypot(pvx, pvy)
            if share > 0.0 and reference > 0.0:
                x = 1.0 - speed / epsilon
                resting = 0.0 if x < 0.0 else x
                friction = share * (1.0 + (k[C_COUNT] - 1.0) * resting)
                x = reference / epsilon
                scale = friction * (1.0 if x > 1.0 else x) / reference
                fx += scale * pvx
                fy += scale * pvy
            fx += k[C_RESISTANCE] * pvx
            fy += k[C_RESISTANCE] * pvy
            steady = True
            steady_x, steady_y = fx - gain * ex, fy - gain * ey
        if abs(fx) < limit and abs(fy) < limit:
            st[L_IX], st[L_IY] = ix + ex * k[C_TIMESTEP], iy + ey * k[C_TIMESTEP]
    fx = -limit if fx < -limit else (limit if fx > limit else fx)
    fy = -limit if fy < -limit else (limit if fy > limit else fy)
    servo_damping = k[C_SERVO_DAMPING] != 0.0
    servo = gain if servo_damping and k[C_PI] != 0.0 else 0.0
    bias_x = bias_y = 0.0
    if servo != 0.0:
        ox, oy = k[C_OX], k[C_OY]
        c, s = math.cos(yaw), math.sin(yaw)
        wx, wy = c * ox - s * oy, s * ox + c * oy
        bias_x = servo * (vx + angular_velocity * wy)
        bias_y = servo * (vy - angular_velocity * wx)
    torque = k[C_YAW_GAIN] * _remainder(yaw_reference - yaw, _TWO_PI)
    if steady:
        moment = k[C_MOMENT_GAIN] * (rx * steady_y - ry * steady_x)
        most = k[C_MOMENT_LIMIT]
        torque -= -most if moment < -most else (most if moment > most else moment)
    if not servo_damping:
        torque -= k[C_OMEGA_GAIN] * angular_velocity
    elif k[C_PATH_YAW] != 0.0:
        turned = next_heading - yaw_reference
        torque += k[C_OMEGA_GAIN] * _remainder(turned, _TWO_PI) / k[C_TIMESTEP]
    most = k[C_MAX_TORQUE]
    torque = -most if torque < -most else (most if torque > most else torque)
    out[O_FX], out[O_FY], out[O_TORQUE] = fx, fy, torque
    out[O_SERVO], out[O_DAMPING] = servo, k[C_OMEGA_GAIN] if servo_damping else 0.0
    out[O_BIAS_X], out[O_BIAS_Y], out[O_DX], out[O_DY] = bias_x, bias_y, dx, dy


class CompiledLeader:
    """A `controllers.Leader`'s law run by `leader_kernel`: its constants read from it once,
    its state in `state`; the path evaluated in Python."""

    def __init__(self, leader) -> None:
        from coop_manip.agents.controllers import TWIST_CUTOFF

        self.leader = leader
        self.trajectory = leader.trajectory
        self.timestep = leader.timestep
        self.feedforward = leader.feedforward
        self.path_yaw = leader.yaw_mode == "path"
        self.path_rate = self.path_yaw and leader.servo_damping
        self.yaw_reference = leader.yaw_reference
        k = np.zeros(LEADER_CONSTANTS_WIDTH)
        k[C_GAIN], k[C_INTEGRAL_GAIN] = leader.gain, leader.integral_gain
        k[C_POSITION_GAIN], k[C_YAW_GAIN] = leader.position_gain, leader.yaw_gain
        k[C_OMEGA_GAIN], k[C_ARRIVAL] = leader.omega_gain, leader.arrival_tolerance
        k[C_END], k[C_SHARE], k[C_RESISTANCE] = leader.end_time, leader.share, leader.resistance
        k[C_EPSILON] = leader.speed_epsilon
        k[C_AX], k[C_AY] = leader.attachment
        k[C_OX], k[C_OY] = leader.wrist_offset
        k[C_MAX_FORCE], k[C_MAX_TORQUE] = leader.max_force, leader.max_torque
        k[C_TIMESTEP], k[C_MASS], k[C_COUNT] = leader.timestep, leader.mass, leader.count
        k[C_MOMENT_LIMIT] = leader.moment_limit
        k[C_FEEDFORWARD] = float(leader.feedforward)
        k[C_SERVO_DAMPING] = float(leader.servo_damping)
        k[C_PI] = float(leader.law == "pi")
        k[C_PATH_YAW] = float(self.path_yaw)
        k[C_CUTOFF] = TWIST_CUTOFF
        k[C_MOMENT_GAIN] = leader.moment_gain
        self.constants = k
        self.state = np.zeros(LEADER_STATE_WIDTH)
        self.state[L_STEP] = math.nan
        self.out = np.zeros(9)
        self._ahead_t, self._ahead = math.nan, (0.0, 0.0, 0.0, 0.0)

    def references(self, t: float) -> tuple[float, ...]:
        """The path's values at t (and t + dt) that the kernel reads."""
        trajectory = self.trajectory
        px, py, pvx, pvy = self._ahead if self._ahead_t == t else trajectory.reference_xy(t)
        qvx = qvy = 0.0
        if self.feedforward:
            following = t + self.timestep
            self._ahead_t, self._ahead = following, trajectory.reference_xy(following)
            qvx, qvy = self._ahead[2], self._ahead[3]
        reference = trajectory.heading_at(t) if self.path_yaw else self.yaw_reference
        after = trajectory.heading_at(t + self.timestep) if self.path_rate else 0.0
        return px, py, pvx, pvy, qvx, qvy, reference, after


@numba.njit(cache=True, nogil=True)
def team_step(
    block, state, made, constants, law, holding, looping, period, lead, leading, leader_row,
    leader_state, leader_constants, leader_out,
    t, px, py, pvx, pvy, qvx, qvy, yaw_reference, next_heading,
):  # fmt: skip
    """The leader's law (`leader_kernel`) on its own row, then every robot's
    (`team_kernel`): a team led by a `Leader`, one call a step."""
    leader_kernel(
        leader_state, leader_constants, leader_out, t, block[lead],
        px, py, pvx, pvy, qvx, qvy, yaw_reference, next_heading,
    )  # fmt: skip
    o = leader_out
    team_kernel(
        block, state, made, constants, law, holding, looping, period, lead, leading,
        leader_row, o[O_FX], o[O_FY], o[O_TORQUE], o[O_SERVO], o[O_DAMPING], o[O_BIAS_X],
        o[O_BIAS_Y],
    )  # fmt: skip
