"""Test configuration: Hypothesis runs derandomized (a fixed sequence of draws, no example
database), so that a random draw never decides whether a submission passes. `make fuzz`
runs the property tests with fresh random draws and more examples
(HYPOTHESIS_PROFILE=fuzz). The rendering tests' modules use `gl_environment_restored`."""

from __future__ import annotations

import os

import pytest
from hypothesis import settings

settings.register_profile("ci", derandomize=True, database=None, max_examples=150, print_blob=True)
settings.register_profile("fuzz", derandomize=False, max_examples=2000, print_blob=True)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


@pytest.fixture
def gl_environment_restored(monkeypatch):
    """Rendering sets MUJOCO_GL and PYOPENGL_PLATFORM (`render.choose_gl_backend`): each is
    put back as it was after the test."""
    for name in ("MUJOCO_GL", "PYOPENGL_PLATFORM"):
        if name in os.environ:
            monkeypatch.setenv(name, os.environ[name])
        else:
            monkeypatch.delenv(name, raising=False)
