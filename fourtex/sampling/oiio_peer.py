"""OpenImageIO peers for compare: ``maketx`` textures sampled by ``TextureSystem``.

:func:`build_tx` writes a texture's level 0 as a float32 OpenEXR and runs the
``maketx`` executable that ships with the OpenImageIO wheel
(``maketx -d float --wrap periodic --filter box``), caching the ``.tx`` by content
hash. :func:`sample_oiio` makes one ``TextureSystem.texture()`` call per pixel
(that is how a renderer uses it; it is also why it is slow from Python).

Coordinates and derivatives
---------------------------
OpenImageIO uses the same conventions as fourtex: texel ``x`` has its centre at
``s = (x + 0.5)/W`` and ``t`` runs down the image (row 0 near ``t = 0``), checked in
the tests. Coordinates are wrapped into [0, 1) in float64 before the float32 call,
so huge ``s`` lose nothing. ``J`` is in level-0 texels per pixel; OIIO wants
derivatives in (s, t) units per pixel:

    dsdx = k J[0,0] / W,  dsdy = k J[0,1] / W,  dtdx = k J[1,0] / H,  dtdy = k J[1,1] / H,
    k = 2 sigma.

OIIO treats its derivatives as the full pixel-to-pixel footprint (its filter spans
about one texel of the chosen level per derivative length, i.e. a ~1-pixel-wide
filter). A Gaussian of standard deviation sigma has a "diameter" 2 sigma by the
usual convention, so ``k = 2 sigma`` hands OIIO exactly the pixel-to-pixel
derivatives at the default ``sigma = 0.5`` and widens its filter in proportion
for larger sigma. fourtex's ``trilinear`` uses the same scaling, so
``trilinear`` vs ``oiio-trilinear`` differ only in OIIO's LOD rule
(``max(|ds|, |dt|)`` component widths with a linear-in-width level blend) and its
float32 arithmetic.

Modes: ``bilinear`` (no MIP, bilinear; derivatives ignored), ``trilinear``
(``MipMode.Trilinear``), ``aniso`` (``MipMode.Aniso``, ``anisotropic`` = 16 by
default: up to ``2*16 - 1`` bilinear probes along the major axis).
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import OpenImageIO as oiio

from fourtex.core.errors import FourtexError
from fourtex.sampling.filters.common import check_coords
from fourtex.sampling.footprint import wrap_unit

__all__ = ["find_maketx", "build_tx", "sample_oiio", "oiio_arguments", "OIIO_PEERS",
           "read_tx_levels", "MAKETX_ARGS"]

#: maketx options: float texels, periodic wrap, the box filter (maketx's default).
MAKETX_ARGS = ("-d", "float", "--wrap", "periodic", "--filter", "box")

_MODES = ("bilinear", "trilinear", "aniso")
_TS = None


def _oiio():

    return oiio


def find_maketx() -> str:
    """Path of the ``maketx`` executable (next to the Python interpreter, else PATH)."""
    exe = "maketx.exe" if os.name == "nt" else "maketx"
    here = Path(sys.executable).parent / exe
    if here.is_file():
        return str(here)
    found = shutil.which("maketx")
    if found:
        return found
    raise FourtexError("maketx executable not found next to the Python interpreter or on PATH",
                       "maketx")


def _default_cache_dir() -> Path:
    return Path(tempfile.gettempdir()) / "fourtex-tx"


def build_tx(texture_or_pixels, *, cache_dir=None) -> Path:
    """A ``maketx`` texture of the given level 0, built once per content.

    Parameters
    ----------
    texture_or_pixels : Texture or array_like (H, W, C)
        Linear-light texels; written as float32.
    cache_dir : path, optional
        Where ``<sha256>.tx`` files live (default ``$TMPDIR/fourtex-tx``).

    Returns
    -------
    Path of the ``.tx`` file.
    """
    oiio = _oiio()
    pixels = getattr(texture_or_pixels, "pixels", texture_or_pixels)
    p = np.asarray(pixels, dtype=np.float64)
    if p.ndim == 2:
        p = p[:, :, None]
    if p.ndim != 3 or not 1 <= p.shape[2] <= 4:
        raise ValueError(f"pixels must have shape (H, W, C) with 1..4 channels, got {p.shape}")
    if not np.isfinite(p).all():
        raise ValueError("pixels contain NaN or Inf; maketx would propagate them")
    p32 = np.ascontiguousarray(p, dtype=np.float32)
    h = hashlib.sha256()
    h.update(repr((p32.shape, MAKETX_ARGS, oiio.__version__)).encode())
    h.update(p32.tobytes())
    cache = Path(cache_dir) if cache_dir is not None else _default_cache_dir()
    cache.mkdir(parents=True, exist_ok=True)
    out = cache / f"{h.hexdigest()[:32]}.tx"
    if out.is_file():
        return out
    H, W, C = p32.shape
    with tempfile.TemporaryDirectory(dir=cache) as tmp:
        src = Path(tmp) / "level0.exr"
        img = oiio.ImageOutput.create(str(src))
        if img is None or not img.open(str(src), oiio.ImageSpec(W, H, C, "float")):
            raise FourtexError(f"cannot write temporary EXR: {oiio.geterror()}", src)
        img.write_image(p32)
        img.close()
        dst = Path(tmp) / "out.tx"
        run = subprocess.run([find_maketx(), *MAKETX_ARGS, str(src), "-o", str(dst)],
                             capture_output=True, text=True)
        if run.returncode != 0 or not dst.is_file():
            raise FourtexError(f"maketx failed: {run.stderr.strip() or run.stdout.strip()}", src)
        os.replace(dst, out)  # atomic: concurrent builders of the same content agree
    return out


def read_tx_levels(tx_path) -> list[np.ndarray]:
    """All MIP levels of a ``.tx`` file as (H_L, W_L, C) float64 arrays."""
    oiio = _oiio()
    inp = oiio.ImageInput.open(str(tx_path))
    if inp is None:
        raise FourtexError(f"cannot open: {oiio.geterror()}", tx_path)
    levels = []
    try:
        m = 0
        while inp.seek_subimage(0, m):
            levels.append(np.asarray(inp.read_image("float"), dtype=np.float64).reshape(
                inp.spec().height, inp.spec().width, inp.spec().nchannels))
            m += 1
    finally:
        inp.close()
    return levels


def _texture_system():
    global _TS
    if _TS is None:
        oiio = _oiio()
        _TS = oiio.TextureSystem(shared=False)
    return _TS


def _options(mode: str, anisotropic: int):
    oiio = _oiio()
    opt = oiio.TextureOpt()
    opt.swrap = oiio.Wrap.Periodic
    opt.twrap = oiio.Wrap.Periodic
    opt.interpmode = oiio.InterpMode.Bilinear
    opt.mipmode = {"bilinear": oiio.MipMode.NoMIP, "trilinear": oiio.MipMode.Trilinear,
                   "aniso": oiio.MipMode.Aniso}[mode]
    opt.anisotropic = int(anisotropic)
    return opt


def oiio_arguments(s, t, J, width: int, height: int, *, sigma: float = 0.5):
    """The ``texture()`` arguments of each row, as :func:`sample_oiio` passes them.

    Parameters
    ----------
    s, t : ndarray (N,) float64
        Normalised coordinates.
    J : ndarray (N, 2, 2) float64
        Footprint Jacobians in level-0 texels per pixel.
    width, height : int
        Level-0 size of the ``.tx`` in texels.
    sigma : float
        Pixel-filter standard deviation (derivatives are scaled by ``2 sigma``).

    Returns
    -------
    ok : ndarray (N,) bool
        Rows with finite s, t and J (the others are not looked up; their output is 0).
    args : tuple of six ndarray (N,) float64
        ``s, t, dsdx, dtdx, dsdy, dtdy`` in the order of ``texture()``'s arguments
        (coordinates wrapped into [0, 1]; invalid rows hold zeros). OpenImageIO
        receives them rounded to float32.
    """
    ok = np.isfinite(s) & np.isfinite(t) & np.isfinite(J).all(axis=(1, 2))
    k = 2.0 * sigma
    Jz = np.where(ok[:, None, None], J, 0.0)
    return ok, (np.where(ok, wrap_unit(s), 0.0), np.where(ok, wrap_unit(t), 0.0),
                k * Jz[:, 0, 0] / width, k * Jz[:, 1, 0] / height,
                k * Jz[:, 0, 1] / width, k * Jz[:, 1, 1] / height)


def sample_oiio(tx_path, s, t, J, *, mode: str = "trilinear", sigma: float = 0.5,
                anisotropic: int = 16) -> np.ndarray:
    """OpenImageIO ``TextureSystem`` lookups, one ``texture()`` call per pixel.

    Parameters
    ----------
    tx_path : path
        A texture from :func:`build_tx`.
    s, t : array_like (N,)
        Normalised coordinates (wrapped into [0, 1) in float64 first).
    J : array_like (N, 2, 2)
        Footprint Jacobians in level-0 texels per pixel (converted as in the module
        docstring).
    mode : {"bilinear", "trilinear", "aniso"}
    sigma : float
        Pixel-filter standard deviation; derivatives are scaled by ``2 sigma``.
    anisotropic : int
        OIIO's maximum anisotropy for ``aniso``.

    Returns
    -------
    ndarray (N, C) float64; rows with non-finite s, t or J are 0.
    """
    if mode not in _MODES:
        raise ValueError(f"mode must be one of {', '.join(_MODES)}, got {mode!r}")
    sigma = float(sigma)
    if not (np.isfinite(sigma) and sigma > 0):
        raise ValueError(f"sigma must be a positive finite number of pixels, got {sigma!r}")
    s, t, J = check_coords(s, t, J)
    oiio = _oiio()
    path = str(tx_path)
    ts = _texture_system()
    spec = ts.imagespec(path)
    if spec is None or spec.width == 0:
        raise FourtexError(f"TextureSystem cannot read it: {ts.geterror()}", path)
    W, H, C = spec.full_width, spec.full_height, spec.nchannels
    ok, args = oiio_arguments(s, t, J, W, H, sigma=sigma)
    ss, tt, dsdx, dtdx, dsdy, dtdy = (a.tolist() for a in args)
    okl = ok.tolist()
    opt = _options(mode, anisotropic)
    tex = ts.texture
    zero = (0.0,) * C
    rows = [tex(path, opt, ss[n], tt[n], dsdx[n], dtdx[n], dsdy[n], dtdy[n], C) if okl[n]
            else zero for n in range(len(okl))]
    del oiio
    return np.asarray(rows, dtype=np.float64).reshape(len(okl), C)


def _peer(mode: str):
    def fn(texture, s, t, J, *, sigma: float = 0.5, precision: str = "float64",
           anisotropic: int = 16, cache_dir=None):
        """OpenImageIO peer with the common filter signature (precision is ignored:
        OIIO always computes in float32)."""
        return sample_oiio(build_tx(texture, cache_dir=cache_dir), s, t, J, mode=mode,
                           sigma=sigma, anisotropic=anisotropic)

    fn.__name__ = f"oiio_{mode}"
    return fn


#: Peers with the common filter signature ``fn(texture, s, t, J, *, sigma, precision)``.
OIIO_PEERS = {f"oiio-{m}": _peer(m) for m in _MODES}
