"""Every parameter has a documented bound, checked when the parameter object is built (NaN, inf, huge)."""

import math

import pytest

from fourtex.core import params as P
from fourtex.core.params import PreprocessParams, SBMJobParams, SBMParams, check_bin_width, check_height_scale

BAD = [math.nan, math.inf, -math.inf, 1e300, -1, 0, 10**400, True, "1", None]


def _check_bounds(params_cls, field, good, bad):
    """``params_cls.check`` accepts every ``good`` value of ``field`` and refuses every ``bad`` one, naming it."""
    for v in good:
        params_cls.check(field, v)
    for v in bad:
        with pytest.raises(ValueError, match=field):
            params_cls.check(field, v)


@pytest.mark.parametrize("field, good, bad", [
    ("harshness", [1e-9, 0.5, 1.0], [math.nan, math.inf, 0.0, 1.0000001, -0.1, True, "0.5"]),
    ("angles", [1, 4, P.MAX_ANGLES], [0, P.MAX_ANGLES + 1, 10000, 10**6, 1.5, math.nan, math.inf, True]),
    ("fourier_from_level", [0, 1, P.MAX_FOURIER_FROM_LEVEL], [-1, P.MAX_FOURIER_FROM_LEVEL + 1, 10**400, math.nan]),
    ("frequencies", [1, 64, "all", None, P.MAX_STORED_ENTRIES], [0, P.MAX_STORED_ENTRIES + 1, 1e12, math.inf]),
    ("sigma", [P.SIGMA_RANGE[0], 0.5, P.SIGMA_RANGE[1]], [math.nan, math.inf, 0.0, 1e-300, 1e300, 16.01, -0.5]),
])
def test_preprocess_bounds(field, good, bad):
    _check_bounds(PreprocessParams, field, good, bad)


@pytest.mark.parametrize("field, good, bad", [
    ("vectors", ["auto", 1, P.MAX_VECTORS], [0, P.MAX_VECTORS + 1, 1000, math.nan, "x", 2.0]),
    ("max_cycles", [1, P.MAX_CYCLES], [0, P.MAX_CYCLES + 1, 10**400, math.inf]),
    ("max_samples", [P.MAX_VECTORS, P.MAX_SAMPLES], [P.MAX_VECTORS - 1, P.MAX_SAMPLES + 1, 10**400]),
    ("alpha", [0.25], [math.nan, math.inf, 0.0, 1.0]),
    ("seed", [0, 2**64 - 1], [-1, 2**64, math.nan]),
])
def test_sbm_bounds(field, good, bad):
    _check_bounds(SBMParams, field, good, bad)


def test_standalone_bounds():
    assert check_bin_width(0.01) == 0.01 and check_height_scale(0) == 0.0
    for v in (math.nan, math.inf, 1e-12, 0.0, 2.0):
        with pytest.raises(ValueError, match="bin_width"):
            check_bin_width(v)
    for v in (math.nan, math.inf, -1.0, 1e7):
        with pytest.raises(ValueError, match="height_scale"):
            check_height_scale(v)


def test_estimate_counts_what_frequency_sets_store():
    import numpy as np

    from fourtex.preprocess.freqsets import candidates, frequency_sets
    from fourtex.preprocess.spectrum import dft2

    for h, w in [(8, 12), (7, 5), (1, 9), (16, 16)]:
        t = np.random.default_rng(h * w).random((h, w, 1))
        spec = dft2(t)
        c = candidates(spec, w)
        for p in (PreprocessParams(angles=3, frequencies=5), PreprocessParams(frequencies=None, fourier_from_level=0)):
            sets = frequency_sets(c, frequencies=p.frequencies, angles=p.angles,
                                  fourier_from_level=p.fourier_from_level)
            est = p.estimate(w, h, 1)
            assert est["rows"] == len(sets.bins) and est["capacity"] == sets.capacity == sets.kx.shape[1]


def test_check_resources_refuses_before_any_work():
    p = PreprocessParams(angles=P.MAX_ANGLES, frequencies=None, fourier_from_level=0)
    with pytest.raises(ValueError, match="entries"):
        p.check_resources(4096, 4096, 4)
    PreprocessParams().check_resources(1024, 1024, 4)


def test_sbm_job_defaults_are_the_learning_dataclass_defaults():
    # issue 19 item 4 / issue 21: one place for the SBM defaults (no untyped dict beside SBMParams)
    job, learning = SBMJobParams(), SBMParams()
    for name in ("vectors", "seed", "max_cycles", "max_samples", "learn_from"):
        assert getattr(job, name) == getattr(learning, name), name
    assert job.learning() == learning
    assert (job.input, job.height_scale, job.text) == ("auto", 1.0, False)
    assert SBMJobParams.from_dict(job.to_dict()) == job


@pytest.mark.parametrize("field,bad,message", [
    ("input", "heights", "input must be one of"),
    ("height_scale", -1.0, "height_scale must be in"),
    ("text", "yes", "text must be true or false"),
    ("vectors", 0, "vectors must be in 1..256"),
    ("max_cycles", 0, "max_cycles must be an integer"),
])
def test_sbm_job_bounds(field, bad, message):
    with pytest.raises(ValueError, match=message):
        SBMJobParams(**{field: bad})
    with pytest.raises(ValueError, match=r"unknown sbm_job parameters \['colour'\]"):
        SBMJobParams.from_dict({"colour": 1})
