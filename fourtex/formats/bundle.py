"""The bundle on disk: ``<stem>.ftex/`` with ``manifest.json``, ``mip.exr`` and ``freqsets.exr``.

- ``mip.exr``: the harsh pyramid as a tiled, MIP-mapped OpenEXR ("Plain Texture",
  periodic wrap, level sizes rounded down), which OpenImageIO's TextureSystem opens
  directly.
- ``mip_residual.exr`` (a split pyramid only, :attr:`PartStorage.split`): the bits of the
  levels past ``mip.exr``'s half values, as half; a reader adds the two in float32.
- ``freqsets.exr``: the frequency sets in the GPU layout of docs/design.md §5
  (RGBA, one row per bin; the manifest says which row is which bin).
- ``manifest.json``: everything needed to interpret and to reproduce the bundle.

Each part is half-float or float32 as :mod:`fourtex.formats.storage` chose (float32
throughout unless a storage is given). Bundles are written into a temporary sibling
folder and renamed into place, so an interrupted or failed run never leaves a
half-written bundle; each EXR file's chunk table is checked against the file before
(:mod:`fourtex.io.exrcheck`), which catches the writes OpenEXR does not report.
"""

from __future__ import annotations

import json
import queue
import threading
from concurrent.futures import Executor, Future
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import OpenImageIO as oiio

from fourtex import __version__
from fourtex.core.constants import (
    BUNDLE_FORMAT,
    BUNDLE_FORMAT_VERSION,
    DEFAULT_BUNDLE_COMPRESSION,
    PLAIN_BUNDLE_FORMAT_VERSION,
)
from fourtex.core.errors import FourtexError
from fourtex.core.levels import level_sizes
from fourtex.core.params import PreprocessParams
from fourtex.core.types import PathLike
from fourtex.formats.gpu_layout import FrequencySets, from_gpu_image, texels_per_frequency, to_gpu_image
from fourtex.formats.integrity import INTEGRITY_KEY, check_bundle, read_bundle_manifest, record_files, seal_manifest
from fourtex.formats.spline_layout import SplineBase, from_spline_image, spline_freqsets_manifest, to_spline_image
from fourtex.formats.storage import (
    FLOAT,
    RESIDUAL_COMPRESSION,
    RESIDUAL_FILE_KEY,
    RESIDUAL_SCALE,
    PartStorage,
    Storage,
    split_half,
    stored,
)
from fourtex.formats.validate import (
    FormatError,
    validate_freqsets_spec,
    validate_freqsets_values,
    validate_mip_levels,
    validate_spline_values,
)
from fourtex.io.atomic import atomic_dir
from fourtex.io.exrcheck import check_exr_chunks
from fourtex.io.files import library_path, open_regular
from fourtex.io.images import LAYOUT_CHANNEL_NAMES, oiio_error, write_levels

FORMAT_NAME = BUNDLE_FORMAT
FORMAT_VERSION = BUNDLE_FORMAT_VERSION
#: A bundle projected above this many times its source's texels as float32, and above
#: LARGE_BUNDLE_BYTES, gets a warning before it is written (issue 21): the defaults give
#: about 1.4-1.8x, ``--frequencies all`` hundreds (a 256x256 texture: about 240x, 178 MiB).
#: Below the byte floor no bundle is worth a warning: tiny textures hold more set entries
#: than texels (an 8x8 one with the defaults: 94x, 60 KiB).
LARGE_BUNDLE_MULTIPLE = 16
LARGE_BUNDLE_BYTES = 16 << 20
#: mip.exr's channel names by (channels, alpha last): fourtex.io.images.LAYOUT_CHANNEL_NAMES,
#: names OpenImageIO reads back in order, marking alpha exactly when there is one.
CHANNEL_NAMES = LAYOUT_CHANNEL_NAMES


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
    spline : SplineBase or None
        A spline-scheme bundle's resolved parameters (``levels`` are then the spline's
        knot values and ``sets`` a :class:`~fourtex.formats.spline_layout.SplineSets`).
    """

    path: Path
    manifest: dict
    levels: list
    sets: FrequencySets
    params: PreprocessParams
    sbm_path: Path | None = None
    timings: dict = field(default_factory=dict)
    spline: SplineBase | None = None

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
    if getattr(result, "spline", None) is not None:  # the spline scheme (docs/formats.md, "Spline bundles")
        return _spline_manifest(result, source, params, shapes)
    return {
        **_manifest_head(result, source, params),
        "levels": _level_entries(shapes),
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


def _spline_manifest(result, source: dict, params: dict, shapes: list) -> dict:
    """The manifest of a spline-scheme result: its resolved parameters and packed sets."""
    freqsets, gpu_shape = spline_freqsets_manifest(result.sets, result.channels)
    return {
        **_manifest_head(result, source, params),
        "spline": result.spline.to_dict(),
        "levels": _level_entries(shapes),
        "freqsets": freqsets,
        "memory": memory_report(shapes, gpu_shape, result.channels),
        "files": {"mip": "mip.exr", "freqsets": "freqsets.exr"},
    }


def _manifest_head(result, source: dict, params: dict) -> dict:
    """The keys every manifest starts with, in the order the files have them (both schemes)."""
    return {
        "format": FORMAT_NAME,
        "format_version": PLAIN_BUNDLE_FORMAT_VERSION,  # write_bundle: 3 with a residual file
        "tool": f"fourtex {__version__}",
        "source": source,
        "width": result.width,
        "height": result.height,
        "channels": result.channels,
        "alpha_channel": result.alpha_channel,
        "params": params,
    }


def _level_entries(shapes: list) -> list:
    return [{"level": i, "width": w, "height": h} for i, (h, w) in enumerate(shapes)]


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


def projected_bytes(width: int, height: int, channels: int, params: PreprocessParams, storage: Storage) -> dict:
    """The bytes a bundle will hold, from the texture's size alone (before pre-processing).

    Returns
    -------
    dict
        ``mip``, ``sets`` and ``total``: the parts' numbers at their stored precision,
        uncompressed (what they take in memory and on the GPU; the files are smaller by
        what compression saves); ``original``: the texels as float32 (``W H C 4``); and
        ``multiple``: ``total / original``.
    """
    est = params.estimate(width, height, channels)
    sizes = level_sizes(width, height)
    mip = sum(w * h for w, h in sizes) * channels * storage.mip.itemsize
    if storage.mip.split:  # the residual file's levels, half
        mip += sum(w * h for w, h in sizes[storage.mip.residual_from:]) * channels * 2
    sets = max(1, est["entries"] * texels_per_frequency(channels)) * 4 * storage.freqsets.itemsize
    original = width * height * channels * 4
    return {"mip": mip, "sets": sets, "total": mip + sets, "original": original, "multiple": (mip + sets) / original}


DEFAULT_COMPRESSION = DEFAULT_BUNDLE_COMPRESSION


def write_mip_exr(path, levels: list, *, compression: str = DEFAULT_COMPRESSION, part: PartStorage = FLOAT,
                  alpha: bool | None = None, residual_path=None, side: Executor | None = None) -> None:
    """Write levels as one tiled, MIP-mapped EXR (TextureSystem-ready), its chunk table checked.

    ``part`` says the pixel type and precision (float32 by default); ``compression``
    ``auto`` lets it choose (:meth:`PartStorage.compression`). A split part
    (:attr:`PartStorage.split`) also writes ``residual_path``: the levels from
    ``part.residual_from`` on, each the half residual of :func:`split_half`, in the same
    tiling (a MIP-mapped file whose level 0 has the size of ``mip.exr``'s first residual
    level; ``--compression auto`` gives it :data:`RESIDUAL_COMPRESSION`).

    ``alpha``: the last channel is alpha (default: when there are 2 or 4 channels, the
    convention of arrays without a recorded alpha). ``side``: an executor that rounds levels
    1 and up and writes the residual file while this thread rounds level 0 and writes
    ``mip.exr`` (OpenEXR compresses in code that releases the GIL); both are finished, or
    the first failure raised, on return.

    Raises
    ------
    FourtexError
        A failed write (disk full, file-size limit), a file whose chunks are not all
        there, or a value the stored type cannot hold.
    """
    nch = levels[0].shape[2]
    alpha = nch in (2, 4) if alpha is None else bool(alpha)
    grey = compression == "auto" and part.pixel_type == "half" and _grey(levels[0], alpha)  # the only use
    codec = part.compression(compression, tiled=True, grey=grey)
    run: Executor = side or _NOW
    specs = [_mip_spec(lv.shape, part.pixel_type, part.mip_tile, alpha, codec) for lv in levels]
    # Level 0 (three quarters of the texels) is rounded here, the other levels on the side thread
    # meanwhile: they are ready when mip.exr reaches them, and the residual file follows there.
    rest = run.submit(_stored_levels, levels[1:], part, path, 1)
    first = _stored_levels(levels[:1], part, path, 0)

    def write_residual():
        lows = [low for _, low in first + rest.result() if low is not None]
        if not lows:
            return
        if residual_path is None:
            raise ValueError("a split pyramid needs residual_path")
        res_codec = RESIDUAL_COMPRESSION if compression == "auto" else compression
        _write_checked(residual_path, [_mip_spec(r.shape, "half", part.mip_tile, alpha, res_codec) for r in lows],
                       lows)

    pending = run.submit(write_residual) if part.split else None

    def stored_values():
        yield first[0][0]
        for high, _ in rest.result():
            yield high

    try:
        _write_checked(path, specs, stored_values())
    except BaseException:
        if pending is not None:
            pending.exception()  # wait for it: the caller discards the folder (its failure is the second)
        raise
    if pending is not None:
        pending.result()  # the residual's own failure


def _stored_levels(levels: list, part: PartStorage, path, first: int) -> list:
    """``(values, residual or None)`` of each level, numbered from ``first`` (:func:`split_half` or :func:`stored`)."""
    if part.split:
        return [split_half(lv, part, path, level0=i == 0) for i, lv in enumerate(levels, first)]
    return [(stored(lv, part, path, level0=i == 0), None) for i, lv in enumerate(levels, first)]


def _write_checked(path, specs: list, levels) -> None:
    write_levels(path, specs, levels)
    check_exr_chunks(path)


def _call_into(future: Future, fn, args, kwargs) -> None:
    """Run ``fn`` and put its result, or what it raised, in ``future`` (as an executor's worker does)."""
    try:
        future.set_result(fn(*args, **kwargs))
    except BaseException as e:  # noqa: BLE001 - handed to the caller by result()
        future.set_exception(e)


class _Now(Executor):
    """An executor that runs a call at once, in this thread (``write_mip_exr`` without a side thread)."""

    def submit(self, fn, /, *args, **kwargs) -> Future:
        future: Future = Future()
        _call_into(future, fn, args, kwargs)
        return future


_NOW = _Now()


class SideThread(Executor):
    """One daemon thread that runs the calls submitted, in order (``write_bundle``'s second thread).

    A daemon, as the batch's job threads are (:mod:`fourtex.batch.thread_pool`): when a
    second signal abandons the textures in progress, the process exits without waiting for
    a write here (a ``ThreadPoolExecutor`` thread would be joined at exit); what it leaves
    is a temporary folder, which the next run removes. Leaving the ``with`` block waits for
    the calls submitted.
    """

    def __init__(self):
        self._calls: queue.SimpleQueue = queue.SimpleQueue()
        self._thread = threading.Thread(target=self._run, name="fourtex-write", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while (call := self._calls.get()) is not None:
            future, fn, args, kwargs = call
            if future.set_running_or_notify_cancel():
                _call_into(future, fn, args, kwargs)

    def submit(self, fn, /, *args, **kwargs) -> Future:
        future: Future = Future()
        self._calls.put((future, fn, args, kwargs))
        return future

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        self._calls.put(None)
        if wait:
            self._thread.join()


def _grey(level0: np.ndarray, alpha: bool) -> bool:
    """All colour channels of level 0 are equal (so are the other levels', computed channel by channel)."""
    colour = level0.shape[2] - (1 if alpha else 0)
    if colour < 2 or not np.array_equal(level0[0, :, 0], level0[0, :, 1]):  # most textures: told by one row
        return False
    return all(np.array_equal(level0[..., 0], level0[..., c]) for c in range(1, colour))


def _mip_spec(shape: tuple, pixel_type: str, tile: int, alpha: bool, compression: str):
    h, w, nch = shape
    spec = oiio.ImageSpec(w, h, nch, pixel_type)
    spec.tile_width = spec.tile_height = tile
    spec.channelnames = CHANNEL_NAMES[nch, alpha]
    spec.alpha_channel = nch - 1 if alpha else -1
    spec.attribute("textureformat", "Plain Texture")
    spec.attribute("wrapmodes", "periodic,periodic")
    spec.attribute("compression", compression)
    spec.attribute("DateTime", "")  # no timestamp: same input, same bytes
    spec.attribute("openexr:roundingmode", 0)  # ROUND_DOWN: W_L = floor(W / 2^L)
    return spec


def write_plain_exr(path, image: np.ndarray, channel_names=("R", "G", "B", "A"), *,
                    compression: str = DEFAULT_COMPRESSION, part: PartStorage = FLOAT) -> None:
    """Write one scanline EXR (the frequency sets) of ``part``'s pixel type, its chunk table checked."""
    if image.size == 0:  # no bins (a texture whose only level is below K): one zero texel
        image = np.zeros((1, 1, image.shape[2]), np.float32)
    h, w, nch = image.shape
    spec = oiio.ImageSpec(w, h, nch, part.pixel_type)
    spec.channelnames = tuple(channel_names[:nch])
    spec.attribute("compression", part.compression(compression))
    spec.attribute("DateTime", "")
    write_levels(path, [spec], [stored(image, part, path)])
    check_exr_chunks(path)


def _write_sets(result, path: Path, compression: str, part: PartStorage) -> None:
    if getattr(result, "spline", None) is not None:  # packed sets (docs/formats.md, "Spline bundles")
        gpu = to_spline_image(result.sets, dtype=np.float64)
    else:
        gpu = to_gpu_image(result.sets, dtype=np.float64)  # rounded once, to the stored type
    write_plain_exr(path, gpu, compression=compression, part=part)


def _alpha_last(result):
    """``result`` with alpha moved to the last channel (bundles store alpha last, or none); as is if it is."""
    nch, a = result.channels, result.alpha_channel
    if a < 0 or a == nch - 1:
        return result
    order = [c for c in range(nch) if c != a] + [a]
    sets = replace(result.sets, coef=result.sets.coef[..., order])
    return replace(result, levels=[lv[..., order] for lv in result.levels], sets=sets, alpha_channel=nch - 1)


def write_bundle(result, bundle_dir, *, source: dict, extra_files: dict | None = None,
                 identity: dict | None = None, compression: str = DEFAULT_COMPRESSION,
                 storage: Storage | None = None) -> dict:
    """Write a bundle atomically; returns the manifest.

    ``extra_files`` maps a file name inside the bundle to a callable
    ``writer(path)`` (used for the SBM file of normal maps); the manifest lists them.
    ``storage`` (:func:`fourtex.formats.storage.choose_storage`; default float32
    throughout) is recorded as the manifest's ``storage``. The manifest's ``integrity``
    records the size and SHA-256 of every file beside it (:mod:`fourtex.formats.integrity`),
    so a damaged bundle is told from a good one.
    """
    bundle_dir = Path(bundle_dir)
    result = _alpha_last(result)
    storage = storage if storage is not None else Storage("float", FLOAT, FLOAT)
    manifest = build_manifest(result, source=source)
    split = storage.mip.split and len(result.levels) > storage.mip.residual_from
    if storage.mip.split and not split:  # a 1x1 texture whose level 0 needs no residual: plain half
        storage = replace(storage, mip=PartStorage("half", storage.mip.level0_bits, storage.mip.level0_bits))
    record = storage.record(sum(lv.size for lv in result.levels),
                            manifest["freqsets"]["image_size"][0] * manifest["freqsets"]["image_size"][1] * 4,
                            sum(lv.size for lv in result.levels[storage.mip.residual_from:]) if split else 0)
    if record is not None:
        manifest["storage"] = record
    residual = None
    if split:  # a reader of format 2 would miss the residual file: format 3 (fourtex.core.constants)
        manifest["format_version"] = BUNDLE_FORMAT_VERSION
        residual = f"{RESIDUAL_FILE_KEY}.exr"
        manifest["files"] = {"mip": "mip.exr", RESIDUAL_FILE_KEY: residual, **manifest["files"]}
    if identity is not None:
        manifest["identity"] = identity  # what an incremental run compares
    with atomic_dir(bundle_dir) as tmp:
        # The sets file, levels 1+ and the residual on a second thread while this one writes mip.exr: a
        # texture alone on two cores writes in about the time of mip.exr (docs/choices.md, "Issue
        # 21: the allocator of a batch, and the write on two threads"); the same files, the same bytes.
        with SideThread() as side:
            sets_written = side.submit(_write_sets, result, tmp / "freqsets.exr", compression, storage.freqsets)
            write_mip_exr(tmp / "mip.exr", result.levels, compression=compression, part=storage.mip,
                          alpha=result.alpha_channel >= 0, residual_path=tmp / residual if residual else None,
                          side=side)  # on failure, leaving the block waits for the side thread first
            sets_written.result()
        for name, writer in (extra_files or {}).items():
            writer(tmp / name)
            manifest["files"][Path(name).stem] = name
        manifest[INTEGRITY_KEY] = record_files(tmp, sorted(manifest["files"].values()))
        seal_manifest(manifest)  # its own digest last: an edited manifest is damage (issue 23)
        (tmp / "manifest.json").write_text(json.dumps(manifest, indent=1, allow_nan=False) + "\n")
        # Never swap in a bundle the loader would refuse (the old one stays): its own check, sizes only.
        written = check_bundle(tmp, hashes=False)
        if not written.ok:
            raise FourtexError(f"the bundle written would not load ({written.describe()}); the old one is kept")
    return manifest


def read_manifest(bundle_dir) -> dict:
    """The validated manifest of a bundle (see :func:`fourtex.formats.integrity.read_bundle_manifest`).

    Raises
    ------
    FormatError
        Not a bundle, an unreadable or corrupt manifest, a newer format version, or a
        manifest that does not follow the schema; names the file and the key.
    """
    manifest, _ = read_bundle_manifest(bundle_dir)
    return manifest


@contextmanager
def _open_exr(path: Path):
    """An ImageInput on a regular file (a FIFO or device named in the manifest never blocks), closed after."""
    with open_regular(path):
        pass
    with library_path(path) as lib:  # also for a bundle path that is not UTF-8
        inp = oiio.ImageInput.open(lib)
        if inp is None:
            raise FormatError(f"unreadable ({oiio_error() or 'not an OpenEXR file'})", str(path))
        try:
            yield inp
        finally:
            inp.close()


def _level_specs(inp) -> list:
    specs, level = [], 0
    while level <= 64 and inp.seek_subimage(0, level):
        specs.append(inp.spec().copy())
        level += 1
    return specs


def _read_levels(path: Path, sizes: list, nch: int, wanted=None, residual: tuple | None = None) -> list:
    """Every level of ``mip.exr`` (or only those in ``wanted``, in that order), after checking its specs.

    ``residual``: ``(path, from_level)`` of a split pyramid's residual file, whose level
    ``L - from_level``, divided by RESIDUAL_SCALE, is added (in float32) to level ``L``
    from ``from_level`` on (:func:`fourtex.formats.storage.join_half`).
    """
    wanted = range(len(sizes)) if wanted is None else list(wanted)
    lows = {}
    if residual is not None:
        res_path, first = residual
        with _open_exr(res_path) as inp:
            validate_mip_levels(_level_specs(inp), sizes[first:], nch, str(res_path))
            if inp.spec().format != oiio.HALF:  # the scale applies to half values (uint16 would read normalised)
                raise FormatError(f"pixel type {inp.spec().format}, a residual file is half", str(res_path))
            for level in wanted:
                if level >= first:
                    low = _read_level(inp, level - first, sizes[level], nch, res_path)
                    lows[level] = low * np.float32(1.0 / RESIDUAL_SCALE)
    with _open_exr(path) as inp:
        validate_mip_levels(_level_specs(inp), sizes, nch, str(path))
        levels = []
        for level in wanted:
            lv = _read_level(inp, level, sizes[level], nch, path)
            if level in lows:
                lv = lv + lows[level]  # float32, as every reader adds them (storage.join_half)
            lv = lv.astype(np.float64)
            if not np.all(np.isfinite(lv)):
                raise FormatError("non-finite texels", str(path), f"level {level}")
            levels.append(lv)
    return levels


def _read_level(inp, level: int, size: tuple, nch: int, path: Path) -> np.ndarray:
    w, h = size
    px = inp.read_image(0, level, 0, nch, "float") if inp.seek_subimage(0, level) else None
    if px is None:
        raise FormatError(f"unreadable MIP level {level} ({oiio_error(inp)})", str(path))
    return np.asarray(px, dtype=np.float32).reshape(h, w, nch)


def _residual_of(path: Path, manifest: dict) -> tuple | None:
    """``(path, from_level)`` of a bundle's residual file, or None (validated with the manifest)."""
    rec = ((manifest.get("storage") or {}).get("mip") or {}).get("residual")
    return None if rec is None else (path / manifest["files"][RESIDUAL_FILE_KEY], rec["from_level"])


def _read_freqsets(path: Path, rows: int, texels: int) -> np.ndarray:
    with _open_exr(path) as inp:
        validate_freqsets_spec(inp.spec(), rows, texels, str(path))
        px = inp.read_image(0, 0, 0, 4, "float")
        if px is None:
            raise FormatError(f"unreadable ({oiio_error(inp)})", str(path))
    return np.asarray(px, dtype=np.float32).reshape(rows, texels, 4)


def load_bundle(path: PathLike, *, verify: bool = True) -> Bundle:
    """Read a bundle written by ``fourtex preprocess``, validating it before reading any array.

    The bundle first goes through :func:`fourtex.formats.integrity.check_bundle`, the check
    ``fourtex verify`` runs: the manifest's schema, consistency and digest, and every
    file's recorded size and (with ``verify``, the default: hashing costs about 6 % of a
    load) SHA-256. A bundle that check calls damaged is refused with its first problem,
    so nothing is read from a copied-in, truncated or extended file.

    Parameters
    ----------
    path : str or Path
        The ``.ftex`` folder (or its ``manifest.json``).
    verify : bool
        Hash the files against the manifest's records (sizes are always checked).

    Returns
    -------
    Bundle
        ``levels`` (the harsh pyramid as float64 arrays) and ``sets``
        (:class:`fourtex.formats.gpu_layout.FrequencySets`), plus the manifest.

    Raises
    ------
    FormatError
        A missing, corrupt, inconsistent or edited manifest; a missing, resized or
        changed ``mip.exr``, ``freqsets.exr`` or ``normals.sbm`` (names the file, the
        key and the reason).

    Examples
    --------
    >>> import pathlib, tempfile
    >>> import numpy as np
    >>> from fourtex import load_bundle, preprocess_image
    >>> from fourtex.formats.bundle import write_bundle
    >>> tmp = tempfile.TemporaryDirectory()
    >>> folder = pathlib.Path(tmp.name) / "noise.ftex"
    >>> result = preprocess_image(np.random.default_rng(0).random((64, 48, 3)))
    >>> _ = write_bundle(result, folder, source={"path": "noise.png"})
    >>> bundle = load_bundle(folder)
    >>> bundle.width, bundle.height, len(bundle.levels)
    (48, 64, 7)
    >>> tmp.cleanup()
    """
    path = Path(path)
    if path.name == "manifest.json":
        path = path.parent
    check = check_bundle(path, hashes=verify)
    check.raise_first()
    assert check.header is not None and check.layout is not None  # raise_first() refused the rest
    manifest, (params, sizes, bins, counts) = check.header, check.layout
    nch = manifest["channels"]
    files = manifest["files"]
    levels = _read_levels(path / files["mip"], sizes, nch, residual=_residual_of(path, manifest))
    fs = manifest["freqsets"]
    sbm = files.get("normals")
    if params.scheme == "spline":  # packed sets (docs/formats.md, "Spline bundles"); validated as such
        width, rows = fs["image_size"]
        gpu = _read_freqsets(path / files["freqsets"], rows, width)
        sets = from_spline_image(gpu, bins, counts, nch, manifest["width"], manifest["height"])
        validate_spline_values(sets.kx, sets.ky, sets.coef, gpu, sets.entries, fs["texels_per_frequency"],
                               manifest["width"], manifest["height"], str(path / files["freqsets"]))
        return Bundle(path, manifest, levels, sets, params, sbm_path=(path / sbm) if sbm else None,
                      spline=SplineBase.from_dict(manifest["spline"]))
    texels = fs["capacity"] * fs["texels_per_frequency"]
    if bins:
        gpu = _read_freqsets(path / files["freqsets"], len(bins), texels)
    else:
        gpu = np.zeros((0, texels, 4), np.float32)
    sets = from_gpu_image(gpu, bins, counts, nch, manifest["width"], manifest["height"])
    validate_freqsets_values(sets.kx, sets.ky, sets.coef, sets.count, manifest["width"], manifest["height"],
                             str(path / files["freqsets"]))
    return Bundle(path, manifest, levels, sets, params, sbm_path=(path / sbm) if sbm else None)


def read_mip_levels(path, wanted) -> tuple:
    """A bundle's manifest and some levels of its harsh pyramid, as float64 ``(H, W, C)``, without reading the rest.

    The bundle is checked as :func:`load_bundle` checks it, but for the SHA-256 of its
    files (their sizes are checked): for previews of many bundles (the batch report page),
    where hashing every file would cost more than the preview.

    Parameters
    ----------
    path : str or Path
        The ``.ftex`` folder.
    wanted : callable
        Given the level sizes ``[(width, height), ...]`` (level 0 first), the level
        numbers to read, each in ``0..levels - 1``.

    Returns
    -------
    (dict, list of ndarray)
        The validated manifest, and the levels in the order ``wanted`` gave.

    Raises
    ------
    FormatError
        As :func:`load_bundle`.
    ValueError
        A level the bundle does not have.
    """
    path = Path(path)
    check = check_bundle(path, hashes=False)
    check.raise_first()
    assert check.header is not None and check.layout is not None  # raise_first() refused the rest
    manifest, (_, sizes, _, _) = check.header, check.layout
    levels = [int(level) for level in wanted(list(sizes))]
    if any(not 0 <= level < len(sizes) for level in levels):
        raise ValueError(f"levels {levels} are not all in 0..{len(sizes) - 1}")
    return manifest, _read_levels(path / manifest["files"]["mip"], sizes, manifest["channels"], levels,
                                  residual=_residual_of(path, manifest))
