"""Rebuild a texture from its n strongest frequencies (the thesis's appendix A experiment).

A real texture of W x H texels has ``M = (W H + s) / 2`` distinct real
frequencies, where ``s`` in {1, 2, 4} counts the self-conjugate ones (each of
kx, ky is 0 or half an even size): every other frequency is a pair ``{k, -k}``
of complex DFT coefficients that together make one real cosine
(docs/design.md §1). Here *one frequency* is one such cosine, so keeping n of them keeps
about 2n of the W H complex coefficients (``ApproxResult.coefficients`` gives
the exact number, for comparison with counts of complex coefficients).

Ranking is the thesis's magnitude rule, the same as frequency-set ranking
``rank="magnitude"`` (:func:`fourtex.preprocess.freqsets.candidates`): amplitude
``a_k = factor * |F_k| / (W H)`` (factor 2, or 1 when self-conjugate), summed
over channels with luminance weights (Rec. 709 for RGB; alpha not weighted);
ties go to the smaller ``|k|^2``, then smaller kx, then smaller ky. The DC term
is a frequency like any other and usually ranks first.

The work is one forward FFT, one sort, and per n one inverse FFT of the
spectrum masked to the top n frequencies.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field

import numpy as np

from fourtex.core.validate import texture_array
from fourtex.preprocess.freqsets import candidates
from fourtex.preprocess.spectrum import dft2, idft2


@dataclass(frozen=True)
class RankedSpectrum:
    """A texture's half spectrum with its distinct frequencies in rank order.

    Attributes
    ----------
    spectrum : ndarray, shape (H, W//2+1, C), complex128
        Half spectrum (:func:`fourtex.preprocess.spectrum.dft2`).
    width : int
    rows, cols : ndarray, shape (M,), int64
        Half-spectrum position of each frequency, best first.
    twin_rows : ndarray, shape (M,), int64
        Row of the conjugate partner when it is also stored in the half spectrum
        (columns 0 and W/2 hold both ``(kx, ky)`` and ``(kx, -ky)``); else ``rows``.
    kx, ky : ndarray, shape (M,), int64
        Signed frequencies (docs/design.md §1 range), best first.
    amplitude : ndarray, shape (M,), float64
        Ranking amplitude (luminance-weighted ``a_k``), non-increasing.
    coefficients : ndarray, shape (M + 1,), int64
        ``coefficients[n]``: complex DFT coefficients (of the full W x H
        spectrum) that the top n frequencies stand for.
    seconds : float
        Wall time of the FFT and the ranking.
    """

    spectrum: np.ndarray = field(repr=False)
    width: int
    rows: np.ndarray = field(repr=False)
    cols: np.ndarray = field(repr=False)
    twin_rows: np.ndarray = field(repr=False)
    kx: np.ndarray = field(repr=False)
    ky: np.ndarray = field(repr=False)
    amplitude: np.ndarray = field(repr=False)
    coefficients: np.ndarray = field(repr=False)
    seconds: float = 0.0

    @property
    def height(self) -> int:
        return self.spectrum.shape[0]

    @property
    def total(self) -> int:
        """Number of distinct real frequencies M."""
        return int(self.rows.shape[0])


@dataclass(frozen=True)
class ApproxResult:
    """The texture rebuilt from its top n frequencies.

    Attributes
    ----------
    requested : int
        The n asked for.
    n : int
        Frequencies used: ``min(requested, total)``.
    total : int
        Distinct real frequencies of the texture.
    coefficients : int
        Complex DFT coefficients kept, out of ``W * H``.
    rmse : float
        Root-mean-square error over all texels and channels, linear light.
    psnr : float
        ``20 log10(1 / rmse)`` dB (peak 1); ``inf`` when exact.
    max_error : float
        Largest absolute texel error.
    seconds : float
        Wall time of this n: masking, inverse FFT and the error measures.
    image : ndarray, shape (H, W, C), or None
        The reconstruction (None when not kept).
    """

    requested: int
    n: int
    total: int
    coefficients: int
    width: int
    height: int
    rmse: float
    psnr: float
    max_error: float
    seconds: float
    image: np.ndarray | None = field(default=None, repr=False)

    @property
    def capped(self) -> bool:
        return self.n < self.requested

    @property
    def fraction(self) -> float:
        """``n / total``: the share of distinct real frequencies kept."""
        return self.n / self.total

    @property
    def coefficient_fraction(self) -> float:
        """``coefficients / (W H)``: the share of complex DFT coefficients kept."""
        return self.coefficients / (self.width * self.height)

    def to_dict(self) -> dict:
        """JSON-ready numbers (no image; ``psnr`` is None when infinite)."""
        d = asdict(self)
        d.pop("image")
        d["capped"] = self.capped
        d["fraction"] = self.fraction
        d["coefficient_fraction"] = self.coefficient_fraction
        d["psnr"] = None if math.isinf(self.psnr) else self.psnr
        return d


def frequency_count(height: int, width: int) -> int:
    """Distinct real frequencies of a real ``height x width`` texture: ``(W H + s) / 2``."""
    if height < 1 or width < 1:
        raise ValueError(f"size must be at least 1x1, got {width}x{height}")
    s = (1 + (width % 2 == 0)) * (1 + (height % 2 == 0))
    return (width * height + s) // 2


def rank_frequencies(image: np.ndarray, *, alpha_channel: int | None = None,
                     workers: int | None = None) -> RankedSpectrum:
    """FFT a texture and rank its distinct frequencies by amplitude.

    Parameters
    ----------
    image : ndarray, shape (H, W) or (H, W, C), C in 1..4, finite
        Linear-light texels.
    alpha_channel : int, optional
        Channel left out of the ranking amplitude. Default: the last channel
        for C = 2 or 4 (fourtex's layout), none otherwise; -1 for none.
    workers : int, optional
        FFT threads.
    """
    t = _check_image(image)
    h, w, nch = t.shape
    if alpha_channel is None:
        alpha_channel = nch - 1 if nch in (2, 4) else -1
    if not -1 <= alpha_channel < nch:
        raise ValueError(f"alpha_channel must be -1 or in 0..{nch - 1}, got {alpha_channel}")
    start = time.perf_counter()
    spec = dft2(t, workers=workers)
    cands = candidates(spec, w, alpha_channel=alpha_channel, split_nyquist=False)
    kx, ky = cands.kx, cands.ky
    order = np.lexsort((ky, kx, kx * kx + ky * ky, -cands.amp))
    rows, cols = cands.rows[order], cands.cols[order]
    edge = (cols == 0) | ((w % 2 == 0) & (cols == w // 2))
    twin = np.where(edge, (-rows) % h, rows)
    # A self-conjugate frequency is one coefficient, any other pair two.
    per = np.where(edge & (twin == rows), 1, 2)
    coefficients = np.concatenate([[0], np.cumsum(per)]).astype(np.int64)
    seconds = time.perf_counter() - start
    return RankedSpectrum(spec, w, rows, cols, twin, kx[order], ky[order], cands.amp[order],
                          coefficients, seconds)


def reconstruct(ranked: RankedSpectrum, n: int, *, workers: int | None = None) -> np.ndarray:
    """The texture rebuilt from its top ``n`` frequencies, shape (H, W, C), float64.

    ``n`` is capped at ``ranked.total``; ``n = 0`` gives zeros.
    """
    n = _check_count(n)
    n = min(n, ranked.total)
    spec = ranked.spectrum
    masked = np.zeros_like(spec)
    r, c, tr = ranked.rows[:n], ranked.cols[:n], ranked.twin_rows[:n]
    masked[r, c] = spec[r, c]
    masked[tr, c] = spec[tr, c]  # keep columns 0 and W/2 Hermitian: a real cosine, not half of one
    return idft2(masked, ranked.width, workers=workers)


def iter_approximations(image: np.ndarray, counts, *, ranked: RankedSpectrum | None = None,
                        keep_images: bool = True, alpha_channel: int | None = None,
                        workers: int | None = None):
    """Yield an :class:`ApproxResult` per entry of ``counts``, in the given order.

    Like :func:`approximate`, but one reconstruction at a time, so a caller can
    use each image and let it go (large textures, many n).
    """
    t = _check_image(image)
    counts = [_check_count(n) for n in counts]
    if ranked is None:
        ranked = rank_frequencies(t, alpha_channel=alpha_channel, workers=workers)
    elif ranked.spectrum.shape[0] != t.shape[0] or ranked.width != t.shape[1]:
        raise ValueError("ranked spectrum does not belong to this image")
    h, w, _ = t.shape
    for req in counts:
        start = time.perf_counter()
        n = min(req, ranked.total)
        rec = reconstruct(ranked, n, workers=workers)
        err = rec - t
        rmse = float(np.sqrt(np.mean(err * err)))
        max_error = float(np.max(np.abs(err)))
        psnr = math.inf if rmse == 0.0 else -20.0 * math.log10(rmse)
        seconds = time.perf_counter() - start
        yield ApproxResult(req, n, ranked.total, int(ranked.coefficients[n]), w, h, rmse, psnr,
                           max_error, seconds, rec if keep_images else None)


def approximate(image: np.ndarray, counts, *, keep_images: bool = True, alpha_channel: int | None = None,
                workers: int | None = None) -> list[ApproxResult]:
    """Rebuild ``image`` from its top-n frequencies for every n in ``counts``.

    Parameters
    ----------
    image : ndarray, shape (H, W) or (H, W, C), C in 1..4, finite
        Linear-light texels (premultiplied when there is alpha).
    counts : iterable of int
        Frequencies to keep, each >= 0; values above the texture's number of
        distinct frequencies are capped (``ApproxResult.capped``).
    keep_images : bool
        Return the reconstructions in ``ApproxResult.image``.
    alpha_channel : int, optional
        See :func:`rank_frequencies`.
    workers : int, optional
        FFT threads.

    Returns
    -------
    list of ApproxResult
        One per entry of ``counts``, in that order.

    Examples
    --------
    >>> import numpy as np
    >>> t = np.random.default_rng(0).random((8, 8))
    >>> [r.n for r in approximate(t, [1, 10, 1000])]
    [1, 10, 34]
    """
    return list(iter_approximations(image, counts, keep_images=keep_images, alpha_channel=alpha_channel,
                                    workers=workers))


def _check_image(image) -> np.ndarray:
    return texture_array(image)


def _check_count(n) -> int:
    if isinstance(n, (bool, np.bool_)) or not isinstance(n, (int, np.integer)):
        raise ValueError(f"frequency counts must be integers, got {n!r}")
    if n < 0:
        raise ValueError(f"frequency counts must be >= 0, got {n}")
    return int(n)
