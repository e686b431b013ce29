"""The follower laws and the yaw hold on arrays of robots' rows, for the tests: each row
through the compiled scalar law (`compiled.cb_ants_force`, `p_ants_force`, `hold_force`),
the arithmetic `Team.control`'s kernel applies to each robot's own row. Row i of the output
is made of row i of the input alone, by construction."""

from __future__ import annotations

import numpy as np

from coop_manip.agents import compiled
from coop_manip.agents.controllers import SharedConstants


def _into(force: np.ndarray, shape: tuple[int, ...], out: np.ndarray | None) -> np.ndarray:
    force = force.reshape(shape)
    if out is None:
        return force
    out[...] = force
    return out


def cb_ants_local(
    velocity: np.ndarray,
    constants: SharedConstants,
    *,
    speed_epsilon: float,
    out: np.ndarray | None = None,
) -> np.ndarray:
    """CB-ANTS (eq. 16) on each row (F, 2) of the followers' own velocities (into `out`)."""
    rows = np.asarray(velocity, dtype=float).reshape(-1, 2)
    force = np.array(
        [
            compiled.cb_ants_force(vx, vy, constants.boost, speed_epsilon)
            for vx, vy in rows.tolist()
        ],
        dtype=float,
    ).reshape(-1, 2)
    return _into(force, np.shape(velocity), out)


def p_ants(velocity: np.ndarray, *, gain: float, out: np.ndarray | None = None) -> np.ndarray:
    """P-ANTS, K v_i, on each row (F, 2) of the followers' own velocities (into `out`)."""
    rows = np.asarray(velocity, dtype=float).reshape(-1, 2)
    force = np.array(
        [compiled.p_ants_force(vx, vy, gain) for vx, vy in rows.tolist()], dtype=float
    ).reshape(-1, 2)
    return _into(force, np.shape(velocity), out)


def rotation_hold(
    levers: np.ndarray,
    heading: np.ndarray,
    turned: np.ndarray,
    omega: np.ndarray,
    *,
    stiffness: float,
    damping: float,
) -> np.ndarray:
    """The yaw hold's force (F, 2), world frame, on each robot's row: its moment share
    -stiffness turned_i - damping omega_i at its own grip (`compiled.hold_force`)."""
    rows = zip(
        np.asarray(levers, dtype=float).tolist(),
        *(np.asarray(a, dtype=float).tolist() for a in (heading, turned, omega)),
        strict=True,
    )
    return np.array(
        [compiled.hold_force(lx, ly, h, t, w, stiffness, damping) for (lx, ly), h, t, w in rows],
        dtype=float,
    ).reshape(-1, 2)
