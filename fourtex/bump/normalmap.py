"""A scene object's normal map: level-0 unit normals plus its SBM and mean-normal pyramids, packed for
the shading kernels.

Opened from a normal-map image, a height map, an ``.sbm`` file or a ``.ftex`` bundle
holding ``normals.sbm``; pyramids are learned in memory on first use and cached per
``(vectors, bump_scale)``.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

import numpy as np

from fourtex.bump.normals import clean_normals, load_normal_input
from fourtex.bump.sbm import sbm_pyramid
from fourtex.core.errors import FourtexError
from fourtex.core.levels import block_bounds, level_sizes
from fourtex.formats.sbmfile import SBMLevel, load_sbm, read_sbm_header

__all__ = ["NormalMap", "PackedSBM", "load_normal_map", "flat_normal_map"]


class PackedSBM(NamedTuple):
    """A pyramid of exemplar groups packed into flat arrays for the shading kernels.

    Texel ``(x, y)`` of level ``L`` owns the ``ks[L]`` slots from
    ``offsets[L] + (y * widths[L] + x) * ks[L]`` on (unused slots have weight 0).

    Attributes
    ----------
    dirs : ndarray (slots, 3) float64
        Group directions, tangent space (the mean-normal pyramid: unnormalised means).
    weights : ndarray (slots,) float64
        Group weights (summing to 1 per texel).
    spreads : ndarray (slots,) float64
        ``Q = 1 - |mean|``.
    covs : ndarray (slots, 3) float64
        Tangent-plane covariance ``(c_tt, c_tb, c_bb)`` (radians^2); zeros: isotropic lobes.
    offsets : ndarray (levels,) int64
        First slot of each level.
    widths, heights, ks : ndarray (levels,) int64
        Level sizes (texels) and slots per texel.
    """

    dirs: np.ndarray
    weights: np.ndarray
    spreads: np.ndarray
    covs: np.ndarray
    offsets: np.ndarray
    widths: np.ndarray
    heights: np.ndarray
    ks: np.ndarray


def _pack(levels) -> PackedSBM:
    """Pack SBMLevels (level 0 first) into a :class:`PackedSBM` (float64)."""
    dirs, ws, qs, cs, offs = [], [], [], [], []
    o = 0
    for lv in levels:
        offs.append(o)
        dirs.append(np.asarray(lv.direction, np.float64).reshape(-1, 3))
        ws.append(np.asarray(lv.weight, np.float64).ravel())
        qs.append(np.asarray(lv.spread, np.float64).ravel())
        cov = getattr(lv, "covariance", None)
        cs.append(np.zeros((ws[-1].shape[0], 3)) if cov is None else np.asarray(cov, np.float64).reshape(-1, 3))
        o += ws[-1].shape[0]
    return PackedSBM(np.ascontiguousarray(np.concatenate(dirs)), np.concatenate(ws), np.concatenate(qs),
                     np.ascontiguousarray(np.concatenate(cs)),
                     np.array(offs, np.int64), np.array([lv.width for lv in levels], np.int64),
                     np.array([lv.height for lv in levels], np.int64), np.array([lv.k for lv in levels], np.int64))


def _mean_levels(normals: np.ndarray):
    """Unnormalised mean normal of every SBM block, per level (the 'average' pyramid)."""
    h, w = normals.shape[:2]
    out = []
    for level, (wl, hl) in enumerate(level_sizes(w, h)):
        rb, cb = block_bounds(h, hl), block_bounds(w, wl)
        sums = np.add.reduceat(np.add.reduceat(normals, rb[:-1], axis=0), cb[:-1], axis=1)
        cnt = np.diff(rb)[:, None] * np.diff(cb)[None, :]
        m = sums / cnt[:, :, None]
        # One slot per texel: direction holds the unnormalised mean (the kernels use it as is).
        out.append(SBMLevel(level, m[:, :, None, :], np.ones((hl, wl, 1)), np.zeros((hl, wl, 1))))
    return out


@dataclass
class NormalMap:
    """A scene object's normal map: level-0 unit normals plus lazily learned pyramids.

    Attributes
    ----------
    path : Path
    kind : {"image", "height", "sbm"}
        ``image``: a normal-map image; ``height``: a height map; ``sbm``: an SBM file
        (or a bundle's ``normals.sbm``), whose levels are used as stored when the scene
        asks for its own ``vectors`` and ``bump_scale = 1``.
    file_levels : list of SBMLevel or None
    file_vectors : "auto" or int or None
    learn_from : {"continuous", "texels"} or None
        What in-memory SBM learning learns from (SBMParams.learn_from); None: the
        default, and an SBM file's own levels are used when they fit.
    """

    path: Path
    kind: str
    file_levels: list | None = None
    file_vectors: object = None
    learn_from: str | None = None
    _normals: dict = field(default_factory=dict, repr=False)
    _cache: dict = field(default_factory=dict, repr=False)
    _variants: dict = field(default_factory=dict, repr=False)

    def learning(self, learn_from: str | None) -> NormalMap:
        """This map with SBM learnt from ``learn_from`` (shares the normals; cached)."""
        if learn_from == self.learn_from:
            return self
        if learn_from not in self._variants:
            self._variants[learn_from] = NormalMap(self.path, self.kind, self.file_levels, self.file_vectors,
                                                   learn_from, self._normals)
        return self._variants[learn_from]

    @classmethod
    def from_normals(cls, normals, name: str = "<array>") -> NormalMap:
        """A normal map over level-0 unit normals already in memory, shape (H, W, 3)."""
        n = np.asarray(normals, dtype=np.float64)
        if n.ndim != 3 or n.shape[2] != 3 or n.shape[0] < 1 or n.shape[1] < 1:
            raise ValueError(f"normals must have shape (H, W, 3), got {n.shape}")
        nm = cls(Path(name), "image")
        nm._normals[1.0] = np.ascontiguousarray(n)
        return nm

    @property
    def width(self) -> int:
        return self.normals(1.0).shape[1]

    @property
    def height(self) -> int:
        return self.normals(1.0).shape[0]

    def normals(self, bump_scale: float = 1.0) -> np.ndarray:
        """Level-0 unit normals (H, W, 3) float64 at this bump scale."""
        key = float(bump_scale)
        if key not in self._normals:

            if self.kind == "height":
                n = load_normal_input(self.path, input="height", height_scale=key).normals
            else:
                if 1.0 not in self._normals:
                    if self.kind == "sbm":
                        base = clean_normals(self.file_levels[0].direction[:, :, 0, :]).normals
                    else:
                        base = load_normal_input(self.path, input="normal").normals
                    self._normals[1.0] = base
                base = self._normals[1.0]
                n = base if key == 1.0 else clean_normals(base * np.array([key, key, 1.0])).normals
            self._normals[key] = np.ascontiguousarray(n)
        return self._normals[key]

    def sbm(self, vectors=None, bump_scale: float = 1.0) -> PackedSBM:
        """The SBM pyramid packed for the kernels (learned in memory unless the file fits)."""
        if vectors is None:
            vectors = self.file_vectors if self.kind == "sbm" else "auto"
        key = ("sbm", vectors, float(bump_scale))
        if key not in self._cache:
            if self.kind == "sbm" and bump_scale == 1.0 and vectors == self.file_vectors and self.learn_from is None:
                levels = self.file_levels
            else:
                learn = {} if self.learn_from is None else {"learn_from": self.learn_from}
                levels = sbm_pyramid(self.normals(bump_scale), vectors=vectors, **learn).levels
            self._cache[key] = _pack(levels)
        return self._cache[key]

    def means(self, bump_scale: float = 1.0) -> PackedSBM:
        """The mean-normal pyramid (block means of the level-0 normals) packed for the kernels."""
        key = ("mean", float(bump_scale))
        if key not in self._cache:
            self._cache[key] = _pack(_mean_levels(self.normals(bump_scale)))
        return self._cache[key]


_MAPS: dict = {}


def load_normal_map(path) -> NormalMap:
    """Open a normal map (image, ``.sbm`` or ``.ftex`` bundle); cached per file and mtime.

    Raises
    ------
    FourtexError
        Unreadable or invalid file; a bundle without ``normals.sbm``.
    """
    p = Path(path)
    if p.is_dir():
        p = p / "normals.sbm"
        if not p.is_file():
            raise FourtexError("bundle has no normals.sbm (run fourtex sbm on the normal map)", str(path))
    st = os.stat(p)
    key = (str(p.resolve()), st.st_mtime_ns, st.st_size)
    if key in _MAPS:
        return _MAPS[key]
    if p.suffix.lower() == ".sbm":

        hdr = read_sbm_header(p)
        nm = NormalMap(p, "sbm", load_sbm(p), (hdr.get("params") or {}).get("vectors", "auto"))
    else:

        src = load_normal_input(p)
        nm = NormalMap(p, src.kind if src.kind == "height" else "image")
        if src.kind != "height":
            nm._normals[1.0] = np.ascontiguousarray(src.normals)
    nm.normals(1.0)  # validate now (a bad file is a scene error, not a render failure)
    if len(_MAPS) > 16:
        _MAPS.clear()
    _MAPS[key] = nm
    return nm


_FLAT = None


def flat_normal_map() -> NormalMap:
    """A 1x1 map of (0, 0, 1): shading about the geometric normal."""
    global _FLAT
    if _FLAT is None:
        _FLAT = NormalMap.from_normals(np.array([[[0.0, 0.0, 1.0]]]), "<flat>")
    return _FLAT
