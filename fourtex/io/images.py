"""Image reading and writing through OpenImageIO: the only place fourtex touches pixels on disk.

Reading returns linear float64 ``(H, W, C)`` texels with colour premultiplied by
alpha (docs/design.md §1). It runs in named steps -- open and validate
the header (a regular file, a size within ``max_pixels``), read the pixels, decode
colour, premultiply alpha -- and refuses a bad input in the first step that can tell.

Integer depths (docs/robustness.md):

- ``uint8``, ``uint16``: display-encoded images; ``auto`` decodes sRGB (codes / 255 or
  / 65535 through a table of every code);
- ``uint32`` (and wider): data (counts, ids, scientific images), never display-encoded:
  ``auto`` takes them as linear ``code / (2^32 - 1)``; ``srgb`` may still be forced;
- signed ``int8``, ``int16``, ``int32``: OpenImageIO's normalisation ``code / (2^(n-1) - 1)``
  (so ``[-1, 1]``, the most negative code slightly below -1), linear; sRGB decoding is
  refused, negative codes have no sRGB meaning.

Writing is atomic (:mod:`fourtex.io.atomic`) and checked: pixels go out one block of
scanlines (or one row of tiles) at a time, stopping at the first failed write, and the
file is read back and compared before it is renamed into place, so a full disk or a
file-size limit gives an error and no file, never a truncated image reported as written.
"""

from __future__ import annotations

import re
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import OpenImageIO as oiio

from fourtex.core.constants import COLORSPACES
from fourtex.core.errors import FourtexError, show_bytes, show_path
from fourtex.core.limits import MAX_PIXELS_ENV, default_max_pixels
from fourtex.io.atomic import atomic_path
from fourtex.io.colour import linear_to_srgb, srgb_to_linear
from fourtex.io.files import check_regular, library_path
from fourtex.io.quiet import captured_stderr

#: Display-encoded integer types: the type to read codes as, and the largest code.
_INTEGER_TYPES = {
    oiio.UINT8: (oiio.TypeDesc("uint8"), 255.0),
    oiio.UINT16: (oiio.TypeDesc("uint16"), 65535.0),
}
_SIGNED = (oiio.INT8, oiio.INT16, oiio.INT32, oiio.INT64)
#: Scanlines per write call: small enough that a failed write stops early.
_SCANLINE_BLOCK = 64
#: How verify_written reads each stored type back (the numpy type OpenImageIO returns).
_STORED = {"uint8": oiio.TypeDesc("uint8"), "uint16": oiio.TypeDesc("uint16"),
           "half": oiio.TypeDesc("half"), "float": oiio.TypeDesc("float")}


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
        Names of the channels of ``pixels``, in that order.
    file_channel_names : tuple of str
        The channel names in the file's order (as OpenImageIO reports them).
    file_alpha_channel : int
        Index of alpha among the file's channels, or -1.

    Notes
    -----
    The channel rule (docs/formats.md, "Channel layouts"): any 1 to 4 channels; alpha
    is the channel the file marks as alpha (OpenImageIO's ``alpha_channel``: an EXR
    channel named ``A``, a TIFF extra sample of type alpha, a PNG or TGA colour type
    with alpha), wherever it is, or none. ``pixels`` holds the colour channels in the
    file's order and then alpha, so ``alpha_channel`` is ``C - 1`` or -1; a 2- or
    4-channel file without alpha (``U, V``; ``R, G, B, Z``) has none.
    """

    pixels: np.ndarray
    path: str
    colorspace: str
    alpha_channel: int
    alpha: str
    source_format: str
    channel_names: tuple
    file_channel_names: tuple = ()
    file_alpha_channel: int = -1


def read_image(path, *, colorspace: str = "auto", data: bool = False, nonfinite: str = "error",
               max_pixels: int | None = None) -> Image:
    """Read an image file into linear float64 texels.

    Parameters
    ----------
    path : str or Path
        A regular file in any format OpenImageIO reads (PNG, JPEG, TIFF, EXR, HDR, TGA, ...).
    colorspace : {"auto", "srgb", "linear"}
        ``auto``: 8/16-bit unsigned integer files are sRGB-decoded; float, 32-bit and
        signed integer files are linear (see the module docstring). ``srgb`` / ``linear``
        force the interpretation of colour channels. Alpha is never colour-converted.
    data : bool
        Values are data (normals, heights): no colour decoding and no alpha
        premultiplication; unsigned integers map to [0, 1], signed to [-1, 1].
    nonfinite : {"error", "keep"}
        NaN/Inf pixels raise (default) or are returned for the caller to handle
        (normal maps replace them).
    max_pixels : int, optional
        Refuse images of more pixels (checked from the header, before any pixel is
        decoded). Default :func:`fourtex.core.limits.default_max_pixels`: what the
        machine's memory holds, or ``$FOURTEX_MAX_PIXELS``.

    Returns
    -------
    Image

    Raises
    ------
    FourtexError
        Not a regular file (a folder, FIFO or device), unreadable, truncated, not an
        image, empty, more than 4 channels, more than ``max_pixels`` pixels, non-finite
        pixels, or sRGB forced on signed integers; the message names the file.
    """
    if colorspace not in COLORSPACES:
        raise ValueError(f"colorspace must be one of {COLORSPACES}, got {colorspace!r}")
    path = str(path)
    limit = default_max_pixels() if max_pixels is None else int(max_pixels)
    with library_path(path) as lib:  # a name OpenImageIO takes, also for non-UTF-8 file names
        inp, spec = _open_checked(path, limit, lib)
        try:
            raw, codes, kind = _read_pixels(inp, spec, path)
            unassociated = bool(spec.get_int_attribute("oiio:UnassociatedAlpha", 0))
            subimages = _subimages(inp)
        finally:
            inp.close()
    if subimages > 1:  # an animated GIF, a multi-page TIFF, a multi-part EXR: say which one is used
        count = f"more than {MAX_SUBIMAGES_COUNTED}" if subimages > MAX_SUBIMAGES_COUNTED else str(subimages)
        warnings.warn(f"{show_path(path)}: {count} subimages (frames, pages or parts); only the first is read",
                      stacklevel=2)
    h, w, nch = spec.height, spec.width, spec.nchannels
    alpha_idx = spec.alpha_channel if 0 <= spec.alpha_channel < nch else -1
    names, fmt = channel_names(spec), str(spec.format)
    px = np.asarray(raw, dtype=np.float64).reshape(h, w, nch)
    if codes is not None:
        px /= _INTEGER_TYPES[spec.format.basetype][1]
    elif nonfinite == "error" and not np.all(np.isfinite(px)):
        bad = int(np.count_nonzero(~np.isfinite(px)))
        raise FourtexError(f"{bad} non-finite (NaN or Inf) pixel values", path)
    if data:
        space, alpha_state = "data", "none"
    else:
        space = _decode_colour(px, codes, kind, colorspace, alpha_idx, path)
        alpha_state = _premultiply(px, alpha_idx, straight=unassociated or kind != "float")
    order = [c for c in range(nch) if c != alpha_idx] + ([alpha_idx] if alpha_idx >= 0 else [])
    if order != list(range(nch)):  # alpha elsewhere (an EXR "A, X"): colour first, alpha last
        px = np.ascontiguousarray(px[:, :, order])
    return Image(px, path, space, nch - 1 if alpha_idx >= 0 else -1, alpha_state, fmt,
                 tuple(names[c] for c in order) if len(names) == nch else names, names, alpha_idx)


#: Most subimages counted (seeking an animated GIF's frames decodes them); past it a warning says "more than".
MAX_SUBIMAGES_COUNTED = 1024


def _subimages(inp) -> int:
    """How many subimages the open file has, or ``MAX_SUBIMAGES_COUNTED + 1`` for more than that."""
    n = 1
    while n <= MAX_SUBIMAGES_COUNTED and inp.seek_subimage(n, 0):
        n += 1
    return n


def image_size(path, *, max_pixels: int | None = None) -> tuple[int, int, int]:
    """``(width, height, channels)`` from an image file's header, checked as :func:`read_image` checks it.

    Lets a caller refuse work from the size alone (a memory estimate) before any pixel
    is decoded. Raises FourtexError like :func:`read_image`'s first step.
    """
    path = str(path)
    limit = default_max_pixels() if max_pixels is None else int(max_pixels)
    with library_path(path) as lib:
        inp, spec = _open_checked(path, limit, lib)
        inp.close()
    return spec.width, spec.height, spec.nchannels


def _open_checked(path: str, max_pixels: int, lib: str | None = None):
    """Step 1: a non-empty regular file whose header describes a 2-D image of at most ``max_pixels``.

    ``lib``: the name OpenImageIO opens (:func:`fourtex.io.files.library_path`), default ``path``.
    """
    st = check_regular(path)  # a FIFO or a device (/dev/zero) would block or stream for ever
    if st.st_size == 0:
        raise FourtexError("empty file", path)
    # Ask for straight (unassociated) alpha so that sRGB decoding happens before
    # premultiplication; OpenImageIO would otherwise premultiply encoded values.
    config = oiio.ImageSpec()
    config.attribute("oiio:UnassociatedAlpha", 1)
    with captured_stderr() as noise:  # codec libraries print their own errors to fd 2
        inp = oiio.ImageInput.open(lib or path, config)
    if inp is None:
        raise FourtexError(f"not a readable image ({_oiio_error() or _noise(noise)})", path)
    try:
        spec = inp.spec()
        w, h, nch = spec.width, spec.height, spec.nchannels
        if w < 1 or h < 1 or nch < 1:
            raise FourtexError(f"empty image ({w}x{h}, {nch} channels)", path)
        if spec.depth > 1 or spec.deep:
            raise FourtexError("volume and deep images are not supported", path)
        if nch > 4:
            raise FourtexError(f"{nch} channels; at most 4 are supported", path)
        if w * h > max_pixels:
            need = w * h * nch * 8
            raise FourtexError(f"{w}x{h} is {w * h:,} pixels, above the limit of {max_pixels:,} "
                               f"(float64 texels alone would take {show_bytes(need)}; raise it with "
                               f"--max-pixels or ${MAX_PIXELS_ENV})", path)
    except BaseException:
        inp.close()
        raise
    return inp, spec


def _read_pixels(inp, spec, path: str):
    """Step 2: the stored values: ``(raw, codes, kind)``; ``codes`` are 8/16-bit integer codes or None.

    ``kind`` is ``"display"`` (uint8/uint16), ``"unsigned"`` (wider unsigned integers),
    ``"signed"`` (signed integers) or ``"float"``.
    """
    base = spec.format.basetype
    nch = spec.nchannels
    with captured_stderr() as noise:  # codec libraries print their own errors to fd 2
        if base in _INTEGER_TYPES:
            raw = inp.read_image(0, 0, 0, nch, _INTEGER_TYPES[base][0])
            codes, kind = raw, "display"
        else:
            raw = inp.read_image(0, 0, 0, nch, oiio.TypeDesc("double"))
            codes = None
            kind = "float" if base in (oiio.HALF, oiio.FLOAT, oiio.DOUBLE) else (
                "signed" if base in _SIGNED else "unsigned")
    err = oiio_error(inp) if hasattr(inp, "geterror") else ""
    if raw is None or err:
        raise FourtexError(f"could not read pixels ({err or _oiio_error() or _noise(noise) or 'truncated?'})", path)
    return raw, codes, kind


def _decode_colour(px, codes, kind: str, colorspace: str, alpha_idx: int, path: str) -> str:
    """Step 3: sRGB-decode the colour channels in place where they are display-encoded; the space used."""
    space = colorspace if colorspace != "auto" else ("srgb" if kind == "display" else "linear")
    if space != "srgb":
        return space
    if kind == "signed":
        raise FourtexError("signed integer pixels cannot be sRGB-decoded (negative codes have no sRGB "
                           "meaning); read them as linear", path)
    h, w, nch = px.shape
    colour = [c for c in range(nch) if c != alpha_idx]
    if codes is not None:
        # Integer codes: decode through a table of every code (same values, far faster).
        top = int(_INTEGER_TYPES[oiio.UINT8 if np.asarray(codes).dtype == np.uint8 else oiio.UINT16][1])
        lut = srgb_to_linear(np.arange(top + 1) / top)
        codes = np.asarray(codes).reshape(h, w, nch)
        for c in colour:
            px[:, :, c] = lut[codes[:, :, c]]
    else:
        px[:, :, colour] = srgb_to_linear(px[:, :, colour])
    return space


def _premultiply(px, alpha_idx: int, *, straight: bool) -> str:
    """Step 4: premultiply straight alpha in place (linear light); the manifest's alpha state."""
    if alpha_idx < 0:
        return "none"
    if not straight:
        return "associated-in-file"
    colour = [c for c in range(px.shape[2]) if c != alpha_idx]
    px[:, :, colour] *= px[:, :, alpha_idx : alpha_idx + 1]
    return "premultiplied-by-fourtex"


#: Channel names by (channels, alpha last): names OpenImageIO reads back in this order (OpenEXR
#: stores channels sorted by name and OpenImageIO moves R, G, B, A first, so other names would not
#: keep their order), marking alpha exactly when there is one (an EXR's alpha is the channel named
#: A). docs/formats.md, "Channel layouts"; bundles' mip.exr use them too.
LAYOUT_CHANNEL_NAMES = {(1, False): ("Y",), (2, False): ("R", "G"), (3, False): ("R", "G", "B"),
                        (4, False): ("R", "G", "B", "W"), (1, True): ("A",), (2, True): ("Y", "A"),
                        (3, True): ("R", "G", "A"), (4, True): ("R", "G", "B", "A")}

#: Formats whose channel count decides alpha (2 = grey + alpha, 4 = RGBA): a 2- or 4-channel
#: image without alpha cannot be stored in them.
_ALPHA_BY_COUNT = (".png", ".tga", ".bmp", ".jpg", ".jpeg", ".webp")


def check_storable(path, channels: int, alpha_channel: int | None = None) -> bool:
    """Whether an image of ``channels`` with ``alpha_channel`` (see :func:`write_image`) has alpha;
    FourtexError naming ``path`` when its format cannot store that layout."""
    has_alpha = channels in (2, 4) if alpha_channel is None else alpha_channel >= 0
    if has_alpha and alpha_channel not in (None, channels - 1):
        raise ValueError(f"alpha_channel must be -1 or the last of {channels} channels, got {alpha_channel}")
    ext = Path(path).suffix.lower()
    if not has_alpha and channels in (2, 4) and ext in _ALPHA_BY_COUNT:
        raise FourtexError(f"{channels} channels without alpha cannot be stored as {ext} (it would read back as "
                           f"{'grey + alpha' if channels == 2 else 'RGBA'}); write .exr or .tif", str(path))
    return has_alpha


def write_image(path, pixels: np.ndarray, *, encoding: str = "auto", dtype: str | None = None,
                alpha_channel: int | None = None) -> None:
    """Write ``pixels`` (H, W, C) linear, premultiplied float atomically (the inverse of `read_image`).

    Parameters
    ----------
    path : str or Path
        Destination; the format follows the extension. An existing destination must be
        a regular file.
    pixels : ndarray, shape (H, W) or (H, W, C)
        Linear light.
    encoding : {"auto", "srgb", "linear"}
        ``auto``: 8-bit formats (PNG, JPEG, TGA, BMP) are sRGB-encoded and
        quantised, float formats (EXR, HDR, float TIFF) store linear values.
        Alpha (channel 4, or 2 of 2) is never encoded.
    dtype : str, optional
        Stored type (``"uint8"``, ``"uint16"``, ``"half"``, ``"float"``);
        default ``uint8`` for 8-bit formats, ``float`` otherwise.
    alpha_channel : int, optional
        The last channel (``C - 1``) or -1 for none; default: the last of 2 or 4
        channels (docs/formats.md, "Channel layouts").

    Raises
    ------
    FourtexError
        The write failed (disk full, file-size limit, read-only folder) or the file read
        back differs; nothing is left at ``path`` (an older file there is kept). Also a
        2- or 4-channel image without alpha for a format where 2 and 4 channels mean
        alpha (PNG, TGA, BMP, JPEG, WebP): it would read back with an alpha it never had.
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
    has_alpha = check_storable(path, nch, alpha_channel)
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
    spec.alpha_channel = nch - 1 if has_alpha else -1  # ImageSpec makes the 4th of 4 alpha by default
    spec.channelnames = LAYOUT_CHANNEL_NAMES[nch, has_alpha]  # an EXR reader finds alpha by its name, A
    if has_alpha and straight:
        spec.attribute("oiio:UnassociatedAlpha", 1)
    with atomic_path(path) as tmp:
        write_levels(tmp, [spec], [out_px], name=str(path))
        verify_written(tmp, [out_px], name=str(path), dtype=dtype)


def write_levels(path, specs: list, levels: list, *, name: str | None = None) -> None:
    """Write one image, or MIP levels (``specs[i]`` for ``levels[i]``), checking every write.

    Scanline images go out in blocks of 64 rows, tiled ones one row of tiles at a
    time, and writing stops at the first failure. (OpenImageIO's ``write_image`` keeps
    calling the tiled writer after a failed row, and OpenEXR's tiled writer never
    returns from the next call: a full disk used to hang ``preprocess`` for ever.)

    Raises
    ------
    FourtexError
        No writer for the format, or a failed open or write (the reason from OpenImageIO).
    """
    name = str(path) if name is None else name
    with library_path(path, write=True) as lib, captured_stderr():  # libpng prints its own errors to fd 2
        _write_levels(lib, specs, levels, name)


def _write_levels(path: str, specs: list, levels: list, name: str) -> None:
    out = oiio.ImageOutput.create(path)
    if out is None:
        raise FourtexError(f"no writer for this format ({_oiio_error()})", name)
    try:
        for i, (spec, px) in enumerate(zip(specs, levels, strict=True)):
            mode = "create" if i == 0 else "appendmiplevel"
            if not out.open(path, spec, mode):
                raise FourtexError(f"cannot write ({oiio_error(out) or _oiio_error()})", name)
            px = np.ascontiguousarray(px)
            h = spec.height
            step = spec.tile_height if spec.tile_width else _SCANLINE_BLOCK
            for y in range(0, h, step):
                y1 = min(h, y + step)
                if spec.tile_width:
                    ok = out.write_tiles(0, spec.width, y, y1, 0, 1, px[y:y1])
                else:
                    ok = out.write_scanlines(y, y1, 0, px[y:y1])
                if not ok:
                    raise FourtexError(f"write failed ({oiio_error(out) or _oiio_error() or 'disk full?'})", name)
    finally:
        if not out.close():
            raise FourtexError(f"write failed on close ({oiio_error(out) or _oiio_error()})", name)


def verify_written(path, levels: list, *, name: str | None = None, dtype: str = "float") -> None:
    """Read ``path`` back and compare every level with what was written (exact equality).

    Raises
    ------
    FourtexError
        Unreadable, a level missing, or different values: the disk did not take the
        whole file (OpenImageIO does not report every failed write, e.g. PNG's, nor
        OpenEXR a failure writing its offset table at close).
    """
    name = str(path) if name is None else name
    with library_path(path) as lib, captured_stderr():  # a truncated PNG makes libpng print to fd 2
        _verify_written(lib, levels, name, dtype)


def _verify_written(path: str, levels: list, name: str, dtype: str) -> None:
    config = oiio.ImageSpec()
    config.attribute("oiio:UnassociatedAlpha", 1)  # the stored (straight) values, as written
    inp = oiio.ImageInput.open(path, config)
    if inp is None:
        raise FourtexError(f"written file does not read back ({_oiio_error() or 'disk full?'})", name)
    try:
        for i, want in enumerate(levels):
            if i and not inp.seek_subimage(0, i):
                raise FourtexError(f"written file lacks MIP level {i} (disk full?)", name)
            want = np.asarray(want)
            got = inp.read_image(0, i, 0, want.shape[2], _STORED[dtype])
            err = oiio_error(inp)
            if got is None or err:
                raise FourtexError(f"written file does not read back ({err or 'truncated'})", name)
            got = np.asarray(got).reshape(want.shape)
            if dtype == "half":
                want = want.astype(np.float16)
            if not np.array_equal(got, want, equal_nan=True):
                raise FourtexError("written file reads back different pixels (disk full?)", name)
    finally:
        inp.close()


def _noise(captured) -> str:
    """What a codec library printed, on one line (used when OpenImageIO itself said nothing)."""
    return one_line(captured.text)


#: Longest library message quoted in an error (a corrupt header can make OpenImageIO
#: quote kilobytes of garbage).
_MAX_QUOTE = 300


def one_line(text: str) -> str:
    """Library text on one printable line of at most 300 characters: lines joined with ``; ``,
    control characters escaped, the codec's own ``libpng error:`` style prefixes dropped."""
    lines = [re.sub(r"^(?:lib\w+ (?:error|warning)|error|warning)\s*:\s*", "", ln.strip(), flags=re.I)
             for ln in str(text).splitlines()]
    out = "; ".join(ln for ln in lines if ln)
    out = "".join(c if c.isprintable() else c.encode("unicode_escape").decode("ascii") for c in out)
    return out if len(out) <= _MAX_QUOTE else out[:_MAX_QUOTE - 3] + "..."


def oiio_error(source=None) -> str:
    """OpenImageIO's pending error text (of ``source``, an ImageInput or ImageOutput, or the global one),
    on one line.

    A corrupt header can make it quote bytes that are not UTF-8, and the Python binding
    then raises UnicodeDecodeError instead of returning the text (issue 23): the bytes
    are decoded with replacement characters instead.
    """
    try:
        text = source.geterror() if source is not None else oiio.geterror()
    except UnicodeDecodeError as e:
        text = e.object.decode("utf-8", "replace") if isinstance(e.object, (bytes, bytearray)) else ""
    return one_line(text)


def _oiio_error() -> str:
    return oiio_error()


def channel_names(spec) -> tuple:
    """A spec's channel names; ``channel0``, ``channel1``, ... where the file's are not text (a corrupt header)."""
    try:
        return tuple(spec.channelnames)
    except UnicodeDecodeError:
        return tuple(f"channel{i}" for i in range(spec.nchannels))
