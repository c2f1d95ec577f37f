"""``gl-fourier`` on spline-scheme bundles: upload, uniform block and the deferred pass (docs/gpu.md, "Spline bundles").

:func:`fourtex.gpu.filters.sample_gl_fourier` hands a spline bundle (``data.spline`` set)
to :func:`sample_gl_spline`. The textures ``fourtex_spline.glsl`` reads are made from the
bundle as it is stored (docs/formats.md, "Spline bundles"): the B-spline coefficients of
every level (the periodic cubic B-spline prefilter of ``mip.exr``'s knot values), the
packed ``freqsets.exr``, a table of each bin's offset and count, and the responses
``R_L(k)`` per level and axis. Everything is uploaded once per bundle and context.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from fourtex.core.errors import FourtexError
from fourtex.formats.gpu_layout import texels_per_frequency
from fourtex.formats.spline_layout import row_layout, to_spline_image
from fourtex.gpu.context import build_program
from fourtex.gpu.source import shader_source
from fourtex.gpu.upload import MAX_SIZE, upload_pyramid
from fourtex.preprocess.spline import level_variances, response_tables, spline_coefficients

__all__ = ["GLSpline", "upload_spline", "spline_uniform_block", "sample_gl_spline", "spline_layout_version",
           "BIN_ROW", "MAX_LEVELS", "MAX_PROBES"]

#: Bins per row of the bin table (``FTXS_BIN_ROW``), levels and probes the uniform block holds.
BIN_ROW = 1024
MAX_LEVELS = 16
MAX_PROBES = 16
_NEAREST, _NEAREST_MIPMAP_NEAREST = 0x2600, 0x2700
_VERT = ("fullscreen.vert",)
_FRAG = ("fourtex_spline.glsl", "deferred_spline.frag")


def spline_layout_version() -> int:
    """``FOURTEX_SPLINE_LAYOUT_VERSION`` of ``fourtex_spline.glsl``: the spline manifest layout it reads."""
    m = re.search(r"^#define FOURTEX_SPLINE_LAYOUT_VERSION (\d+)\s*$", shader_source("fourtex_spline.glsl"), re.M)
    return int(m.group(1))


@dataclass
class GLSpline:
    """A spline bundle's textures on one context and what the uniform block needs."""

    coefs: object
    sets: object
    bins: object
    resp: object
    width: int
    height: int
    levels: int
    channels: int
    angles: int
    elongations: int
    tpf: int
    per_row: int
    most: int
    shift: float
    anisotropy: float
    probes: int
    variances: np.ndarray

    def release(self) -> None:
        for t in (self.coefs, self.sets, self.bins, self.resp):
            t.release()


def _name(data) -> str:
    path = getattr(data, "path", None)
    return str(path) if path is not None else "<in-memory pre-processing>"


def upload_spline(ctx, data) -> GLSpline:
    """Upload a spline bundle (or in-memory result); FourtexError for one the shader cannot read."""
    h, w, nch = data.levels[0].shape
    sp = data.spline
    if max(w, h) > MAX_SIZE:
        raise FourtexError(f"{w}x{h} is larger than the shader's exact phases allow ({MAX_SIZE})", _name(data))
    if len(data.levels) > MAX_LEVELS or sp.probes > MAX_PROBES:
        raise FourtexError(f"{len(data.levels)} levels or {sp.probes} probes exceed the shader's {MAX_LEVELS} and "
                           f"{MAX_PROBES}", _name(data))
    limit = int(ctx.info.get("GL_MAX_TEXTURE_SIZE", 16384))
    image = to_spline_image(data.sets)
    if max(image.shape[:2]) > limit or max(w, h) > limit:
        raise FourtexError(f"spline textures of {image.shape[1]}x{image.shape[0]} and {max(w, h)} texels exceed "
                           f"GL_MAX_TEXTURE_SIZE {limit}", _name(data))
    coefs = upload_pyramid(ctx, [spline_coefficients(lv) for lv in data.levels],
                           filter=(_NEAREST_MIPMAP_NEAREST, _NEAREST))
    sets = ctx.texture((image.shape[1], image.shape[0]), 4, np.ascontiguousarray(image).tobytes(), dtype="f4")
    nb = len(data.sets.bins)
    table = np.zeros((max(1, -(-nb // BIN_ROW)), BIN_ROW, 2), np.int32)
    flat = table.reshape(-1, 2)
    flat[:nb, 0] = data.sets.offsets[:-1]
    flat[:nb, 1] = data.sets.count
    bins = ctx.texture((BIN_ROW, table.shape[0]), 2, table.tobytes(), dtype="i4")
    rx, ry = response_tables(w, h, sp.gammas)
    side = max(w, h)
    resp_img = np.zeros((2 * len(data.levels), side), np.float32)
    resp_img[0::2, :w] = rx
    resp_img[1::2, :h] = ry
    resp = ctx.texture((side, resp_img.shape[0]), 1, resp_img.tobytes(), dtype="f4")
    for t in (sets, bins, resp):
        t.filter = (_NEAREST, _NEAREST)
    per_row, _ = row_layout(data.sets.entries)
    return GLSpline(coefs, sets, bins, resp, w, h, len(data.levels), nch, int(data.params.angles), int(sp.elongations),
                    texels_per_frequency(nch), per_row, int(data.sets.capacity), float(sp.lod_shift),
                    float(sp.anisotropy), int(sp.probes), level_variances(w, h, sp.gammas))


def spline_uniform_block(gls: GLSpline, *, sigma: float, frequencies: int) -> bytes:
    """The std140 bytes of ``FourtexSpline`` for ``frequencies`` terms per bin (capped at the largest bin)."""
    head = np.zeros(16, np.int32)
    head[0:4] = gls.width, gls.height, gls.levels, gls.channels
    head[4:8] = gls.angles, gls.elongations, min(int(frequencies), gls.most), gls.tpf
    head[8:12] = np.array([sigma, 0.5 * sigma * sigma, gls.shift, gls.anisotropy], np.float32).view(np.int32)
    head[12:16] = gls.probes, gls.per_row, 0, 0
    lv = np.zeros((MAX_LEVELS, 4), np.float32)
    lv[: gls.levels, :2] = gls.variances
    return head.tobytes() + lv.tobytes()


def _spline_on_gpu(texture, key, data, timings, on_gpu):
    def upload(ctx):
        return upload_spline(ctx, data), ctx.buffer(reserve=16 * 4 + 16 * MAX_LEVELS)

    return on_gpu(texture, ("spline", key), upload, timings)


# long: gl-fourier's checked arguments and fourtex.gpu.filters' three helpers, passed in (one-way import)
def sample_gl_spline(texture, key, data, s, t, J, *, sigma: float, frequencies: int | None, glsl: str,
                     timings: dict, deferred_pass, valid, on_gpu):
    """The spline scheme on the GPU (``fourtex_spline.glsl``); arguments already checked by ``gl-fourier``.

    ``key`` is the data's cache key (``fourier_source``). ``deferred_pass``, ``valid`` and
    ``on_gpu`` are :mod:`fourtex.gpu.filters`' deferred pass, row check and per-texture,
    per-context GL cache (passed in: that module imports this one).
    """
    gls, ubo = _spline_on_gpu(texture, key, data, timings, on_gpu)
    n_use = gls.most if frequencies is None else int(frequencies)
    program = build_program(_VERT, _FRAG, version=glsl)
    ubo.write(spline_uniform_block(gls, sigma=sigma, frequencies=n_use))
    ok = valid(s, t, J)
    out = np.zeros((s.shape[0], gls.channels))
    program["FourtexSpline"].binding = 1
    ubo.bind_to_uniform_block(1)
    res = deferred_pass(program, {"sps_coefs": gls.coefs, "sps_sets": gls.sets, "sps_bintab": gls.bins,
                                  "sps_resp": gls.resp}, (gls.width, gls.height), s[ok], t[ok], J[ok],
                        timings=timings)
    out[ok] = res[:, : gls.channels]
    return out
