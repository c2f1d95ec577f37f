"""Looking at a texture's spectrum: centred log-magnitude images and a radial amplitude profile.

These are the thesis's figures 55-56 (Fourier-space pictures and amplitude
histograms of the test textures), made precise:

* :func:`log_magnitude` gives, per channel, ``log(1 + |F_k|)`` of the
  unnormalised DFT (numpy convention), divided by its channel maximum, laid out
  with DC in the middle: pixel ``(row, col) = (H//2 + ky, W//2 + kx)`` holds
  frequency ``k`` for ``kx`` in ``[-floor(W/2), ceil(W/2) - 1]`` (docs/design.md §1), which
  is ``numpy.fft.fftshift`` of the full spectrum.
* :func:`radial_profile` bins the distinct real frequencies (one per cosine pair
  ``{k, -k}``) by radial frequency ``f = sqrt((kx/W)^2 + (ky/H)^2)`` in cycles
  per texel (Nyquist along an axis is 0.5; the corners reach about 0.707) and
  reports the mean real-cosine amplitude ``a_k`` (docs/design.md §1) per bin and channel,
  plus the power per bin, which sums to the mean square texel value (Parseval).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fourtex.core.validate import texture_array
from fourtex.io.atomic import atomic_path
from fourtex.preprocess.freqsets import amplitude_weights, candidates
from fourtex.preprocess.spectrum import dft2, full_spectrum


def log_magnitude(image: np.ndarray, *, method: str = "fft", workers: int | None = None,
                  spectrum: np.ndarray | None = None) -> np.ndarray:
    """Centred, normalised log-magnitude spectrum of every channel.

    Parameters
    ----------
    image : ndarray, shape (H, W) or (H, W, C), finite
    method : {"fft", "direct"}
        Spectrum method (:func:`fourtex.preprocess.spectrum.dft2`).
    workers : int, optional
    spectrum : ndarray, shape (H, W//2+1, C), optional
        The image's half spectrum, if already computed.

    Returns
    -------
    ndarray, shape (H, W, C), float64 in [0, 1]
        ``log(1 + |F|) / max(log(1 + |F|))`` per channel (all zeros for an
        all-zero channel), DC at ``(H // 2, W // 2)``.
    """
    t = _check_image(image)
    h, w, _ = t.shape
    full = full_spectrum(_spectrum(t, spectrum, method, workers), w)
    mag = np.log1p(np.abs(np.fft.fftshift(full, axes=(0, 1))))
    peak = mag.max(axis=(0, 1), keepdims=True)
    return np.divide(mag, peak, out=np.zeros_like(mag), where=peak > 0)


def frequency_pixel(kx: int, ky: int, height: int, width: int) -> tuple[int, int]:
    """``(row, col)`` of frequency ``(kx, ky)`` in a :func:`log_magnitude` image (any integer k, wrapped)."""
    col = (int(kx) + width // 2) % width
    row = (int(ky) + height // 2) % height
    return row, col


@dataclass(frozen=True)
class RadialProfile:
    """Amplitude and power of a texture's frequencies per radial-frequency bin.

    Bin ``i`` holds radial frequencies ``f`` (cycles/texel) with
    ``round(f / bin_width) == i``: bin 0 is ``[0, bin_width/2)`` (DC alone with
    the default width), bin ``i`` is centred on ``i * bin_width``.

    Attributes
    ----------
    edges : ndarray, shape (B + 1,)
        Bin edges, cycles/texel.
    centres : ndarray, shape (B,)
    counts : ndarray, shape (B,), int64
        Distinct real frequencies per bin (0 for an empty bin).
    mean_amplitude : ndarray, shape (B, C)
        Mean ``a_k`` over the bin's frequencies per channel (NaN when empty).
    luminance : ndarray, shape (B,)
        Mean luminance-weighted amplitude (the ranking amplitude; NaN when empty).
    power : ndarray, shape (B, C)
        ``sum |F_k|^2 / (W H)^2`` over the bin's complex coefficients; summed
        over bins it is the mean of ``T^2`` per channel.
    bin_width : float
    width, height : int
    """

    edges: np.ndarray
    centres: np.ndarray
    counts: np.ndarray
    mean_amplitude: np.ndarray
    luminance: np.ndarray
    power: np.ndarray
    bin_width: float
    width: int
    height: int

    def to_dict(self, channel_names=None) -> dict:
        """JSON-ready columns; empty bins have ``null`` means."""
        nch = self.mean_amplitude.shape[1]
        names = list(channel_names) if channel_names is not None else [f"c{c}" for c in range(nch)]

        def col(a):
            return [None if not math.isfinite(v) else float(v) for v in a]

        return {
            "width": self.width,
            "height": self.height,
            "unit": "cycles/texel",
            "nyquist": 0.5,
            "bin_width": self.bin_width,
            "edges": [float(e) for e in self.edges],
            "centres": [float(c) for c in self.centres],
            "counts": [int(n) for n in self.counts],
            "mean_amplitude": {n: col(self.mean_amplitude[:, c]) for c, n in enumerate(names)},
            "luminance_amplitude": col(self.luminance),
            "power": {n: col(self.power[:, c]) for c, n in enumerate(names)},
        }


def radial_profile(image: np.ndarray, *, bin_width: float | None = None, method: str = "fft",
                   alpha_channel: int | None = None, workers: int | None = None,
                   spectrum: np.ndarray | None = None) -> RadialProfile:
    """Mean amplitude per radial-frequency bin (the thesis's Fourier-space histograms).

    Parameters
    ----------
    image : ndarray, shape (H, W) or (H, W, C), finite
        Linear-light texels.
    bin_width : float, optional
        Cycles per texel; default ``1 / max(W, H)``, one ring of integer
        frequencies of the longer side per bin.
    method : {"fft", "direct"}
    alpha_channel : int, optional
        Left out of the luminance amplitude; default the last channel for
        C = 2 or 4, else none (-1).
    workers : int, optional
    spectrum : ndarray, shape (H, W//2+1, C), optional
        The image's half spectrum, if already computed.

    Returns
    -------
    RadialProfile
    """
    t = _check_image(image)
    h, w, nch = t.shape
    if bin_width is None:
        bin_width = 1.0 / max(w, h)
    if not (isinstance(bin_width, (int, float)) and math.isfinite(bin_width) and bin_width > 0):
        raise ValueError(f"bin_width must be a positive number of cycles/texel, got {bin_width!r}")
    if alpha_channel is None:
        alpha_channel = nch - 1 if nch in (2, 4) else -1
    spec = _spectrum(t, spectrum, method, workers)
    cands = candidates(spec, w, alpha_channel=alpha_channel, split_nyquist=False)
    f = np.sqrt((cands.kx / w) ** 2 + (cands.ky / h) ** 2)
    idx = np.floor(f / bin_width + 0.5).astype(np.int64)
    nbins = int(idx.max()) + 1
    amp = np.abs(spec[cands.rows, cands.cols, :]) * cands.factor[:, None]  # a_k per channel
    # A self-conjugate frequency (factor 1/(WH)) is one coefficient, others two.
    mult = np.where(cands.factor * (w * h) < 1.5, 1.0, 2.0)
    coef_power = mult[:, None] * (np.abs(spec[cands.rows, cands.cols, :]) / (w * h)) ** 2
    counts = np.bincount(idx, minlength=nbins)
    lum = amp @ amplitude_weights(nch, alpha_channel)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.stack([np.bincount(idx, amp[:, c], nbins) for c in range(nch)], axis=1) / counts[:, None]
        mean_lum = np.bincount(idx, lum, nbins) / counts
    power = np.stack([np.bincount(idx, coef_power[:, c], nbins) for c in range(nch)], axis=1)
    edges = np.concatenate([[0.0], (np.arange(nbins) + 0.5) * bin_width])
    centres = np.arange(nbins) * bin_width
    return RadialProfile(edges, centres, counts, mean, mean_lum, power, float(bin_width), w, h)


def strongest_frequencies(image: np.ndarray, count: int = 8, *, include_dc: bool = False,
                          alpha_channel: int | None = None, workers: int | None = None,
                          spectrum: np.ndarray | None = None) -> list[dict]:
    """The ``count`` strongest distinct frequencies (ranking amplitude, docs/design.md §5 tie rule).

    Returns dicts with ``kx``, ``ky``, ``radius`` (cycles/texel), ``amplitude``
    (luminance-weighted ``a_k``) and ``channels`` (``a_k`` per channel).
    """
    t = _check_image(image)
    h, w, nch = t.shape
    if alpha_channel is None:
        alpha_channel = nch - 1 if nch in (2, 4) else -1
    spec = _spectrum(t, spectrum, "fft", workers)
    c = candidates(spec, w, alpha_channel=alpha_channel, split_nyquist=False)
    keep = np.ones(c.size, dtype=bool) if include_dc else (c.kx != 0) | (c.ky != 0)
    sel = np.flatnonzero(keep)
    kx, ky = c.kx[sel], c.ky[sel]
    order = sel[np.lexsort((ky, kx, kx * kx + ky * ky, -c.amp[sel]))][: max(0, int(count))]
    out = []
    for i in order:
        per = np.abs(spec[c.rows[i], c.cols[i], :]) * c.factor[i]
        out.append({"kx": int(c.kx[i]), "ky": int(c.ky[i]),
                    "radius": float(math.hypot(c.kx[i] / w, c.ky[i] / h)),
                    "amplitude": float(c.amp[i]), "channels": [float(a) for a in per]})
    return out


def _spectrum(t, spectrum, method, workers) -> np.ndarray:
    if spectrum is None:
        return dft2(t, method=method, workers=workers)
    spec = np.asarray(spectrum)
    h, w, nch = t.shape
    if spec.shape != (h, w // 2 + 1, nch):
        raise ValueError(f"spectrum must have shape {(h, w // 2 + 1, nch)} for this image, got {spec.shape}")
    return spec


def _check_image(image) -> np.ndarray:
    return texture_array(image)


_PLOT_COLOURS = {"R": "tab:red", "G": "tab:green", "B": "tab:blue", "A": "0.5"}


def profile_plot(prof, labels, alpha_channel: int, name: str, path: Path) -> None:
    """``radial_profile.png``: mean amplitude per radial bin (log y) per channel, plus luminance for colour."""
    # deferred: matplotlib costs 0.5 s to import and only this plot needs it
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6.4, 4.2), dpi=110)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    ok = prof.counts > 0
    x = prof.centres[ok]
    for c, label in enumerate(labels):
        y = prof.mean_amplitude[ok, c]
        colour = _PLOT_COLOURS.get(label.upper()) if len(labels) > 1 else "black"
        ax.plot(x, np.where(y > 0, y, np.nan), "-", lw=1.2, color=colour, label=label)
    if sum(c != alpha_channel for c in range(len(labels))) == 3:
        y = prof.luminance[ok]
        ax.plot(x, np.where(y > 0, y, np.nan), "--", lw=1.0, color="black", label="luminance")
    ax.set_yscale("log", nonpositive="mask")
    ax.axvline(0.5, color="grey", ls=":", lw=1)
    ax.text(0.5, 0.98, " Nyquist", transform=ax.get_xaxis_transform(), color="grey", va="top", fontsize=8)
    ax.set_xlim(0.0, max(prof.centres[-1], 0.5) * 1.02 + 1e-9)
    ax.set_xlabel("radial frequency (cycles/texel)")
    ax.set_ylabel("mean amplitude per bin (log)")
    ax.set_title(f"{name} {prof.width}x{prof.height}: amplitude vs radial frequency", fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")
