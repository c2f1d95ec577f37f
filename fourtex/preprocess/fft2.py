"""2-D real inverse DFT of (H, W//2+1, C) half spectra as two 1-D passes, bit-identical to ``scipy.fft.irfft2``.

``scipy.fft.irfft2(g, axes=(0, 1))`` on a channel-interleaved half spectrum costs 1.5x
the same work done as ``ifft`` along y then ``irfft`` along x (measured on 1024² RGB,
one thread: 37.9 ms against 24.5 ms). The passes run unscaled and the result is scaled
once by ``1 / (H W)`` (computed in long double, as pocketfft computes it), as pocketfft's
multi-axis transform scales its last pass, so the
bytes are the same as ``irfft2``'s for every shape and thread count
(tests/preprocess/test_fft2.py); scaling each pass by its own ``1 / n`` would not be.
"""

from __future__ import annotations

import os

import numpy as np
import scipy.fft

__all__ = ["irfft2_hwc"]


def irfft2_hwc(g: np.ndarray, shape: tuple[int, int], *, workers: int | None = None,
               overwrite: bool = False) -> np.ndarray:
    """The real image (H, W, C) float64 of a half spectrum: ``scipy.fft.irfft2(g, s=shape, axes=(0, 1))``.

    Parameters
    ----------
    g : ndarray (H, W//2+1, C) complex
    shape : (H, W)
    workers : int, optional
        FFT threads (default: all cores); the bytes do not depend on it.
    overwrite : bool
        ``g`` may be used as scratch space (the caller's temporary).

    Examples
    --------
    >>> import numpy as np, scipy.fft
    >>> t = np.random.default_rng(0).random((6, 5, 3))
    >>> g = scipy.fft.rfft2(t, axes=(0, 1))
    >>> bool(np.array_equal(irfft2_hwc(g, (6, 5)), scipy.fft.irfft2(g, s=(6, 5), axes=(0, 1))))
    True
    """
    h, w = shape
    n = os.cpu_count() or 1 if workers is None else int(workers)
    col = scipy.fft.ifft(g, axis=0, norm="forward", workers=n, overwrite_x=overwrite)
    out = scipy.fft.irfft(col, n=w, axis=1, norm="forward", workers=n, overwrite_x=True)
    # pocketfft's factor is double(1 / (long double) N): 1.0 / N in double differs for some N
    # (N = H W = 2731, 4623 = 69 x 67, ...: 4,465 of the N below 2^24), and with it the bytes
    out *= float(np.longdouble(1) / np.longdouble(h * w))
    return out
