"""Test configuration: Hypothesis runs derandomized (a fixed sequence of draws, no example
database), so that a random draw never decides whether a submission passes. `make fuzz`
runs the property tests with fresh random draws and more examples
(HYPOTHESIS_PROFILE=fuzz)."""

from __future__ import annotations

import os

from hypothesis import settings

settings.register_profile("ci", derandomize=True, database=None, max_examples=150, print_blob=True)
settings.register_profile("fuzz", derandomize=False, max_examples=2000, print_blob=True)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))
