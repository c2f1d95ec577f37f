"""Tangent-space normals from normal maps and height maps (the input side of Super Bump Mapping).

Normal and height maps are *data*: they are never colour-converted, whatever their bit
depth. Integer files read as values in [0, 1]; float files are taken as stored.

Conventions
-----------
A normal map stores ``c = (n + 1) / 2`` per channel, so ``n = 2c - 1``; ``n`` is then
renormalised. Axes (the common "OpenGL" / MikkTSpace convention): ``x`` points right
(+u, increasing column), ``y`` points *up* the image (decreasing row), ``z`` out of the
surface. A flat texel is ``(0, 0, 1)``, stored as RGB (0.5, 0.5, 1).

A height map ``h`` (larger is higher) gives, by periodic central differences,
``n ~ (-scale * dh/dx, -scale * dh/dy_up, 1)`` with ``dh/dx = (h[r, c+1] - h[r, c-1]) / 2``
and ``dh/dy_up = (h[r-1, c] - h[r+1, c]) / 2`` (rows wrap around: the map tiles).
``scale`` converts a height value of 1 to level-0 texels of displacement.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit, prange

from fourtex.core.errors import FourtexError
from fourtex.core.params import SBM_INPUTS
from fourtex.io.hashing import sha256_file
from fourtex.io.images import read_image

#: A decoded normal shorter than this counts as zero (undefined direction) and is
#: replaced by (0, 0, 1). It sits above sqrt(3)/255 = 0.0068, the length of 8-bit
#: mid-grey (128, 128, 128) or (127, 127, 127) decoded, which is a "no normal" texel,
#: and far below the length of any real encoded unit vector (>= 1 - sqrt(3)/255).
ZERO_LENGTH = 0.01

INPUT_KINDS = SBM_INPUTS  # what an SBM job reads its input as (fourtex.core.params)

#: A tangent-space normal map stores unit vectors: the mean of ``| |2c - 1| - 1 |`` is about
#: 0.004 for 8-bit quantisation and stays below 0.05 with lossy compression; a photograph's
#: mid-tones decode to short vectors (0.5 or more).
PLAUSIBLE_LENGTH_ERROR = 0.1
#: Tangent-space normals point out of the surface (z >= 0); a photograph's blue channel is
#: below mid-grey (z < 0) for a large share of its texels.
PLAUSIBLE_INWARD_FRACTION = 0.05
#: Texels sampled (a regular stride) for the plausibility statistics.
_STAT_SAMPLES = 1 << 18

FLAT = np.array([0.0, 0.0, 1.0])


@dataclass
class CleanNormals:
    """Unit normals after decoding.

    Attributes
    ----------
    normals : ndarray, shape (H, W, 3), float64
        Unit vectors (x right, y up, z out).
    replaced : ndarray, shape (H, W), bool
        Texels whose vector was zero (shorter than `ZERO_LENGTH`) or non-finite and
        was replaced by (0, 0, 1).
    """

    normals: np.ndarray
    replaced: np.ndarray

    @property
    def n_replaced(self) -> int:
        return int(np.count_nonzero(self.replaced))


@dataclass
class NormalInput:
    """A normal or height map file turned into unit normals.

    Attributes
    ----------
    normals : ndarray, shape (H, W, 3), float64
    kind : str
        ``"normal"`` or ``"height"``: how the file was interpreted.
    n_replaced : int
        Zero or non-finite normals replaced by (0, 0, 1) (always 0 for height maps).
    channels : int
        Channels in the file.
    source_format : str
        The file's pixel type (``"uint8"``, ``"uint16"``, ``"half"``, ``"float"``, ...).
    sha256 : str
        SHA-256 of the file's bytes (hex).
    path : str
    stats : dict or None
        For normal maps, `normal_map_statistics` of the decoded vectors.
    """

    normals: np.ndarray
    kind: str
    n_replaced: int
    channels: int
    source_format: str
    sha256: str
    path: str
    stats: dict | None = None


def normal_map_statistics(encoded) -> dict:
    """How much an image looks like a tangent-space normal map.

    Parameters
    ----------
    encoded : array_like, shape (H, W, C), C >= 3
        Stored values in [0, 1]; channels 0..2 are x, y, z.

    Returns
    -------
    dict
        ``length_error``: mean of ``| |2c - 1| - 1 |`` over texels that are not zero
        vectors (0 for a perfect unit normal map); ``inward``: fraction of them with
        ``z < 0`` (pointing into the surface). At most ``2^18`` texels, on a regular
        stride, are looked at.
    """
    c = np.asarray(encoded)
    flat = c.reshape(-1, c.shape[-1])
    step = max(1, flat.shape[0] // _STAT_SAMPLES)
    v = 2.0 * np.asarray(flat[::step, :3], dtype=np.float64) - 1.0
    length = np.sqrt(np.sum(v * v, axis=1))
    use = np.isfinite(length) & (length >= ZERO_LENGTH)
    if not np.any(use):
        return {"length_error": 1.0, "inward": 0.0}
    return {"length_error": float(np.mean(np.abs(length[use] - 1.0))),
            "inward": float(np.mean(v[use, 2] < 0.0))}


def plausibility_warning(stats: dict | None, name: str) -> str | None:
    """A warning when `normal_map_statistics` say the image is no tangent-space normal map, else None."""
    if not stats:
        return None
    bad_length = stats["length_error"] > PLAUSIBLE_LENGTH_ERROR
    inward = stats["inward"] > PLAUSIBLE_INWARD_FRACTION
    if not (bad_length or inward):
        return None
    return (f"{name}: does not look like a tangent-space normal map (mean | |2c-1| - 1 | = "
            f"{stats['length_error']:.2f}, a normal map has about 0; {100 * stats['inward']:.0f}% of texels "
            f"point into the surface); it was read as one -- pass --input normal if that is right, "
            f"or --input height for a height map")


def clean_normals(vectors) -> CleanNormals:
    """Renormalise vectors, replacing zero and non-finite ones by (0, 0, 1).

    Parameters
    ----------
    vectors : array_like, shape (..., 3)
        Decoded (not encoded) normals, any length.

    Returns
    -------
    CleanNormals
        ``normals`` has the input's leading shape; ``replaced`` marks the replaced rows.
    """
    v = np.asarray(vectors, dtype=np.float64)
    if v.ndim < 1 or v.shape[-1] != 3:
        raise ValueError(f"vectors must have shape (..., 3), got {v.shape}")
    return _clean(v.reshape(-1, 3), v.shape[:-1], 1.0, 0.0)


def _clean(rows, shape, scale, offset) -> CleanNormals:
    """`clean_normals` of ``scale * rows[:, :3] - offset`` (rows (N, C >= 3)), shaped ``shape``."""
    out = np.empty((rows.shape[0], 3))
    bad = np.empty(rows.shape[0], np.bool_)
    _clean_kernel(rows, scale, offset, out, bad)
    return CleanNormals(out.reshape(*shape, 3), bad.reshape(shape))


@njit(cache=True, parallel=True)
def _clean_kernel(rows, scale, offset, out, bad):
    """Row ``i``: ``v = scale * rows[i, :3] - offset`` (1, 0: the vector as it is; 2, 1: a
    decoded normal map), renormalised, or (0, 0, 1) with ``bad[i]`` where it is non-finite or
    shorter than `ZERO_LENGTH`. Each row is independent (any thread count, same bits).

    The float operations are the numpy formulation's, in its order: divide by the largest
    component first, so huge finite values (float files) cannot overflow the squared length;
    the sum of squares ``(x^2 + y^2) + z^2``; components divided (not multiplied by a
    reciprocal) by the norm. One pass instead of numpy's dozen temporaries over (N, 3)
    arrays: 1024² normals in 5 ms instead of 0.16 s (issue 24, the SBM benchmark).
    """
    for i in prange(rows.shape[0]):
        x = scale * rows[i, 0] - offset
        y = scale * rows[i, 1] - offset
        z = scale * rows[i, 2] - offset
        finite = math.isfinite(x) and math.isfinite(y) and math.isfinite(z)
        if not finite:
            x = y = z = 0.0
        big = max(abs(x), abs(y), abs(z))
        d = big if big > 0.0 else 1.0
        sx, sy, sz = x / d, y / d, z / d
        norm = math.sqrt((sx * sx + sy * sy) + sz * sz)
        if not finite or norm * big < ZERO_LENGTH:
            bad[i] = True
            out[i, 0], out[i, 1], out[i, 2] = 0.0, 0.0, 1.0
        else:
            bad[i] = False
            out[i, 0], out[i, 1], out[i, 2] = sx / norm, sy / norm, sz / norm


def decode_normals(encoded) -> CleanNormals:
    """Decode a normal map ``c`` in [0, 1] into unit normals ``n = 2c - 1``.

    Parameters
    ----------
    encoded : array_like, shape (H, W, C), C in 2..4
        Channels 0..2 are x, y, z (a fourth channel, alpha, is ignored). With two
        channels (BC5-style maps) z is reconstructed as ``sqrt(max(0, 1 - x^2 - y^2))``.

    Returns
    -------
    CleanNormals
    """
    c = np.asarray(encoded, dtype=np.float64)
    if c.ndim != 3 or not 2 <= c.shape[2] <= 4:
        raise ValueError(f"a normal map must have shape (H, W, C) with C in 2..4, got {c.shape}")
    if c.shape[2] == 2:
        xy = 2.0 * c - 1.0
        with np.errstate(invalid="ignore"):
            z = np.sqrt(np.maximum(0.0, 1.0 - xy[..., 0] ** 2 - xy[..., 1] ** 2))
        return clean_normals(np.concatenate([xy, z[..., None]], axis=2))
    return _clean(np.ascontiguousarray(c).reshape(-1, c.shape[2]), c.shape[:2], 2.0, 1.0)


def encode_normals(normals) -> np.ndarray:
    """Inverse of `decode_normals` for unit vectors: ``c = (n + 1) / 2`` in [0, 1], shape (H, W, 3)."""
    n = np.asarray(normals, dtype=np.float64)
    if n.ndim != 3 or n.shape[2] != 3:
        raise ValueError(f"normals must have shape (H, W, 3), got {n.shape}")
    return np.clip((n + 1.0) * 0.5, 0.0, 1.0)


def height_to_normals(height, scale: float = 1.0) -> np.ndarray:
    """Unit normals of a periodic height field by central differences.

    Parameters
    ----------
    height : array_like, shape (H, W) or (H, W, 1)
        Heights; must be finite.
    scale : float
        Level-0 texels of displacement per unit of height (finite, >= 0).

    Returns
    -------
    ndarray, shape (H, W, 3), float64
        ``normalize(-scale * dh/dx, -scale * dh/dy_up, 1)`` (see the module docstring).
        Width or height 1 or 2 gives zero slope along that axis (the neighbours on both
        sides are the same texel).
    """
    h = np.asarray(height, dtype=np.float64)
    if h.ndim == 3 and h.shape[2] == 1:
        h = h[:, :, 0]
    if h.ndim != 2 or h.size == 0:
        raise ValueError(f"height must have shape (H, W) or (H, W, 1), got {np.shape(height)}")
    scale = float(scale)
    if not np.isfinite(scale) or scale < 0:
        raise ValueError(f"scale must be finite and >= 0, got {scale}")
    if not np.all(np.isfinite(h)):
        raise ValueError("height contains non-finite values")
    dx = 0.5 * (np.roll(h, -1, axis=1) - np.roll(h, 1, axis=1))
    dy_up = 0.5 * (np.roll(h, 1, axis=0) - np.roll(h, -1, axis=0))
    n = np.stack([-scale * dx, -scale * dy_up, np.ones_like(h)], axis=2)
    n /= np.linalg.norm(n, axis=2, keepdims=True)
    return n


def read_data_image(path) -> tuple[np.ndarray, str]:
    """Read an image file as data: float64 (H, W, C), integers mapped to [0, 1], no colour conversion.

    Non-finite values are kept (the caller decides); everything else that makes the file
    unusable raises.

    Returns
    -------
    pixels : ndarray, shape (H, W, C), float64
    source_format : str

    Raises
    ------
    FourtexError
        No such file, empty file, not an image, unreadable pixels, a volume or deep
        image, or more than 4 channels.
    """
    im = read_image(path, data=True, nonfinite="keep")
    return im.pixels, im.source_format


def load_normal_input(path, *, input: str = "auto", height_scale: float = 1.0) -> NormalInput:
    """Read a normal map or height map file into unit normals.

    Parameters
    ----------
    path : str or Path
    input : {"auto", "height", "normal"}
        ``auto``: one channel is a height map, three or four channels a normal map
        (two channels are ambiguous - grey+alpha or a BC5-style XY normal map - and need
        an explicit choice). ``height`` with several channels uses the mean of the
        colour channels (alpha, the 2nd of 2 or the 4th of 4, is ignored).
    height_scale : float
        See `height_to_normals`.

    Raises
    ------
    FourtexError
        Bad file (see `read_data_image`), ambiguous channels, non-finite heights.
    """
    if input not in INPUT_KINDS:
        raise ValueError(f"input must be one of {INPUT_KINDS}, got {input!r}")
    px, fmt = read_data_image(path)
    nch = px.shape[2]
    kind = input
    stats = None
    if kind == "auto":
        if nch == 1:
            kind = "height"
        elif nch >= 3:
            kind = "normal"
        else:
            raise FourtexError("2-channel image is ambiguous: pass --input height (channel 0 is "
                               "height) or --input normal (RG is XY, z reconstructed)", str(path))
    if kind == "height":
        colour = 1 if nch <= 2 else 3
        h = px[:, :, :colour].mean(axis=2)
        if not np.all(np.isfinite(h)):
            bad = int(np.count_nonzero(~np.isfinite(h)))
            raise FourtexError(f"height map has {bad} non-finite (NaN or Inf) texels", str(path))
        normals = height_to_normals(h, height_scale)
        n_replaced = 0
    else:
        if nch == 1:
            raise FourtexError("a 1-channel image cannot be a normal map", str(path))
        clean = decode_normals(px)
        normals, n_replaced = clean.normals, clean.n_replaced
        if nch >= 3:
            stats = normal_map_statistics(px)
    return NormalInput(normals, kind, n_replaced, nch, fmt, sha256_file(path), str(path), stats)


