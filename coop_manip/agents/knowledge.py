"""What each robot knows: every quantity a robot's law or its setup uses, and where it comes from.

    python -m coop_manip.agents.knowledge      # the table, as docs/control.md shows it

One row per quantity the compiled laws read (`coop_manip.agents.compiled`: a column of the
sensor block, a column of a robot's own state, a team or leader constant) or the path the
leader alone is given. `tests/test_knowledge.py` checks that every quantity the kernels read
has a row here, and docs/control.md carries this table.

Each row's source is one of SOURCES. Nothing a robot knows comes from another robot's grip,
from another robot's readings, or from which robot leads: a robot knows only whether it
itself leads (its role).
"""

from __future__ import annotations

from dataclasses import dataclass

OWN_SENSOR = "its own sensor"
ASSUMPTION_1 = "Assumption 1"
OWN_GRIP = "its own grip, as an estimate"
OWN_ROBOT = "its own robot"
EXTENSION = "declared extension"
SOURCES = (OWN_SENSOR, ASSUMPTION_1, OWN_GRIP, OWN_ROBOT, EXTENSION)


@dataclass(frozen=True)
class Known:
    """One quantity a robot knows."""

    names: tuple[str, ...]  # the code's names for it (`compiled`'s columns and constants)
    quantity: str  # what it is
    who: str  # "every robot", "a follower", "the leader"
    source: str  # one of SOURCES
    note: str  # how it is made from its source, and, for an extension, why


_EVERY, _FOLLOWER, _LEADER = "every robot", "a follower", "the leader"

KNOWLEDGE: tuple[Known, ...] = (
    # ---------------------------------------------------------------- its own sensors
    Known(("attachment_velocity",), "the object's velocity at its grip", _EVERY, OWN_SENSOR,
          "the object's side of its own mount; the followers' laws push along it (eq. 16), "
          "the leader tells from it whether the object moves"),
    Known(("attachment_omega",), "the object's turn rate at its grip", _EVERY, OWN_SENSOR,
          "its gyro on the object's side of its mount: the followers' yaw hold and its "
          "count of the turn; the leader's omega (Assumption 2)"),
    Known(("force_site", "torque"), "its wrist's force and torque", _EVERY, OWN_SENSOR,
          "its wrist force/torque sensor: its wrist loop"),
    Known(("motor",), "what its motors applied", _EVERY, OWN_SENSOR,
          "its own motors' output: its wrist loop"),
    Known(("yaw",), "its base's heading", _EVERY, OWN_SENSOR,
          "its heading encoder: its wrist's frame, the leader's yaw"),
    Known(("contact_velocity", "angular_velocity"), "its wrist's velocity and turn rate",
          _EVERY, OWN_SENSOR,
          "its wrist's odometry and gyro: the leader's speed loop and servos, every robot's "
          "yaw-servo limit"),
    Known(("position",), "its wrist's position", _LEADER, OWN_SENSOR,
          "its own localisation: its estimate of the centre, p_1 - R(psi) r_1"),
    # --------------------------------------------------------- its own state, from those
    Known(("TURNED", "HELD", "START"),
          "how far the object has turned (also blended with its encoder), and its heading then",
          _FOLLOWER, OWN_SENSOR,
          "its attachment gyro integrated from its first update, and its heading encoder"),
    Known(("CORR_X", "CORR_Y", "CORR_T"), "its wrist-loop correction", _EVERY, OWN_SENSOR,
          "its motors' output less its wrist's reading, smoothed"),
    Known(("ROLE",), "whether it leads, follows, or is detached, limp or stuck", _EVERY,
          OWN_ROBOT,
          "its own role; the robot that leads is handed the path (a hand-over passes no "
          "message); no robot is told which other robot leads"),
    Known(("LEVER_X", "LEVER_Y"), "its yaw-hold lever z x r_i / (2 J/M)", _FOLLOWER, OWN_GRIP,
          "`controllers.rotation_lever`: its grip r_i from the outline's centroid (the centre "
          "of mass is unknown in practice: the envelope runs with it offset) and J/M"),
    # -------------------------------------------------------------- Assumption 1: M, mu_k, N
    Known(("K_BOOST", "C_SHARE"), "the boost mu_k*M*g/N", _EVERY, ASSUMPTION_1,
          "eq. 9 and 16; the leader's share of the friction"),
    Known(("C_MASS", "C_COUNT"), "M and N", _LEADER, ASSUMPTION_1,
          "its feedforward M a_ref and the followers' ramp at rest"),
    Known(("C_RESISTANCE",), "the resistance the followers leave, mu_v - (N-1)K", _LEADER,
          ASSUMPTION_1, "mu_v and N by Assumption 1; K is every robot's own gain (below)"),
    # ------------------------------------------------------------ its own robot's design
    Known(("K_PUSH_GAIN",), "P-ANTS's gain K", _EVERY, OWN_ROBOT,
          "a constant of the identical robots' controller, as the law itself is"),
    Known(("K_EPSILON", "C_EPSILON"), "the speed below which the boost ramps to zero",
          _EVERY, OWN_ROBOT, "a constant of the identical robots' controller"),
    Known(("K_CENTRE",), "whether it pushes along its grip's motion or the centre's", _FOLLOWER,
          OWN_ROBOT, "`followers.motion`: a setting of the identical robots' controller"),
    Known(("K_BLEND",), "its gyro-encoder blend's time constant", _FOLLOWER, OWN_ROBOT,
          "a constant of the identical robots' controller: bounds a gyro bias's effect"),
    Known(("K_WRIST_GAIN",), "its wrist loop's gain", _EVERY, OWN_ROBOT,
          "from its own sensors' latency and its own control period"),
    Known(("K_MAX_FORCE", "K_MAX_TORQUE", "C_MAX_FORCE", "C_MAX_TORQUE"),
          "its motors' force and torque limits", _EVERY, OWN_ROBOT, "its own motors"),
    Known(("C_TIMESTEP", "C_CUTOFF", "C_ARRIVAL", "C_FEEDFORWARD", "C_SERVO_DAMPING", "C_PI"),
          "its control step, filter cutoff, arrival tolerance and law's options", _LEADER,
          OWN_ROBOT, "its own controller's settings"),
    Known(("C_OX", "C_OY", "C_MOMENT_LIMIT"),
          "its wrist's offset from its base, and its moment limit", _LEADER, OWN_ROBOT,
          "its own body: the limit follows its base's yaw inertia and its torque limit"),
    Known(("GRIP_X", "GRIP_Y"), "its grip r_i from the centroid", _FOLLOWER, OWN_GRIP,
          "`followers.motion = centre`: its estimate of the centre's velocity, v_i - omega x "
          "r_i (eq. 7)"),
    Known(("C_AX", "C_AY"), "its grip r_1 from the centroid", _LEADER, OWN_GRIP,
          "its estimate of the centre, and the moment of its own force about it"),
    # ------------------------------------------------------------- beyond the paper
    Known(("C_END", "path"), "the path: position, velocity, heading, end", _LEADER, EXTENSION,
          "the leader alone knows the path (the paper's leader knows its desired velocity)"),
    Known(("C_GAIN", "C_INTEGRAL_GAIN", "C_POSITION_GAIN", "C_YAW_GAIN", "C_OMEGA_GAIN"),
          "its speed, path and yaw gains", _LEADER, EXTENSION,
          "from M and J, its own loop delay and the lag of the bases the wrist loops carry "
          "(`controllers.leader_gains`): J, the object's yaw inertia, is given as M is (eq. "
          "4-6 use it); the bases' mass is its own and N - 1 of the identical robots' model"),
    Known(("K_FOLLOWER_DAMPING",), "its rotation damping", _FOLLOWER, EXTENSION,
          "b J/M / 0.06 m/s (CB-ANTS) or K J/M (P-ANTS): J, as the leader's gains use it"),
    Known(("K_STIFFNESS", "K_DAMPING"), "its share of the yaw hold's PD", _FOLLOWER, EXTENSION,
          "lambda^2 J/N and 2 lambda J/N; the stiffness only when the task is to carry the "
          "object without turning it (`leader.yaw_mode = hold`): the team is told, before the "
          "run, whether the object's yaw is to be held, as it is told the scheme"),
    Known(("C_PATH_YAW",), "whether it holds the yaw or turns with the path", _LEADER,
          EXTENSION, "the task's yaw mode, the same setting the followers' stiffness follows"),
)  # fmt: skip


def known_names() -> set[str]:
    """Every code name the table gives a row."""
    return {name for row in KNOWLEDGE for name in row.names}


def markdown() -> str:
    """The table as docs/control.md shows it."""
    lines = ["| quantity | who | from | how, and why |", "|---|---|---|---|"]
    for row in KNOWLEDGE:
        code = ", ".join(f"`{name}`" for name in row.names)
        lines.append(f"| {row.quantity} ({code}) | {row.who} | {row.source} | {row.note} |")
    return "\n".join(lines)


if __name__ == "__main__":
    print(markdown())
