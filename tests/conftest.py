"""Shared fixtures (helpers live in tests/helpers.py)."""

import os

import numpy as np
import pytest
from hypothesis import settings

# Property tests explore fresh random cases on every developer run; CI (.ci/run sets
# FOURTEX_HYPOTHESIS=ci) runs the same derandomised cases every time, so a red CI is a
# reproducible failure rather than a lucky draw. docs/choices.md "Property tests in CI".
settings.register_profile("ci", derandomize=True, database=None, print_blob=True)
if os.environ.get("FOURTEX_HYPOTHESIS"):
    settings.load_profile(os.environ["FOURTEX_HYPOTHESIS"])


@pytest.fixture
def rng():
    return np.random.default_rng(20081213)
