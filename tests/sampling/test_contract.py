"""Every registered filter against its contract, generated from the registry (fourtex.sampling.filters.contract).

No filter is listed here by hand: the cases are the records in ``FILTERS`` (lazy ones
imported) and their variants, and each record's capabilities (backend, precisions,
:class:`Contract`) decide what applies. A new filter is tested by registering it. GL
filters need a context (``gl_or_skip``; ``FOURTEX_REQUIRE_GL=1`` fails instead).
"""

import warnings
from dataclasses import fields

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fourtex.sampling.filters import (
    FILTERS,
    Filter,
    FilterOptions,
    OptionError,
    SampleCapWarning,
    filter_records,
    sample,
)
from fourtex.sampling.filters.contract import Bound
from fourtex.sampling.texture import Texture
from helpers import gl_or_skip, grid_bilinear, random_footprints, rotations

RECORDS = filter_records()
#: (record, options, contract, id): every record with its default options, then its variants.
CASES = [(r, {}, r.contract, r.name) for r in RECORDS] + [
    (r, dict(v.options), v.contract, f"{r.name}-{v.label}") for r in RECORDS for v in r.variants]
IDS = [c[3] for c in CASES]
#: Options that only make a test cheaper (the reference's cap), given where the case takes them.
SPEED = {"max_samples": 4096}

EXT = Texture(np.random.default_rng(11).random((12, 10, 3)))
EXT_MEAN = EXT.pixels.reshape(-1, 3).mean(axis=0)


def _opts(case, extra=None):
    """The case's options plus those of ``extra`` (default SPEED) that it accepts."""
    rec, opts = case[0], dict(case[1])
    for k, v in (SPEED if extra is None else extra).items():
        try:
            rec.parse({**opts, k: v})
        except OptionError:
            continue
        opts[k] = v
    return opts


def run(case, texture, s, t, J, precision="float64", **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SampleCapWarning)
        return sample(case[0].name, texture, np.asarray(s, float), np.asarray(t, float), np.asarray(J, float),
                      precision=precision, **{**_opts(case), **kw})


def _needs(case):
    if case[0].backend == "gl":
        gl_or_skip()


def _tol(case, precision):
    """What 'equal' means for a case: float64 kernels to 1e-12, float32 ones to their bound."""
    return 1e-12 if (precision == "float64" and "float64" in case[0].precisions) else 1e-5


@pytest.fixture(params=CASES, ids=IDS)
def case(request):
    _needs(request.param)
    return request.param


# --- the registry itself -----------------------------------------------------------------

def test_every_registered_filter_is_a_case():
    assert {c[0].name for c in CASES} == set(FILTERS.names())
    for name in FILTERS.names():
        assert FILTERS.get(name).name == name


@pytest.mark.parametrize("rec", RECORDS, ids=[r.name for r in RECORDS])
def test_records_are_complete_and_options_are_frozen_hashable_keys(rec):
    assert isinstance(rec, Filter) and rec.summary and rec.backend in ("cpu", "gl")
    assert issubclass(rec.options, FilterOptions)
    a, b = rec.parse(), rec.parse({})
    assert a == b and hash(a) == hash(b) and rec.parse(a) is a
    assert rec.parse(a.as_dict()) == a
    with pytest.raises(AttributeError):
        a.__setattr__(rec.options.names()[0] if rec.options.names() else "x", 1)
    for v in rec.variants:
        rec.parse(dict(v.options))  # a variant's options are valid
    if rec.backend == "gl":
        assert rec.precisions == ("float32",) and "timings" in rec.hooks
        cpu = FILTERS.get(rec.shares)
        assert cpu.backend == "cpu"
        # Shared options are the same fields: the same defaults and the same bounds.
        mine = {f.name: f for f in fields(rec.options)}
        theirs = {f.name: f for f in fields(cpu.options)}
        shared = set(mine) & set(theirs)
        assert shared or not theirs
        for k in shared:
            assert mine[k].default == theirs[k].default and mine[k].metadata == theirs[k].metadata, k


def test_gl_filters_read_their_counterparts_tables():
    gl = FILTERS.get("gl-fourier")
    tables = {"fourier": {"frequencies": 64, "band": "exact", "harshness": 0.5}, "gl-fourier": {"harshness": 0.7},
              "ewa": {"radius": 2.0}}
    # fourier's band has no GL form and is not read; gl-fourier's own table wins.
    assert gl.option_table(tables) == {"frequencies": 64, "harshness": 0.7}
    assert FILTERS.get("gl-aniso").option_table({"ewa": {"max_anisotropy": 4.0, "radius": 2.0}}) == {
        "max_anisotropy": 4.0}
    assert FILTERS.get("fourier").option_table(tables) == tables["fourier"]


def test_a_registered_filter_becomes_a_case_and_a_bare_callable_is_untyped():
    def box(texture, s, t, J, opts, *, sigma, precision):
        return np.broadcast_to(texture.pixels.mean(axis=(0, 1)), (s.shape[0], texture.channels)).copy()

    FILTERS.register("box-test", Filter("box-test", box, summary="mean"))
    try:
        assert "box-test" in [r.name for r in filter_records()]
        out = sample("box-test", EXT, np.zeros(2), np.zeros(2), np.zeros((2, 2, 2)))
        np.testing.assert_allclose(out, np.repeat(EXT_MEAN[None], 2, 0))
        with pytest.raises(OptionError, match="unknown box-test option radius"):
            sample("box-test", EXT, np.zeros(2), np.zeros(2), np.zeros((2, 2, 2)), radius=1)
        with pytest.raises(ValueError, match="registered as"):
            FILTERS.register("other", Filter("box-test", box))
    finally:
        FILTERS.unregister("box-test")
    seen = {}

    def spy(texture, s, t, J, *, sigma, precision, **options):
        seen.update(options)
        return np.zeros((s.shape[0], texture.channels))

    FILTERS.register("spy-test", spy)
    try:
        assert FILTERS.get("spy-test").options is None
        sample("spy-test", EXT, np.zeros(1), np.zeros(1), np.zeros((1, 2, 2)), anything=3)
        assert seen == {"anything": 3}
    finally:
        FILTERS.unregister("spy-test")


# --- arguments and options ---------------------------------------------------------------

def _bad_values(bound: Bound):
    """Values ``bound`` must refuse."""
    if bound.kind == "bool":
        return [1, "yes"]
    if bound.kind == "choice":
        return ["no-such-choice", 3]
    out = ["3", True, float("nan"), float("inf")]
    if bound.low is not None:
        out.append(bound.low if bound.low_open else bound.low - 1)
    if bound.high is not None:
        out += [bound.high * 2 + 1, 10 ** 400 if bound.kind == "int" else 1e300]
    if bound.kind == "int":
        out.append(1.5)
    if not bound.none:
        out.append(None)
    return out


@pytest.mark.parametrize("rec", RECORDS, ids=[r.name for r in RECORDS])
def test_argument_errors_and_every_option_bound(rec):
    # No GL context needed: arguments and options are checked before a filter runs.
    tex = Texture(np.ones((4, 4, 1)))
    z = np.zeros(3)
    J = np.zeros((3, 2, 2))
    with pytest.raises(ValueError, match="precision"):
        sample(rec.name, tex, z, z, J, precision="float16")
    with pytest.raises(ValueError, match="J must"):
        sample(rec.name, tex, z, z, J[:2])
    with pytest.raises(ValueError, match="s and t"):
        sample(rec.name, tex, z, z[:2], J)
    for sigma in (0.0, -1.0, float("nan"), float("inf"), "x"):
        with pytest.raises(ValueError, match="sigma"):
            sample(rec.name, tex, z, z, J, sigma=sigma)
    with pytest.raises(OptionError, match=f"unknown {rec.name} option no_such_option") as info:
        sample(rec.name, tex, z, z, J, no_such_option=1)
    assert info.value.option == "no_such_option"
    for f in fields(rec.options):
        bound = f.metadata.get("bound")
        if bound is None:
            continue
        for bad in _bad_values(bound):
            with pytest.raises(OptionError, match=f"{rec.name} option '{f.name}' must be") as info:
                rec.parse({f.name: bad})
            assert info.value.option == f.name


def test_issue_23_unbounded_options_are_refused_before_any_work():
    tex = Texture(np.random.default_rng(1).random((8, 8, 3)))
    one = (np.zeros(1), np.zeros(1), np.eye(2)[None] * 3.0)
    with pytest.raises(OptionError, match="ewa option 'radius' must be a finite number in \\(0, 9\\]"):
        sample("ewa", tex, *one, max_anisotropy=None, radius=1e6)
    with pytest.raises(OptionError, match="reference option 'density'|reference option 'max_samples'"):
        sample("reference", tex, *one, max_samples=2 ** 62, density=1e6)
    with pytest.raises(OptionError, match="reference option 'max_samples' must be an integer in 4..16777216"):
        sample("reference", tex, *one, max_samples=2 ** 62)
    with pytest.raises(OptionError, match="reference option 'density' must be a finite number in \\(0, 1024\\]"):
        sample("reference", tex, *one, density=1e6)
    with pytest.raises(OptionError, match="'max_samples' must be >= min_samples\\*\\*2"):
        sample("reference", tex, *one, min_samples=300)
    # The limits themselves still run, and the widest EWA (no clamp, radius 9) of a needle is finite.
    needle = rotations(np.array([0.3])) @ np.diag([1e4, 1e-3])
    assert np.isfinite(sample("ewa", tex, one[0], one[1], needle, max_anisotropy=None, radius=9.0)).all()


# --- exact invariants ----------------------------------------------------------------------

@pytest.mark.parametrize("precision", ["float64", "float32"])
@pytest.mark.parametrize("shape", [(1, 1, 1), (1, 17, 3), (13, 7, 2), (16, 16, 4)])
def test_constant_texture_gives_the_constant(case, precision, shape):
    rng = np.random.default_rng(5)
    value = rng.uniform(-3, 3, shape[2])
    tex = Texture(np.broadcast_to(value, shape).copy())
    s, t, J = random_footprints(rng, 60, lmin=1e-3, lmax=300.0, amax=50.0)
    out = run(case, tex, s, t, J, precision)
    tol = 1e-12 if _tol(case, precision) == 1e-12 else 1e-5 * np.abs(value).max()
    np.testing.assert_allclose(out, np.broadcast_to(value, out.shape), rtol=tol, atol=tol)


def test_invalid_rows_are_zero_and_leave_the_others_alone(case):
    rng = np.random.default_rng(6)
    tex = Texture(rng.random((16, 12, 3)))
    s, t, J = random_footprints(rng, 40, lmax=30.0)
    good = run(case, tex, s, t, J)
    s, t, J = s.copy(), t.copy(), J.copy()
    s[3], t[5], s[6] = np.nan, np.inf, -np.inf
    J[7, 0, 1], J[9, 1, 1] = np.nan, np.inf
    got = run(case, tex, s, t, J)
    bad = [3, 5, 6, 7, 9]
    assert np.all(got[bad] == 0) and np.isfinite(got).all()
    keep = np.setdiff1d(np.arange(40), bad)
    np.testing.assert_allclose(got[keep], good[keep], rtol=0, atol=1e-12 if case[0].backend == "cpu" else 1e-6)


def test_zero_footprint_gives_the_promised_centre_value(case):
    centre = case[2].centre
    if centre is None:
        pytest.skip(f"{case[3]} promises no particular value at J = 0")
    rng = np.random.default_rng(9)
    img = rng.random((9, 14, 3))
    s, t = rng.uniform(-5, 5, 300), rng.uniform(-5, 5, 300)
    J = rotations(rng.uniform(0, np.pi, 300)) * 0.0
    out = run(case, Texture(img), s, t, J)
    tol = 1e-12 if case[0].backend == "cpu" else 2e-6
    if centre == "bilinear":
        np.testing.assert_allclose(out, grid_bilinear(img, s % 1, t % 1), rtol=0, atol=tol)
    else:
        ix = np.minimum(np.floor((s % 1) * 14).astype(int), 13)
        iy = np.minimum(np.floor((t % 1) * 9).astype(int), 8)
        np.testing.assert_array_equal(out, img[iy, ix])


@pytest.mark.parametrize("precision", ["float64", "float32"])
@pytest.mark.parametrize("big", [2.0 ** 63, -(2.0 ** 63), 2.0 ** 64 + 2.0 ** 12, 1e300, -1e300])
def test_huge_integer_coordinates_wrap_to_zero(case, precision, big):
    # Every float64 this large is an integer: it wraps to s = 0 exactly (repeat mode).
    J = np.array([[[0.7, 0.2], [-0.1, 0.9]], [[3.0, 0.0], [0.0, 0.5]], [[0.0, 0.0], [0.0, 0.0]]])
    s0, t0, zero = np.zeros(3), np.array([0.3, 0.55, 0.8]), np.zeros(3)
    tol = 1e-12 if _tol(case, precision) == 1e-12 else (2e-5 if case[0].backend == "cpu" else 1e-6)
    for s, t, want in ((s0 + big, t0, (s0, t0)), (s0, zero + big, (s0, zero)), (s0 + big, zero + big, (s0, zero))):
        got = run(case, EXT, s, t, J, precision)
        assert np.all(np.isfinite(got))
        np.testing.assert_allclose(got, run(case, EXT, *want, J, precision), rtol=0, atol=tol)


@pytest.mark.parametrize("precision", ["float64", "float32"])
@pytest.mark.parametrize("scale", [3.4e38, np.finfo(np.float32).max, 1e39, 1e300])
def test_jacobian_entries_at_the_float32_limit_and_beyond(case, precision, scale):
    J = scale * np.array([[[1.0, 0.5], [-0.25, 1.0]], [[1.0, 0.0], [0.0, 1.0]], [[0.0, 1.0], [1.0, 0.0]],
                          [[1.0, 1.0], [1.0, 1.0]]])
    s = np.array([0.1, 0.4, 0.6, 0.9])
    t = np.array([0.2, 0.5, 0.3, 0.7])
    got = run(case, EXT, s, t, J, precision)
    assert np.all(np.isfinite(got))
    tol = 1e-6 if precision == "float64" and case[0].backend == "cpu" else 2e-5
    full = [0, 1, 2]  # full-rank rows; the last, rank-1 row averages along one line only
    wide = case[2].wide
    if wide == "mean":
        np.testing.assert_allclose(got[full], np.repeat(EXT_MEAN[None], 3, 0), rtol=0, atol=tol)
    elif wide == "top-level":
        # Already at the 1x1 level for a footprint of 1e8 texels, far from any overflow.
        np.testing.assert_allclose(got, run(case, EXT, s, t, J / scale * 1e8, precision), rtol=0, atol=tol)
    elif wide == "ignored":
        np.testing.assert_allclose(got, run(case, EXT, s, t, np.zeros_like(J), precision), rtol=0, atol=1e-12)
    else:  # no promise beyond the common one: a weighted average of texels, if convex
        if case[2].convex:
            px = EXT.pixels.reshape(-1, 3)
            assert np.all((got >= px.min(axis=0) - 1e-6) & (got <= px.max(axis=0) + 1e-6))


_HARD_J = [
    np.zeros((2, 2)),
    np.array([[2.0, 4.0], [3.0, 6.0]]),                 # rank 1
    np.array([[1e3, 0.0], [0.0, 1e-3]]),                # anisotropy 1e6
    np.array([[1e-12, 1e-12], [-1e-12, 1e-12]]),
    np.array([[1e12, 3e11], [-2e11, 1e12]]),
    np.array([[1e12, 1e-12], [1e-12, 1e-12]]),
    np.array([[0.0, -3.0], [-2.0, 0.5]]),               # mirrored (det < 0)
    np.array([[np.nan, 0.0], [0.0, 1.0]]),
    np.array([[1.0, np.inf], [0.0, 1.0]]),
]
_HARD_TEX = {
    "noise": Texture(np.random.default_rng(15).random((16, 12, 3)) * 2 - 0.5),
    "line": Texture(np.random.default_rng(16).random((1, 9, 1))),
}


@pytest.mark.parametrize("case_", CASES, ids=IDS)
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                 HealthCheck.function_scoped_fixture])
@given(
    tex=st.sampled_from(sorted(_HARD_TEX)),
    jidx=st.lists(st.integers(0, len(_HARD_J) - 1), min_size=1, max_size=6),
    scale=st.sampled_from([1.0, -1.0, 1e-6, 1e3]),
    s=st.floats(-1e7, 1e7, allow_nan=False),
    t=st.floats(-1e7, 1e7, allow_nan=False),
)
def test_hypothesis_hard_cases(case_, tex, jidx, scale, s, t):
    """Finite, 0 on invalid rows, a texel average if convex, periodic, and float32 within its bound."""
    _needs(case_)
    texture = _HARD_TEX[tex]
    J = np.array([_HARD_J[i] * scale for i in jidx])
    n = len(J)
    # Make s + 1e6 exact so that the shifted lookup sees the same coordinate.
    s = np.full(n, (s + 1e6) - 1e6) + np.arange(n) * 0.125
    t = np.full(n, t)
    out = run(case_, texture, s, t, J)
    shifted = run(case_, texture, s + 1e6, t, J)
    out32 = run(case_, texture, s, t, J, "float32")
    valid = np.isfinite(J).all(axis=(1, 2))
    assert np.isfinite(out).all() and np.isfinite(out32).all()
    assert np.all(out[~valid] == 0)
    lo = texture.pixels.min(axis=(0, 1))
    hi = texture.pixels.max(axis=(0, 1))
    if case_[2].convex:
        tol = 1e-12 * (hi - lo).max() if case_[0].backend == "cpu" else 1e-6
        assert np.all((out[valid] >= lo - tol) & (out[valid] <= hi + tol))
    np.testing.assert_allclose(shifted, out, atol=1e-9 if case_[0].backend == "cpu" else 1e-6, rtol=0)
    # float32 bound (documented in the README): 1e-4 of the texture's range.
    assert np.abs(out32 - out).max() <= 1e-4 * (hi - lo).max()


def test_float32_stays_within_the_promised_bound(case):
    rng = np.random.default_rng(17)
    tex = Texture(rng.random((64, 48, 3)))
    s, t, J = random_footprints(rng, 200, coord=1e4)
    a = run(case, tex, s, t, J)
    b = run(case, tex, s, t, J, "float32")
    assert np.abs(a - b).max() <= case[2].float32_bound
    if "float64" not in case[0].precisions:
        assert np.array_equal(a, b)  # the precision argument changes nothing


def test_channels_are_independent(case):
    # 1..4 channels go through separate code branches in the kernels.
    rng = np.random.default_rng(18)
    img = rng.random((12, 20, 4))
    s, t, J = random_footprints(rng, 100, lmax=60.0, amax=20.0)
    tol = max(1e-13 if case[0].backend == "cpu" else 1e-6, case[2].channel_bound)
    full = run(case, Texture(img), s, t, J)
    for C in (1, 2, 3):
        part = run(case, Texture(img[:, :, :C]), s, t, J)
        np.testing.assert_allclose(part, full[:, :C], rtol=0, atol=tol)
    single = np.column_stack([run(case, Texture(img[:, :, c:c + 1]), s, t, J)[:, 0] for c in range(4)])
    np.testing.assert_allclose(single, full, rtol=0, atol=tol)


def test_row_blocks_on_threads_give_the_same_bits_as_one_call(case, monkeypatch):
    if case[0].backend != "cpu":
        pytest.skip("row blocks are the CPU kernels' threading")
    import fourtex._kernels.threads as T

    rng = np.random.default_rng(11)
    tex = Texture(rng.random((32, 32, 3)))
    n = T.MIN_PARALLEL_ROWS + 123
    s, t = rng.uniform(-2, 2, n), rng.uniform(-2, 2, n)
    J = rng.normal(0, 1, (n, 2, 2)) * np.exp2(rng.uniform(-2, 3, (n, 1, 1)))
    par = run(case, tex, s, t, J, max_samples=256) if "max_samples" in _opts(case) else run(case, tex, s, t, J)
    monkeypatch.setattr(T, "MIN_PARALLEL_ROWS", 10**12)
    one = run(case, tex, s, t, J, max_samples=256) if "max_samples" in _opts(case) else run(case, tex, s, t, J)
    assert np.array_equal(par, one)
