"""The bundle on disk: ``<stem>.ftex/`` with ``manifest.json``, ``mip.exr`` and ``freqsets.exr``.

- ``mip.exr``: the harsh pyramid as a tiled, MIP-mapped float32 OpenEXR
  ("Plain Texture", periodic wrap, level sizes rounded down), which
  OpenImageIO's TextureSystem opens directly.
- ``freqsets.exr``: the frequency sets in the GPU layout of docs/design.md §5
  (float32 RGBA, one row per bin; the manifest says which row is which bin).
- ``manifest.json``: everything needed to interpret and to reproduce the bundle.

Bundles are written into a temporary sibling folder and renamed into place, so
an interrupted or failed run never leaves a half-written bundle.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import OpenImageIO as oiio

from fourtex import __version__
from fourtex.core.errors import FourtexError
from fourtex.core.params import PreprocessParams
from fourtex.formats.gpu_layout import FrequencySets, from_gpu_image, texels_per_frequency, to_gpu_image
from fourtex.io.atomic import atomic_dir

FORMAT_NAME = "fourtex-bundle"
FORMAT_VERSION = 1
TILE = 64
_CHANNEL_NAMES = {1: ["Y"], 2: ["Y", "A"], 3: ["R", "G", "B"], 4: ["R", "G", "B", "A"]}


@dataclass
class Bundle:
    """A bundle read back from disk (:func:`load_bundle`).

    Attributes
    ----------
    path : Path
    manifest : dict
    levels : list of ndarray (H_L, W_L, C) float64
        The harsh MIP pyramid (stored as float32), level 0 first.
    sets : FrequencySets
        Coefficients as stored (float32 precision).
    params : PreprocessParams
        The pre-processing parameters (``frequencies`` None means all).
    sbm_path : Path or None
        The Super Bump Mapping file of a normal-map bundle.
    """

    path: Path
    manifest: dict
    levels: list
    sets: FrequencySets
    params: PreprocessParams
    sbm_path: Path | None = None
    timings: dict = field(default_factory=dict)

    @property
    def width(self) -> int:
        return self.manifest["width"]

    @property
    def height(self) -> int:
        return self.manifest["height"]

    @property
    def channels(self) -> int:
        return self.manifest["channels"]

    @property
    def alpha_channel(self) -> int:
        return self.manifest["alpha_channel"]


def build_manifest(result, *, source: dict) -> dict:
    """The manifest of a pre-processed texture (docs/design.md §5 memory figures included).

    ``source`` carries ``path``, ``sha256``, ``colorspace``, ``alpha`` and ``format``.
    """
    sets = result.sets
    gpu_shape = (len(sets.bins), sets.capacity * texels_per_frequency(result.channels))
    shapes = [lv.shape[:2] for lv in result.levels]
    params = result.params.to_dict()
    return {
        "format": FORMAT_NAME,
        "format_version": FORMAT_VERSION,
        "tool": f"fourtex {__version__}",
        "source": source,
        "width": result.width,
        "height": result.height,
        "channels": result.channels,
        "alpha_channel": result.alpha_channel,
        "params": params,
        "levels": [{"level": i, "width": w, "height": h} for i, (h, w) in enumerate(shapes)],
        "freqsets": {
            "layout": "float32 RGBA; per frequency texels: (kx, ky, Re0, Im0), (Re1, Im1, Re2, Im2), ...",
            "texels_per_frequency": texels_per_frequency(result.channels),
            "capacity": sets.capacity,
            "image_size": [gpu_shape[1], gpu_shape[0]],
            "bins": [{"row": r, "angle_sector": a, "level": L, "sub_level": S, "count": int(sets.count[r])}
                     for r, (a, L, S) in enumerate(sets.bins)],
        },
        "memory": memory_report(shapes, gpu_shape, result.channels),
        "files": {"mip": "mip.exr", "freqsets": "freqsets.exr"},
    }


def memory_report(levels_shapes: list, sets_shape: tuple, channels: int) -> dict:
    """Bytes and multiples of the original (float32 storage of both; docs/design.md §5).

    Parameters
    ----------
    levels_shapes : list of (H_L, W_L)
    sets_shape : (rows, texels)
        Shape of the GPU frequency image (4 floats a texel).
    channels : int
    """
    base = levels_shapes[0][0] * levels_shapes[0][1] * channels * 4
    mip = sum(h * w for h, w in levels_shapes) * channels * 4
    sets = sets_shape[0] * sets_shape[1] * 4 * 4
    return {
        "original_bytes": base,
        "mip_bytes": mip,
        "sets_bytes": sets,
        "mip_multiple": mip / base,
        "sets_multiple": sets / base,
        "total_multiple": (mip + sets) / base,
    }


#: EXR compressions offered for bundles. Float32 texels of real textures compress
#: poorly: zip level 1 saves about 20% of the bytes for about 3x the write time of
#: ``none`` (measured on 1024x1024 RGB: 0.22 s / 13.1 MB versus 0.07 s / 16.4 MB).
COMPRESSIONS = ("zip:1", "zip", "none", "rle", "piz")
DEFAULT_COMPRESSION = "zip:1"


def write_mip_exr(path, levels: list, *, compression: str = DEFAULT_COMPRESSION) -> None:
    """Write levels as one tiled, MIP-mapped float32 EXR (TextureSystem-ready)."""
    nch = levels[0].shape[2]
    out = oiio.ImageOutput.create(str(path))
    if out is None:
        raise FourtexError(f"cannot create EXR writer ({oiio.geterror()})", str(path))
    try:
        for i, lv in enumerate(levels):
            spec = oiio.ImageSpec(lv.shape[1], lv.shape[0], nch, "float")
            spec.tile_width = spec.tile_height = TILE
            spec.channelnames = tuple(_CHANNEL_NAMES[nch])
            if nch in (2, 4):
                spec.alpha_channel = nch - 1
            spec.attribute("textureformat", "Plain Texture")
            spec.attribute("wrapmodes", "periodic,periodic")
            spec.attribute("compression", compression)
            spec.attribute("DateTime", "")  # no timestamp: same input, same bytes
            spec.attribute("openexr:roundingmode", 0)  # ROUND_DOWN: W_L = floor(W / 2^L)
            mode = "create" if i == 0 else "appendmiplevel"
            if not out.open(str(path), spec, mode) or not out.write_image(np.ascontiguousarray(lv, np.float32)):
                raise FourtexError(f"EXR write failed ({out.geterror()})", str(path))
    finally:
        out.close()


def write_plain_exr(path, image: np.ndarray, channel_names=("R", "G", "B", "A"), *,
                    compression: str = DEFAULT_COMPRESSION) -> None:
    if image.size == 0:  # no bins (a texture whose only level is below K): one zero texel
        image = np.zeros((1, 1, image.shape[2]), np.float32)
    h, w, nch = image.shape
    spec = oiio.ImageSpec(w, h, nch, "float")
    spec.channelnames = tuple(channel_names[:nch])
    spec.attribute("compression", compression)
    spec.attribute("DateTime", "")
    out = oiio.ImageOutput.create(str(path))
    try:
        if not out.open(str(path), spec) or not out.write_image(np.ascontiguousarray(image, np.float32)):
            raise FourtexError(f"EXR write failed ({out.geterror()})", str(path))
    finally:
        out.close()


def write_bundle(result, bundle_dir, *, source: dict, extra_files: dict | None = None,
                 identity: dict | None = None, compression: str = DEFAULT_COMPRESSION) -> dict:
    """Write a bundle atomically; returns the manifest.

    ``extra_files`` maps a file name inside the bundle to a callable
    ``writer(path)`` (used for the SBM file of normal maps); the manifest lists them.
    """
    bundle_dir = Path(bundle_dir)
    manifest = build_manifest(result, source=source)
    if identity is not None:
        manifest["identity"] = identity  # what an incremental run compares
    with atomic_dir(bundle_dir) as tmp:
        write_mip_exr(tmp / "mip.exr", result.levels, compression=compression)
        gpu = to_gpu_image(result.sets)
        write_plain_exr(tmp / "freqsets.exr", gpu, compression=compression)
        for name, writer in (extra_files or {}).items():
            writer(tmp / name)
            manifest["files"][Path(name).stem] = name
        (tmp / "manifest.json").write_text(json.dumps(manifest, indent=1) + "\n")
    return manifest


def read_manifest(bundle_dir) -> dict:
    path = Path(bundle_dir) / "manifest.json"
    try:
        manifest = json.loads(path.read_text())
    except FileNotFoundError:
        raise FourtexError("not a fourtex bundle (no manifest.json)", str(bundle_dir)) from None
    except (OSError, json.JSONDecodeError) as e:
        raise FourtexError(f"unreadable manifest ({e})", str(path)) from None
    if manifest.get("format") != FORMAT_NAME:
        raise FourtexError(f"not a fourtex bundle (format {manifest.get('format')!r})", str(path))
    if manifest.get("format_version", 0) > FORMAT_VERSION:
        raise FourtexError(f"bundle format version {manifest['format_version']} is newer than "
                           f"this fourtex reads ({FORMAT_VERSION})", str(path))
    return manifest


def _read_levels(path: Path, nch: int) -> list:
    inp = oiio.ImageInput.open(str(path))
    if inp is None:
        raise FourtexError(f"unreadable ({oiio.geterror()})", str(path))
    levels = []
    try:
        level = 0
        while inp.seek_subimage(0, level):
            px = inp.read_image(0, level, 0, nch, "float")
            if px is None:
                raise FourtexError(f"unreadable MIP level {level} ({inp.geterror()})", str(path))
            spec = inp.spec()
            levels.append(np.asarray(px, dtype=np.float64).reshape(spec.height, spec.width, nch))
            level += 1
    finally:
        inp.close()
    return levels


def load_bundle(path) -> Bundle:
    """Read a bundle written by ``fourtex preprocess``.

    Parameters
    ----------
    path : str or Path
        The ``.ftex`` folder (or its ``manifest.json``).

    Returns
    -------
    Bundle
        ``levels`` (the harsh pyramid as float64 arrays) and ``sets``
        (:class:`fourtex.formats.gpu_layout.FrequencySets`), plus the manifest.
    """
    path = Path(path)
    if path.name == "manifest.json":
        path = path.parent
    manifest = read_manifest(path)
    nch = manifest["channels"]
    levels = _read_levels(path / manifest["files"]["mip"], nch)
    expect = [(lv["height"], lv["width"]) for lv in manifest["levels"]]
    if [lv.shape[:2] for lv in levels] != expect:
        raise FourtexError("mip.exr levels do not match the manifest", str(path / "mip.exr"))
    fs = manifest["freqsets"]
    bins = [(b["angle_sector"], b["level"], b["sub_level"]) for b in fs["bins"]]
    counts = [b["count"] for b in fs["bins"]]
    if bins:
        gpu = _read_levels(path / manifest["files"]["freqsets"], 4)[0].astype(np.float32)
    else:
        gpu = np.zeros((0, fs["capacity"] * fs["texels_per_frequency"], 4), np.float32)
    sets = from_gpu_image(gpu, bins, counts, nch, manifest["width"], manifest["height"])
    try:
        params = PreprocessParams.from_dict(manifest["params"])
    except (ValueError, TypeError) as e:
        raise FourtexError(f"bad params in manifest ({e})", str(path / "manifest.json")) from None
    sbm = manifest["files"].get("normals")
    return Bundle(path, manifest, levels, sets, params, sbm_path=(path / sbm) if sbm else None)
