"""Generate fourtex's sample textures, deterministically.

Usage::

    python samples/make_samples.py [OUT_DIR]     # default: samples/textures next to this file

Every texture is procedural, built from seeded numpy randomness only (one
``numpy.random.Generator`` per texture, seeded from ``SEED`` and the texture's
name, so changing one texture never changes another). Re-running the script
produces the same pixel values; ``tests/test_samples.py`` checks this against
the committed files. All textures tile (wrap = repeat, docs/design.md §1): noise is
shaped in the Fourier domain of the texture's own size, and every geometric
pattern has a period that divides the texture size.

Files (8- and 16-bit files hold sRGB-encoded code values, as painted textures do)

==========================  ===========  =============================================
file                        size         content (kind from the thesis's test set)
==========================  ===========  =============================================
brick.png                   256x256 RGB  running-bond brick wall, 64x32 bricks, mortar
fence.png                   256x256 RGB  horizontal fence slats with wood grain (stripes)
text.png                    256x256 RGB  lines of procedural glyphs (text-like)
grass.png                   256x256 RGB  fractal + blade noise (near-random spectrum)
hex.png                     256x256 RGB  hexagonal tiles with grout
metal.png                   256x256 RGB  brushed metal (very anisotropic noise)
zoneplate.png               256x256 Y    zone plate with an analytic spectrum (below)
rock_383x191.png            383x191 RGB  fractal rock with cracks (both sizes prime)
extra/marble_16bit.tif      160x96 RGB   16-bit marble (smooth gradients)
extra/lava_hdr.exr          128x128 RGB  float32 *linear* lava, values 1e-4 .. ~1e2
extra/leaves_rgba.png       128x128 RGBA leaves with soft, varying (straight) alpha
==========================  ===========  =============================================

Zone plate
----------
With ``N = 256`` and texel indices ``x, y`` in ``0 .. N-1`` the stored code values are
``round(255 * Z)`` with

    Z(x, y) = 1/2 + 1/2 * cos(pi * ((x - N/2)^2 + (y - N/2)^2) / N)

(``cos(pi r^2 / R)`` with ``R = N``, centred at texel (128, 128)). Its local
frequency at radius ``r`` is ``r / N`` cycles per texel: Nyquist (0.5) is reached
at the mid-points of the edges, and the corners fold back. Because ``N`` is even,
the chirp is exactly N-periodic and its DFT (numpy convention, any integer
representatives ``kx, ky``) is real and known in closed form (a Gauss sum):

    DFT2(Z)[ky, kx] = (N^2 / 2) * [k = 0]
                      + (N / 2) * (-1)^(kx + ky) * sin(pi * (kx^2 + ky^2) / N)

so every frequency of the texture is present, with amplitude |sin| of a chirp in
``k``. Read it with ``read_image(path, colorspace="linear")`` to get ``Z`` itself
(to 8-bit quantisation, error <= 1/510); the default sRGB decoding gives a
monotone remapping of it instead.
"""

from __future__ import annotations

import sys
import zlib
from pathlib import Path

import numpy as np
import OpenImageIO as oiio

from fourtex.io.atomic import atomic_path
from fourtex.io.images import write_image

SEED = 2008  # the thesis's year; every texture derives its own stream from it

# Relative paths; other fourtex code refers to these exact names.
FILES = (
    "brick.png", "fence.png", "text.png", "grass.png", "hex.png", "metal.png",
    "zoneplate.png", "rock_383x191.png",
    "extra/marble_16bit.tif", "extra/lava_hdr.exr", "extra/leaves_rgba.png",
)


# --------------------------------------------------------------------------- helpers

def _rng(name: str) -> np.random.Generator:
    # crc32 of the name: a stable per-texture stream (Python's hash() is salted).
    return np.random.default_rng([SEED, zlib.crc32(name.encode())])


def _freqs(h: int, w: int) -> tuple[np.ndarray, np.ndarray]:
    """(fy, fx) in cycles per texel on the rfft2 grid of an (h, w) texture."""
    fy = np.fft.fftfreq(h)[:, None]
    fx = np.fft.rfftfreq(w)[None, :]
    return fy, fx


def _shaped_noise(rng: np.random.Generator, h: int, w: int, gain) -> np.ndarray:
    """Periodic noise: white Gaussian noise with its spectrum multiplied by ``gain(fy, fx)``.

    The result has zero mean and unit standard deviation, shape (h, w).
    """
    white = rng.standard_normal((h, w))
    fy, fx = _freqs(h, w)
    g = np.asarray(gain(fy, fx), dtype=np.float64) * np.ones_like(fy * fx)
    g[0, 0] = 0.0
    n = np.fft.irfft2(np.fft.rfft2(white) * g, s=(h, w))
    return (n - n.mean()) / n.std()


def _fractal(rng, h, w, beta=1.0, f0=None):
    """1/f^beta amplitude noise; ``f0`` (cycles/texel) flattens it below that frequency."""
    f0 = f0 if f0 is not None else 1.0 / max(h, w)

    def gain(fy, fx):
        f = np.sqrt(fx * fx + fy * fy)
        return 1.0 / np.maximum(f, f0) ** beta

    return _shaped_noise(rng, h, w, gain)


def _streaks(rng, h, w, sx, sy):
    """Anisotropic Gaussian-spectrum noise: spectral widths ``sx``, ``sy`` (cycles/texel)."""
    return _shaped_noise(rng, h, w, lambda fy, fx: np.exp(-0.5 * ((fx / sx) ** 2 + (fy / sy) ** 2)))


def _mix(a, b, t):
    """Blend colours ``a`` -> ``b`` by ``t`` (H, W) in [0, 1]; returns (H, W, 3)."""
    t = np.clip(t, 0.0, 1.0)[..., None]
    return np.asarray(a) * (1.0 - t) + np.asarray(b) * t


def _codes(encoded: np.ndarray, bits: int = 8) -> np.ndarray:
    """Quantise encoded values in [0, 1] to integer code values."""
    top = (1 << bits) - 1
    dtype = np.uint8 if bits == 8 else np.uint16
    return np.clip(np.rint(np.asarray(encoded) * top), 0, top).astype(dtype)


# ------------------------------------------------------------------------- textures

def brick() -> np.ndarray:
    """Running-bond brick: 64x32 texel bricks (4 across, 8 rows), 4-texel mortar."""
    rng = _rng("brick")
    h = w = 256
    bw, bh, m = 64, 32, 4
    y, x = np.mgrid[0:h, 0:w]
    y = (y + m // 2) % h  # mortar lines straddle the tile edges, as they would on a wall
    row = y // bh
    xs = (x + m // 2 + (row % 2) * (bw // 2)) % w  # every other row is offset by half a brick
    col = xs // bw
    lx, ly = xs % bw, y % bh
    # Distance (texels) from the mortar, inside a brick: for the bevel shading.
    dx = np.minimum(lx - m + 0.5, bw - 0.5 - lx)
    dy = np.minimum(ly - m + 0.5, bh - 0.5 - ly)
    d = np.minimum(dx, dy)
    mortar = d < 0
    tint = rng.normal(0.0, 1.0, size=(h // bh, w // bw, 3))
    base = np.array([0.62, 0.30, 0.22]) + tint[row, col] * np.array([0.05, 0.035, 0.03])
    grain = _fractal(rng, h, w, beta=0.9)
    speck = _fractal(rng, h, w, beta=0.3)
    brick_rgb = base * (1.0 + 0.07 * grain[..., None] + 0.04 * speck[..., None])
    brick_rgb *= (1.0 - 0.22 * np.exp(-np.maximum(d, 0.0) / 1.5))[..., None]
    mortar_rgb = np.array([0.74, 0.71, 0.66]) * (1.0 + 0.06 * speck[..., None])
    rgb = np.where(mortar[..., None], mortar_rgb, brick_rgb)
    return _codes(rgb)


def fence() -> np.ndarray:
    """Horizontal slats (period 32, 4-texel dark gaps) on two vertical battens, with grain."""
    rng = _rng("fence")
    h = w = 256
    y, x = np.mgrid[0:h, 0:w]
    period, gap = 32, 4
    ly = y % period
    slat = y // period
    tint = rng.normal(0.0, 1.0, size=(h // period, 3)) * np.array([0.04, 0.03, 0.02])
    grain = _streaks(rng, h, w, sx=0.006, sy=0.12)      # long along x: wood grain
    knots = _fractal(rng, h, w, beta=1.4)
    wood = np.array([0.58, 0.42, 0.26]) + tint[slat]
    wood = wood * (1.0 + 0.10 * grain[..., None] + 0.04 * knots[..., None])
    # Rounded slat edges: darker towards the gaps.
    edge = np.minimum(ly - gap + 0.5, period - 0.5 - ly)
    wood *= (1.0 - 0.25 * np.exp(-np.maximum(edge, 0.0) / 2.0))[..., None]
    # Battens behind the slats, seen through the gaps (period 128 in x).
    batten = ((x + 40) % 128) < 14
    gap_rgb = np.where(batten[..., None], np.array([0.30, 0.22, 0.14]), np.array([0.08, 0.07, 0.05]))
    rgb = np.where((ly < gap)[..., None], gap_rgb, wood)
    return _codes(rgb)


# 14-segment-like strokes in a glyph box of 6 x 9 texels: (x0, y0, x1, y1).
_STROKES = (
    (0, 0, 5, 0), (0, 4, 5, 4), (0, 8, 5, 8),          # top, middle, bottom
    (0, 0, 0, 4), (0, 4, 0, 8), (5, 0, 5, 4), (5, 4, 5, 8),  # sides
    (2.5, 0, 2.5, 4), (2.5, 4, 2.5, 8),                # centre verticals
    (0, 0, 2.5, 4), (5, 0, 2.5, 4), (0, 8, 2.5, 4), (5, 8, 2.5, 4),  # diagonals
    (0, 8, 5, 0),
)


def text() -> np.ndarray:
    """Dark procedural glyphs on paper: 32 x 16 cells of 8 x 16 texels, words and spaces.

    Glyphs are random sets of 2-5 strokes of a 14-segment cell, drawn at 4x and
    box-filtered (anti-aliased); no font file is involved, so it is the same everywhere.
    """
    rng = _rng("text")
    h = w = 256
    cw, ch, ss = 8, 16, 4
    alphabet = []
    for _ in range(40):
        k = int(rng.integers(2, 6))
        alphabet.append(sorted(rng.choice(len(_STROKES), size=k, replace=False).tolist()))
    cover = np.zeros((h * ss, w * ss), dtype=bool)
    ts = np.linspace(0.0, 1.0, 64)
    for line in range(h // ch):
        col = 0
        while col < w // cw:
            word = int(rng.integers(2, 9))
            for c in range(col, min(col + word, w // cw)):
                ox, oy = c * cw + 1, line * ch + 4  # glyph box origin (texels)
                for s in alphabet[int(rng.integers(len(alphabet)))]:
                    x0, y0, x1, y1 = _STROKES[s]
                    px = ((ox + x0 + (x1 - x0) * ts) * ss).astype(np.int64)
                    py = ((oy + y0 + (y1 - y0) * ts) * ss).astype(np.int64)
                    for dy in range(ss):      # a stroke is one texel thick
                        for dx in range(ss):
                            cover[(py + dy) % (h * ss), (px + dx) % (w * ss)] = True
            col += word + 1
    ink = cover.reshape(h, ss, w, ss).mean(axis=(1, 3))
    paper = np.array([0.93, 0.91, 0.85]) * (1.0 + 0.025 * _fractal(rng, h, w, beta=0.8)[..., None])
    rgb = paper * (1.0 - ink[..., None]) + np.array([0.08, 0.08, 0.13]) * ink[..., None]
    return _codes(rgb)


def grass() -> np.ndarray:
    """Grass: fractal clumps plus vertical blade streaks; a broad, near-random spectrum."""
    rng = _rng("grass")
    h = w = 256
    clumps = _fractal(rng, h, w, beta=1.0)
    blades = _streaks(rng, h, w, sx=0.25, sy=0.03)       # long along y
    fine = _fractal(rng, h, w, beta=0.2)
    t = 0.5 + 0.16 * clumps + 0.14 * blades + 0.08 * fine
    rgb = _mix(np.array([0.08, 0.22, 0.04]), np.array([0.56, 0.72, 0.24]), t)
    return _codes(rgb)


def hex_tiles() -> np.ndarray:
    """Hexagonal tiles: Voronoi cells of the lattice (32, 0), (16, 25.6) on the 256 torus."""
    rng = _rng("hex")
    h = w = 256
    a1 = np.array([32.0, 0.0])
    a2 = np.array([16.0, 25.6])  # 10 rows fit 256; 10 * 16 = 5 * 32, so the lattice tiles
    pts = np.array([i * a1 + j * a2 for j in range(10) for i in range(8)]) % [w, h]
    y, x = np.mgrid[0:h, 0:w] + 0.5
    d1 = np.full((h, w), np.inf)
    d2 = np.full((h, w), np.inf)
    cell = np.zeros((h, w), dtype=np.int64)
    for idx, (px, py) in enumerate(pts):
        ddx = (x - px + w / 2) % w - w / 2  # periodic offsets
        ddy = (y - py + h / 2) % h - h / 2
        d = np.hypot(ddx, ddy)
        closer = d < d1
        d2 = np.where(closer, d1, np.minimum(d2, d))
        cell = np.where(closer, idx, cell)
        d1 = np.where(closer, d, d1)
    palette = np.array([[0.70, 0.36, 0.24], [0.88, 0.84, 0.74], [0.34, 0.40, 0.46], [0.62, 0.58, 0.40]])
    colour = palette[rng.integers(len(palette), size=len(pts))]
    colour *= 1.0 + rng.normal(0.0, 0.04, size=(len(pts), 1))
    edge = d2 - d1                      # about twice the distance to the cell border
    surface = 1.0 + 0.04 * _fractal(rng, h, w, beta=0.7)
    tile = colour[cell] * surface[..., None]
    tile *= (1.0 - 0.2 * np.exp(-np.maximum(edge - 2.5, 0.0) / 2.0))[..., None]
    grout = np.array([0.45, 0.44, 0.42]) * surface[..., None]
    rgb = np.where((edge < 2.5)[..., None], grout, tile)
    return _codes(rgb)


def metal() -> np.ndarray:
    """Brushed metal: noise stretched along x, a soft sheen and a few wrapped scratches."""
    rng = _rng("metal")
    h = w = 256
    brush = _streaks(rng, h, w, sx=0.004, sy=0.35)
    fine = _fractal(rng, h, w, beta=0.0)
    y, x = np.mgrid[0:h, 0:w]
    sheen = np.cos(2.0 * np.pi * (y / h + x / w))  # one diagonal cycle per tile: periodic
    v = 0.60 + 0.05 * brush + 0.012 * fine + 0.06 * sheen
    scratch = np.zeros((h, w))
    for _ in range(6):
        x0, y0 = rng.uniform(0, w), rng.uniform(0, h)
        slope = rng.uniform(-0.15, 0.15)
        length = rng.uniform(40, 120)
        xs = x0 + np.arange(int(length))
        ys = y0 + slope * (xs - x0)
        scratch[ys.astype(np.int64) % h, xs.astype(np.int64) % w] = 1.0
    v = v + 0.12 * scratch
    rgb = v[..., None] * np.array([0.98, 1.0, 1.04])
    return _codes(rgb)


def zoneplate() -> np.ndarray:
    """Zone plate ``1/2 + 1/2 cos(pi ((x - N/2)^2 + (y - N/2)^2) / N)``, N = 256 (see module doc)."""
    n = 256
    y, x = np.mgrid[0:n, 0:n].astype(np.float64)
    # Reduce the phase modulo 2 N before scaling: exact integers, no large arguments.
    q = ((x - n / 2) ** 2 + (y - n / 2) ** 2) % (2 * n)
    return _codes(0.5 + 0.5 * np.cos(np.pi * q / n))


def rock() -> np.ndarray:
    """Rock, 383 x 191 (both prime): fractal grey-brown with dark ridged cracks."""
    rng = _rng("rock")
    h, w = 191, 383
    body = _fractal(rng, h, w, beta=1.2)
    detail = _fractal(rng, h, w, beta=0.5)
    ridge = np.abs(_fractal(rng, h, w, beta=1.6, f0=1.0 / 64))
    crack = np.exp(-((ridge / 0.08) ** 2))
    t = 0.5 + 0.18 * body + 0.06 * detail
    rgb = _mix(np.array([0.30, 0.27, 0.24]), np.array([0.72, 0.66, 0.58]), t)
    rgb *= (1.0 - 0.6 * crack)[..., None]
    return _codes(rgb)


def marble() -> np.ndarray:
    """16-bit marble, 160 x 96: smooth veins from a turbulent sine (gradients need 16 bits)."""
    rng = _rng("marble")
    h, w = 96, 160
    y, x = np.mgrid[0:h, 0:w]
    turb = _streaks(rng, h, w, sx=0.03, sy=0.03)  # smooth, low-frequency turbulence
    phase = 2.0 * np.pi * (2 * x / w + y / h) + 1.4 * turb  # periodic: integer cycles
    vein = (0.5 + 0.5 * np.sin(phase)) ** 4
    rgb = _mix(np.array([0.92, 0.91, 0.88]), np.array([0.30, 0.36, 0.33]), vein)
    return _codes(rgb, bits=16)


def lava() -> np.ndarray:
    """Float32 linear lava, 128 x 128: dark crust (~1e-4..0.05) and glowing cracks (up to ~1e2)."""
    rng = _rng("lava")
    h = w = 128
    ridge = np.abs(_fractal(rng, h, w, beta=1.5, f0=1.0 / 32))
    glow = np.exp(-((ridge / 0.12) ** 2))
    crust = 0.012 * np.exp(1.2 * _fractal(rng, h, w, beta=0.8))
    emit = 80.0 * glow ** 3
    rgb = crust[..., None] * np.array([1.0, 0.9, 0.85]) + emit[..., None] * np.array([1.0, 0.32, 0.04])
    return np.maximum(rgb, 1e-4).astype(np.float32)


def leaves() -> np.ndarray:
    """RGBA 128 x 128, straight alpha: soft leaves (alpha 0..1) over a translucent veil."""
    rng = _rng("leaves")
    h = w = 128
    y, x = np.mgrid[0:h, 0:w] + 0.5
    alpha = 0.3 * (0.5 + 0.5 * np.cos(2.0 * np.pi * x / w))  # a faint veil, alpha 0..0.3
    rgb = np.zeros((h, w, 3)) + np.array([0.55, 0.60, 0.35])
    for _ in range(14):
        cx, cy = rng.uniform(0, w), rng.uniform(0, h)
        ang = rng.uniform(0, np.pi)
        a, b = rng.uniform(14, 26), rng.uniform(5, 10)
        dx = (x - cx + w / 2) % w - w / 2
        dy = (y - cy + h / 2) % h - h / 2
        u = dx * np.cos(ang) + dy * np.sin(ang)
        v = -dx * np.sin(ang) + dy * np.cos(ang)
        r = np.sqrt((u / a) ** 2 + (v / b) ** 2)
        cover = np.clip((1.0 - r) * 4.0, 0.0, 1.0)           # soft rim
        colour = np.array([0.20, 0.45, 0.10]) * rng.uniform(0.7, 1.3) + np.array([0.0, 0.1, 0.0]) * (
            np.abs(v) < 0.8)[..., None]                        # a lighter midrib
        rgb = rgb * (1.0 - cover[..., None]) + colour * cover[..., None]
        alpha = alpha * (1.0 - cover) + cover * 1.0
    rgba = np.concatenate([rgb, alpha[..., None]], axis=2)
    rgba[alpha <= 0.0, :3] = 0.0
    return _codes(rgba)


_GENERATORS = {
    "brick.png": brick, "fence.png": fence, "text.png": text, "grass.png": grass,
    "hex.png": hex_tiles, "metal.png": metal, "zoneplate.png": zoneplate,
    "rock_383x191.png": rock, "extra/marble_16bit.tif": marble,
    "extra/lava_hdr.exr": lava, "extra/leaves_rgba.png": leaves,
}


# ----------------------------------------------------------------------------- I/O

def generate(names=FILES) -> dict[str, np.ndarray]:
    """Pixel arrays of the samples, keyed by relative path.

    Integer arrays (uint8 / uint16, shape (H, W) or (H, W, C)) are the stored
    code values (sRGB-encoded, straight alpha); the EXR is float32 linear.
    """
    return {name: _GENERATORS[name]() for name in names}


def write_samples(out_dir) -> list[Path]:
    """Generate every sample into ``out_dir`` (atomic writes); returns the paths written."""
    out_dir = Path(out_dir)
    written = []
    for name, px in generate().items():
        path = out_dir / name
        if px.dtype == np.float32:
            write_image(path, px, encoding="linear", dtype="float")
        else:
            _write_codes(path, px)
        written.append(path)
    return written


def _write_codes(path: Path, codes: np.ndarray) -> None:
    """Store integer code values as they are (no colour conversion), atomically."""
    px = codes if codes.ndim == 3 else codes[:, :, None]
    h, w, nch = px.shape
    spec = oiio.ImageSpec(w, h, nch, "uint8" if px.dtype == np.uint8 else "uint16")
    spec.attribute("oiio:ColorSpace", "sRGB")
    if path.suffix == ".png":
        spec.attribute("png:compressionLevel", 9)
    else:
        spec.attribute("compression", "zip")
    if nch == 4:
        spec.alpha_channel = 3
        spec.attribute("oiio:UnassociatedAlpha", 1)  # the codes hold straight alpha
    with atomic_path(path) as tmp:
        out = oiio.ImageOutput.create(str(tmp))
        if out is None or not out.open(str(tmp), spec):
            raise OSError(f"{path}: cannot open for writing ({oiio.geterror()})")
        try:
            if not out.write_image(np.ascontiguousarray(px)):
                raise OSError(f"{path}: write failed ({out.geterror()})")
        finally:
            out.close()


def read_codes(path) -> np.ndarray:
    """Stored values of a sample file in their native type (integers or float32), (H, W, C)."""
    config = oiio.ImageSpec()
    config.attribute("oiio:UnassociatedAlpha", 1)  # straight alpha as stored, not premultiplied
    inp = oiio.ImageInput.open(str(path), config)
    if inp is None:
        raise OSError(f"{path}: {oiio.geterror()}")
    try:
        spec = inp.spec()
        cfg = {oiio.UINT8: "uint8", oiio.UINT16: "uint16"}.get(spec.format.basetype, "float")
        data = inp.read_image(0, 0, 0, spec.nchannels, cfg)
    finally:
        inp.close()
    return np.asarray(data).reshape(spec.height, spec.width, spec.nchannels)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    out = Path(argv[0]) if argv else Path(__file__).resolve().parent / "textures"
    paths = write_samples(out)
    total = sum(p.stat().st_size for p in paths)
    for p in paths:
        print(f"{p.stat().st_size:>9,d}  {p}")
    print(f"{total:>9,d}  total bytes")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
