"""The one loop: `EpisodeBatch` (S simulations on `mujoco.batch`) gives each run exactly what
`simulate` (S = 1, its own MjData) gives: the same log bytes, the same metrics."""

from __future__ import annotations

from pathlib import Path

import pytest
from sessions import same_metrics

from coop_manip.config.scenario import load_scenario
from coop_manip.runner.batch import EpisodeBatch, unbatchable
from coop_manip.runner.simulation import Diverged, RunResult, simulate, simulate_batch
from coop_manip.world.scene import build_scene

BUILT_IN = sorted(
    p.stem for p in (Path(__file__).parent.parent / "coop_manip" / "scenarios").glob("*.toml")
)
# all but those with obstacles, which a batch refuses (test_a_batch_refuses_what_it_cannot_hold)
SCENARIOS = [name for name in BUILT_IN if load_scenario(name).flat()["scene.obstacles"] == "[]"]
# a configuration that blows up within a second (tests/test_robustness.py's)
UNSTABLE = {  # the runaway check off: MuJoCo's own cause ends it
    "sim.runaway_distance": 0.0,
    "sim.runaway_angle": 0.0,
    "sim.timestep": 0.02,
    "robots.mass": 0.001,
    "leader.gain": 100000,
    "robots.max_force": 1000000,
    "log.rate": 10,
}


@pytest.mark.parametrize("name", SCENARIOS)
def test_s_equals_k_is_s_equals_1_bit_for_bit(name: str, tmp_path: Path) -> None:
    """Every built-in scenario that a batch holds, three to a batch (itself, another seed,
    a heavier object: its own model), against each run alone: identical MCAP files. The
    events (hand-overs, detaching), the sensor noise, the human leader and the radio all run
    batched."""
    base = load_scenario(name)
    base = base.with_overrides({"sim.duration": 0.2 if name == "swarm-piano" else 1.5})
    assert unbatchable(base, build_scene(base)) is None
    scenarios = [
        base,
        base.with_overrides({"seed": base.seed + 1}),
        base.with_overrides({"object.mass": base.object.mass * 1.25}),
    ]
    outs = [tmp_path / f"batch-{k}.mcap" for k in range(3)]
    results = simulate_batch(scenarios, outs=outs)
    for k, (scenario, result) in enumerate(zip(scenarios, results, strict=True)):
        assert isinstance(result, RunResult), result
        alone = simulate(scenario, out=tmp_path / f"alone-{k}.mcap")
        assert outs[k].read_bytes() == (tmp_path / f"alone-{k}.mcap").read_bytes(), k
        assert same_metrics(result.metrics, alone.metrics)
        assert (result.steps, result.sim_time) == (alone.steps, alone.sim_time)
        assert (result.notes, result.verdict) == (alone.notes, alone.verdict)


def test_a_run_that_blows_up_leaves_the_batch_and_the_others_go_on(tmp_path: Path) -> None:
    plain = load_scenario("cb-ants", ["sim.duration=1"])
    scenarios = [plain, plain.with_overrides(UNSTABLE), plain.with_overrides({"seed": 2})]
    results = simulate_batch(scenarios, outs=[None, tmp_path / "d.mcap", None])
    assert isinstance(results[1], Diverged) and 0 < results[1].t < 1.0
    with pytest.raises(Diverged) as alone:
        simulate(scenarios[1])
    assert results[1].t == alone.value.t  # the same step; the cause's MuJoCo text is global
    for k in (0, 2):
        assert same_metrics(results[k].metrics, simulate(scenarios[k]).metrics)


def test_in_memory_metrics_equal_the_logs(tmp_path: Path) -> None:
    scenario = load_scenario("p-ants", ["sim.duration=2"])
    from_memory = simulate(scenario)
    from_file = simulate(scenario, out=tmp_path / "p.mcap")
    assert from_memory.metrics and same_metrics(from_memory.metrics, from_file.metrics)
    assert simulate(scenario, analyse=False).metrics == {}


def test_a_batch_refuses_what_it_cannot_hold() -> None:
    plain = load_scenario("cb-ants", ["sim.duration=0.5"])
    with pytest.raises(ValueError, match="static friction"):
        EpisodeBatch([plain, plain.with_overrides({"object.mu_s": 0.8})])
    assert set(BUILT_IN) - set(SCENARIOS) == {"corridor"}
    with pytest.raises(ValueError, match="obstacle"):
        EpisodeBatch([load_scenario("corridor")])
    with pytest.raises(ValueError, match="one model structure"):
        EpisodeBatch([plain, plain.with_overrides({"robots.count": 6})])
    with pytest.raises(ValueError, match="at least one"):
        EpisodeBatch([])
