"""``auto`` parameters of the spline scheme (docs/spline.md §5)."""

import numpy as np
import pytest

from fourtex.core.levels import level_sizes
from fourtex.core.params import PreprocessParams
from fourtex.formats.spline_layout import SplineBase
from fourtex.preprocess.freqsets import candidates
from fourtex.preprocess.pipeline import preprocess_image
from fourtex.preprocess.spectrum import dft2
from fourtex.preprocess.spline import level_gammas
from fourtex.preprocess.spline_auto import (
    AUTO_FRACTION,
    GAMMA0_GRID,
    GAMMA_GRID,
    SHIFT_GRID,
    choose_parameters,
    predicted_residuals,
    prior_weights,
)
from fourtex.preprocess.spline_pipeline import resolve_base
from fourtex.preprocess.spline_sets import score_all, spline_sets


def pink(rng, n=64, channels=3):
    """1/f noise: most energy at low frequencies, as natural textures."""
    ky, kx = np.fft.fftfreq(n)[:, None], np.fft.fftfreq(n)[None, :]
    r = np.hypot(kx, ky)
    r[0, 0] = 1.0
    out = [np.real(np.fft.ifft2(np.fft.fft2(rng.normal(size=(n, n))) / r)) for _ in range(channels)]
    t = np.stack(out, -1)
    return 0.5 + 0.1 * t / t.std()


def test_prior_is_a_distribution():
    for n in (1, 2, 9, 13):
        w = prior_weights(n)
        assert w.shape == (n, 5) and np.all(w >= 0) and w.sum() == pytest.approx(1.0)


def test_choice_is_deterministic_and_on_the_grids(rng):
    t = pink(rng)
    p = PreprocessParams(scheme="spline", gamma0="auto", gamma="auto", lod_shift="auto")
    c = candidates(dft2(t), 64)
    a, b = choose_parameters(c, p), choose_parameters(c, p)
    assert (a["gamma0"], a["gamma"], a["lod_shift"]) == (b["gamma0"], b["gamma"], b["lod_shift"])
    assert a["gamma0"] in GAMMA0_GRID and a["gamma"] in GAMMA_GRID and a["lod_shift"] in SHIFT_GRID
    rep = a["report"]["gamma0"]
    assert rep["chosen"] == GAMMA0_GRID[int(np.argmin(rep["predicted_rmse"]))]
    r1 = preprocess_image(t, params=p)
    r2 = preprocess_image(t, params=p)
    assert r1.spline == r2.spline and np.array_equal(r1.sets.kx, r2.sets.kx)
    assert r1.spline.gammas[0] == a["gamma0"] and r1.spline.auto["gamma0"]["chosen"] == a["gamma0"]


def test_fixed_fields_are_kept(rng):
    p = PreprocessParams(scheme="spline", gamma0=0.7, gamma="auto", lod_shift=1.0, budget=1.8)
    out = choose_parameters(candidates(dft2(pink(rng)), 64), p)
    assert out["gamma0"] == 0.7 and out["lod_shift"] == 1.0 and out["budget"] == 1.8 and out["bin_floor"] is None


def test_predicted_residual_matches_the_exact_sum(rng):
    """The drawn estimate of sum amp^2 m_b against the full sum over every candidate (images left out)."""
    t = pink(rng, 32, 1)
    c = candidates(dft2(t), 32)
    n_levels = len(level_sizes(32, 32))
    base = SplineBase(tuple(level_gammas(n_levels, 1.0, 1.4)), 0.5, 4.0, 6, 5, 2.0, 128)
    exact = score_all(c, base=base, angles=4)
    before, after = predicted_residuals(c, base, angles=4, levels=[2, 3], terms=8)
    for L in (2, 3):
        for E in range(5):
            b = 4 * (L * 5 + E)
            total = exact[b].sum()
            assert before[L, E] >= 0.5 * total  # images only add; the draw is within its noise
            assert before[L, E] <= 4.0 * total + 1e-12
            assert after[L, E] <= before[L, E]


def test_budget_auto_floors_each_bin_by_its_class(rng):
    t = pink(rng)
    p = PreprocessParams(scheme="spline", budget="auto")
    c = candidates(dft2(t), 64)
    choice = choose_parameters(c, p)
    base = resolve_base(p, 64, 64, choice)
    sets = spline_sets(c, base=base, angles=4, budget=2.0, terms=128, bin_floor=choice["bin_floor"])
    off = sets.offsets
    for r, (_a, L, E) in enumerate(sets.bins):
        assert np.all(sets.score[off[r]:off[r + 1]] >= choice["bin_floor"][L, E])
    before = predicted_residuals(c, base, angles=4)[0]
    assert np.all(choice["bin_floor"][0] == AUTO_FRACTION * before[0]) and np.all(choice["bin_floor"][1:] == 0)


def test_budget_auto_stores_nothing_where_energy_is_spread(rng):
    """White noise spreads a level-0 footprint's residual over every frequency: no entry takes back a
    thousandth of it (the zone plate's case); 1/f noise concentrates it in a few."""
    p = PreprocessParams(scheme="spline", budget="auto")
    base = SplineBase(tuple(level_gammas(8, 1.0, 1.4)), 0.5, 4.0, 6, 5, 2.0, 128)
    counts = {}
    for name, t in (("white", rng.random((128, 128, 1))), ("pink", pink(rng, 128, 1))):
        c = candidates(dft2(t), 128)
        floor = choose_parameters(c, p)["bin_floor"]
        free = spline_sets(c, base=base, angles=4, budget=np.inf, terms=128)
        kept = spline_sets(c, base=base, angles=4, budget=np.inf, terms=128, bin_floor=floor)
        lvl0 = [[r for r, (_, L, E) in enumerate(kept.bins) if L == 0 and E == e] for e in (0, 1)]
        counts[name] = [sum(kept.count[r] for r in rows) for rows in lvl0]
        assert all(free.count[r] == 128 for rows in lvl0 for r in rows)
    assert counts["white"][0] <= 4 and counts["white"][1] <= 4
    assert counts["pink"][1] > 100
