"""``auto`` parameters of the spline scheme, chosen per texture (docs/spline.md §5).

From the texture's spectrum and a footprint prior.

No scene is needed. The **prior** is a distribution of pixel footprints: a share of the
pixels per base level and elongation class (:func:`prior_weights`, shaped after the
pooled footprints of four views -- a ground plane receding from 1:1 to the horizon at two
resolutions, the stripes' grazing plane and a plane facing the camera at about 1:1), and
inside a class the 8 sample footprints of its bin (docs/spline.md §3), angle sector 0
standing for every sector; level 0 adds magnified footprints (``l2w`` of 0.5 and 0.8
texels, ``MAGNIFIED_SHARE`` of its pixels), which close-ups and a ground plane's
nearest pixels have.

The **predicted residual** of a class before terms is ``sum_k amp_k^2 (m_b(k) + i_b(k))``
(``m_b`` the mean squared residual of docs/spline.md §3, ``i_b`` the energy of the base's
B-spline images, ``G^2 (T_x T_y - T_x^2 T_y^2)`` per level weighted by the blend, which no
term corrects), estimated from candidates drawn in
proportion to ``amp^2`` by a fixed, seeded, stratified stream, so every choice is
deterministic. After terms it loses the best ``terms`` scores among the strongest
candidates, scored exactly. The **predicted error** of a parameter choice is the
prior-weighted sum of what is left.

``gamma0`` only enters level 0's classes, so it is chosen on them; then ``gamma`` and the
LOD map's shift on the first ``SCORED_LEVELS`` levels (the prior's pixels); each the
best of a short grid. ``budget="auto"`` keeps in every bin only the entries worth at
least ``AUTO_FRACTION`` of its class's predicted residual on level 0, within
``AUTO_BUDGET_MAX``: a texture whose energy is spread over many frequencies (a zone
plate) stores few level-0 terms, and its near-1:1 lookups cost little more than the base.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from fourtex.core.levels import level_sizes
from fourtex.formats.spline_layout import SplineBase
from fourtex.preprocess.pyramid import band_limit
from fourtex.preprocess.spline import (
    ELONGATIONS,
    bspline_gram,
    bspline_hat,
    level_gammas,
    level_variances,
    probe_config,
)
from fourtex.preprocess.spline_sets import _BATCH, _residual2_batch, class_samples

__all__ = ["choose_parameters", "prior_weights", "predicted_residuals", "GAMMA0_GRID", "GAMMA_GRID", "SHIFT_GRID",
           "AUTO_FRACTION", "AUTO_BUDGET_MAX", "MAGNIFIED_SHARE"]

#: Grids ``auto`` picks from (docs/spline.md §5: the measured optima of the sample views lie inside).
GAMMA0_GRID = (0.6, 0.8, 1.0, 1.2, 1.4)
GAMMA_GRID = (1.2, 1.4, 1.7)
SHIFT_GRID = (0.25, 0.5, 1.0)
#: What a field that is "auto" holds while an earlier one is chosen (the fixed defaults).
START = {"gamma0": 0.95, "gamma": 1.4, "lod_shift": 0.5}
#: Candidates drawn for the estimates, and the strongest scored exactly for the terms' share.
SAMPLE_CANDIDATES = 512
STRONGEST = 256
#: ``budget="auto"``: the smallest share of its level-0 class's predicted residual an entry must
#: take back (measured, docs/spline.md §6: 1e-3 keeps the zone plate's lookups at the base's
#: cost, 226 ns against 690 ns with every term, for no change in its error).
AUTO_FRACTION = 1e-3
#: ... and the largest memory multiple the sets may use.
AUTO_BUDGET_MAX = 2.0
#: Levels the gamma and shift choices are scored on (90% of the prior's pixels).
SCORED_LEVELS = 4
#: Magnified level-0 footprints of the prior: their ``l2w`` (texels) and share of level 0
#: (0.3 moves every sample texture's choice to 0.8, 0 to 1.2-1.4; the views' measured
#: optima of brick are 1.0-1.3, docs/spline.md §5).
MAGNIFIED = (0.5, 0.8)
MAGNIFIED_SHARE = 0.15
#: Seed of the candidate stream.
_SEED = 20


def prior_weights(n_levels: int) -> np.ndarray:
    """Share of the prior's pixels in each (level, elongation) class, ``(n_levels, ELONGATIONS)``.

    Level 0 holds 45% (39-83% in the four views), split between elongations 0 and 1; the
    other levels ``2^(-L/2)`` of the rest, shared by the classes ``0 .. min(L + 1, 4)``
    (a receding plane's footprints lengthen with distance).
    """
    w = np.zeros((n_levels, ELONGATIONS))
    if n_levels == 1:
        w[0, :2] = 0.5
        return w
    w[0, :2] = 0.225
    rest = np.array([2.0 ** (-0.5 * L) for L in range(1, n_levels)])
    rest *= 0.55 / rest.sum()
    for L in range(1, n_levels):
        k = min(L + 1, ELONGATIONS - 1) + 1
        w[L, :k] = rest[L - 1] / k
    return w


def _draw(cands):
    """``(drawn, strongest, total)``: candidate indices drawn in proportion to ``amp^2`` (stratified,
    seeded), the ``STRONGEST`` largest amplitudes, and ``sum amp^2``."""
    amp2 = cands.amp * cands.amp
    cdf = np.cumsum(amp2)
    total = float(cdf[-1]) if cdf.size else 0.0
    if total <= 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64), 0.0
    rng = np.random.default_rng(_SEED)
    u = (np.arange(SAMPLE_CANDIDATES) + rng.random(SAMPLE_CANDIDATES)) / SAMPLE_CANDIDATES
    idx = np.minimum(np.searchsorted(cdf, u * total, side="right"), amp2.size - 1)
    k = min(STRONGEST, amp2.size)
    strong = np.argpartition(-amp2, k - 1)[:k] if k < amp2.size else np.arange(amp2.size)
    return idx.astype(np.int64), np.sort(strong), total


def _response_at(k, n: int, n_level: int, gamma: float):
    """``(G T, G)`` along one axis at the signed frequencies ``k`` of a level (0 outside its band)."""
    xi = 2.0 * np.pi * k / n_level
    g = np.exp(-0.5 * (0.5 * gamma * n / n_level) ** 2 * (2.0 * np.pi * k / n) ** 2)
    t = bspline_hat(xi) ** 2 / bspline_gram(xi)
    inside = np.abs(k) <= band_limit(n_level, 1.0)
    return np.where(inside, g * t, 0.0), np.where(inside, g, 0.0)


# long: a numba step takes plain arrays, not a NamedTuple (docs/choices.md "Kernel arguments")
@numba.njit(cache=True, error_model="numpy")
def _mean_residual2(ox, oy, r0, r1, smp_c, smp_s, a1, a2, f, half_spacing, coef, out):
    """:func:`fourtex.preprocess.spline_sets._residual2_batch` of every frequency (N,), into ``out``."""
    n = ox.shape[0]
    buf = np.empty((5, _BATCH))
    bres = np.empty(_BATCH)
    for a in range(0, n, _BATCH):
        m = min(_BATCH, n - a)
        _residual2_batch(ox[a:a + m], oy[a:a + m], r0[a:a + m], r1[a:a + m], m, smp_c, smp_s, a1, a2, f,
                         half_spacing, coef, buf, bres)
        out[a:a + m] = bres[:m]


def _magnified(smp, base, var):
    """Level 0's magnified samples: each minified sample's angle and elongation at ``l2w`` in MAGNIFIED."""
    coef = np.zeros(base.probes)
    wts = np.zeros(base.probes)
    cols = [[] for _ in range(7)]
    for q in range(smp[0].shape[0]):
        c, s = smp[0][q], smp[1][q]
        rho = min(smp[2][q] / smp[3][q], base.anisotropy)
        for l2w in MAGNIFIED:
            l1 = rho * l2w
            _, _, f, _, spacing = probe_config(l1, l2w, c, s, base.lod_shift, var, base.anisotropy, base.probes,
                                               coef, wts)
            for col, v in zip(cols, (c, s, 0.5 * l1, 0.5 * l2w, f, 0.5 * spacing, coef.copy()), strict=True):
                col.append(v)
    return [np.ascontiguousarray(np.array(c)) for c in cols]


def predicted_residuals(cands, base: SplineBase, *, angles: int, levels=None, terms: int = 128, draw=None):
    """Predicted residual energy of each (level, elongation) class before and after its terms (module docstring).

    Returns ``(before, after)``, each ``(n_levels, ELONGATIONS)``; classes outside
    ``levels`` (default all) are 0.
    """
    w, h = cands.width, cands.height
    sizes = level_sizes(w, h)
    n_levels = len(sizes)
    levels = range(n_levels) if levels is None else [L for L in levels if L < n_levels]
    idx, strong, total = draw if draw is not None else _draw(cands)
    before = np.zeros((n_levels, ELONGATIONS))
    after = np.zeros((n_levels, ELONGATIONS))
    if idx.size == 0:
        return before, after
    amp2 = cands.amp * cands.amp
    var = level_variances(w, h, base.gammas)
    groups = {"draw": idx, "strong": strong}
    ox = {k: 2.0 * np.pi * cands.kx[v] / w for k, v in groups.items()}
    oy = {k: 2.0 * np.pi * cands.ky[v] / h for k, v in groups.items()}
    resp, imgs = {}, {}
    for L in levels:
        for lv in (L, min(L + 1, n_levels - 1)):
            if lv not in resp:
                resp[lv], imgs[lv] = {}, None
                for k, v in groups.items():
                    rx, gx = _response_at(cands.kx[v], w, sizes[lv][0], base.gammas[lv])
                    ry, gy = _response_at(cands.ky[v], h, sizes[lv][1], base.gammas[lv])
                    resp[lv][k] = rx * ry
                    if k == "draw":  # the images' energy fraction G^2 (T - T^2) = G R - R^2
                        imgs[lv] = np.maximum(gx * gy * rx * ry - (rx * ry) ** 2, 0.0)
        L1 = min(L + 1, n_levels - 1)
        for E in range(ELONGATIONS):
            sets = [(class_samples(w, h, angles, base, L, E), 1.0)]
            if L == 0:
                sets = [(sets[0][0], 1.0 - MAGNIFIED_SHARE), (_magnified(sets[0][0], base, var), MAGNIFIED_SHARE)]
            m = {k: np.zeros(v.size) for k, v in groups.items()}
            for smp, share in sets:
                for k, v in groups.items():
                    out = np.empty(v.size)
                    _mean_residual2(ox[k], oy[k], resp[L][k], resp[L1][k], *smp, out)
                    m[k] += share * out
            f = float(np.mean(sets[0][0][4]))
            img = (1.0 - f) ** 2 * imgs[L] + (f * f * imgs[L1] if L1 != L else 0.0)
            est = total * float((m["draw"] + img).mean())
            taken = float(np.sort(amp2[strong] * m["strong"])[::-1][:terms].sum())
            before[L, E] = est
            after[L, E] = max(est - taken, 0.0)
    return before, after


def choose_parameters(cands, params) -> dict:
    """Values for the ``auto`` fields of ``params`` (module docstring) and the class floors of ``budget="auto"``.

    Returns
    -------
    dict
        ``gamma0``, ``gamma``, ``lod_shift``, ``budget`` (resolved), ``bin_floor``
        (``(n_levels, ELONGATIONS)`` or None) and ``report``: per chosen field its grid,
        predicted RMSEs and choice (stored in the manifest's ``spline.auto``).
    """
    w, h = cands.width, cands.height
    n_levels = len(level_sizes(w, h))
    draw = _draw(cands)
    terms = 128 if params.terms is None else int(params.terms)
    cur = {k: (START[k] if getattr(params, k) == "auto" else getattr(params, k)) for k in START}
    prior = prior_weights(n_levels)
    report = {}

    def base_of(c):
        return SplineBase(tuple(level_gammas(n_levels, c["gamma0"], c["gamma"])), float(c["lod_shift"]),
                          float(params.anisotropy), int(params.probes), ELONGATIONS, AUTO_BUDGET_MAX, terms)

    for name, grid, levels in (("gamma0", GAMMA0_GRID, (0,)), ("gamma", GAMMA_GRID, range(SCORED_LEVELS)),
                               ("lod_shift", SHIFT_GRID, range(SCORED_LEVELS))):
        if getattr(params, name) != "auto":
            continue
        errs = []
        for v in grid:
            _, after = predicted_residuals(cands, base_of({**cur, name: v}), angles=params.angles, levels=levels,
                                           terms=terms, draw=draw)
            errs.append(float((prior * after).sum()))
        best = int(np.argmin(errs))
        cur[name] = grid[best]
        report[name] = {"grid": list(grid), "predicted_rmse": [math.sqrt(max(e, 0.0)) for e in errs],
                        "chosen": grid[best]}
    out = dict(cur)
    out["bin_floor"] = None
    out["budget"] = params.budget
    if params.budget == "auto":
        # Level 0 only: there EWA is nearly a bilinear lookup, so a term must earn its time; from
        # level 1 on, EWA's cost grows with the footprint and the stripes' many small harmonics
        # pay (a floor on every level cost them 40% more error). So only level 0 is predicted.
        before, _ = predicted_residuals(cands, base_of(cur), angles=params.angles, levels=(0,), terms=terms,
                                        draw=draw)
        out["budget"] = AUTO_BUDGET_MAX
        floor = np.zeros_like(before)
        floor[0] = AUTO_FRACTION * before[0]
        out["bin_floor"] = floor
        report["budget"] = {"max": AUTO_BUDGET_MAX, "fraction": AUTO_FRACTION}
    out["report"] = report
    return out
