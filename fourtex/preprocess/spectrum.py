"""Stage 1 — the spectrum: the 2-D DFT of every channel (docs/design.md §3).

Two methods give the same numbers: ``fft`` (scipy.fft, multi-threaded) and
``direct``, the exact matrix DFT ``F = E_H T E_W^T`` whose phases are reduced
modulo N in integers before the exponential, so no large-argument ``exp`` ever
loses precision. ``direct`` costs O(W H (W + H)); it exists to cross-check the
FFT and to show what that exactness costs in time.

Spectra here are *half* spectra along x (``rfft`` layout): shape
``(H, W // 2 + 1, C)``, column ``j`` holding ``kx = j`` and row ``i`` holding
``ky = i`` (mod H). Real textures lose nothing by this, and it halves memory.
"""

from __future__ import annotations

import os

import numpy as np
import scipy.fft

from fourtex.core.params import METHODS  # noqa: E402


def _workers(workers):
    return os.cpu_count() or 1 if workers is None else int(workers)


def dft2(texture: np.ndarray, *, method: str = "fft", workers: int | None = None) -> np.ndarray:
    """Half spectrum of a real texture, numpy sign convention, unnormalised.

    Parameters
    ----------
    texture : ndarray, shape (H, W) or (H, W, C), real
    method : {"fft", "direct"}
    workers : int, optional
        Threads for ``fft`` (default: all cores).

    Returns
    -------
    F : ndarray, shape (H, W // 2 + 1, C), complex128
        ``F[ky, kx, c] = sum_{y,x} T[y, x, c] exp(-2 pi i (kx x / W + ky y / H))``.
    """
    t = _as_hwc(texture)
    if method == "fft":
        return scipy.fft.rfft2(t, axes=(0, 1), workers=_workers(workers))
    if method == "direct":
        h, w, _ = t.shape
        ex = dft_matrix(w)[: w // 2 + 1]  # rows kx = 0 .. W//2
        ey = dft_matrix(h)
        # F = E_H T E_W^T, one channel at a time through tensordot.
        tmp = np.einsum("kx,yxc->ykc", ex, t.astype(np.complex128), optimize=True)
        return np.einsum("ly,ykc->lkc", ey, tmp, optimize=True)
    raise ValueError(f"method must be one of {METHODS}, got {method!r}")


def idft2(spectrum: np.ndarray, width: int, *, workers: int | None = None) -> np.ndarray:
    """Inverse of :func:`dft2`: real texture (H, W, C) from a half spectrum."""
    f = np.asarray(spectrum)
    if f.ndim == 2:
        f = f[:, :, None]
    if f.shape[1] != width // 2 + 1:
        raise ValueError(f"half spectrum of width {width} needs {width // 2 + 1} columns, got {f.shape[1]}")
    return scipy.fft.irfft2(f, s=(f.shape[0], width), axes=(0, 1), workers=_workers(workers))


def dft_matrix(n: int) -> np.ndarray:
    """Exact DFT matrix ``E[k, m] = exp(-2 pi i ((k m) mod n) / n)``, shape (n, n).

    The product ``k m`` is reduced modulo ``n`` in integers, so the phase handed to
    ``exp`` is always in ``[0, 2 pi)`` and carries no rounding from large products.
    """
    k = np.arange(n, dtype=np.int64)
    phase = np.outer(k, k) % n
    return np.exp(-2j * np.pi * phase / n)


def full_spectrum(half: np.ndarray, width: int) -> np.ndarray:
    """Expand a half spectrum (H, W//2+1, C) to the full (H, W, C) by Hermitian symmetry."""
    h = half.shape[0]
    full = np.empty((h, width) + half.shape[2:], dtype=np.complex128)
    nh = width // 2 + 1
    full[:, :nh] = half
    if width > nh:
        kx = np.arange(nh, width)
        ky = (-np.arange(h)) % h
        full[:, nh:] = np.conj(half[ky][:, (width - kx)])
    return full


def parseval_energy(texture: np.ndarray, half: np.ndarray) -> tuple[float, float]:
    """Return ``(sum |T|^2, sum |F|^2 / (W H))`` over the full spectrum; they must agree."""
    t = _as_hwc(texture)
    h, w, _ = t.shape
    mult = half_weights(w)[None, :, None]
    return float(np.sum(t * t)), float(np.sum(mult * np.abs(half) ** 2) / (w * h))


def half_weights(width: int) -> np.ndarray:
    """How many full-spectrum columns each half-spectrum column stands for (1 or 2)."""
    m = np.full(width // 2 + 1, 2.0)
    m[0] = 1.0
    if width % 2 == 0:
        m[-1] = 1.0
    return m


def signed_freq(n: int) -> np.ndarray:
    """Integer frequencies of DFT indices 0..n-1 in the range ``[-floor(n/2), ceil(n/2) - 1]``."""
    k = np.arange(n, dtype=np.int64)
    return np.where(k <= (n + 1) // 2 - 1, k, k - n)


def _as_hwc(texture) -> np.ndarray:
    t = np.asarray(texture, dtype=np.float64)
    if t.ndim == 2:
        t = t[:, :, None]
    if t.ndim != 3:
        raise ValueError(f"texture must have shape (H, W) or (H, W, C), got {t.shape}")
    if t.shape[0] < 1 or t.shape[1] < 1:
        raise ValueError(f"texture must not be empty, got {t.shape}")
    return t
