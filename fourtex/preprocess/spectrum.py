"""Stage 1 — the spectrum: the 2-D DFT of every channel (docs/design.md §3).

Two methods give the same numbers: ``fft`` (pocketfft: :func:`rfft2`, :func:`irfft2`) and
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
import threading

import numpy as np

from fourtex.core.params import METHODS  # noqa: E402

#: Textures of at least this many texels (per channel) run their FFTs on scipy.fft's threads
#: when more than one worker is asked for; smaller ones on numpy.fft, in the calling thread,
#: unless scipy.fft was loaded already (:func:`preload_scipy_fft`). Both are pocketfft and give
#: the same bits (the inverse's 1 / (H W) applied as scipy applies it:
#: tests/preprocess/test_spectrum.py), so the choice moves time, never output. numpy.fft spares
#: a run scipy.fft's import -- 0.15-0.3 s of wall time, scipy.special with it, most of a small
#: batch's start-up (issue 21) -- but is slower per texture (a 1024x1024 RGB texture's forward
#: transform 36 against 21 ms of CPU: it copies strided lines one at a time, where scipy's
#: pocketfft does two per SIMD register); from 2048x2048 on, threads save more than the import.
THREADED_FFT_TEXELS = 1 << 22
#: scipy.fft once its import has finished (None before): a module in ``sys.modules`` may still
#: be initialising in another thread, so the jobs look here, not there.
_SCIPY_FFT: dict = {"module": None}
_PRELOAD_LOCK = threading.Lock()


def _workers(workers):
    return os.cpu_count() or 1 if workers is None else int(workers)


def _load_scipy_fft():
    import importlib  # deferred: scipy.fft only where its threads pay for its import (THREADED_FFT_TEXELS)

    module = importlib.import_module("scipy.fft")
    _SCIPY_FFT["module"] = module
    return module


def preload_scipy_fft() -> threading.Thread | None:
    """Import scipy.fft on a daemon thread, for the FFTs that start after it finished.

    For runs of many textures (``fourtex preprocess``, :data:`FFT_PRELOAD_TEXTURES`): its
    import, paid once, then costs less than numpy.fft's slower transforms would; the first
    textures do not wait for it. Returns the thread (None if scipy.fft is loaded already or
    loading).
    """
    with _PRELOAD_LOCK:
        if _SCIPY_FFT["module"] is not None or _SCIPY_FFT.get("thread") is not None:
            return None
        thread = threading.Thread(target=_load_scipy_fft, name="fourtex-import-scipy.fft", daemon=True)
        _SCIPY_FFT["thread"] = thread
    thread.start()
    return thread


#: A batch of at least this many textures preloads scipy.fft (:func:`preload_scipy_fft`): its
#: import (about 0.2 s) against numpy.fft's 15 ms more CPU a 1024x1024 RGB texture.
FFT_PRELOAD_TEXTURES = 16


def _scipy_fft(shape, workers):
    """scipy.fft, if a transform of ``shape`` (H, W, ...) on ``workers`` threads uses it, else None (numpy.fft)."""
    if _SCIPY_FFT["module"] is not None:
        return _SCIPY_FFT["module"]
    if _workers(workers) > 1 and shape[0] * shape[1] >= THREADED_FFT_TEXELS:
        return _load_scipy_fft()
    return None


def rfft2(a: np.ndarray, *, workers: int | None = None) -> np.ndarray:
    """Unnormalised half spectrum of a real array along axes (0, 1): ``scipy.fft.rfft2(a, axes=(0, 1))``."""
    lib = _scipy_fft(a.shape, workers)
    if lib is not None:
        return lib.rfft2(a, axes=(0, 1), workers=_workers(workers))
    return np.fft.rfft2(a, axes=(0, 1))


def irfft2(f: np.ndarray, shape: tuple[int, int], *, workers: int | None = None) -> np.ndarray:
    """Real array of ``shape`` (H, W) from its half spectrum along axes (0, 1), scaled by ``1 / (H W)``.

    Bit for bit ``scipy.fft.irfft2(f, s=shape, axes=(0, 1))``: pocketfft there applies the
    scale once, ``double(1 / (long double)(H W))`` times each output of the last pass, where
    ``numpy.fft`` would scale each pass by its own ``1 / n``; so the numpy path transforms
    unscaled and multiplies by that same factor.
    """
    lib = _scipy_fft(shape, workers)
    if lib is not None:
        return lib.irfft2(f, s=shape, axes=(0, 1), workers=_workers(workers))
    out = np.fft.irfft2(f, s=shape, axes=(0, 1), norm="forward")
    out *= float(np.longdouble(1) / np.longdouble(int(shape[0]) * int(shape[1])))
    return out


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
        return rfft2(t, workers=workers)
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
    return irfft2(f, (f.shape[0], width), workers=workers)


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
