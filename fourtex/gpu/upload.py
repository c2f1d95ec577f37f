"""A bundle on the GPU: harsh pyramid and frequency sets as float textures, one uniform block (docs/gpu.md).

Everything is uploaded exactly as a bundle stores it (docs/formats.md): every level of
``mip.exr`` as the matching MIP level (``C`` components, wrap REPEAT; the shader reads it
with ``texelFetch``), ``freqsets.exr`` as one RGBA level -- each as half-float textures
where the manifest's ``storage`` says the part is half, float32 otherwise -- and the
``FourtexBundle`` block of ``fourtex_fourier.glsl`` (std140: sizes, angles, K, n, sigma
and the per-row counts). A bundle whose layout the shader does not know is refused:
its format version must be the shader's ``FOURTEX_LAYOUT_VERSION`` and its rows must
be in the order the shader computes.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from fourtex.core.errors import FourtexError
from fourtex.formats.bundle import FORMAT_VERSION
from fourtex.formats.gpu_layout import layout_of_format, texels_per_frequency, to_gpu_image
from fourtex.gpu.source import layout_version, shader_source
from fourtex.preprocess.freqsets import bin_list

__all__ = ["GLBundle", "check_layout", "upload_bundle", "upload_pyramid", "uniform_block", "DEFAULT_MAX_ROWS",
           "MAX_SIZE"]

#: Widest texture the exact modular phase products handle: (W - 1)^2 < 2^31 in int32.
MAX_SIZE = 32768
#: GL enums (moderngl accepts them as ints): the min/mag filters the textures use.
_NEAREST, _NEAREST_MIPMAP_NEAREST = 0x2600, 0x2700


def _default_max_rows() -> int:
    m = re.search(r"#define FOURTEX_MAX_ROWS (\d+)", shader_source("fourtex_fourier.glsl"))
    return int(m.group(1))


#: Rows the uniform block holds unless the program is built with a larger FOURTEX_MAX_ROWS.
DEFAULT_MAX_ROWS = _default_max_rows()


def _name(data) -> str:
    path = getattr(data, "path", None)
    return str(path) if path is not None else "<in-memory pre-processing>"


def check_layout(data) -> int:
    """Refuse data the shader cannot read; return its layout version.

    ``data`` is a :class:`~fourtex.formats.bundle.Bundle` (its manifest's
    ``format_version`` and ``texels_per_frequency`` are checked) or an in-memory
    :class:`~fourtex.preprocess.pipeline.PreprocessResult` (the version a bundle written
    now would carry).

    Raises
    ------
    FourtexError
        Unknown layout version, rows out of the shader's order, or a texture too
        large for exact integer phases.
    """
    manifest = getattr(data, "manifest", None)
    known = layout_version()
    fmt = manifest.get("format_version") if manifest is not None else FORMAT_VERSION
    version = layout_of_format(fmt)
    if version != known:
        raise FourtexError(f"bundle format version {fmt!r} has layout version {version} and the shader "
                           f"reads layout version {known} (FOURTEX_LAYOUT_VERSION)", _name(data))
    h, w, nch = data.levels[0].shape
    if manifest is not None:
        tpf = (manifest.get("freqsets") or {}).get("texels_per_frequency")
        if tpf != texels_per_frequency(nch):
            raise FourtexError(f"freqsets texels_per_frequency {tpf!r} is not the layout's "
                               f"{texels_per_frequency(nch)} for {nch} channels", _name(data))
    expect = bin_list(len(data.levels), angles=data.params.angles, fourier_from_level=data.params.fourier_from_level)
    if list(data.sets.bins) != expect:
        raise FourtexError("frequency-set rows are not in (level, sub-level, sector) order", _name(data))
    if max(w, h) > MAX_SIZE:
        raise FourtexError(f"{w}x{h} is larger than the shader's exact phases allow ({MAX_SIZE})", _name(data))
    return version


def _dtype(data, part: str) -> str:
    """moderngl's texel type for a part: ``f2`` (half) where the bundle stores it as half, else ``f4``.

    A split pyramid (half plus a residual file, docs/formats.md "Storage precision") is
    ``f4``: its values, the float32 sums, are what the CPU filters read.
    """
    store = ((getattr(data, "manifest", None) or {}).get("storage") or {}).get(part) or {}
    return "f2" if store.get("type") == "half" and "residual" not in store else "f4"


def upload_pyramid(ctx, levels, *, filter=(_NEAREST_MIPMAP_NEAREST, _NEAREST), dtype: str = "f4"):
    """A mipmapped float texture holding ``levels`` (list of (H_L, W_L, C)), every level explicit.

    Wrap REPEAT on both axes; ``filter`` (min, mag) as GL enums; ``dtype`` ``f4`` (float32)
    or ``f2`` (half, for a bundle storing its pyramid as half: its values are exact halfs).
    The level sizes must be OpenGL's chain, ``max(1, floor(W / 2^L))`` down to 1x1
    (fourtex.core.levels).
    """
    h, w, nch = levels[0].shape
    np_type = np.float16 if dtype == "f2" else np.float32
    tex = ctx.texture((w, h), nch, np.ascontiguousarray(levels[0], np_type).tobytes(), dtype=dtype)
    tex.build_mipmaps(0, len(levels) - 1)  # allocates the chain; each level is overwritten below
    for L, lv in enumerate(levels):
        if lv.shape[:2] != (max(1, h >> L), max(1, w >> L)):
            raise ValueError(f"level {L} is {lv.shape[1]}x{lv.shape[0]}, OpenGL's chain needs "
                             f"{max(1, w >> L)}x{max(1, h >> L)}")
        tex.write(np.ascontiguousarray(lv, np_type).tobytes(), level=L)
    tex.repeat_x = tex.repeat_y = True
    tex.filter = filter
    return tex


@dataclass
class GLBundle:
    """A bundle's textures on one context and what the uniform block needs.

    Attributes
    ----------
    harsh, sets : moderngl.Texture
    width, height, levels, channels, angles, K, capacity, tpf : int
    counts : ndarray (rows,) int32
    max_rows : int
        ``FOURTEX_MAX_ROWS`` the program must be built with (>= rows, multiple of 4).
    version : int
        The layout version checked.
    """

    harsh: object
    sets: object
    width: int
    height: int
    levels: int
    channels: int
    angles: int
    K: int
    capacity: int
    tpf: int
    counts: np.ndarray
    max_rows: int
    version: int

    def release(self) -> None:
        self.harsh.release()
        self.sets.release()


def upload_bundle(ctx, data) -> GLBundle:
    """Upload a bundle (or in-memory pre-processing) after :func:`check_layout`."""
    version = check_layout(data)
    h, w, nch = data.levels[0].shape
    sets_type = _dtype(data, "freqsets")
    image = to_gpu_image(data.sets, np.float16 if sets_type == "f2" else np.float32)  # exactly freqsets.exr
    rows, texels = image.shape[:2]
    limit = int(ctx.info.get("GL_MAX_TEXTURE_SIZE", 16384))
    if texels > limit or rows > limit:
        raise FourtexError(f"frequency sets of {texels}x{rows} texels exceed GL_MAX_TEXTURE_SIZE {limit} "
                           "(store fewer frequencies per bin)", _name(data))
    if rows == 0:
        image = np.zeros((1, 1, 4), image.dtype)
    sets = ctx.texture((image.shape[1], image.shape[0]), 4, np.ascontiguousarray(image).tobytes(), dtype=sets_type)
    sets.filter = (_NEAREST, _NEAREST)
    harsh = upload_pyramid(ctx, data.levels, dtype=_dtype(data, "mip"))
    max_rows = max(DEFAULT_MAX_ROWS, -(-rows // 4) * 4)
    return GLBundle(harsh, sets, w, h, len(data.levels), nch, int(data.params.angles),
                    int(data.params.fourier_from_level), int(data.sets.capacity), texels_per_frequency(nch),
                    np.asarray(data.sets.count, np.int32), max_rows, version)


def uniform_block(glb: GLBundle, *, sigma: float, frequencies: int) -> bytes:
    """The std140 bytes of ``FourtexBundle`` for ``frequencies`` terms per set (capped at the capacity)."""
    head = np.zeros(12, np.int32)
    head[0:4] = glb.width, glb.height, glb.levels, glb.channels
    head[4:8] = glb.angles, glb.K, min(int(frequencies), glb.capacity), glb.tpf
    filt = np.array([sigma, 0.5 * sigma * sigma, 0.0, 0.0], np.float32)
    head[8:12] = filt.view(np.int32)
    counts = np.zeros(glb.max_rows, np.int32)
    counts[: glb.counts.shape[0]] = glb.counts
    return head.tobytes() + counts.tobytes()
