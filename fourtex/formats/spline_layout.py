"""The spline scheme's frequency sets and resolved parameters, in memory and in their GPU layout.

See docs/formats.md, "Spline bundles".

The sets of the spline scheme (docs/spline.md §3) have one bin per footprint class
``(a, L, E)`` -- angle sector, base level, elongation class -- and a variable number of
entries per bin (one global threshold sized to a memory budget). They are stored packed:
entry after entry, bin after bin (rows ordered by level, then elongation, then sector),
each entry ``texels_per_frequency`` texels of the thesis layout (``kx, ky, Re0, Im0``,
``Re1, Im1, Re2, Im2``, ...), ``entries_per_row`` entries an image row; bin ``r``'s
entries are ``offset[r] .. offset[r] + count[r]``, ``offset`` the running sum of the
counts. The responses the filter multiplies by are not stored: they follow from the
resolved parameters (:class:`SplineBase`) and the texture size (docs/spline.md §1).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fourtex.formats.gpu_layout import texels_per_frequency

__all__ = ["SplineBase", "SplineSets", "spline_bins", "bin_row", "row_layout", "to_spline_image",
           "from_spline_image", "spline_freqsets_manifest", "MAX_ENTRIES_PER_ROW", "LAYOUT"]

#: The manifest's one-line description of the packed layout (``freqsets.layout``).
LAYOUT = ("spline, packed: float32 RGBA, entry after entry, bin after bin; per entry texels (kx, ky, Re0, Im0), "
          "(Re1, Im1, Re2, Im2), ...")
#: Most entries a row of the packed image holds: 512 entries of 3 texels (RGBA) are 1536
#: texels, inside OpenGL ES 3.0's smallest GL_MAX_TEXTURE_SIZE (2048).
MAX_ENTRIES_PER_ROW = 512


@dataclass(frozen=True)
class SplineBase:
    """The resolved parameters a spline bundle is read with (``auto`` already chosen).

    Attributes
    ----------
    gammas : tuple of float
        Prefilter width ``gamma_L`` of every level (standard deviation ``gamma_L h_L / 2``).
    lod_shift : float
        The LOD map's shift (docs/spline.md §2).
    anisotropy : float
        Elongation the probes take on before the minor axis is widened.
    probes : int
        Most probes along the major axis (1: isotropic base).
    elongations : int
        Elongation classes of the bins.
    budget : float
        Memory multiple the sets were sized to (base plus sets over the float32 texture;
        ``inf``: no limit, written ``"all"``).
    terms : int or None
        Most entries per bin (None: no cap).
    auto : dict
        What ``auto`` chose and the predicted errors it compared (empty when nothing was auto).
    """

    gammas: tuple
    lod_shift: float
    anisotropy: float
    probes: int
    elongations: int
    budget: float
    terms: int | None
    auto: dict = field(default_factory=dict, compare=False, hash=False)

    def to_dict(self) -> dict:
        """JSON form (the manifest's ``spline`` section)."""
        return {"gammas": [float(g) for g in self.gammas], "lod_shift": float(self.lod_shift),
                "anisotropy": float(self.anisotropy), "probes": int(self.probes),
                "elongations": int(self.elongations),
                "budget": "all" if self.budget == float("inf") else float(self.budget),
                "terms": "all" if self.terms is None else int(self.terms), "auto": dict(self.auto)}

    @classmethod
    def from_dict(cls, d: dict) -> SplineBase:
        terms = d["terms"]
        return cls(tuple(float(g) for g in d["gammas"]), float(d["lod_shift"]), float(d["anisotropy"]),
                   int(d["probes"]), int(d["elongations"]),
                   float("inf") if d["budget"] == "all" else float(d["budget"]),
                   None if terms == "all" else int(terms), dict(d.get("auto", {})))


def spline_bins(n_levels: int, angles: int, elongations: int) -> list[tuple[int, int, int]]:
    """Bins ``(a, L, E)`` in row order: level, then elongation class, then angle sector."""
    return [(a, L, E) for L in range(n_levels) for E in range(elongations) for a in range(angles)]


def bin_row(a: int, level: int, elongation: int, angles: int, elongations: int) -> int:
    """Row of bin ``(a, L, E)``: ``A (L E_n + E) + a``."""
    return angles * (level * elongations + elongation) + a


@dataclass
class SplineSets:
    """The spline scheme's frequency sets of one texture (packed, variable length).

    Attributes
    ----------
    bins : list of (a, L, E)
    count : ndarray (B,) int64
        Entries of each bin, best first.
    kx, ky : ndarray (M,) int64
        Frequencies of all entries, bin after bin (``M = count.sum()``).
    coef : ndarray (M, C) complex128
        Real-cosine coefficients ``2 F_k / (W H)`` (1x for self-conjugate frequencies).
    score : ndarray (M,) float64
        The ranking score of each entry (0 when read back from a bundle, which does not store it).
    width, height : int
    evaluations : ndarray (B,) int64 or None
        Candidates the selection scored in each bin (None when read back).
    """

    bins: list
    count: np.ndarray
    kx: np.ndarray
    ky: np.ndarray
    coef: np.ndarray
    width: int
    height: int
    score: np.ndarray | None = None
    evaluations: np.ndarray | None = None

    @property
    def offsets(self) -> np.ndarray:
        """(B + 1,) int64: bin ``r``'s entries are ``offsets[r] : offsets[r + 1]``."""
        out = np.zeros(len(self.bins) + 1, np.int64)
        np.cumsum(self.count, out=out[1:])
        return out

    @property
    def entries(self) -> int:
        return int(self.kx.shape[0])

    @property
    def capacity(self) -> int:
        """The largest bin (entries)."""
        return int(self.count.max(initial=0))

    def row(self, a: int, level: int, elongation: int) -> int:
        """Row of bin ``(a, level, elongation)``."""
        return self.bins.index((a, level, elongation))


def row_layout(entries: int) -> tuple[int, int]:
    """``(entries_per_row, rows)`` of the packed image for ``entries`` entries.

    ``rows = ceil(entries / MAX_ENTRIES_PER_ROW)`` and ``entries_per_row =
    ceil(entries / rows)``, so padding is below one entry a row; no entries: one row of one.
    """
    if entries <= 0:
        return 1, 1
    rows = -(-entries // MAX_ENTRIES_PER_ROW)
    return -(-entries // rows), rows


def to_spline_image(sets: SplineSets, dtype=np.float32) -> np.ndarray:
    """The packed GPU image, RGBA of ``dtype`` (float32 by default) ``(rows, entries_per_row * tpf, 4)``; padding
    zero. A writer that rounds to its storage asks for float64, so that every value is rounded once."""
    nch = sets.coef.shape[1] if sets.coef.ndim == 2 else 1
    tpf = texels_per_frequency(nch)
    per_row, rows = row_layout(sets.entries)
    flat = np.zeros((rows * per_row, 4 * tpf), dtype=np.float64)
    m = sets.entries
    flat[:m, 0] = sets.kx
    flat[:m, 1] = sets.ky
    flat[:m, 2 : 2 + 2 * nch : 2] = sets.coef.real
    flat[:m, 3 : 3 + 2 * nch : 2] = sets.coef.imag
    return flat.reshape(rows, per_row * tpf, 4).astype(dtype, copy=False)


def from_spline_image(image: np.ndarray, bins: list, counts, channels: int, width: int, height: int) -> SplineSets:
    """Inverse of :func:`to_spline_image` (coefficients come back as float32 values)."""
    tpf = texels_per_frequency(channels)
    counts = np.asarray(counts, dtype=np.int64)
    m = int(counts.sum())
    flat = np.asarray(image, dtype=np.float64).reshape(-1, 4 * tpf)[:m]
    kx = np.rint(flat[:, 0]).astype(np.int64)
    ky = np.rint(flat[:, 1]).astype(np.int64)
    coef = flat[:, 2 : 2 + 2 * channels : 2] + 1j * flat[:, 3 : 3 + 2 * channels : 2]
    return SplineSets(list(bins), counts, kx, ky, coef, width, height, np.zeros(m))


def spline_freqsets_manifest(sets: SplineSets, channels: int) -> tuple[dict, tuple[int, int]]:
    """The manifest's ``freqsets`` section of packed spline sets, and the image shape ``(rows, texels)``."""
    tpf = texels_per_frequency(channels)
    per_row, rows = row_layout(sets.entries)
    offsets = sets.offsets
    section = {
        "layout": LAYOUT,
        "texels_per_frequency": tpf,
        "entries": sets.entries,
        "entries_per_row": per_row,
        "image_size": [per_row * tpf, rows],
        "bins": [{"row": r, "angle_sector": a, "level": L, "elongation": E, "offset": int(offsets[r]),
                  "count": int(sets.count[r])} for r, (a, L, E) in enumerate(sets.bins)],
    }
    return section, (rows, per_row * tpf)
