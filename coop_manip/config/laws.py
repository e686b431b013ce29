"""The table of follower laws: each law declared once, and read by every stage that treats
laws differently (the schema's choices, the team, the episode's warnings, the summary, the
envelope, the plots, the CLI and the environments).

    law = LAWS["p-ants"]           # or law_named(scenario.followers.law)
    law.code, law.local, law.rotation_hold, law.damping, law.prediction, law.envelope

A new law is one entry here plus, for a local law, its branch in the compiled kernel
(`coop_manip.agents.compiled.team_kernel`, which branches on `code`).
"""

from __future__ import annotations

from dataclasses import dataclass
from types import MappingProxyType

# `code`: the integer the compiled kernel branches on
PRESET = 0  # no branch of its own: the forces are set by the caller (`agents.team.Team`)

# `prediction`: what the theory predicts for the law, and so what the summary and the
# envelope compare a run with (`coop_manip.config.theory`)
SHARE = "share"  # each follower pushes mu_k*M*g/N along its motion, their sum phi (Theorem 1)
AMPLIFICATION = "amplification"  # K v each: the team applies mu_v/(mu_v-(N-1)K) x the leader's
NO_PREDICTION = ""

# `damping`: what a follower's `auto` rotation damping is sized from
# (`coop_manip.agents.controllers.follower_damping`)
BOOST_DAMPING = "boost"  # its constant push mu_k*M*g/N
GAIN_DAMPING = "gain"  # its push K v
NO_DAMPING = ""


@dataclass(frozen=True)
class Law:
    """One follower law: how the simulation runs it and what the analysis expects of it."""

    name: str  # the value of `followers.law`
    label: str  # how the plots title its runs
    code: int  # the compiled kernel's branch (PRESET: its forces are set in Python)
    # each follower's force is made of its own readings alone (Assumption 1): judged by
    # the envelope's targets; the others are baselines the local laws are compared with
    local: bool
    rotation_hold: bool  # whether `followers.rotation_hold` applies to its followers
    damping: str  # BOOST_DAMPING, GAIN_DAMPING or NO_DAMPING
    prediction: str  # SHARE, AMPLIFICATION or NO_PREDICTION
    # its own figures in the envelope beside every cell's (`evaluation.envelope`'s names)
    envelope: tuple[str, ...] = ()
    plots: tuple[str, ...] = ()  # its own figures beside every run's (`evaluation.plots`)
    radio: bool = False  # told the leader's force over a radio (`comm.*`)
    oracle: bool = False  # handed the object's true velocity (eq. 9)

    @property
    def gain(self) -> bool:
        """Whether its push is K v (it reads `followers.gain`)."""
        return self.prediction == AMPLIFICATION


CB_ANTS = Law(
    name="cb-ants",
    label="CB-ANTS",
    code=1,
    local=True,
    rotation_hold=True,
    damping=BOOST_DAMPING,
    prediction=SHARE,
    envelope=("internal_force", "internal_force_peak", "share_error"),
)
P_ANTS = Law(
    name="p-ants",
    label="P-ANTS",
    code=2,
    local=True,
    rotation_hold=True,
    damping=GAIN_DAMPING,
    prediction=AMPLIFICATION,
    envelope=("amplification_error",),
    plots=("p_ants_forces",),
)
CB_ANTS_COM = Law(
    name="cb-ants-com",
    label="CB-ANTS",
    code=PRESET,
    local=False,
    rotation_hold=False,
    damping=NO_DAMPING,
    prediction=SHARE,
    oracle=True,
)
COMM = Law(
    name="comm",
    label="comm",
    code=PRESET,
    local=False,
    rotation_hold=False,
    damping=NO_DAMPING,
    prediction=NO_PREDICTION,
    radio=True,
)

# every law, in the order the schema lists them
LAWS = MappingProxyType({law.name: law for law in (CB_ANTS, CB_ANTS_COM, P_ANTS, COMM)})


def law_named(name: str | None) -> Law | None:
    """The law called `name` (a log's `followers.law`), or None for a name this version does
    not know (an older log's, or none)."""
    return LAWS.get(name or "")
