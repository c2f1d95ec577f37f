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

import numpy as np

from fourtex.core.levels import level_sizes
from fourtex.core.params import MAX_STORED_ENTRIES, RANKS
from fourtex.formats.gpu_layout import FrequencySets
from fourtex.preprocess.pyramid import band_limit, level_harshness
from fourtex.preprocess.selection import select_top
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
    # Hermitian in ky, so only rows 0..H//2 of them are canonical. The kept cells in
    # row-major order: rows 0..H//2 whole, then the interior columns 1..last of the others.
    edge_cols = [0] + ([w // 2] if w % 2 == 0 and w // 2 > 0 else [])
    top, last = h // 2 + 1, nh - 1 if len(edge_cols) == 2 else nh  # rows kept whole; interior is 1..last-1
    below = h - top
    rows = np.concatenate([np.repeat(np.arange(top, dtype=np.int32), nh),  # int32: half the bytes of M indices
                           np.repeat(np.arange(top, h, dtype=np.int32), max(0, last - 1))])
    cols = np.concatenate([np.tile(np.arange(nh, dtype=np.int32), top),
                           np.tile(np.arange(1, last, dtype=np.int32), below)])
    kx = np.where(cols <= (w + 1) // 2 - 1, cols, cols - w).astype(np.int64)
    ky = signed_freq(h)[rows]
    # Rows 0..H//2 are kept whole, so cell (r, j) of them is candidate r * nh + j: the (at most
    # four) self-conjugate cells, on the edge columns in rows 0 and H/2, are found without a scan.
    factor = np.full(rows.size, 2.0 / (w * h))
    factor[[r * nh + j for r in {0, h // 2} if 2 * r in (0, h) for j in edge_cols]] = 1.0 / (w * h)
    weights = amplitude_weights(nch, alpha_channel)
    # summed over the whole half spectrum, then the kept cells taken once (one gather, not one a channel)
    grid = np.zeros((h, nh))
    term = np.empty((h, nh))
    for c in np.flatnonzero(weights):
        np.abs(spectrum[:, :, c], out=term)
        term *= weights[c]
        grid += term
    del term
    amp = np.concatenate([grid[:top].reshape(-1), grid[top:, 1:last].reshape(-1)])
    del grid
    amp *= factor
    if split_nyquist:
        kx, ky, amp, rows, cols, factor = _split_nyquist(kx, ky, amp, rows, cols, factor, w, h, nh)
    return Candidates(kx, ky, amp, rows, cols, factor, spectrum, w, h)


def _split_nyquist(kx, ky, amp, rows, cols, factor, w, h, nh):
    """Halve every non-axial even-size Nyquist candidate and append its mirror twin.

    ``kx = -W/2`` with ``ky != 0`` (the corner included) gets the twin ``kx = +W/2``;
    ``ky = -H/2`` with ``kx`` neither 0 nor ``-W/2`` gets ``ky = +H/2``. The twin
    reads the same DFT coefficient (the frequencies are equal modulo the size). ``amp``
    and ``factor`` are halved in place.

    The split candidates lie in rows 0..H//2, kept whole (cell ``(r, j)`` is candidate
    ``r nh + j``): ``kx = -W/2`` is column W/2 of rows 1..H/2, ``ky = -H/2`` row H/2 --
    so they are indexed directly rather than found by scanning all M candidates.
    """
    sx = (np.arange(1, h // 2 + 1) * nh + w // 2) if w > 1 and w % 2 == 0 else np.zeros(0, np.int64)
    if h > 1 and h % 2 == 0:
        j = np.arange(1, nh)
        if w % 2 == 0:
            j = j[j != w // 2]  # the corner: split along x already
        sy = (h // 2) * nh + j
    else:
        sy = np.zeros(0, np.int64)
    if sx.size + sy.size == 0:
        return kx, ky, amp, rows, cols, factor
    idx = np.sort(np.concatenate([sx, sy]))
    amp[idx] *= 0.5
    factor[idx] *= 0.5
    along_x = np.isin(idx, sx, assume_unique=True)
    tx = np.where(along_x, -kx[idx], kx[idx])
    ty = np.where(along_x, ky[idx], -ky[idx])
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
    sel, count = select_top(cands.kx, cands.ky, cands.amp, w, h, limits, geom, cap,
                            footprint=rank == "footprint", half_sigma2=0.5 * sigma * sigma)
    valid = np.arange(cap)[None, :] < count[:, None]
    chosen = np.where(valid, sel, 0)
    kx = np.where(valid, cands.kx[chosen], 0)
    ky = np.where(valid, cands.ky[chosen], 0)
    coef = np.where(valid[:, :, None], cands.coef(chosen.ravel()).reshape(chosen.shape + (nch,)), 0.0)
    return FrequencySets(bins, kx, ky, coef, count, w, h)
