"""How a bundle stores its numbers: half-float or float32, per part, so that it stays exact for its source (issue 21).

A bundle has two parts of numbers: ``mip`` (``mip.exr``, the harsh pyramid) and
``freqsets`` (``freqsets.exr``, frequencies and coefficients). ``--storage`` chooses how
each is stored:

- ``float``: float32 throughout, bit for bit the bundles written before issue 21.
- ``half``: half-float both (the sets stay float32 above 4096 texels a side, where half's
  integers, exact only up to 2048, could no longer hold every frequency). No bound.
- ``auto`` (the default): the least precision that keeps *the bound* (docs/formats.md,
  "Storage precision"): for an 8-bit source, every texel of ``fourtex reconstruct`` at
  every level, with every frequency (a bundle of ``--frequencies all``), lands within half
  an 8-bit code value of the source, in the source's encoding -- writing the
  reconstruction back as 8-bit gives the source's codes. Measured on 23 photographs
  (scikit-image's, whole; ``benchmarks/preprocess_vs_maketx.py`` prints it), per source:

  * 8-bit, read as linear (``--colorspace linear``) or as data (normal maps): both parts
    half; at most 0.26 code values.
  * 8-bit, decoded from sRGB: half misses the bound on most photographs: near black,
    sRGB's slope of 12.92 turns half's rounding of a bright neighbour's level texel into
    up to 1.35 code values (0.89 for half coefficients alone). So float32 files, whose
    values are rounded to what the bound needs: level 0 -- the source itself, for
    ``fourier_from_level >= 1`` -- to half's 11 significant bits (at most 0.037 code
    values, over all 256 codes: ``tests/formats/test_storage.py``), the other levels and
    the sets to 16 (at most 0.05; 13 would do, 0.15). OpenEXR's pxr24 stores those
    exactly in three bytes: the sets use it; the pyramid is zip:1 in 256-texel tiles,
    cheaper to write (sets of textures above 2^17 texels a side stay full float32: their
    frequencies need more than 16 bits).
  * 16-bit, 32-bit and float sources: float32 (their codes are finer than any rounding).
  * The spline scheme's levels, any source: full float32. Its ``reconstruct`` divides a
    level's band by responses down to 1e-3, amplifying their rounding (16-bit levels gave
    up to 0.40 code values, half ones 1.43); full float32 gives at most 0.06 with every
    entry stored (docs/formats.md, "Spline bundles"). Its sets are stored as above.

The choice is recorded in the manifest's ``storage`` (absent: float32 throughout, as every
bundle before issue 21); readers need nothing from it -- OpenImageIO reads half and float
alike -- but the GPU upload uploads half parts as half textures.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fourtex.core.constants import BUNDLE_STORAGES
from fourtex.core.errors import FourtexError

#: Largest finite half-float.
HALF_MAX = 65504.0
#: Every integer up to this magnitude is a half-float (11 significant bits): the sets'
#: frequencies (``|kx| <= W/2``) are exact in half for sides up to twice it.
HALF_EXACT_INTEGER = 2048
#: Significant bits (the implicit one included) of half and of float32.
HALF_BITS, FLOAT_BITS = 11, 24
#: Significant bits ``auto`` keeps of an sRGB 8-bit source's levels above level 0 and of its
#: sets (whose frequencies, integers, stay exact up to 2^16: sides up to 2^17).
SRGB_LEVEL_BITS = 16
#: mip.exr's tile side for full float32 parts (every bundle before issue 21) and for the others.
LEGACY_TILE, MIP_TILE = 64, 256


@dataclass(frozen=True)
class PartStorage:
    """How one part is stored.

    Attributes
    ----------
    pixel_type : {"half", "float"}
        The EXR pixel type.
    bits : int
        Significant bits of every stored value (half 11; float32 24, or fewer where
        fourtex rounded them).
    level0_bits : int
        Significant bits of level 0 (the MIP part only; ``bits`` elsewhere).
    """

    pixel_type: str
    bits: int
    level0_bits: int

    def record(self) -> dict:
        out = {"type": self.pixel_type, "significant_bits": self.bits}
        if self.level0_bits != self.bits:
            out["level0_significant_bits"] = self.level0_bits
        return out

    @property
    def itemsize(self) -> int:
        """Bytes of one stored value (in the file before compression, and on the GPU)."""
        return 2 if self.pixel_type == "half" else 4

    @property
    def full_float(self) -> bool:
        """float32 values as computed (no rounding): the storage of every bundle before issue 21."""
        return self.pixel_type == "float" and min(self.bits, self.level0_bits) >= FLOAT_BITS

    def compression(self, option: str, *, tiled: bool = False) -> str:
        """The EXR compression of this part for ``--compression option``.

        ``auto``: zip level 1, but pxr24 for float32 values of at most 16 significant bits
        in a scanline file (the sets: it stores exactly those in 3 bytes, 8% fewer bytes
        than zip:1 for the same time). A tiled pyramid of them is zip:1 in MIP_TILE tiles:
        24% less CPU than pxr24 in 64-texel tiles, for 2% fewer bytes (docs/choices.md,
        "Issue 21: pre-processing at maketx's pace"). Any other option is taken as given (all
        of them lossless).
        """
        if option != "auto":
            return option
        rounded16 = self.pixel_type == "float" and max(self.bits, self.level0_bits) <= 16
        return "pxr24" if rounded16 and not tiled else "zip:1"

    @property
    def mip_tile(self) -> int:
        """The side of ``mip.exr``'s tiles: 64 for full float32 (the bundles before issue 21,
        bit for bit), MIP_TILE for half and rounded float32 (fewer, larger blocks for the
        compressor: 17% fewer bytes for half zip:1, and OpenImageIO's TextureSystem reads any)."""
        return LEGACY_TILE if self.full_float else MIP_TILE


FLOAT = PartStorage("float", FLOAT_BITS, FLOAT_BITS)
HALF = PartStorage("half", HALF_BITS, HALF_BITS)


@dataclass(frozen=True)
class Storage:
    """The storage of a bundle's parts, and the ``--storage`` option that chose it."""

    option: str
    mip: PartStorage
    freqsets: PartStorage

    def record(self, mip_values: int, sets_values: int) -> dict | None:
        """The manifest's ``storage`` (None for ``float``: the bundles before issue 21 had none).

        ``mip_values``, ``sets_values``: the numbers each part holds, for its ``bytes``
        (uncompressed, as uploaded).
        """
        if self.option == "float":
            return None
        return {"option": self.option,
                "mip": {**self.mip.record(), "bytes": mip_values * self.mip.itemsize},
                "freqsets": {**self.freqsets.record(), "bytes": sets_values * self.freqsets.itemsize}}


def choose_storage(option: str, *, source_format: str, colorspace: str, width: int, height: int,
                   level0_is_source: bool, spline: bool = False) -> Storage:
    """The storage ``--storage option`` gives a source (see the module docstring).

    Parameters
    ----------
    option : {"auto", "half", "float"}
    source_format : str
        The file's pixel type (``"uint8"``, ``"uint16"``, ``"half"``, ...).
    colorspace : {"srgb", "linear", "data"}
        How the source was decoded.
    width, height : int
    level0_is_source : bool
        Level 0 is the source itself (``fourier_from_level >= 1``), not band-limited.
    spline : bool
        A spline-scheme bundle (docs/spline.md): ``auto`` keeps its levels full float32,
        because ``reconstruct`` divides each level's band by its prefilter response (down
        to ``MIN_RESPONSE`` = 1e-3), which amplifies their rounding: on the test
        photographs 16-bit levels gave up to 0.40 code values (sRGB) and half levels 1.43
        (linear), full float32 0.0012. The sets are added unscaled and stored as for the
        thesis scheme.
    """
    if option not in BUNDLE_STORAGES:
        raise ValueError(f"storage must be one of {BUNDLE_STORAGES}, got {option!r}")
    sets_half = HALF if max(width, height) <= 2 * HALF_EXACT_INTEGER else FLOAT
    if option == "float":
        return Storage(option, FLOAT, FLOAT)
    if option == "half":
        return Storage(option, HALF, sets_half)
    if source_format != "uint8":
        return Storage(option, FLOAT, FLOAT)
    if colorspace in ("linear", "data"):
        return Storage(option, FLOAT if spline else HALF, sets_half)
    level0 = HALF_BITS if level0_is_source else SRGB_LEVEL_BITS
    sets16 = PartStorage("float", SRGB_LEVEL_BITS, SRGB_LEVEL_BITS)
    return Storage(option, FLOAT if spline else PartStorage("float", SRGB_LEVEL_BITS, level0),
                   sets16 if max(width, height) <= 2 << SRGB_LEVEL_BITS else FLOAT)


#: Values rounded at a time by :func:`round_significant`: its five passes over a block of
#: 2^16 float64 (512 KiB) stay in cache, where passes over a whole 1024x1024 RGB level (25 MB)
#: would each go to memory (21 -> about 9 ms of CPU for a pyramid; the same bits).
ROUND_BLOCK = 1 << 16


def round_significant(a: np.ndarray, bits: int) -> np.ndarray:
    """``a`` rounded to ``bits`` significant bits (to nearest, ties to even), as contiguous float32.

    Rounded once, from float64, on the bit pattern: adding half a unit of the kept last
    place (less one, plus the kept last bit, for ties to even) and clearing the dropped bits
    rounds the significand, a carry moving into the exponent as it should. ``bits >= 24``
    is the plain float32 conversion. The largest finite values may round to infinity,
    which the writers refuse. Done a block (:data:`ROUND_BLOCK` values) at a time.
    """
    if bits >= FLOAT_BITS:
        with np.errstate(over="ignore"):
            return np.array(a, dtype=np.float32, order="C", copy=True)
    src = np.ascontiguousarray(a).reshape(-1)
    out = np.empty(np.shape(a), np.float32)
    flat = out.reshape(-1)
    drop = 53 - int(bits)
    shift, one = np.uint64(drop), np.uint64(1)
    half_less_one = np.uint64((1 << (drop - 1)) - 1)
    keep = np.uint64((0xFFFFFFFFFFFFFFFF << drop) & 0xFFFFFFFFFFFFFFFF)
    x = np.empty(min(ROUND_BLOCK, src.size), np.float64)
    u, last = x.view(np.uint64), np.empty(x.size, np.uint64)
    with np.errstate(over="ignore"):
        for i in range(0, src.size, ROUND_BLOCK):
            n = min(ROUND_BLOCK, src.size - i)
            xs, us, ls = x[:n], u[:n], last[:n]
            xs[...] = src[i:i + n]
            np.right_shift(us, shift, out=ls)
            ls &= one
            us += half_less_one
            us += ls
            us &= keep
            flat[i:i + n] = xs
    return out


def stored(a: np.ndarray, part: PartStorage, path, *, level0: bool = False) -> np.ndarray:
    """``a`` as the part stores it (float16, or float32 rounded to its bits), contiguous.

    Raises
    ------
    FourtexError
        A value that does not fit the stored type (names ``path``): float32 overflow, or
        beyond half's largest finite value (65504) for half storage.
    """
    if part.pixel_type == "half":
        big = float(np.max(np.abs(a), initial=0.0))
        if not big <= HALF_MAX:
            raise FourtexError(f"values up to {big:.3g} overflow half-float storage (largest finite "
                               f"{HALF_MAX:g}); use --storage float or auto", str(path))
        return np.ascontiguousarray(a, np.float16)
    out = round_significant(a, part.level0_bits if level0 else part.bits)
    if not np.all(np.isfinite(out)):
        big = float(np.max(np.abs(np.asarray(a, np.float64))))
        raise FourtexError(f"values up to {big:.3g} overflow float32 storage (largest finite "
                           f"{float(np.finfo(np.float32).max):.3g})", str(path))
    return out
