"""What a log says of its run, typed: its scenario (`logged_scenario`), the team it resolved
(`team_setup`, the log's "setup" record) and the paper's predictions for that team
(`team_predictions`). The envelope, the analysis, the plots and the command line read a log's
constants and gains here, not from its strings.

    team_setup(read_log("run.mcap")).followers.boost     # N, a float
"""

from __future__ import annotations

import warnings
from typing import TYPE_CHECKING, Any

from coop_manip.config import theory
from coop_manip.record.log import Log

if TYPE_CHECKING:  # the resolver imports MuJoCo: the command line imports this module first
    from coop_manip.agents.resolve import TeamSetup

# the keys a log's scenario must have for its team to be resolved again (the constants of
# Assumption 1, the followers' law and gain, the leader's speed): every version has written them
TEAM_KEYS = (
    "object.mass",
    "object.mu_k",
    "object.mu_v",
    "sim.gravity",
    "robots.count",
    "followers.law",
    "followers.gain",
    "leader.speed",
)


def logged_scenario(log: Log | dict[str, str]) -> Any:
    """The typed `Scenario` of a log (or of its `scenario` metadata, the flat dotted keys
    whose values are all strings): `logged_scenario(log).object.mass` is 2.0, a float,
    where `log.scenario["object.mass"]` is "2.0". Keys the log lacks (a log of an older
    version) take their defaults; keys this version does not know are left out. Raises
    ScenarioError where the values do not validate."""
    import tomllib

    from coop_manip.config.scenario import SCHEMA, _build

    flat = log.scenario if isinstance(log, Log) else log
    values: dict[str, Any] = {}
    for key, text in flat.items():
        spec = SCHEMA.get(key)
        if spec is None:
            continue
        if spec.type == "str":
            values[key] = text
            continue
        try:
            values[key] = tomllib.loads(f"v = {text}")["v"]
        except tomllib.TOMLDecodeError:
            values[key] = text  # "auto" and the like: a string where a number may be
    return _build(values)


def team_setup(log: Log, *, scenario: Any = None, scene: Any = None) -> TeamSetup:
    """The team the run resolved (`coop_manip.agents.resolve`): the log's "setup" metadata,
    or, for a log written before it was kept, resolved again from its scenario
    (`logged_scenario`; `scenario` and `scene` save that rebuild) and kept in the log's
    `metadata` from then on. Raises ScenarioError or ValueError where the log's scenario does
    not resolve (a log of another version)."""
    from coop_manip.agents.resolve import TeamSetup, resolve

    flat = log.metadata.get("setup")
    if flat:
        # parsed once per record: the analysis asks for it at every figure
        kept = log.__dict__.get("_team_setup")
        if kept is not None and kept[0] is flat:
            return kept[1]
        setup = TeamSetup.from_flat(flat)
        log.__dict__["_team_setup"] = (flat, setup)
        return setup
    from coop_manip.world.scene import build_scene

    missing = [key for key in TEAM_KEYS if key not in log.scenario]
    if missing:
        raise ValueError(f"the log's scenario does not name its team: no {', '.join(missing)}")
    scenario = logged_scenario(log) if scenario is None else scenario
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        setup = resolve(scenario, build_scene(scenario) if scene is None else scene)
    log.metadata["setup"] = setup.flat()  # resolved once: kept with the log read back
    return setup


def team_predictions(setup: TeamSetup) -> dict[str, float]:
    """The paper's predictions for a resolved team (`theory.predicted`)."""
    constants = setup.constants
    return theory.predicted(
        mass=constants.mass,
        mu_k=constants.mu_k,
        mu_v=constants.mu_v,
        gravity=constants.gravity,
        count=constants.robot_count,
        gain=setup.followers.push_gain,
        speed=setup.leader.speed,
    )
