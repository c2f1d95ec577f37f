"""The frequency sets in memory and in their GPU layout (docs/formats.md, "freqsets.exr and the GPU layout").

A :class:`FrequencySets` holds, per bin ``(a, L, S)``, the ranked frequencies
``(kx, ky)`` and their real-cosine coefficients. On disk and on the GPU they are one
float32 RGBA image, one row per bin, ``texels_per_frequency`` texels per entry.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Version of the frequency-set layout (row order, texels per entry) that the shaders read
#: (``FOURTEX_LAYOUT_VERSION``). It is not the bundle's ``format_version``: format 2 added
#: integrity records to the manifest and format 3 the pyramid's residual file; both kept layout 1.
LAYOUT_VERSION = 1
_LAYOUT_OF_FORMAT = {1: 1, 2: 1, 3: 1}


def layout_of_format(format_version) -> int | None:
    """The frequency-set layout version of bundle format ``format_version`` (None if unknown)."""
    return _LAYOUT_OF_FORMAT.get(format_version) if isinstance(format_version, int) else None


@dataclass
class FrequencySets:
    """The frequency sets of one texture.

    Attributes
    ----------
    bins : list of (a, L, S)
        Row order of the sets (and of the GPU image).
    kx, ky : ndarray, shape (B, n), int64
        Frequencies (level-0 units, the signed range of docs/design.md §1), zero in padding slots.
    coef : ndarray, shape (B, n, C), complex128
        Real-cosine coefficients ``2 F_k / (W H)`` (1x for self-conjugate); zero padding.
    count : ndarray, shape (B,), int64
        Stored (non-padding) entries per row, ranked best first.
    width, height : int
        Level-0 size the frequencies refer to.
    """

    bins: list
    kx: np.ndarray
    ky: np.ndarray
    coef: np.ndarray
    count: np.ndarray
    width: int
    height: int

    @property
    def capacity(self) -> int:
        return self.kx.shape[1]

    def row(self, a: int, level: int, sub: int) -> int:
        """Row of bin ``(a, level, sub)``."""
        return self.bins.index((a, level, sub))


def texels_per_frequency(channels: int) -> int:
    """GPU texels per stored frequency: ``(kx, ky)`` plus ``(Re, Im)`` per channel, 4 floats a texel."""
    return -(-(2 + 2 * channels) // 4)


def to_gpu_image(sets: FrequencySets, dtype=np.float32) -> np.ndarray:
    """The GPU layout: RGBA of ``dtype`` (float32 by default), one row per bin, ``texels_per_frequency`` texels
    per entry.

    RGB: ``(kx, ky, Re_R, Im_R), (Re_G, Im_G, Re_B, Im_B)``; one channel:
    ``(kx, ky, Re, Im)``; RGBA: three texels, the last ``(Re_A, Im_A, 0, 0)``.
    Short rows are zero (zero amplitude adds nothing). A writer that rounds to half asks
    for float64, so that every value is rounded once.
    """
    nb, cap = sets.kx.shape
    nch = sets.coef.shape[2]
    tpf = texels_per_frequency(nch)
    flat = np.zeros((nb, cap, 4 * tpf), dtype=np.float64)
    flat[:, :, 0] = sets.kx
    flat[:, :, 1] = sets.ky
    flat[:, :, 2 : 2 + 2 * nch : 2] = sets.coef.real
    flat[:, :, 3 : 3 + 2 * nch : 2] = sets.coef.imag
    return flat.reshape(nb, cap * tpf, 4).astype(dtype, copy=False)


def from_gpu_image(image: np.ndarray, bins: list, counts, channels: int, width: int, height: int) -> FrequencySets:
    """Inverse of :func:`to_gpu_image` (coefficients come back as float32 values)."""
    nb = image.shape[0]
    tpf = texels_per_frequency(channels)
    cap = image.shape[1] // tpf
    flat = np.asarray(image, dtype=np.float64).reshape(nb, cap, 4 * tpf)
    kx = np.rint(flat[:, :, 0]).astype(np.int64)
    ky = np.rint(flat[:, :, 1]).astype(np.int64)
    coef = flat[:, :, 2 : 2 + 2 * channels : 2] + 1j * flat[:, :, 3 : 3 + 2 * channels : 2]
    return FrequencySets(list(bins), kx, ky, coef, np.asarray(counts, dtype=np.int64), width, height)
