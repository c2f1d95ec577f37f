"""``fourier`` filter: harsh pyramid plus frequency terms with exact suppression (docs/design.md §7).

A pixel's value is the trilinear lookup of the *harsh* pyramid (alias-free by
construction) plus, blended by ``frac(LOD)``, the stored frequency terms of bins
``(a, floor(LOD), sub)`` and ``(a, floor(LOD) + 1, sub')``, each term multiplied by
its own Gaussian response for the pixel's exact Jacobian,

    S_k = exp(-(sigma^2 / 2) |J^T omega_k|^2)

(docs/design.md §2). Phases are computed from coordinates first wrapped into
``[0, W) x [0, H)`` in float64, so a texture tiled out to coordinates of 1e6 keeps
full precision (the thesis lost it to GPU sin/cos).

Level choice uses the footprint of ``2 sigma J`` (``log2`` of the major axis at
the default ``sigma = 0.5``, as docs/design.md §6 defines it), the same rule as
``trilinear``, so a wider pixel filter reads blurrier levels and the bins keep
meaning what their representative footprints assumed.

``band="exact"`` replaces the trilinear MIP part by the level's own band
frequencies, suppressed exactly: with a bundle made with ``frequencies="all"``
the filter then *is* the analytic all-frequency sum of docs/design.md §2, which the tests
use to prove the pieces fit together. It costs O(band size) per pixel: a
verification mode, not a renderer.
"""

from __future__ import annotations

import math
from collections.abc import Hashable, Mapping
from dataclasses import dataclass, replace
from typing import NamedTuple

import numba
import numpy as np

from fourtex._kernels.bilinear import store4
from fourtex._kernels.fastmath import exp_neg, sincos
from fourtex._kernels.threads import for_row_blocks
from fourtex.core.params import MAX_STORED_ENTRIES, PreprocessParams
from fourtex.preprocess.freqsets import candidates
from fourtex.preprocess.pyramid import level_spectrum_to_level0
from fourtex.preprocess.spectrum import dft2
from fourtex.sampling.filters.common import check_precision, pack_levels
from fourtex.sampling.filters.contract import Contract, Filter, FilterOptions, OptionError, Variant, option
from fourtex.sampling.filters.fourier_spline import SPLINE_OPTIONS, sample_fourier_spline
from fourtex.sampling.filters.registry import FILTERS
from fourtex.sampling.filters.trilinear import trilinear_kernel
from fourtex.sampling.footprint import bounded_columns, footprint_row

__all__ = ["FOURIER", "SPLINE_VARIANTS", "FourierOptions", "FourierDataOptions", "band_terms", "fourier_data",
           "fourier_source", "DEFAULT_STORED"]

#: Frequencies stored per bin when a texture without a bundle is pre-processed in memory
#: (``frequencies`` then chooses how many of them a pixel uses).
DEFAULT_STORED = 256
#: What the ``fourier`` filter promises on spline-scheme data (``gl-fourier``'s with ``float32_bound=0``): no
#: bilinear value at ``J = 0`` (level 0 is the source under its prefilter plus residual terms), the mean for
#: wide footprints (the 1x1 level), as the thesis scheme. With every entry stored (``budget``, ``terms``
#: "all") channels are independent; under a budget the entries are chosen by the luma residual of all
#: channels, so a channel moves when the others change (up to 0.10 on unit-range noise, 6 textures measured).
SPLINE_CONTRACT = Contract(convex=False, wide="mean", centre=None)
SPLINE_BUDGET_CONTRACT = replace(SPLINE_CONTRACT, channel_bound=0.25)
#: The spline cases of the generated contract tests (tests/sampling/test_contract.py): every entry, and the defaults.
SPLINE_VARIANTS = (Variant("spline", (("scheme", "spline"), ("budget", "all"), ("terms", "all")), SPLINE_CONTRACT),
                   Variant("spline-budget", (("scheme", "spline"),), SPLINE_BUDGET_CONTRACT))
#: The pre-processing parameters a ``fourier`` lookup may ask for (fields of
#: :class:`~fourtex.core.params.PreprocessParams`), validated by that class.
_PREPROCESS_KEYS = ("harshness", "fourier_from_level", "angles", "rank", "dft") + SPLINE_OPTIONS


@dataclass(frozen=True)
class FourierDataOptions(FilterOptions):
    """Which Fourier data a lookup reads and how many terms it uses: shared by ``fourier`` and ``gl-fourier``.

    The pre-processing fields are None unless asked for. With none of them and no
    ``stored``, a texture's bundle is used as it is; otherwise the texture is
    pre-processed in memory (cached per parameter set) with these and the
    :class:`~fourtex.core.params.PreprocessParams` defaults. The data decide the
    scheme: a bundle's is its manifest's, in-memory data's ``scheme`` (or the default).

    Attributes
    ----------
    frequencies : int in 0..MAX_STORED_ENTRIES, or None
        Terms used from each set (its best ones); None: all stored.
    harshness, fourier_from_level, angles, rank, dft : optional
        The thesis scheme's pre-processing parameters, bounded as
        :class:`~fourtex.core.params.PreprocessParams`.
    scheme, gamma0, gamma, lod_shift, budget, terms, probes, anisotropy : optional
        The scheme and the spline scheme's parameters (docs/spline.md §5), bounded
        likewise; ``budget`` and ``terms`` take ``"all"``, the gammas, ``lod_shift`` and
        ``budget`` ``"auto"``.
    stored : int in 1..MAX_STORED_ENTRIES, "all", or None
        Frequencies stored per bin for in-memory pre-processing (None: DEFAULT_STORED).
    """

    frequencies: int | None = option(None, "int", low=0, high=MAX_STORED_ENTRIES, none=True)
    harshness: float | None = None
    fourier_from_level: int | None = None
    angles: int | None = None
    rank: str | None = None
    dft: str | None = None
    scheme: str | None = None
    gamma0: float | str | None = None
    gamma: float | str | None = None
    lod_shift: float | str | None = None
    budget: float | str | None = None
    terms: int | str | None = None
    probes: int | None = None
    anisotropy: float | None = None
    stored: int | str | None = None

    def validate(self) -> None:
        for name in _PREPROCESS_KEYS:
            value = getattr(self, name)
            if value is not None:
                try:
                    value = PreprocessParams.check(name, value)
                except (ValueError, TypeError) as e:
                    why = str(e)
                    why = why[len(name) + 1:] if why.startswith(name + " ") else why
                    raise OptionError(f"option {name!r} {why}", name) from None
                # PreprocessParams spells "all" None, which here means "not asked for"
                object.__setattr__(self, name, "all" if value is None else value)
        if self.stored is not None and self.stored != "all":
            try:
                value = PreprocessParams.check("frequencies", self.stored)
            except (ValueError, TypeError):
                raise OptionError(f"option 'stored' must be an integer in 1..{MAX_STORED_ENTRIES} or 'all', "
                                  f"got {self.stored!r}", "stored") from None
            if value is None:  # PreprocessParams spells "all" None
                raise OptionError(f"option 'stored' must be an integer in 1..{MAX_STORED_ENTRIES} or 'all', "
                                  f"got {self.stored!r}", "stored")
            object.__setattr__(self, "stored", value)

    def preprocess(self) -> dict:
        """The pre-processing parameters asked for (no ``stored``)."""
        return {k: getattr(self, k) for k in _PREPROCESS_KEYS if getattr(self, k) is not None}


@dataclass(frozen=True)
class FourierOptions(FourierDataOptions):
    """Options of ``fourier`` (module docstring): :class:`FourierDataOptions` plus ``band``.

    Attributes
    ----------
    band : {"trilinear", "exact"}
        How the MIP part is evaluated: the harsh pyramid's trilinear lookup, or its
        level's own band as suppressed terms (a verification mode).
    """

    band: str = option("trilinear", "choice", choices=("trilinear", "exact"))


def fourier_source(texture, opts: FourierDataOptions) -> tuple[Hashable, object]:
    """``(key, data)``: the bundle or in-memory pre-processing a lookup with ``opts`` reads.

    ``key`` (``("bundle",)`` or the :class:`~fourtex.core.params.PreprocessParams` of the
    in-memory data) keys what filters derive from the data (packed levels, GPU uploads).
    With no pre-processing options and no ``stored``, the texture's bundle (if any);
    otherwise the defaults with ``stored`` (DEFAULT_STORED) frequencies per bin. A
    ``scheme`` that is the bundle's own counts as no option, so a row pinned to
    ``scheme="thesis"`` reads a thesis bundle as an unpinned one did, and pre-processes
    in memory only for a spline bundle.
    """
    params = opts.preprocess()
    bundle = texture.bundle
    if bundle is not None and params.get("scheme") == getattr(bundle.params, "scheme", "thesis"):
        del params["scheme"]  # naming the bundle's own scheme asks for nothing else (compare's pinned rows)
    if bundle is not None and not params and opts.stored is None:
        return ("bundle",), bundle
    params["frequencies"] = DEFAULT_STORED if opts.stored is None else opts.stored
    return PreprocessParams.from_dict(params), texture.fourier(**params)


def fourier_data(texture, opts: FourierDataOptions | Mapping | None = None):
    """The bundle or in-memory pre-processing a ``fourier`` lookup with ``opts`` reads (:func:`fourier_source`)."""
    if not isinstance(opts, FourierDataOptions):
        opts = FourierOptions.parse(opts)
    return fourier_source(texture, opts)[1]


def _packed_harsh(texture, key, data, dtype):
    return texture.derived(("harsh", key, np.dtype(dtype).str), lambda: pack_levels(data.levels, dtype))


def _packed_sets(texture, key, data, dtype):
    """Per-bin arrays for the kernel, cached on the texture: a :class:`_Sets`.

    omega is stored (B, 2, n), the x components of a bin's terms then its y components,
    so the first pass of :func:`_terms_kernel` reads both as unit-stride rows (vector loads).
    """
    return texture.derived(("sets", key, np.dtype(dtype).str), lambda: _pack_sets(data, dtype))


def _pack_sets(data, dtype):
    sets = data.sets
    w, h = sets.width, sets.height
    nb, cap = sets.kx.shape
    omega = np.zeros((nb, 2, cap), dtype=dtype)
    omega[:, 0, :] = 2.0 * np.pi * sets.kx / w
    omega[:, 1, :] = 2.0 * np.pi * sets.ky / h
    re = np.ascontiguousarray(sets.coef.real, dtype=dtype)
    im = np.ascontiguousarray(sets.coef.imag, dtype=dtype)
    n_levels = len(data.levels)
    angles = data.params.angles
    rows = -np.ones((angles, n_levels, n_levels), dtype=np.int64)
    for r, (a, L, S) in enumerate(sets.bins):
        rows[a, L, S] = r
    return _Sets(omega, re, im, sets.count.astype(np.int64), rows)


def band_terms(data, level: int):
    """The band of a stored level as real cosine terms at level-0 frequencies.

    Returns ``kx, ky`` (M,) and ``coef`` (M, C) complex: exactly what the level
    holds (its DFT with the texel-centre phase ramp undone), so that
    ``sum Re(coef e^{i phi})`` at level-0 coordinates is the level's band-limited
    interpolant.
    """
    h, w = data.levels[0].shape[:2]
    band = level_spectrum_to_level0(data.levels[level], (h, w)) if level > 0 else data.levels[0]
    c = candidates(dft2(band), w)
    keep = np.flatnonzero(c.amp > 0)
    return c.kx[keep], c.ky[keep], c.coef(keep)


def _run(texture, s, t, J, opts: FourierOptions, *, sigma: float, precision: str) -> np.ndarray:
    """Fourier texture filtering of ``texture`` at (s, t) for footprints J (module docstring).

    The texture's bundle is used when it has one and no pre-processing option is given;
    otherwise it is pre-processed in memory (cached) with the options
    (:func:`fourier_source`). Phases are always wrapped in float64 first. Returns (N, C)
    float64; rows with non-finite s, t or J are 0.
    """
    dtype = check_precision(precision)
    key, data = fourier_source(texture, opts)
    if getattr(data, "spline", None) is not None:  # spline-scheme data (docs/spline.md §4)
        return sample_fourier_spline(texture, key, data, s, t, J, sigma=sigma, dtype=dtype,
                                     frequencies=opts.frequencies, band=opts.band,
                                     jacobian=_kernel_jacobian(J, dtype))
    g = _geometry(s, t, J, sigma, data)
    ok, lod, frac, sw, tw, u, v = g.ok, g.lod, g.frac, g.sw, g.tw, g.u, g.v
    L0, L1 = g.L0, g.L1
    n_levels = len(data.levels)
    out = np.zeros((s.shape[0], data.levels[0].shape[2]), dtype=dtype)
    if opts.band == "trilinear":
        packed = _packed_harsh(texture, key, data, dtype)
        fsizes = np.zeros((n_levels, 4), dtype=dtype)
        fsizes[:, 0] = packed.widths
        fsizes[:, 1] = packed.heights
        fsizes[:, 2] = 0.5
        fsizes[:, 3] = 1.0
        trilinear_kernel(packed.data, packed.offsets, packed.widths, packed.heights, fsizes,
                         sw.astype(dtype), tw.astype(dtype), lod.astype(dtype), ok, out)
    else:
        _exact_band(data, out, g, J, sigma, dtype)
    sets = _packed_sets(texture, key, data, dtype)
    cap = sets.omega.shape[2]
    n_use = sets.count.max(initial=0) if opts.frequencies is None else opts.frequencies
    if sets.rows.size and cap and n_use > 0:
        Jd, widx, Jw, scale = _kernel_jacobian(J, dtype)
        px = _Pixels(g.sector, L0, L1, g.S0, g.S1, frac.astype(dtype), u.astype(dtype), v.astype(dtype),
                     Jd, ok, widx, Jw, scale)
        K = data.params.fourier_from_level
        _terms_kernel(sets, px, _Terms(min(n_use, cap), dtype(0.5 * sigma * sigma), 0.5 * sigma * sigma, K), out)
    return out.astype(np.float64)


def _geometry(s, t, J, sigma, data) -> _Geometry:
    """The per-pixel :class:`_Geometry` of a lookup on ``data`` (row blocks on all cores)."""
    n_levels = len(data.levels)
    h, w = data.levels[0].shape[:2]
    N = s.shape[0]
    g = _Geometry(np.empty(N, np.bool_), *(np.empty(N, np.int64) for _ in range(5)),
                  *(np.empty(N) for _ in range(6)))
    Jc = np.ascontiguousarray(J)

    def run(a, b):
        _geometry_kernel(s[a:b], t[a:b], Jc[a:b], 2.0 * sigma, n_levels, data.params.angles, w, h,
                         _Geometry(*(x[a:b] for x in g)))

    for_row_blocks(run, N)
    return g


class _Geometry(NamedTuple):
    """Per-pixel geometry of a ``fourier`` lookup, all (N,), float64 unless noted.

    ok : bool, s, t and ``2 sigma J`` finite; sector, L0, L1, S0, S1 : int64 angle
    sector, the two levels ``floor(lod)`` and ``min(L0 + 1, Lmax)``, and their
    sub-levels ``clip(floor(log2 l2), 0, L)``; lod : ``clamp(log2 l1, 0, Lmax)``
    (0 where not ok); frac : ``lod - L0``; sw, tw : ``s - floor(s)``, ``t - floor(t)``
    (0 where not ok); u, v : level-0 texel coordinates ``sw W - 0.5`` and ``tw H - 0.5``
    wrapped into [0, W] and [0, H].
    """

    ok: np.ndarray
    sector: np.ndarray
    L0: np.ndarray
    L1: np.ndarray
    S0: np.ndarray
    S1: np.ndarray
    lod: np.ndarray
    frac: np.ndarray
    sw: np.ndarray
    tw: np.ndarray
    u: np.ndarray
    v: np.ndarray


@numba.njit(cache=True, nogil=True)
def _geometry_kernel(s, t, J, k2s, n_levels, n_angles, w, h, g):
    """Fill the :class:`_Geometry` ``g`` from s, t (N,) and J (N, 2, 2), float64.

    One pass with :func:`fourtex.sampling.footprint.footprint_row` on ``k2s * J``
    (``k2s = 2 sigma``): the same operations as ``footprint()`` followed by the numpy
    steps it replaces (about 250 ns of the filter's time in array passes,
    docs/performance.md), so the same bits. Rows with non-finite J use the identity's
    footprint, as ``footprint()`` does. Not ``parallel=True``: numba's parfors lose
    writes into arrays taken from a NamedTuple (found here: ``g`` stayed unwritten), so
    callers split rows with :func:`fourtex._kernels.threads.for_row_blocks` instead.
    """
    ok_, sector_, L0_, L1_, S0_, S1_ = g.ok, g.sector, g.L0, g.L1, g.S0, g.S1
    lod_, frac_, sw_, tw_, u_, v_ = g.lod, g.frac, g.sw, g.tw, g.u, g.v
    lmax = float(n_levels - 1)
    wf = float(w)
    hf = float(h)
    for n in range(s.shape[0]):
        a = J[n, 0, 0] * k2s
        b = J[n, 0, 1] * k2s
        c = J[n, 1, 0] * k2s
        d = J[n, 1, 1] * k2s
        jok = np.isfinite(a) and np.isfinite(b) and np.isfinite(c) and np.isfinite(d)
        if not jok:
            a, b, c, d = 1.0, 0.0, 0.0, 1.0
        fr = footprint_row(a, b, c, d, lmax, n_angles, 0.0)
        l2, sec, lo = fr[1], fr[8], fr[9]
        ok = jok and np.isfinite(s[n]) and np.isfinite(t[n])
        if not ok:
            lo = 0.0
        L0 = int(np.floor(lo))
        L1 = min(L0 + 1, n_levels - 1)
        sr = np.floor(math.log2(l2))
        ok_[n] = ok
        sector_[n] = sec
        L0_[n] = L0
        L1_[n] = L1
        S0_[n] = int(min(max(sr, 0.0), float(L0)))
        S1_[n] = int(min(max(sr, 0.0), float(L1)))
        lod_[n] = lo
        frac_[n] = lo - L0
        sw = s[n] - np.floor(s[n]) if ok else 0.0
        tw = t[n] - np.floor(t[n]) if ok else 0.0
        sw_[n] = sw
        tw_[n] = tw
        x = sw * wf - 0.5
        y = tw * hf - 0.5
        u_[n] = x + wf if x < 0 else x  # np.mod(x, W) for x in [-0.5, W)
        v_[n] = y + hf if y < 0 else y


def _kernel_jacobian(J, dtype):
    """The Jacobians as the terms kernel reads them: ``(Jd, widx, Jw, scale)``.

    ``Jd`` (N, 2, 2) is J in the kernel dtype for the rows whose entries are all at
    most ``JACOBIAN_CLAMP[dtype]``. The other rows ("wide": a float32 cast of 3.4e38
    would be ``inf`` and ``0 * inf`` or ``inf - inf`` give NaN) are evaluated in
    float64: ``widx`` (N,) int64 is their index into ``Jw`` (M, 2, 2) float64 (-1 for
    the others), ``Jw`` their columns bounded by a power of two to float64's clamp and
    ``scale`` (M, 2) the factors that undo it after the product
    (:func:`fourtex.sampling.footprint.bounded_columns`). So ``J^T omega`` is the
    float64 product, exact until it overflows to an infinity whose ``S_k`` is 0, a
    column's small entries keep their value next to a huge one (scaling them with it
    gave ``(4, 1e308) . (w, 0) = w / 4``), and frequencies orthogonal to a huge column
    still pass (clipping each entry would change its direction: float32 values off by
    0.08 at ``(1e39, 2e39)``).
    """
    lim = JACOBIAN_CLAMP[np.dtype(dtype).str]
    with np.errstate(invalid="ignore"):
        wide = np.abs(J).max(axis=(1, 2)) > lim  # NaN rows are not ok: never read
    widx = np.full(J.shape[0], -1, np.int64)
    rows = np.flatnonzero(wide)
    widx[rows] = np.arange(rows.size)
    Jw, scale = bounded_columns(J[rows], JACOBIAN_CLAMP[np.dtype(np.float64).str], return_scale=True)
    Jd = np.where(wide[:, None, None], 0.0, J).astype(dtype) if rows.size else J.astype(dtype)
    return Jd, widx, Jw, scale


#: Largest |J| entry the terms kernel reads in its dtype: max / 16 (two products of at
#: most clamp * pi each stay finite; their squares may overflow to inf, which
#: exp(-inf) = 0 handles). Rows beyond it are evaluated in float64 (_kernel_jacobian).
JACOBIAN_CLAMP = {np.dtype(np.float32).str: float(np.finfo(np.float32).max) / 16,
                  np.dtype(np.float64).str: float(np.finfo(np.float64).max) / 16}


def _exact_band(data, out, g: _Geometry, J, sigma, dtype):
    """MIP part as exact suppressed band terms (verification mode; see module doc)."""
    u, v, L0, L1, frac, ok = g.u, g.v, g.L0, g.L1, g.frac, g.ok
    h, w = data.levels[0].shape[:2]
    for level in np.unique(np.concatenate([L0[ok], L1[ok]])):
        kx, ky, coef = band_terms(data, int(level))
        wgt = np.where(L0 == level, 1.0 - frac, 0.0) + np.where((L1 == level) & (frac > 0), frac, 0.0)
        sel = np.flatnonzero(ok & (wgt > 0))
        if sel.size == 0 or kx.size == 0:
            continue
        ox, oy = 2 * np.pi * kx / w, 2 * np.pi * ky / h
        for chunk in np.array_split(sel, max(1, sel.size * kx.size // 4_000_000)):
            jt0 = J[chunk, 0, 0, None] * ox + J[chunk, 1, 0, None] * oy
            jt1 = J[chunk, 0, 1, None] * ox + J[chunk, 1, 1, None] * oy
            S = np.exp(-0.5 * sigma * sigma * (jt0 * jt0 + jt1 * jt1))
            phi = u[chunk, None] * ox + v[chunk, None] * oy
            val = (S * np.cos(phi)) @ coef.real - (S * np.sin(phi)) @ coef.imag
            out[chunk] += (wgt[chunk, None] * val).astype(dtype)


class _Sets(NamedTuple):
    """The frequency sets as the terms kernel reads them (data dtype unless noted).

    omega : (B, 2, n) angular frequencies of each bin's terms, radians per level-0
    texel (x row, then y row); re, im : (B, n, C) coefficients; count : (B,) int64
    terms stored per bin; rows : (A, L, L) int64 bin index of (sector, level,
    sub-level), -1 where none.
    """

    omega: np.ndarray
    re: np.ndarray
    im: np.ndarray
    count: np.ndarray
    rows: np.ndarray


class _Pixels(NamedTuple):
    """Per-pixel inputs of the terms kernel, all (N,) unless noted.

    sector, L0, L1, S0, S1 : int64 angle sector, the two levels and their sub-levels;
    frac : blend towards L1; u, v : level-0 texel coordinates wrapped into [0, W) and
    [0, H); J : (N, 2, 2) Jacobians; ok : bool rows to evaluate; widx, Jw, scale :
    the rows evaluated in float64 (:func:`_kernel_jacobian`). Data dtype except the
    integers, ok and the float64 rows.
    """

    sector: np.ndarray
    L0: np.ndarray
    L1: np.ndarray
    S0: np.ndarray
    S1: np.ndarray
    frac: np.ndarray
    u: np.ndarray
    v: np.ndarray
    J: np.ndarray
    ok: np.ndarray
    widx: np.ndarray
    Jw: np.ndarray
    scale: np.ndarray


class _Terms(NamedTuple):
    """Scalars of the terms kernel: terms used per bin, ``sigma^2 / 2`` (data dtype, and
    float64 for the wide rows) and the hybrid level K (bins below it are skipped: the MIP
    part holds their full band)."""

    n_use: int
    half_s2: float
    half_s2_64: float
    K: int


#: Rows per parallel block of the terms kernel: each block owns one pair of term buffers.
_TERM_BLOCK = 256


@numba.njit(cache=True, parallel=True, error_model="numpy")
def _terms_kernel(sets, px, tk, out):
    """out[n] += sum over the two levels' bins of weight * S_k * (Re cos phi - Im sin phi).

    Long (87 lines) on purpose: both passes and the float64 branch for wide rows stay in the
    block loop, which owns its term buffers; a step with array arguments costs reference
    counting per call (docs/choices.md,
    "Kernel arguments: NamedTuples at the entry, plain arrays in the steps (issue 8)").

    Two passes per bin (docs/performance.md): the first evaluates ``wgt * S_k cos phi_k``
    and ``wgt * S_k sin phi_k`` for all the bin's terms into two buffers with the
    branch-free :func:`fourtex._kernels.fastmath.exp_neg` and ``sincos``, a loop LLVM
    vectorises (``error_model="numpy"`` keeps numba's division guard out of it); the
    second accumulates the coefficients in the original term order. Against libm's
    ``exp``/``cos``/``sin`` per term (the previous one-pass loop) the float64 sums
    differ by at most 2.2e-16 per term (fastmath's bound), float32 by one float32 ulp
    of a factor (the float64 result rounded once). ``sincos`` is exact to 2.3e-16 for
    ``|phi| <= 2**20``; beyond (``pi (W + H) > 2**20``) its reduction error grows like
    the rounding error of ``phi`` itself, ``|phi| 2**-53``.
    """
    omega, re, im, count, rows = sets.omega, sets.re, sets.im, sets.count, sets.rows
    sector, L0, L1, S0, S1, frac = px.sector, px.L0, px.L1, px.S0, px.S1, px.frac
    u, v, J, ok, widx, Jw, scale = px.u, px.v, px.J, px.ok, px.widx, px.Jw, px.scale
    n_use, nh, nh64, K = tk.n_use, -tk.half_s2, -tk.half_s2_64, tk.K
    nch = out.shape[1]
    ty = frac.dtype.type
    one = ty(1.0)
    N = out.shape[0]
    for blk in numba.prange((N + _TERM_BLOCK - 1) // _TERM_BLOCK):
        bc = np.empty(n_use, dtype=frac.dtype)
        bs = np.empty(n_use, dtype=frac.dtype)
        for n in range(blk * _TERM_BLOCK, min(N, (blk + 1) * _TERM_BLOCK)):
            if not ok[n]:
                continue
            a = sector[n]
            for side in range(2):
                if side == 0:
                    level, sub, wgt = L0[n], S0[n], one - frac[n]
                else:
                    level, sub, wgt = L1[n], S1[n], frac[n]
                    if wgt <= 0 or level == L0[n]:
                        continue
                if level < K or wgt <= 0:
                    continue  # below the hybrid level the MIP has the full band
                r = rows[a, level, sub]
                if r < 0:
                    continue
                m = min(count[r], n_use)
                un = u[n]
                vn = v[n]
                wi = widx[n]
                if wi < 0:
                    j00, j01, j10, j11 = J[n, 0, 0], J[n, 0, 1], J[n, 1, 0], J[n, 1, 1]
                    for i in range(m):  # pass 1: vectorised factors
                        ox = omega[r, 0, i]
                        oy = omega[r, 1, i]
                        p = j00 * ox + j10 * oy
                        q = j01 * ox + j11 * oy
                        sk = wgt * ty(exp_neg(np.float64(nh * (p * p + q * q))))
                        sn, cs = sincos(np.float64(ox * un + oy * vn))
                        bc[i] = ty(cs) * sk
                        bs[i] = ty(sn) * sk
                else:  # a wide row: J^T omega in float64, the bounding undone
                    w00, w01, w10, w11 = Jw[wi, 0, 0], Jw[wi, 0, 1], Jw[wi, 1, 0], Jw[wi, 1, 1]
                    c0 = scale[wi, 0]
                    c1 = scale[wi, 1]
                    for i in range(m):
                        ox = omega[r, 0, i]
                        oy = omega[r, 1, i]
                        p = (w00 * np.float64(ox) + w10 * np.float64(oy)) * c0
                        q = (w01 * np.float64(ox) + w11 * np.float64(oy)) * c1
                        sk = wgt * ty(exp_neg(nh64 * (p * p + q * q)))
                        sn, cs = sincos(np.float64(ox * un + oy * vn))
                        bc[i] = ty(cs) * sk
                        bs[i] = ty(sn) * sk
                # pass 2: the sums in term order, one register per channel (C <= 4):
                # independent dependency chains, so the channels' additions overlap
                z = one - one
                a0 = out[n, 0]
                a1 = out[n, 1] if nch > 1 else z
                a2 = out[n, 2] if nch > 2 else z
                a3 = out[n, 3] if nch > 3 else z
                for i in range(m):
                    cp = bc[i]
                    sp = bs[i]
                    a0 += re[r, i, 0] * cp - im[r, i, 0] * sp
                    if nch > 1:
                        a1 += re[r, i, 1] * cp - im[r, i, 1] * sp
                        if nch > 2:
                            a2 += re[r, i, 2] * cp - im[r, i, 2] * sp
                            if nch > 3:
                                a3 += re[r, i, 3] * cp - im[r, i, 3] * sp
                store4(out, n, a0, a1, a2, a3)


FOURIER = FILTERS.register("fourier", Filter(
    "fourier", _run, FourierOptions,
    summary="harsh pyramid plus frequency terms, each suppressed exactly for the pixel's footprint",
    contract=Contract(convex=False, wide="mean", centre="bilinear"),
    variants=SPLINE_VARIANTS))
