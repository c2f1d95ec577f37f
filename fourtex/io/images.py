"""Image reading and writing through OpenImageIO: the only place fourtex touches pixels on disk.

Reading returns linear float64 ``(H, W, C)`` texels with colour premultiplied by
alpha (docs/design.md §1). Writing is atomic (:mod:`fourtex.io.atomic`):
a failed write never leaves a half-written image behind.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import OpenImageIO as oiio

from fourtex.core.constants import COLORSPACES
from fourtex.core.errors import FourtexError
from fourtex.io.atomic import atomic_path
from fourtex.io.colour import linear_to_srgb, srgb_to_linear

_INTEGER_TYPES = {
    oiio.UINT8: (oiio.TypeDesc("uint8"), 255.0),
    oiio.UINT16: (oiio.TypeDesc("uint16"), 65535.0),
}


@dataclass
class Image:
    """A decoded image.

    Attributes
    ----------
    pixels : ndarray, shape (H, W, C), float64
        Linear light (unless decoded as data), colour premultiplied by alpha.
    path : str
        Source file.
    colorspace : str
        How the stored values were interpreted: ``"srgb"`` (decoded to linear)
        or ``"linear"`` (taken as they are).
    alpha_channel : int
        Index of the alpha channel, or -1.
    alpha : str
        ``"none"``, ``"premultiplied-by-fourtex"`` (the file held straight alpha)
        or ``"associated-in-file"`` (the file's colour was already premultiplied).
    source_format : str
        The file's pixel data type (``"uint8"``, ``"half"``, ``"float"``, ...).
    channel_names : tuple of str
    """

    pixels: np.ndarray
    path: str
    colorspace: str
    alpha_channel: int
    alpha: str
    source_format: str
    channel_names: tuple


def read_image(path, *, colorspace: str = "auto", data: bool = False, nonfinite: str = "error") -> Image:
    """Read an image file into linear float64 texels.

    Parameters
    ----------
    path : str or Path
        Any format OpenImageIO reads (PNG, JPEG, TIFF, EXR, HDR, TGA, ...).
    colorspace : {"auto", "srgb", "linear"}
        ``auto``: 8/16-bit integer files are sRGB-decoded, float files are linear.
        ``srgb`` / ``linear`` force the interpretation of colour channels. Alpha is
        never colour-converted.
    data : bool
        Values are data (normals, heights): no colour decoding and no alpha
        premultiplication; integers map to [0, 1].
    nonfinite : {"error", "keep"}
        NaN/Inf pixels raise (default) or are returned for the caller to handle
        (normal maps replace them).

    Returns
    -------
    Image

    Raises
    ------
    FourtexError
        Unreadable, truncated, not an image, empty, more than 4 channels, or
        non-finite pixels; the message names the file.
    """
    if colorspace not in COLORSPACES:
        raise ValueError(f"colorspace must be one of {COLORSPACES}, got {colorspace!r}")
    path = str(path)
    if not os.path.isfile(path):
        raise FourtexError("no such file", path)
    if os.path.getsize(path) == 0:
        raise FourtexError("empty file", path)
    # Ask for straight (unassociated) alpha so that sRGB decoding happens before
    # premultiplication; OpenImageIO would otherwise premultiply encoded values.
    config = oiio.ImageSpec()
    config.attribute("oiio:UnassociatedAlpha", 1)
    inp = oiio.ImageInput.open(path, config)
    if inp is None:
        raise FourtexError(f"not a readable image ({_oiio_error()})", path)
    try:
        spec = inp.spec()
        w, h, nch = spec.width, spec.height, spec.nchannels
        if w < 1 or h < 1 or nch < 1:
            raise FourtexError(f"empty image ({w}x{h}, {nch} channels)", path)
        if spec.depth > 1 or spec.deep:
            raise FourtexError("volume and deep images are not supported", path)
        if nch > 4:
            raise FourtexError(f"{nch} channels; at most 4 are supported", path)
        base = spec.format.basetype
        if base in _INTEGER_TYPES:
            np_type, scale = _INTEGER_TYPES[base]
            raw = inp.read_image(0, 0, 0, nch, np_type)
            is_int = True
            codes = raw
        else:
            raw = inp.read_image(0, 0, 0, nch, oiio.TypeDesc("double"))
            scale = 1.0
            is_int = base not in (oiio.HALF, oiio.FLOAT, oiio.DOUBLE)
        err = inp.geterror() if hasattr(inp, "geterror") else ""
        if raw is None or err:
            raise FourtexError(f"could not read pixels ({err or _oiio_error() or 'truncated?'})", path)
        unassociated = bool(spec.get_int_attribute("oiio:UnassociatedAlpha", 0))
        alpha_idx = spec.alpha_channel if 0 <= spec.alpha_channel < nch else -1
        names = tuple(spec.channelnames)
        fmt = str(spec.format)
    finally:
        inp.close()
    px = np.asarray(raw, dtype=np.float64).reshape(h, w, nch)
    if scale != 1.0:
        px /= scale
    elif nonfinite == "error" and not np.all(np.isfinite(px)):
        bad = int(np.count_nonzero(~np.isfinite(px)))
        raise FourtexError(f"{bad} non-finite (NaN or Inf) pixel values", path)
    if data:
        return Image(px, path, "data", alpha_idx, "none", fmt, names)
    space = colorspace if colorspace != "auto" else ("srgb" if is_int else "linear")
    colour = [c for c in range(nch) if c != alpha_idx]
    if space == "srgb":
        if scale != 1.0:
            # Integer codes: decode through a table of every code (same values, far faster).
            lut = srgb_to_linear(np.arange(int(scale) + 1) / scale)
            codes = np.asarray(codes).reshape(h, w, nch)
            for c in colour:
                px[:, :, c] = lut[codes[:, :, c]]
        else:
            px[:, :, colour] = srgb_to_linear(px[:, :, colour])
    alpha_state = "none"
    if alpha_idx >= 0:
        if unassociated or is_int:
            px[:, :, colour] *= px[:, :, alpha_idx : alpha_idx + 1]
            alpha_state = "premultiplied-by-fourtex"
        else:
            alpha_state = "associated-in-file"
    return Image(px, path, space, alpha_idx, alpha_state, fmt, names)


def write_image(path, pixels: np.ndarray, *, encoding: str = "auto", dtype: str | None = None) -> None:
    """Write ``pixels`` (H, W, C) linear, premultiplied float atomically (the inverse of `read_image`).

    Parameters
    ----------
    path : str or Path
        Destination; the format follows the extension.
    pixels : ndarray, shape (H, W) or (H, W, C)
        Linear light.
    encoding : {"auto", "srgb", "linear"}
        ``auto``: 8-bit formats (PNG, JPEG, TGA, BMP) are sRGB-encoded and
        quantised, float formats (EXR, HDR, float TIFF) store linear values.
        Alpha (channel 4, or 2 of 2) is never encoded.
    dtype : str, optional
        Stored type (``"uint8"``, ``"uint16"``, ``"half"``, ``"float"``);
        default ``uint8`` for 8-bit formats, ``float`` otherwise.
    """
    path = Path(path)
    px = np.asarray(pixels, dtype=np.float64)
    if px.ndim == 2:
        px = px[:, :, None]
    h, w, nch = px.shape
    ext = path.suffix.lower()
    if dtype is None:
        dtype = "float" if ext in (".exr", ".hdr", ".tif", ".tiff") else "uint8"
    if encoding == "auto":
        encoding = "linear" if dtype in ("float", "half") else "srgb"
    out_px = px.copy()
    has_alpha = nch in (2, 4)
    colour = [c for c in range(nch) if not (has_alpha and c == nch - 1)]
    straight = has_alpha and dtype in ("uint8", "uint16")
    if straight:
        # Integer files hold straight alpha: un-premultiply in linear light first.
        a = out_px[:, :, -1:]
        safe = np.where(a > 0, a, 1.0)
        out_px[:, :, colour] = np.where(a > 0, out_px[:, :, colour] / safe, 0.0)
    if encoding == "srgb":
        out_px[:, :, colour] = linear_to_srgb(out_px[:, :, colour])
    if dtype in ("uint8", "uint16"):
        top = 255.0 if dtype == "uint8" else 65535.0
        out_px = np.clip(np.rint(out_px * top), 0, top).astype(np.uint8 if dtype == "uint8" else np.uint16)
    else:
        out_px = out_px.astype(np.float32)
    spec = oiio.ImageSpec(w, h, nch, dtype)
    spec.attribute("DateTime", "")  # no timestamp: same input, same bytes
    if has_alpha:
        spec.alpha_channel = nch - 1
        if straight:
            spec.attribute("oiio:UnassociatedAlpha", 1)
    with atomic_path(path) as tmp:
        out = oiio.ImageOutput.create(str(tmp))
        if out is None:
            raise FourtexError(f"no writer for this format ({_oiio_error()})", str(path))
        try:
            if not out.open(str(tmp), spec) or not out.write_image(out_px):
                raise FourtexError(f"write failed ({out.geterror()})", str(path))
        finally:
            out.close()


def _oiio_error() -> str:
    return oiio.geterror().strip().replace("\n", "; ")
