"""The start-up cost of the compiled laws: the import of numba and the first `Team.control`
call (JIT compile, or load from the cache in coop_manip/agents/__pycache__) in a fresh process."""

import time

t0 = time.perf_counter()
import numba  # noqa: E402,F401

t1 = time.perf_counter()
from coop_manip.agents import compiled  # noqa: E402,F401
from coop_manip.config.scenario import load_scenario  # noqa: E402
from coop_manip.runner.episode import Episode  # noqa: E402

t2 = time.perf_counter()
episode = Episode(load_scenario("cb-ants", ["sim.duration=1"]))
measured = episode.sense()
t3 = time.perf_counter()
episode.team.control(episode.data.time, measured)
t4 = time.perf_counter()
episode.team.control(episode.data.time, measured)
t5 = time.perf_counter()
print(
    f"import numba {t1 - t0:.3f} s; import coop_manip (compiled + runner) {t2 - t1:.3f} s; "
    f"first Team.control {t4 - t3:.3f} s; second {1e6 * (t5 - t4):.1f} us"
)
