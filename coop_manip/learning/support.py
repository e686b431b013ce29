"""What the Gymnasium and PettingZoo interfaces share, without importing either: the
scenario under a learner's seed, the flat observation of a dm_env spec, and a frame of an
episode drawn by the project's renderer."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence

import numpy as np
from dm_env import specs

from coop_manip.config.scenario import MAX_SEED, Scenario
from coop_manip.runner.episode import Episode
from coop_manip.runner.simulation import RunLog
from coop_manip.view.render import DEFAULT_SIZE, LogRenderer

# An observation's bounds: every finite float64 (a reading is finite, or the episode ends)
FINITE = float(np.finfo(np.float64).max)


def reseeded(scenario: Scenario, seed: int) -> Scenario:
    """`scenario` with its `seed` key set to `seed` (the key that seeds the sensor noise, the
    random layout and the radio's losses). Raises ValueError outside 0 .. 2**63 - 1."""
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer):
        raise ValueError(f"seed must be a whole number, got {seed!r}")
    if not 0 <= int(seed) <= MAX_SEED:
        raise ValueError(f"seed must be within 0 .. {MAX_SEED}, got {seed}")
    return dataclasses.replace(scenario, seed=int(seed))


def flat_width(spec: Mapping[str, specs.Array]) -> int:
    """The length of `flatten(observation)` for observations of `spec`."""
    return sum(int(np.prod(array.shape)) for array in spec.values())


def flatten(observation: Mapping[str, np.ndarray]) -> np.ndarray:
    """A dm_env observation (a dict of arrays) as one float64 vector, in the dict's order."""
    return np.concatenate([np.ravel(value) for value in observation.values()]).astype(np.float64)


def episode_frame(
    episode: Episode, width: int = DEFAULT_SIZE[0], height: int = DEFAULT_SIZE[1]
) -> np.ndarray:
    """The (height, width, 3) uint8 frame of `episode` now, drawn as `coop-manip render`
    draws a log (`LogRenderer`: the track camera, the measured forces as arrows scaled to
    this frame's forces, the time). The frame is the renderer's on a one-tick log of the
    current state, kept in memory."""
    snapshot = RunLog(None, episode)
    t = float(episode.data.time)
    snapshot.recorder.add(t)
    snapshot.finish("interrupted")
    log = snapshot.writer.log()
    with LogRenderer(log, width=width, height=height) as renderer:
        return renderer.render(t)


def checked_render_mode(render_mode: str | None, modes: Sequence[str]) -> None:
    """Raise ValueError unless `render_mode` is None or one of `modes`."""
    if render_mode is not None and render_mode not in modes:
        raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
