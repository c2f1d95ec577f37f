"""Stage 3 — frequency sets binned by footprint angle, level and sub-level (docs/design.md §5).

What level L's harsh MIP lost (every frequency outside its band ``B_L``) is
ranked per bin ``(a, L, S)`` and the best ``n`` are kept, so that a pixel whose
footprint falls in that bin can add them back with its own exact Gaussian
attenuation.

Frequencies are handled as *real cosine pairs*: the canonical member ``k`` of
each pair ``{k, -k}`` stands for both, with coefficient ``2 F_k / (W H)``
(``F_k / (W H)`` for the self-conjugate ones). Such a term evaluates at level-0
coordinate ``(u, v)`` as ``Re * cos(phi) - Im * sin(phi)`` with
``phi = 2 pi (kx u / W + ky v / H)``.

Even sizes follow the symmetric Nyquist convention of docs/design.md §1 (see
docs/ground-truths.md): a DFT coefficient at ``kx = -W/2`` is split equally
between ``-W/2`` and ``+W/2`` (likewise ``ky``; the corner four ways), so the sum
of the terms is the standard real band-limited interpolant between texel centres
too. A split frequency is two candidates, ``(-W/2, ky)`` and ``(+W/2, ky)`` (or
``(kx, -H/2)`` and ``(kx, +H/2)``), each with half the coefficient; each gets its
own Gaussian response ``S_k(J)`` in the filter. At texel centres the two halves
add up to the unsplit term, so nothing changes there. Purely axial Nyquist
frequencies (``(-W/2, 0)``, ``(0, -H/2)``) need no split: their two halves are one
real cosine with the same ``|J^T omega|``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from fourtex._kernels.heap import better, sift_down, sift_up
from fourtex.core.levels import level_sizes
from fourtex.core.params import MAX_STORED_ENTRIES, RANKS  # noqa: E402
from fourtex.formats.gpu_layout import FrequencySets
from fourtex.preprocess.pyramid import band_limit, level_harshness
from fourtex.preprocess.spectrum import signed_freq

# Rec. 709 luminance weights: the amplitude that ranks a colour frequency is how
# strongly it changes perceived brightness.
_LUMA = np.array([0.2126, 0.7152, 0.0722])


@dataclass
class Candidates:
    """Every canonical frequency of a texture (one per real cosine pair).

    Arrays have shape (M,), in half-spectrum scan order; ``coef`` gathers the
    coefficients of chosen entries from the spectrum on demand, so a large
    texture never holds a second copy of its spectrum.
    """

    kx: np.ndarray
    ky: np.ndarray
    amp: np.ndarray
    rows: np.ndarray
    cols: np.ndarray
    factor: np.ndarray
    spectrum: np.ndarray
    width: int
    height: int

    @property
    def size(self) -> int:
        return self.kx.shape[0]

    def coef(self, idx: np.ndarray) -> np.ndarray:
        """Real-cosine coefficients (len(idx), C) complex128 of candidates ``idx``."""
        idx = np.asarray(idx)
        return self.spectrum[self.rows[idx], self.cols[idx], :] * self.factor[idx][:, None]


def amplitude_weights(channels: int, alpha_channel: int = -1) -> np.ndarray:
    """Per-channel weights of the ranking amplitude (colour luminance; alpha ignored).

    One channel: 1. Two (grey + alpha): (1, 0). Three: Rec. 709. Four: Rec. 709, 0.
    A texture that is all alpha is ranked on that channel.
    """
    w = np.zeros(channels)
    colour = [c for c in range(channels) if c != alpha_channel]
    if len(colour) == 3:
        w[colour] = _LUMA
    elif colour:
        w[colour] = 1.0 / len(colour)
    else:
        w[:] = 1.0
    return w


def candidates(spectrum: np.ndarray, width: int, *, alpha_channel: int = -1,
               split_nyquist: bool = True) -> Candidates:
    """All canonical frequencies of a half spectrum, with their ranking amplitudes.

    Parameters
    ----------
    spectrum : ndarray, shape (H, W//2+1, C)
        Half spectrum of the level-0 texture (kept by reference, not copied).
    width : int
    alpha_channel : int
        Channel excluded from the ranking amplitude (-1 for none).
    split_nyquist : bool
        Split every non-axial even-size Nyquist frequency into its two symmetric
        halves (module docstring; default). ``False`` keeps one entry per DFT pair,
        for callers that count DFT coefficients or evaluate only at texel centres
        (``approximate``, ``spectrum``), where the two are the same function.
    """
    h, nh, nch = spectrum.shape
    w = width
    # Interior columns hold one member of each pair; columns 0 and W/2 are
    # Hermitian in ky, so only rows 0..H//2 of them are canonical.
    keep = np.ones((h, nh), dtype=bool)
    edge_cols = [0] + ([w // 2] if w % 2 == 0 and w // 2 > 0 else [])
    for j in edge_cols:
        keep[h // 2 + 1 :, j] = False
    rows, cols = (a.astype(np.int32) for a in np.nonzero(keep))  # int32: half the bytes of M indices
    kx = np.where(cols <= (w + 1) // 2 - 1, cols, cols - w).astype(np.int64)
    ky = signed_freq(h)[rows]
    self_conj = np.isin(cols, edge_cols) & ((rows == 0) | (2 * rows == h))
    factor = np.where(self_conj, 1.0, 2.0) / (w * h)
    weights = amplitude_weights(nch, alpha_channel)
    amp = np.zeros(rows.shape[0])
    for c in np.flatnonzero(weights):
        amp += weights[c] * np.abs(spectrum[:, :, c][keep])
    amp *= factor
    if split_nyquist:
        kx, ky, amp, rows, cols, factor = _split_nyquist(kx, ky, amp, rows, cols, factor, w, h)
    return Candidates(kx, ky, amp, rows, cols, factor, spectrum, w, h)


def _split_nyquist(kx, ky, amp, rows, cols, factor, w, h):
    """Halve every non-axial even-size Nyquist candidate and append its mirror twin.

    ``kx = -W/2`` with ``ky != 0`` (the corner included) gets the twin ``kx = +W/2``;
    ``ky = -H/2`` with ``kx`` neither 0 nor ``-W/2`` gets ``ky = +H/2``. The twin
    reads the same DFT coefficient (the frequencies are equal modulo the size).
    """
    sx = (w % 2 == 0) & (kx == -(w // 2)) & (ky != 0) if w > 1 else np.zeros(kx.shape, bool)
    sy = ((h % 2 == 0) & (ky == -(h // 2)) & (kx != 0) & ~sx) if h > 1 else np.zeros(kx.shape, bool)
    split = sx | sy
    if not split.any():
        return kx, ky, amp, rows, cols, factor
    factor = np.where(split, 0.5 * factor, factor)
    amp = np.where(split, 0.5 * amp, amp)
    idx = np.flatnonzero(split)
    tx = np.where(sx[idx], -kx[idx], kx[idx])
    ty = np.where(sy[idx], -ky[idx], ky[idx])
    return (np.concatenate([kx, tx]), np.concatenate([ky, ty]), np.concatenate([amp, amp[idx]]),
            np.concatenate([rows, rows[idx]]), np.concatenate([cols, cols[idx]]),
            np.concatenate([factor, factor[idx]]))


def bin_list(n_levels: int, *, angles: int, fourier_from_level: int) -> list[tuple[int, int, int]]:
    """Bins ``(a, L, S)`` in row order: level, then sub-level, then angle sector."""
    return [(a, level, sub)
            for level in range(fourier_from_level, n_levels)
            for sub in range(level + 1)
            for a in range(angles)]


def bin_footprint(a: int, level: int, sub: int, angles: int) -> tuple[float, float, float]:
    """Representative footprint of a bin: ``(theta_radians, l1, l2)``.

    Major axis ``2^(L + 0.5)`` texels at the sector's centre angle ``a * 180 / A``
    degrees, minor axis ``2^(S + 0.5)``: the geometric middle of the octave of
    footprint sizes that select the bin.
    """
    return math.pi * a / angles, 2.0 ** (level + 0.5), 2.0 ** (sub + 0.5)


def frequency_sets(cands: Candidates, *, frequencies: int | None = 64, angles: int = 4,
                   rank: str = "footprint", harshness: float = 0.8, fourier_from_level: int = 1,
                   sigma: float = 0.5) -> FrequencySets:
    """Rank and keep the best frequencies of every bin.

    Parameters
    ----------
    cands : Candidates
        From :func:`candidates`.
    frequencies : int or None
        Entries kept per bin; ``None`` keeps every candidate (verification).
    angles : int
        Angle sectors A over [0, 180) degrees.
    rank : {"footprint", "magnitude"}
        ``footprint``: score ``a_k * S_k(J_b)`` for the bin's representative
        footprint; ``magnitude``: ``a_k`` (the thesis's rule).
    harshness, fourier_from_level : as for :func:`fourtex.preprocess.pyramid.harsh_pyramid`.
    sigma : float
        Pixel-filter standard deviation in pixels, for the footprint score.
    """
    if rank not in RANKS:
        raise ValueError(f"rank must be one of {RANKS}, got {rank!r}")
    if angles < 1:
        raise ValueError(f"angles must be >= 1, got {angles}")
    if frequencies is not None and frequencies < 1:
        raise ValueError(f"frequencies must be >= 1 or None (all), got {frequencies}")
    if sigma <= 0:
        raise ValueError(f"sigma must be > 0, got {sigma}")
    w, h = cands.width, cands.height
    sizes = level_sizes(w, h)
    bins = bin_list(len(sizes), angles=angles, fourier_from_level=fourier_from_level)
    nb = len(bins)
    nch = cands.spectrum.shape[2]
    limits = np.zeros((nb, 2), dtype=np.int64)
    geom = np.zeros((nb, 3))
    for r, (a, level, sub) in enumerate(bins):
        c = level_harshness(level, harshness=harshness, fourier_from_level=fourier_from_level)
        wl, hl = sizes[level]
        limits[r] = band_limit(wl, c), band_limit(hl, c)
        geom[r] = bin_footprint(a, level, sub, angles)
    cap = cands.size if frequencies is None else min(frequencies, cands.size)
    if nb * cap > MAX_STORED_ENTRIES:
        raise ValueError(f"storing {cap} frequencies in each of {nb} bins of a {w}x{h} texture "
                         f"({nb * cap:,} entries) exceeds {MAX_STORED_ENTRIES:,}; ask for fewer "
                         f"frequencies ('all' is meant for verification on small textures)")
    # Scan from low to high |omega|: with the largest log-amplitude still ahead
    # (a suffix maximum) this bounds every remaining score, so a bin's scan stops
    # as soon as no later candidate can enter its top n.
    fx, fy = 2.0 * np.pi / w, 2.0 * np.pi / h  # radians per texel of one unit of kx, ky
    order = np.argsort((fx * cands.kx) ** 2 + (fy * cands.ky) ** 2, kind="stable")
    with np.errstate(divide="ignore"):
        log_amp = np.log(cands.amp[order])  # zero amplitude ranks last (-inf)
    suffix_max = np.maximum.accumulate(log_amp[::-1])[::-1].copy()
    sel, count = _select(cands.kx[order], cands.ky[order], log_amp, fx, fy, suffix_max,
                         limits, geom, cap, rank == "footprint", 0.5 * sigma * sigma)
    del log_amp, suffix_max
    idx = order[sel]
    valid = np.arange(cap)[None, :] < count[:, None]
    chosen = np.where(valid, idx, 0)
    kx = np.where(valid, cands.kx[chosen], 0)
    ky = np.where(valid, cands.ky[chosen], 0)
    coef = np.where(valid[:, :, None], cands.coef(chosen.ravel()).reshape(chosen.shape + (nch,)), 0.0)
    return FrequencySets(bins, kx, ky, coef, count, w, h)


@numba.njit(cache=True)
def _select(kx, ky, log_amp, fx, fy, suffix_max, limits, geom, cap, footprint, half_sigma2):
    """Top-``cap`` out-of-band candidates of every bin, best first.

    Scores are compared as logarithms, ``log a_k - (sigma^2/2)|J_b^T omega_k|^2``,
    so the scan needs no exponential and no score underflows to a meaningless
    zero for the huge footprints of the top levels. A bounded min-heap keeps the
    best ``cap``; a candidate is only pushed when it beats the worst kept one.

    Candidates come in ascending ``|omega|``; every later score is at most
    ``suffix_max[i] - (sigma^2/2) l2^2 |omega_i|^2`` (minor axis, ``l2 <= l1``), so
    once that bound is below the worst kept score the bin is final: the result
    is exactly the top ``cap`` of the full ranking.
    """
    nb = limits.shape[0]
    m = log_amp.shape[0]
    out = np.zeros((nb, cap), dtype=np.int64)
    count = np.zeros(nb, dtype=np.int64)
    ksq = kx * kx + ky * ky
    for r in range(nb):
        mx, my = limits[r, 0], limits[r, 1]
        theta, l1, l2 = geom[r, 0], geom[r, 1], geom[r, 2]
        a1 = half_sigma2 * l1 * l1
        a2 = half_sigma2 * l2 * l2
        c1, s1 = math.cos(theta), math.sin(theta)
        heap_i = np.empty(cap, dtype=np.int64)  # min-heap on rank: worst kept at the root
        heap_s = np.empty(cap, dtype=np.float64)
        size = 0
        for i in range(m):
            wx = fx * kx[i]
            wy = fy * ky[i]
            if size == cap:
                w2 = wx * wx + wy * wy
                if suffix_max[i] - (a2 * w2 if footprint else 0.0) < heap_s[0]:
                    break
            if abs(kx[i]) <= mx and abs(ky[i]) <= my:
                continue  # inside the band: the MIP level already has it
            s = log_amp[i]
            if footprint:
                p = c1 * wx + s1 * wy
                q = -s1 * wx + c1 * wy
                s -= a1 * p * p + a2 * q * q
            if size < cap:
                heap_i[size] = i
                heap_s[size] = s
                size += 1
                sift_up(heap_i, heap_s, size - 1, ksq, kx, ky)
            elif s >= heap_s[0] and better(s, i, heap_s[0], heap_i[0], ksq, kx, ky):
                heap_i[0] = i
                heap_s[0] = s
                sift_down(heap_i, heap_s, size, ksq, kx, ky)
        # Pop worst-first into the tail, giving best-first order.
        count[r] = size
        n = size
        while n > 0:
            out[r, n - 1] = heap_i[0]
            n -= 1
            heap_i[0] = heap_i[n]
            heap_s[0] = heap_s[n]
            sift_down(heap_i, heap_s, n, ksq, kx, ky)
    return out, count


