"""The robots' per-step laws, compiled with numba: the one implementation of their arithmetic.

    team_kernel(block, state, made, constants, law, ...)   # every robot's command, any N
    leader_kernel(state, constants, out, t, ...)            # the leader's force and torque
    team_step(...)                                          # both, one call a step

`team.Team` (roles, events, the state's arrays) and `controllers` (the laws' parameters)
call these; nothing else computes a law. Which law a code is: the table of laws
(`coop_manip.config.laws`).

Locality: row i of `team_kernel`'s output is made of row i of the sensor block, robot i's
own state row and the shared constants alone (plus, for the leader's row, the leader's own
command): each robot's law is a function of scalars (`cb_ants_force`, `p_ants_force`,
`hold_force`, `wrist_correction`) called on its own row, and every per-robot constant in
its state row (its lever) comes from its own grip (`coop_manip.agents.knowledge` lists what
each robot knows). tests/test_locality.py checks it: another robot's readings (the leader's
included) changed over many updates, or its grip or role changed at setup, leave a
follower's commands the same to the bit; and the check fails on planted leaks.

Each robot's state is one float64 row of `state` (N, STATE_WIDTH):
    TURNED, START: its count of the object's turn (its attachment gyro integrated) and its
        heading at the start: the object's heading, for the hold's direction and the grip's
    HELD: the turn the hold's stiffness acts on: that count blended with its own heading
        encoder's (yaw - START) below 1/`followers.heading_blend` (none at 0: then equal to
        TURNED), so that a gyro bias b leaves b*tau, not b*t
    LEVER_X, LEVER_Y: its yaw-hold lever, from its own grip (`controllers.rotation_lever`)
    CORR_X, CORR_Y, CORR_T: its wrist-loop correction
    ROLE: its role's code (ROLE_CODES)
    GRIP_X, GRIP_Y: its own grip r_i from the centroid, object frame (`followers.motion =
        centre`: its estimate of the centre's velocity)

The kernels are compiled at their first call and cached (`coop_manip.agents.jit`).
"""

from __future__ import annotations

import math

import numpy as np

from coop_manip.agents.jit import compiled as _compiled  # the package's njit
from coop_manip.agents.sensing import COLUMNS
from coop_manip.config import laws

ROLE_LEADER, ROLE_HUMAN, ROLE_FOLLOWER, ROLE_DETACHED, ROLE_FAILED, ROLE_STUCK = range(6)
ROLE_CODES = {
    "leader": ROLE_LEADER,
    "human": ROLE_HUMAN,
    "follower": ROLE_FOLLOWER,
    "detached": ROLE_DETACHED,
    "failed": ROLE_FAILED,
    "stuck": ROLE_STUCK,
}
TURNED, START, LEVER_X, LEVER_Y, CORR_X, CORR_Y, CORR_T, ROLE, HELD, GRIP_X, GRIP_Y = range(11)
STATE_WIDTH = 11
# the laws' codes, from the table of laws (`Law.code`); LAW_PRESET: forces set by the caller
LAW_PRESET, LAW_CB_ANTS, LAW_P_ANTS = laws.PRESET, laws.CB_ANTS.code, laws.P_ANTS.code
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
    K_BLEND,
    K_CENTRE,
) = range(11)
CONSTANTS_WIDTH = 11
# Each slot of the team's constants and the `resolve.TeamSetup` field it is packed from
# (`pack`): the one place a slot meets its value.
TEAM_LAYOUT = {
    K_BOOST: "followers.boost",
    K_PUSH_GAIN: "followers.push_gain",
    K_EPSILON: "followers.speed_epsilon",
    K_FOLLOWER_DAMPING: "followers.rotation_damping",
    K_WRIST_GAIN: "robots.wrist_gain",
    K_MAX_FORCE: "robots.max_force",
    K_MAX_TORQUE: "robots.max_torque",
    K_STIFFNESS: "followers.hold_stiffness",
    K_DAMPING: "followers.hold_damping",
    K_BLEND: "followers.heading_blend",
    K_CENTRE: "followers.centre",
}


def pack(layout: dict[int, str], source: object) -> np.ndarray:
    """The float64 array a kernel reads: slot i holds the field `layout[i]` of `source` (a
    dotted path of attributes; a flag as 1.0 or 0.0). Every slot 0 .. len(layout) - 1 has
    exactly one field."""
    if sorted(layout) != list(range(len(layout))):
        raise ValueError(f"a layout must name each slot 0..{len(layout) - 1} once")
    packed = np.zeros(len(layout))
    for slot, path in layout.items():
        value = source
        for name in path.split("."):
            value = getattr(value, name)
        packed[slot] = float(value)
    return packed


# the sensor block's columns (`sensing.COLUMNS`), constants of the compiled code
_SX = COLUMNS["force_site"].start  # the wrist's force, its own frame (x, y)
_WT = COLUMNS["torque"]  # the wrist's torque
_VX = COLUMNS["contact_velocity"].start  # the wrist's velocity (x, y)
_OMEGA = COLUMNS["angular_velocity"]  # the wrist's angular velocity
_PX = COLUMNS["position"].start  # the wrist's position (x, y)
_YAW = COLUMNS["yaw"]  # the base's heading
_MX = COLUMNS["motor"].start  # the motors' force (x, y, world frame) and torque
_AX = COLUMNS["attachment_velocity"].start  # the object's velocity at the grip (x, y)
_SPIN = COLUMNS["attachment_omega"]  # the object's angular velocity at the grip


def role_codes(roles) -> np.ndarray:
    return np.array([ROLE_CODES[r] for r in roles], dtype=float)


# ------------------------------------------------------------------------ the follower laws


@_compiled
def cb_ants_force(vx: float, vy: float, boost: float, epsilon: float) -> tuple[float, float]:
    """CB-ANTS with local measurements (eq. 16): F_i = (mu_k*M*g/N) v_i/|v_i| on the
    robot's own velocity v_i = (vx, vy), `boost` = mu_k*M*g/N.

    At v = 0 the direction of motion is undefined: below `epsilon` the boost ramps linearly
    to zero, which keeps the command continuous and finite there (zero at rest) and exactly
    v/|v| above. A broken reading (inf or NaN) gives no push. |v| is the C library's hypot
    (numpy's)."""
    v = math.hypot(vx, vy)
    if not v < math.inf:
        return 0.0, 0.0
    scale = boost / (v if v > epsilon else epsilon)
    return vx * scale, vy * scale


@_compiled
def p_ants_force(vx: float, vy: float, gain: float) -> tuple[float, float]:
    """P-ANTS: the robot pushes with K (`gain`) times its own measured velocity; a command
    that is not finite (a broken sensor reading NaN, inf or an absurd value) gives zero."""
    fx, fy = gain * vx, gain * vy
    if not (math.isfinite(fx) and math.isfinite(fy)):
        return 0.0, 0.0
    return fx, fy


@_compiled
def hold_force(
    lx: float,
    ly: float,
    heading: float,
    turned: float,
    omega: float,
    stiffness: float,
    damping: float,
) -> tuple[float, float]:
    """The force (world frame) with which one robot holds the object's yaw: its moment share
    tau_i = -stiffness turned_i - damping omega_i (`turned`: how far the object has turned
    from the heading to hold; no stiffness, no turn held), delivered at its own attachment
    point as tau_i R(heading_i) L_i (L_i = (lx, ly) its lever, `controllers.rotation_lever`:
    its own grip, in the object's frame at the start; `heading` how far that frame has
    turned since). Every input is the robot's own reading, its own grip or a shared
    constant."""
    moment = -damping * omega - stiffness * turned
    c, s = math.cos(heading), math.sin(heading)
    return moment * (c * lx - s * ly), moment * (s * lx + c * ly)


@_compiled
def wrist_correction(kept: float, took: float, gain: float) -> float:
    """One component of a robot's wrist-loop correction, updated.

    A robot's base sits between its motors and the object: the wrist reads the motors'
    force minus what the base's own inertia (and its weld) took, `took` = motor - wrist.
    Adding that to the law's force makes the object receive the law's force from the next
    step on, so that each robot carries its own base and the object feels the laws alone.
    The correction `kept` moves toward `took` by `gain` (`controllers.wrist_loop_gain`;
    1: deadbeat) each update. Every input is the robot's own reading or state."""
    if gain >= 1.0:
        return took
    return kept + gain * (took - kept)


@_compiled
def _clamp(x: float, low: float, high: float) -> float:
    """min(max(x, low), high), as conditionals."""
    return low if x < low else (high if x > high else x)


# ------------------------------------------------------------------------------- the team


@_compiled
def team_kernel(
    block,  # (N, SENSOR_WIDTH) sensor block
    state,  # (N, STATE_WIDTH) each robot's own state, updated in place
    made,  # (N, 9) out: motor commands (6), the laws' force x, y and torque; LAW_PRESET reads 6:9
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
    """Every robot's motor command, robot by robot: a follower's law (`law`) on its own
    attachment velocity (or, with K_CENTRE, its estimate of the centre's), its yaw hold
    (`hold_force`) and rotation damping; the leader's command, its servos and their bias;
    then every robot's wrist loop (`wrist_correction`) and motor limits.

    The limits keep what each robot's motor and servo apply together within range, from its
    own readings: |ctrl - servo v| <= max_force per axis and |ctrl - c omega| <= max_torque
    (a servo's damping is balanced by the command at the desired velocity, so the command
    alone may exceed the limit; clamping the damping instead would leave a fast-turning
    team's leader no torque to hold its yaw)."""
    boost = constants[K_BOOST]
    push_gain = constants[K_PUSH_GAIN]
    epsilon = constants[K_EPSILON]
    follower_damping = constants[K_FOLLOWER_DAMPING]
    gain = constants[K_WRIST_GAIN]
    limit = constants[K_MAX_FORCE]
    most = constants[K_MAX_TORQUE]
    stiffness = constants[K_STIFFNESS]
    damping = constants[K_DAMPING]
    blend = constants[K_BLEND]  # the gyro-encoder blend's time constant (0: gyro alone)
    decay = math.exp(-period / blend) if blend > 0.0 else 1.0
    centre = constants[K_CENTRE] != 0.0  # push along its estimate of the centre's motion
    counting = holding or centre
    for i in range(block.shape[0]):
        row = block[i]  # robot i's own readings
        own = state[i]  # and its own state
        role = int(own[ROLE])
        spin = row[_SPIN]
        fx = 0.0
        fy = 0.0
        torque = 0.0
        servo = 0.0
        yaw_damping = 0.0
        if counting:  # its own count of the object's turn, from its attachment gyro
            own[TURNED] += period * spin
            held = own[HELD] + period * spin
            if decay < 1.0:  # its encoder's turn below 1/blend, its gyro's above
                held = decay * held + (1.0 - decay) * (row[_YAW] - own[START])
            own[HELD] = held
        if i == lead and leading:
            fx, fy, torque = lfx, lfy, ltorque
        elif role in (ROLE_FOLLOWER, ROLE_STUCK):  # the pushing roles
            yaw_damping = follower_damping
            vx, vy = row[_AX], row[_AX + 1]  # its grip's motion v_i
            if centre:  # v_i - omega x r_i (eq. 7), r_i its own grip turned as it counts
                c, s = math.cos(own[START] + own[TURNED]), math.sin(own[START] + own[TURNED])
                gx, gy = own[GRIP_X], own[GRIP_Y]
                vx += spin * (s * gx + c * gy)
                vy -= spin * (c * gx - s * gy)
            if law == LAW_PRESET:
                fx, fy, torque = made[i, 6], made[i, 7], made[i, 8]
            elif law == LAW_CB_ANTS:
                fx, fy = cb_ants_force(vx, vy, boost, epsilon)
            else:
                fx, fy = p_ants_force(vx, vy, push_gain)
            if holding:  # its share of the yaw hold, at its own grip
                hx, hy = hold_force(
                    own[LEVER_X], own[LEVER_Y], own[START] + own[TURNED], own[HELD], spin,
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
            yaw = row[_YAW]  # the wrist loop: carry its own base
            c, s = math.cos(yaw), math.sin(yaw)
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
        out = made[i]
        out[0], out[1], out[2] = fx, fy, torque
        out[3], out[4], out[5] = servo, servo, yaw_damping
        out[6], out[7], out[8] = law_fx, law_fy, law_torque


# ------------------------------------------------------------------------------ the leader
# `controllers.Leader`'s law: its state in one float64 array (L_*), its constants in another
# (C_*), its command written to `out` (O_*). The path's references are the caller's (the
# trajectory stays Python, `Leader.references`): at t, at t + dt (feedforward) and headings.
(L_HAS_OBJECT, L_SINCE, L_HEADING, L_KEPT, L_STEP, L_SMOOTH, L_IX, L_IY, L_MOVING) = range(9)
LEADER_STATE_WIDTH = 9
(
    C_GAIN, C_INTEGRAL_GAIN, C_POSITION_GAIN, C_YAW_GAIN, C_OMEGA_GAIN, C_ARRIVAL, C_END,
    C_SHARE, C_RESISTANCE, C_EPSILON, C_AX, C_AY, C_OX, C_OY, C_MAX_FORCE, C_MAX_TORQUE,
    C_TIMESTEP, C_MASS, C_COUNT, C_MOMENT_LIMIT, C_FEEDFORWARD, C_SERVO_DAMPING, C_PI,
    C_PATH_YAW, C_CUTOFF,
) = range(25)  # fmt: skip
LEADER_CONSTANTS_WIDTH = 25
# Each slot of the leader's constants and the `controllers.Leader` attribute it is packed
# from (`pack`)
LEADER_LAYOUT = {
    C_GAIN: "gain",
    C_INTEGRAL_GAIN: "integral_gain",
    C_POSITION_GAIN: "position_gain",
    C_YAW_GAIN: "yaw_gain",
    C_OMEGA_GAIN: "omega_gain",
    C_ARRIVAL: "arrival_tolerance",
    C_END: "end_time",
    C_SHARE: "share",
    C_RESISTANCE: "resistance",
    C_EPSILON: "speed_epsilon",
    C_AX: "attachment_x",
    C_AY: "attachment_y",
    C_OX: "wrist_offset_x",
    C_OY: "wrist_offset_y",
    C_MAX_FORCE: "max_force",
    C_MAX_TORQUE: "max_torque",
    C_TIMESTEP: "timestep",
    C_MASS: "mass",
    C_COUNT: "count",
    C_MOMENT_LIMIT: "moment_limit",
    C_FEEDFORWARD: "feedforward",
    C_SERVO_DAMPING: "servo_damping",
    C_PI: "pi",
    C_PATH_YAW: "path_yaw",
    C_CUTOFF: "twist_cutoff",
}
O_FX, O_FY, O_TORQUE, O_SERVO, O_DAMPING, O_BIAS_X, O_BIAS_Y, O_DX, O_DY = range(9)
LEADER_OUT_WIDTH = 9
_TWO_PI = 2.0 * math.pi


@_compiled
def _remainder(x: float, y: float) -> float:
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


@_compiled
def _two_product(x: float, y: float) -> tuple[float, float]:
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


@_compiled
def _py_hypot(a: float, b: float) -> float:
    """CPython's math.hypot (Modules/mathmodule.c vector_norm: scaled exact squares, a
    compensated sum, one differential correction), not the C library's hypot that numba's
    math.hypot and numpy's np.hypot call: the two differ by an ulp in about 0.6% of cases;
    the leader's law has always used Python's (its results' bits stay the same)."""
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
    if e < -1023:  # subnormals: ldexp(1, -e) would overflow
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


@_compiled
def leader_kernel(
    st, k, out, t, vx, vy, avx, avy, posx, posy, yaw, angular_velocity, turn_rate, gyro,
    px, py, pvx, pvy, qvx, qvy, yaw_reference, next_heading,
):  # fmt: skip
    """The leader's force and torque (`controllers.Leader`, whose docstring states the law) from
    its own measurements at time t: its wrist's velocity (vx, vy), the object's velocity at its
    grip (avx, avy: the object's side of its mount, which tells it whether the object moves),
    its wrist's position (posx, posy) and angular velocity, its base's heading (`yaw`, for its
    own yaw loop) and, with `gyro`, the object's turn rate where it holds it (`turn_rate`;
    without, taken as its wrist's `angular_velocity`). `st` (L_*) is its state, `k` (C_*) its
    constants; the command goes to `out` (O_*).

    The path's values: (px, py, pvx, pvy) at t; (qvx, qvy) its velocity at t + dt
    (feedforward); `yaw_reference` the heading held (the path's at t in `path` mode);
    `next_heading` the path's heading at t + dt (`path` mode with the servo damping).
    Lengths are Python's math.hypot (`_py_hypot`), remainders math.remainder's."""
    if not math.isfinite(
        vx + vy + avx + avy + posx + posy + yaw + angular_velocity + (turn_rate if gyro else 0.0)
    ):  # a broken sensor: push nothing rather than pass NaN to the motors
        for j in range(out.shape[0]):
            out[j] = 0.0
        return
    if not gyro:
        heading, spin = yaw, angular_velocity
    else:
        # The object's heading psi and angular velocity omega where the leader holds it.
        # psi: its base's heading at the first update, then the object's turn rate (the
        # attachment gyro) integrated: the base twists on its weld under the leader's
        # torque, the object does not. omega: the wrist's own gyro (collocated with its
        # motors) plus its base's twist rate, the object's rate minus the wrist's, through a
        # first-order low-pass at TWIST_CUTOFF: the slow twist is the object's, the weld's
        # fast give its base's own (the object's rate alone rang the 100-robot piano's floor
        # team into a 14 degree turn; the wrist's alone let a 1.2 t platform ring after each
        # stop).
        twist = turn_rate - angular_velocity
        if st[L_HAS_OBJECT] == 0.0:
            heading, kept = yaw, twist
        else:
            heading, kept = st[L_HEADING], st[L_KEPT]
            step = t - st[L_SINCE]
            if step != st[L_STEP]:  # the low-pass's factor for this update period
                st[L_STEP] = step
                st[L_SMOOTH] = 1.0 - math.exp(-step * k[C_CUTOFF])
            heading += step * turn_rate
            kept += st[L_SMOOTH] * (twist - kept)
        st[L_HAS_OBJECT], st[L_SINCE], st[L_HEADING], st[L_KEPT] = 1.0, t, heading, kept
        spin = angular_velocity + kept
    c, s = math.cos(heading), math.sin(heading)
    ax, ay = k[C_AX], k[C_AY]
    rx, ry = c * ax - s * ay, s * ax + c * ay  # r_1 in the world frame
    cx, cy = posx - rx, posy - ry  # estimated centre
    cvx, cvy = vx + spin * ry, vy - spin * rx  # v_1 - omega x r_1
    dx = pvx + k[C_POSITION_GAIN] * (px - cx)  # desired velocity v_d
    dy = pvy + k[C_POSITION_GAIN] * (py - cy)
    limit = k[C_MAX_FORCE]
    gain, integral_gain, share, epsilon = k[C_GAIN], k[C_INTEGRAL_GAIN], k[C_SHARE], k[C_EPSILON]
    fed = False
    forward_x = forward_y = 0.0
    fx = fy = 0.0
    if (
        share > 0.0  # on the floor; a rolling platform has no friction to hold it
        and t >= k[C_END]
        and _py_hypot(px - cx, py - cy) < k[C_ARRIVAL]
    ):  # arrived: let friction hold the object
        st[L_IX] = st[L_IY] = 0.0
    elif k[C_PI] == 0.0:  # the paper's law, eq. 10
        desired_speed = _py_hypot(dx, dy)
        x = desired_speed - _py_hypot(vx, vy)
        magnitude = gain * (0.0 if x < 0.0 else x)
        scale = magnitude / desired_speed if desired_speed > 0.0 else 0.0
        if scale < math.inf:
            fx, fy = scale * dx, scale * dy
        else:  # an error past the float range: full push along v_d (inf * 0 would be NaN)
            fx = math.copysign(limit, dx) if dx else 0.0
            fy = math.copysign(limit, dy) if dy else 0.0
    else:  # the PI
        ex, ey = dx - cvx, dy - cvy
        # whether the object moves, from its own velocity at the grip, not the wrist's: a
        # base on its weld shakes at centimetres a second while the leader pulls tens of kN
        # on a stuck object (a 6 t slab on mu_k = 1), which read as moving dropped the
        # friction's feedforward and capped the integral over and over, for a second
        speed = _py_hypot(avx + spin * ry, avy - spin * rx)
        moving = speed > epsilon
        if moving and st[L_MOVING] == 0.0 and integral_gain > 0.0 and share > 0.0:
            # Break-away: the object just started to move. From rest the leader alone had to
            # overcome the whole static friction (the followers push nothing at v = 0), but
            # once it moves the followers take (N-1)/N of it: the integral is capped at the
            # leader's share mu_k*M*g/N so the wound-up force does not throw the object
            # forward. On a rolling platform (share 0) there is nothing to break away from.
            ix, iy = st[L_IX], st[L_IY]
            magnitude = _py_hypot(ix, iy) * integral_gain
            if magnitude > share:
                scale = share / magnitude
                st[L_IX], st[L_IY] = ix * scale, iy * scale
        st[L_MOVING] = 1.0 if moving else 0.0
        ix, iy = st[L_IX], st[L_IY]
        fx = gain * ex + integral_gain * ix
        fy = gain * ey + integral_gain * iy
        if k[C_FEEDFORWARD] != 0.0:
            feedback_x, feedback_y = fx, fy
            # F_1 plus M a_ref plus, on the floor, the friction the followers do not push
            # along v_ref: its share b = mu_k*M*g/N while the object moves, and what the
            # followers' ramp below speed_epsilon leaves (all of mu_k*M*g at rest, where they
            # push nothing: the leader breaks the object away); on a rolling platform
            # `resistance` v_ref, the viscous resistance the followers leave it.
            inertia = k[C_MASS] / k[C_TIMESTEP]
            fx += inertia * (qvx - pvx)
            fy += inertia * (qvy - pvy)
            reference = _py_hypot(pvx, pvy)
            if share > 0.0 and reference > 0.0:
                x = 1.0 - speed / epsilon
                resting = 0.0 if x < 0.0 else x  # the followers' ramp
                friction = share * (1.0 + (k[C_COUNT] - 1.0) * resting)
                x = reference / epsilon
                scale = friction * (1.0 if x > 1.0 else x) / reference
                fx += scale * pvx
                fy += scale * pvy
            fx += k[C_RESISTANCE] * pvx
            fy += k[C_RESISTANCE] * pvy
            fed = True  # its moment: the feedforward alone
            forward_x, forward_y = fx - feedback_x, fy - feedback_y
        if abs(fx) < limit and abs(fy) < limit:  # conditional integration (anti-windup)
            st[L_IX], st[L_IY] = ix + ex * k[C_TIMESTEP], iy + ey * k[C_TIMESTEP]
    fx = _clamp(fx, -limit, limit)  # the motors' range
    fy = _clamp(fy, -limit, limit)
    servo_damping = k[C_SERVO_DAMPING] != 0.0
    servo = gain if servo_damping and k[C_PI] != 0.0 else 0.0
    bias_x = bias_y = 0.0
    if servo != 0.0:  # the servo's damping takes -K_p v_base: the motor adds K_p v_base
        ox, oy = k[C_OX], k[C_OY]
        c, s = math.cos(yaw), math.sin(yaw)  # the base's own heading
        wx, wy = c * ox - s * oy, s * ox + c * oy  # wrist offset from the base centre
        bias_x = servo * (vx + angular_velocity * wy)
        bias_y = servo * (vy - angular_velocity * wx)
    torque = k[C_YAW_GAIN] * _remainder(yaw_reference - yaw, _TWO_PI)
    if fed:  # cancel the moment of F_1's feedforward about the centre
        moment = rx * forward_y - ry * forward_x
        most = k[C_MOMENT_LIMIT]
        torque -= _clamp(moment, -most, most)
    if not servo_damping:
        torque -= k[C_OMEGA_GAIN] * angular_velocity
    elif k[C_PATH_YAW] != 0.0:  # the servo resists omega - omega_ref: add K_omega omega_ref
        turned = next_heading - yaw_reference
        torque += k[C_OMEGA_GAIN] * _remainder(turned, _TWO_PI) / k[C_TIMESTEP]
    most = k[C_MAX_TORQUE]
    torque = _clamp(torque, -most, most)
    out[O_FX], out[O_FY], out[O_TORQUE] = fx, fy, torque
    out[O_SERVO], out[O_DAMPING] = servo, k[C_OMEGA_GAIN] if servo_damping else 0.0
    out[O_BIAS_X], out[O_BIAS_Y], out[O_DX], out[O_DY] = bias_x, bias_y, dx, dy


@_compiled
def team_step(
    block, state, made, constants, law, holding, looping, period, lead, leading, leader_row,
    leader_state, leader_constants, leader_out,
    t, px, py, pvx, pvy, qvx, qvy, yaw_reference, next_heading,
):  # fmt: skip
    """The leader's law (`leader_kernel`) on its own row, then every robot's
    (`team_kernel`): a team led by a `Leader`, one call a step."""
    row = block[lead]
    leader_kernel(
        leader_state, leader_constants, leader_out, t, row[_VX], row[_VX + 1], row[_AX],
        row[_AX + 1], row[_PX], row[_PX + 1], row[_YAW], row[_OMEGA], row[_SPIN], True,
        px, py, pvx, pvy, qvx, qvy, yaw_reference, next_heading,
    )  # fmt: skip
    o = leader_out
    team_kernel(
        block, state, made, constants, law, holding, looping, period, lead, leading,
        leader_row, o[O_FX], o[O_FY], o[O_TORQUE], o[O_SERVO], o[O_DAMPING], o[O_BIAS_X],
        o[O_BIAS_Y],
    )  # fmt: skip
