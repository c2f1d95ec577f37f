"""EWA against its output before issue 12's optimisations (docs/performance.md, "EWA (applied)").

``data/ewa_previous.npz`` holds the output of the kernel at main 29a9e48 on
``helpers.ewa_regression_cases()`` (the slope scene, random footprints on 1-4 channel and
odd-sized textures, the hard cases, non-default options), float64 and float32. The
optimised kernel sums the same terms in the same order, lane-wise; only the Gaussian
weights changed, from libm's ``exp`` to ``exp_neg`` (within 1 ulp). Stated bound:
float64 within 1e-15 of the previous output (measured 2.2e-16), float32 identical,
NaN in exactly the same places.
"""

from pathlib import Path

import numpy as np
import pytest

from fourtex.sampling.filters import sample
from helpers import ewa_regression_cases

PREVIOUS = np.load(Path(__file__).parent / "data" / "ewa_previous.npz")
CASES = ewa_regression_cases()
#: float64 bound (absolute; texels in [0, 1]): 1-ulp weights move a normalised sum by a few ulp.
F64_BOUND = 1e-15


@pytest.mark.parametrize("precision", ["float64", "float32"])
@pytest.mark.parametrize("name", sorted(CASES))
def test_ewa_equals_its_previous_output(name, precision):
    tex, s, t, J, opts = CASES[name]
    got = sample("ewa", tex, s, t, J, precision=precision, **opts)
    want = PREVIOUS[f"{name}|{precision}"]
    assert got.shape == want.shape
    np.testing.assert_array_equal(np.isnan(got), np.isnan(want))
    if precision == "float32":
        np.testing.assert_array_equal(got.astype(np.float32), want)
        return
    ok = ~np.isnan(want)
    assert np.abs(got[ok] - want[ok]).max(initial=0.0) <= F64_BOUND
