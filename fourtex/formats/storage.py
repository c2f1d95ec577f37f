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
  * 8-bit, decoded from sRGB: half alone misses the bound on most photographs: near
    black, sRGB's slope of 12.92 turns half's rounding of a bright neighbour's level texel
    into up to 1.35 code values (0.89 for half coefficients alone). Level 0 -- the source
    itself, for ``fourier_from_level >= 1`` -- needs only half's 11 significant bits (at
    most 0.037 code values, over all 256 codes: ``tests/formats/test_storage.py``); the
    other levels and the sets need 16 (at most 0.05; 13 would do, 0.15). So the pyramid
    is a *split* half part: ``mip.exr`` holds every level as half (what OpenImageIO and
    the GPU read), and ``mip_residual.exr`` the rest of every level above level 0 (and of
    level 0 too when it is band-limited, ``fourier_from_level = 0``), scaled by 2^11, also
    as half (:func:`split_half`; a reader adds the two in float32, which gives exactly the
    level rounded to the coarser of 16 significant bits and a multiple of 2^-16).
    Half in PIZ and a 5-bit residual in zip:1 take 40 % fewer bytes than the 16-bit
    float32 pyramid in zip:1 did, for the same write time
    (docs/choices.md, "Issue 21: an exact pyramid in two half files"). The sets are float32 rounded to 16 bits, which
    OpenEXR's pxr24 stores exactly in three bytes (sets of textures above 2^17 texels a
    side stay full float32: their frequencies need more than 16 bits).
  * 16-bit, 32-bit and float sources: float32 (their codes are finer than any rounding).
  * The spline scheme's levels, any source: full float32. Its ``reconstruct`` divides a
    level's band by responses down to 1e-3, amplifying their rounding (16-bit levels gave
    up to 0.40 code values, half ones 1.43); full float32 gives at most 0.06 with every
    entry stored (docs/formats.md, "Spline bundles"). Its sets are stored as above.

The choice is recorded in the manifest's ``storage`` (absent: float32 throughout, as every
bundle before issue 21): OpenImageIO reads half and float alike, a split part's reader adds
its residual file (``storage.mip.residual``), and the GPU upload uploads half parts as half
textures and a split pyramid as float32 (the sums).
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
#: Half's spacing below its normal range (its subnormals), 2^-24.
HALF_STEP = 2.0 ** -24
#: Significant bits ``auto`` keeps of an sRGB 8-bit source's levels above level 0 and of its
#: sets (whose frequencies, integers, stay exact up to 2^16: sides up to 2^17).
SRGB_LEVEL_BITS = 16
#: The absolute step of those levels: below 0.5 (where 16 significant bits are finer than
#: it) they are rounded to multiples of 2^-16 instead, so every level texel of magnitude
#: below 1 is within 2^-17 -- the precision 16 bits give the brightest ones, which is what
#: the bound's worst case is made of (a bright texel's error spread onto a dark one). On
#: the test photographs: at most 0.062 code values against 0.05 with 16 bits throughout,
#: for a residual file half as large
#: (docs/choices.md, "Issue 21: an exact pyramid in two half files").
SRGB_LEVEL_STEP = 2.0 ** -16
#: mip.exr's tile side for full float32 parts (every bundle before issue 21) and for the others.
LEGACY_TILE, MIP_TILE = 64, 256
#: The manifest's ``files`` key (and file stem) of a split pyramid's residual file.
RESIDUAL_FILE_KEY = "mip_residual"
#: A split pyramid's residual file stores ``(value - high) * RESIDUAL_SCALE``: the scale keeps
#: the residual (at most 2^-11 of the value, its last bit 2^-15 of it) a normal half for
#: every value from 2^-20 to half's largest, so that ``high + low / RESIDUAL_SCALE`` is the
#: rounded value exactly there (below, within 2^-36). A power of two: scaling is exact.
RESIDUAL_SCALE = 2048.0


@dataclass(frozen=True)
class PartStorage:
    """How one part is stored.

    Attributes
    ----------
    pixel_type : {"half", "float"}
        The EXR pixel type.
    bits : int
        Significant bits of every stored value (half 11; float32 24, or fewer where
        fourtex rounded them). A half part of more than 11 (the MIP part only) is *split*:
        the bits past half's are a second half value in a residual file (:attr:`split`).
    level0_bits : int
        Significant bits of level 0 (the MIP part only; ``bits`` elsewhere).
    step : float
        A split part's absolute rounding step (a power of two, or 0 for none): every value
        its residual file refines is rounded to the coarser of ``bits`` significant bits
        and a multiple of ``step``, so that dark texels, whose half rounding is already
        finer, need no residual (:func:`split_half`).
    """

    pixel_type: str
    bits: int
    level0_bits: int
    step: float = 0.0

    def record(self) -> dict:
        out = {"type": self.pixel_type, "significant_bits": self.bits}
        if self.level0_bits != self.bits:
            out["level0_significant_bits"] = self.level0_bits
        if self.step:
            out["absolute_step"] = self.step
        return out

    def __post_init__(self):
        if self.split and not self.step:
            raise ValueError("a split part (half of more than 11 bits) needs a step, which keeps its residual exact")

    @property
    def split(self) -> bool:
        """Half values plus a half residual (``mip_residual.exr``) for the levels that need more than 11 bits."""
        return self.pixel_type == "half" and max(self.bits, self.level0_bits) > HALF_BITS

    @property
    def residual_from(self) -> int:
        """The first level a split part's residual file holds (1 when level 0 needs only half's bits)."""
        return 0 if self.level0_bits > HALF_BITS else 1

    @property
    def itemsize(self) -> int:
        """Bytes of one stored value (in the file before compression, and on the GPU)."""
        return 2 if self.pixel_type == "half" else 4

    @property
    def full_float(self) -> bool:
        """float32 values as computed (no rounding): the storage of every bundle before issue 21."""
        return self.pixel_type == "float" and min(self.bits, self.level0_bits) >= FLOAT_BITS

    def compression(self, option: str, *, tiled: bool = False, grey: bool = False) -> str:
        """The EXR compression of this part for ``--compression option``.

        ``auto``: zip level 1, but pxr24 for float32 values of at most 16 significant bits
        in a scanline file (the sets: it stores exactly those in 3 bytes, 8% fewer bytes
        than zip:1 for the same time), and PIZ for a tiled half pyramid (on photographs and
        textures 1.5-2.5x fewer bytes than zip:1, and less time to write and to read; its
        residual file stays zip:1, 2x smaller than PIZ for its few bits). ``grey``: the
        pyramid's colour channels are all equal (a grey image stored as RGB), which zip
        finds as repeats and PIZ does not (1.6x fewer bytes than PIZ): zip:1 then. A tiled float32
        pyramid is zip:1 in MIP_TILE tiles: 24% less CPU than pxr24 in 64-texel tiles, for
        2% fewer bytes (docs/choices.md, "Issue 21: pre-processing at maketx's pace"). Any
        other option is taken as given (all of them lossless).
        """
        if option != "auto":
            return option
        if tiled and self.pixel_type == "half":
            return "zip:1" if grey else "piz"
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
#: The compression of a split part's residual file for ``--compression auto``: its values
#: have at most 5 significant bits, which zip's byte planes take better than PIZ's wavelets.
RESIDUAL_COMPRESSION = "zip:1"


@dataclass(frozen=True)
class Storage:
    """The storage of a bundle's parts, and the ``--storage`` option that chose it."""

    option: str
    mip: PartStorage
    freqsets: PartStorage

    def record(self, mip_values: int, sets_values: int, residual_values: int = 0) -> dict | None:
        """The manifest's ``storage`` (None for ``float``: the bundles before issue 21 had none).

        ``mip_values``, ``sets_values``: the numbers each part holds, for its ``bytes``
        (uncompressed, at the stored type); ``residual_values``: those of a split MIP
        part's residual file (its levels from :attr:`PartStorage.residual_from`).
        """
        if self.option == "float":
            return None
        mip = {**self.mip.record(), "bytes": mip_values * self.mip.itemsize}
        if self.mip.split:
            mip["residual"] = {"file": RESIDUAL_FILE_KEY, "type": "half", "from_level": self.mip.residual_from,
                               "scale": RESIDUAL_SCALE, "bytes": residual_values * 2}
        return {"option": self.option, "mip": mip,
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
    return Storage(option, FLOAT if spline else PartStorage("half", SRGB_LEVEL_BITS, level0, SRGB_LEVEL_STEP),
                   sets16 if max(width, height) <= 2 << SRGB_LEVEL_BITS else FLOAT)


#: Values rounded at a time by :func:`round_significant`: its five passes over a block of
#: 2^16 float64 (512 KiB) stay in cache, where passes over a whole 1024x1024 RGB level (25 MB)
#: would each go to memory (21 -> about 9 ms of CPU for a pyramid; the same bits).
ROUND_BLOCK = 1 << 16


def round_significant(a: np.ndarray, bits: int, step: float = 0.0) -> np.ndarray:
    """``a`` rounded to ``bits`` significant bits (to nearest, ties to even), as contiguous float32.

    Rounded once, from float64, on the bit pattern: adding half a unit of the kept last
    place (less one, plus the kept last bit, for ties to even) and clearing the dropped bits
    rounds the significand, a carry moving into the exponent as it should. ``bits >= 24``
    is the plain float32 conversion. The largest finite values may round to infinity,
    which the writers refuse. Done a block (:data:`ROUND_BLOCK` values) at a time.

    ``step`` (a power of two, or 0): where ``|a| < step 2^(bits - 1)`` -- there ``bits``
    significant bits are finer than ``step`` -- ``a`` is rounded to a multiple of ``step``
    instead (``np.rint``: to nearest, ties to even, the sign kept): the coarser of the two
    roundings. ``bits = 11`` with ``step = 2^-24`` is half-float's own rounding
    (:func:`half_values`).
    """
    if bits >= FLOAT_BITS and not step:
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
    if step:
        below, inverse = step * 2.0 ** (bits - 1), 1.0 / step
        y, small, pick = np.empty(x.size), np.empty(x.size, bool), np.empty(x.size, np.uint64)
        v = y.view(np.uint64)
    with np.errstate(over="ignore"):
        for i in range(0, src.size, ROUND_BLOCK):
            n = min(ROUND_BLOCK, src.size - i)
            xs, us, ls = x[:n], u[:n], last[:n]
            xs[...] = src[i:i + n]
            mixed = everywhere = False
            if step:  # the multiples of step, before xs is rounded in place
                ys, ss = y[:n], small[:n]
                np.less(np.abs(xs, out=ys), below, out=ss)
                everywhere = bool(ss.all())
                mixed = not everywhere and bool(ss.any())
                if everywhere or mixed:
                    np.rint(np.multiply(xs, inverse, out=ys), out=ys)
                    ys *= step
                if everywhere:  # a dark block: no bits to round
                    flat[i:i + n] = ys
                    continue
            np.right_shift(us, shift, out=ls)
            ls &= one
            us += half_less_one
            us += ls
            us &= keep
            if mixed:  # us = ss ? v : us, on the bit patterns (a masked copy costs 4x more, arithmetic loses -0)
                ps, vs = pick[:n], v[:n]
                np.negative(ss, out=ps, dtype=np.uint64, casting="unsafe")
                np.bitwise_xor(vs, us, out=vs)
                vs &= ps
                us ^= vs
            flat[i:i + n] = xs
    return out


def half_values(a: np.ndarray, path) -> np.ndarray:
    """``a`` rounded as half-float rounds it, as float32 (each value a half, which OpenEXR then stores exactly).

    Half's grid is 11 significant bits, and multiples of 2^-24 below 2^-14 (its subnormals):
    :func:`round_significant` with :data:`HALF_STEP` gives it, the same values as numpy's
    float16 conversion (to nearest, ties to even) at a quarter of its time; OpenImageIO then
    converts float32 data for a half file without rounding.

    Raises
    ------
    FourtexError
        A value beyond half's largest finite value (names ``path``).
    """
    _check_half(a, path)
    return round_significant(a, HALF_BITS, HALF_STEP)


def stored(a: np.ndarray, part: PartStorage, path, *, level0: bool = False) -> np.ndarray:
    """``a`` as a reader of the part reads it, as contiguous float32: half values, or rounded to its bits.

    For a split part (:attr:`PartStorage.split`), :func:`join_half` of :func:`split_half`'s
    two halves: exactly the value rounded to the coarser of the part's bits and its step.

    Raises
    ------
    FourtexError
        A value that does not fit the stored type (names ``path``): float32 overflow, or
        beyond half's largest finite value (65504) for half storage.
    """
    if part.split:
        high, low = split_half(a, part, path, level0=level0)
        return high if low is None else join_half(high, low)
    if part.pixel_type == "half":
        return half_values(a, path)
    return _rounded(a, part.level0_bits if level0 else part.bits, path)


def split_half(a: np.ndarray, part: PartStorage, path, *, level0: bool = False) -> tuple:
    """A split part's level as ``(high, low)``: ``mip.exr``'s and the residual file's half values, as float32.

    ``value`` is ``a`` rounded to the level's bits (11 for a level 0 that is the source,
    which then has no residual: ``low`` is None) or, past 11, to the coarser of those bits
    and ``part.step``; ``high`` is ``value`` rounded to half, and ``low`` the difference,
    exact in float32, times :data:`RESIDUAL_SCALE`. ``low`` is an exact half: with the
    step 2^-16 it is a multiple of 2^-5 of at most 16 units below 0.5, and above it has at
    most 5 significant bits, its last at least 2^-4 of the value's leading one. So
    :func:`join_half` gives ``value`` back exactly (numerically: a negative zero, whose
    residual is +0, reads back as +0).

    Raises
    ------
    FourtexError
        A value beyond half's largest finite value (names ``path``).
    """
    bits = part.level0_bits if level0 else part.bits
    if bits <= HALF_BITS:
        return half_values(a, path), None
    _check_half(a, path)
    value = _rounded(a, bits, path, part.step)
    high = round_significant(value, HALF_BITS, HALF_STEP)
    low = value - high
    low *= np.float32(RESIDUAL_SCALE)
    return high, low


def join_half(high: np.ndarray, low: np.ndarray) -> np.ndarray:
    """The float32 values of a split level: ``high + low / RESIDUAL_SCALE`` in float32 (what every reader does)."""
    out = np.multiply(low, np.float32(1.0 / RESIDUAL_SCALE), dtype=np.float32)
    out += high
    return out


def _check_half(a: np.ndarray, path) -> None:
    a = np.asarray(a)
    big = max(float(a.max(initial=0.0)), -float(a.min(initial=0.0))) if a.size else 0.0  # NaN propagates
    if not big <= HALF_MAX:
        raise FourtexError(f"values up to {big:.3g} overflow half-float storage (largest finite "
                           f"{HALF_MAX:g}); use --storage float or auto", str(path))


def _rounded(a: np.ndarray, bits: int, path, step: float = 0.0) -> np.ndarray:
    out = round_significant(a, bits, step)
    # the input too: a NaN whose payload fills its significand carries into zero on the bit pattern
    if not (np.all(np.isfinite(out)) and np.all(np.isfinite(a))):
        big = float(np.max(np.abs(np.asarray(a, np.float64))))
        raise FourtexError(f"values up to {big:.3g} overflow float32 storage (largest finite "
                           f"{float(np.finfo(np.float32).max):.3g})", str(path))
    return out
