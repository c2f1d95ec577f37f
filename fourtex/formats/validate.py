"""Schema validation of what fourtex reads back: bundle manifests, their EXR headers and SBM headers.

Loaders call these before reading any array, so a corrupt or hostile file is refused
with one error type, :class:`FormatError`, naming the file, the key and the reason --
never a KeyError, a TypeError, a RecursionError, an inf pixel at render time or a 4 GiB
allocation. What is checked (docs/robustness.md, "Files read back (bundles, SBM files)"):

- types: every key the readers use has the right JSON type (integers are not booleans,
  numbers are finite);
- ranges: sizes within :data:`fourtex.core.limits.MAX_SIDE`, channels 1..4, bins and
  counts inside the parameters' bounds;
- consistency: level sizes are exactly :func:`fourtex.core.levels.level_sizes` of the
  level-0 size, the bin list is exactly the one the parameters produce, array shapes
  follow from the level sizes, offsets lie inside the file and arrays do not overlap;
- after reading: values finite (and in range where the format says so).

:class:`Check` is what the one shared check of an output found
(:func:`fourtex.formats.integrity.check_bundle`, :func:`fourtex.formats.sbmfile.check_sbm`):
``fourtex verify``, incremental runs, ``fourtex inspect`` and the loaders all run it,
so what ``verify`` calls valid is what the loaders load (issue 23).
"""

from __future__ import annotations

import hashlib
import json
import math
import re
from itertools import pairwise
from pathlib import Path, PurePath

import numpy as np

from fourtex.core.constants import SPLINE_ELONGATIONS
from fourtex.core.errors import FourtexError
from fourtex.core.levels import level_sizes
from fourtex.core.limits import MAX_SIDE, default_max_pixels
from fourtex.core.params import (
    ANISOTROPY_RANGE,
    BUDGET_RANGE,
    GAMMA_RANGE,
    LOD_SHIFT_RANGE,
    MAX_PROBES,
    MAX_STORED_ENTRIES,
    MAX_VECTORS,
    PreprocessParams,
)
from fourtex.formats.gpu_layout import texels_per_frequency
from fourtex.formats.spline_layout import MAX_ENTRIES_PER_ROW, row_layout, spline_bins
from fourtex.formats.storage import RESIDUAL_FILE_KEY, RESIDUAL_SCALE

__all__ = ["FormatError", "Check", "parse_json", "validate_manifest", "validate_records", "validate_mip_levels",
           "validate_freqsets_spec", "validate_freqsets_values", "validate_spline_values", "validate_sbm_header",
           "validate_sbm_level", "canonical_sha256", "MAX_JSON_BYTES"]

#: Largest manifest or SBM header read (a bundle at the parameter bounds needs ~2 MB).
MAX_JSON_BYTES = 64 << 20
#: Tolerances of the SBM value checks (float32 storage of unit vectors and weight sums).
UNIT_TOLERANCE = 1e-3
WEIGHT_SUM_TOLERANCE = 1e-3


class FormatError(FourtexError):
    """A file fourtex wrote earlier that is corrupt or does not follow its format.

    ``path`` is the file, ``key`` the JSON key path (``freqsets.bins[3].level``) or
    array concerned, ``reason`` what is wrong.
    """

    def __init__(self, reason: str, path, key: str | None = None):
        self.key = key
        super().__init__(f"{key}: {reason}" if key else reason, str(path))
        self.reason = reason


class Check:
    """What checking one output (a bundle folder or an SBM file) found.

    Attributes
    ----------
    path : str
    kind : {"bundle", "sbm"}
    errors : list of FormatError
        Each names the part (``manifest.json``, ``mip.exr``, the SBM file), the key and
        the reason; empty when the output is intact.
    verified : bool
        False when the output carries no record to check against (bundle format 1, or
        files written before the records); it is then neither known good nor damaged.
    unverified : str
        Why it is unverified (for messages), when ``verified`` is False.
    header : dict or None
        The manifest or SBM header, when it could be read and follows the schema.
    layout : tuple or None
        What the schema check derived from it (the loaders use it).
    records : dict or None
        A bundle's integrity records (file name -> ``{size, sha256}``).
    """

    def __init__(self, path, kind: str):
        self.path = str(path)
        self.kind = kind
        self.errors: list = []
        self.verified = True
        self.unverified = ""
        self.header: dict | None = None
        self.layout = None
        self.records: dict | None = None

    @property
    def ok(self) -> bool:
        return not self.errors

    @property
    def status(self) -> str:
        """``"valid"``, ``"damaged"`` or ``"unverified"`` (intact as far as can be told, but no records)."""
        if self.errors:
            return "damaged"
        return "valid" if self.verified else "unverified"

    @property
    def problems(self) -> list[str]:
        """One line per error: ``"mip.exr: missing"``, ``"manifest.json: levels[2]: ..."``, ``"header: x: ..."``."""
        return [self.line(e) for e in self.errors]

    def line(self, e: FormatError) -> str:
        """An error as a problem line, naming the part relative to the output."""
        text = f"{e.key}: {e.reason}" if e.key else e.reason
        if self.kind == "sbm":
            return f"header: {text}" if e.key else text
        try:
            part = Path(e.path).relative_to(self.path).as_posix()
        except ValueError:
            part = e.path
        return f"{part}: {text}" if part and part != "." else text

    def describe(self) -> str:
        """The problems on one line (``"mip.exr: missing; ..."``)."""
        if self.errors:
            return "; ".join(self.problems)
        return "intact" if self.verified else self.unverified

    def fail(self, reason: str, path, key: str | None = None) -> None:
        self.errors.append(FormatError(reason, path, key))

    def raise_first(self) -> None:
        """Raise the first error (what a loader does with a damaged output)."""
        if self.errors:
            raise self.errors[0]


def canonical_sha256(doc: dict, drop=()) -> str:
    """SHA-256 of ``doc`` as canonical JSON (keys sorted, no spaces, ASCII), without the top-level keys ``drop``.

    What a manifest's ``manifest_sha256`` and an SBM header's ``integrity.header_sha256``
    record: the meaning of the document, whatever its whitespace.
    """
    kept = {k: v for k, v in doc.items() if k not in drop}
    text = json.dumps(kept, sort_keys=True, separators=(",", ":"), ensure_ascii=True, allow_nan=False)
    return hashlib.sha256(text.encode("ascii")).hexdigest()


def parse_json(raw: bytes, path, what: str) -> dict:
    """Decode a JSON object from ``raw`` bytes; FormatError for bad UTF-8, syntax, NaN/Infinity or nesting."""
    if len(raw) > MAX_JSON_BYTES:
        raise FormatError(f"{what} of {len(raw):,} bytes exceeds {MAX_JSON_BYTES:,}", path)

    def no_constant(name):
        raise ValueError(f"{name} is not valid JSON")

    try:
        doc = json.loads(raw.decode("utf-8"), parse_constant=no_constant)
    except UnicodeDecodeError as e:
        raise FormatError(f"corrupt {what} (not UTF-8: {e.reason} at byte {e.start})", path) from None
    except RecursionError:
        raise FormatError(f"corrupt {what} (nested too deeply)", path) from None
    except ValueError as e:  # JSONDecodeError, NaN/Infinity, integers of thousands of digits
        raise FormatError(f"corrupt {what} ({e})", path) from None
    if not isinstance(doc, dict):
        raise FormatError(f"corrupt {what} (expected a JSON object, got {type(doc).__name__})", path)
    return doc


class _Check:
    """Typed getters that raise FormatError naming the file and the key path."""

    def __init__(self, path):
        self.path = path

    def fail(self, key, reason):
        raise FormatError(reason, self.path, key)

    def get(self, d, key, prefix=""):
        if not isinstance(d, dict):
            self.fail(prefix.rstrip(".") or "<top>", f"expected an object, got {type(d).__name__}")
        if key not in d:
            self.fail(prefix + key, "missing")
        return d[key]

    def integer(self, d, key, lo, hi, prefix=""):
        v = self.get(d, key, prefix)
        if isinstance(v, bool) or not isinstance(v, int):
            self.fail(prefix + key, f"expected an integer, got {_show(v)}")
        if not lo <= v <= hi:
            self.fail(prefix + key, f"must be in {lo}..{hi}, got {_show(v)}")
        return v

    def number(self, d, key, prefix="", lo=-math.inf):
        v = self.get(d, key, prefix)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < lo:
            self.fail(prefix + key, f"expected a finite number >= {lo:g}, got {_show(v)}")
        return v

    def string(self, d, key, prefix="", optional=False):
        if optional and (not isinstance(d, dict) or key not in d):
            return None
        v = self.get(d, key, prefix)
        if not isinstance(v, str):
            self.fail(prefix + key, f"expected a string, got {_show(v)}")
        return v

    def table(self, d, key, prefix="", optional=False):
        if optional and isinstance(d, dict) and key not in d:
            return {}
        v = self.get(d, key, prefix)
        if not isinstance(v, dict):
            self.fail(prefix + key, f"expected an object, got {_show(v)}")
        return v

    def array(self, d, key, prefix="", max_len=None):
        v = self.get(d, key, prefix)
        if not isinstance(v, list):
            self.fail(prefix + key, f"expected an array, got {_show(v)}")
        if max_len is not None and len(v) > max_len:
            self.fail(prefix + key, f"has {len(v)} entries, at most {max_len} expected")
        return v

    def file_name(self, d, key, prefix=""):
        v = self.string(d, key, prefix)
        p = PurePath(v)
        if not v or p.name != v or v in (".", ".."):
            self.fail(prefix + key, f"expected a file name inside the bundle, got {_show(v)}")
        return v


def _show(v) -> str:
    r = repr(v) if not isinstance(v, (dict, list)) else f"{type(v).__name__} of {len(v)}"
    return r if len(r) <= 60 else r[:57] + "..."


# --------------------------------------------------------------------------- bundles


def validate_manifest(m: dict, path) -> tuple:
    """Check a bundle manifest; returns ``(params, level sizes [(W, H)], bins [(a, L, S)], counts)``.

    ``format`` and ``format_version`` are checked by the caller (so that a newer
    version gets its own message).

    Raises
    ------
    FormatError
        Naming ``path`` (the manifest), the key and the reason.
    """
    c = _Check(path)
    w = c.integer(m, "width", 1, MAX_SIDE)
    h = c.integer(m, "height", 1, MAX_SIDE)
    if w * h > default_max_pixels():
        c.fail("width", f"{w}x{h} exceeds the pixel limit of {default_max_pixels():,}")
    nch = c.integer(m, "channels", 1, 4)
    alpha = c.integer(m, "alpha_channel", -1, nch - 1)
    if alpha not in (-1, nch - 1):  # the channel rule (docs/formats.md): alpha is stored last, or absent
        c.fail("alpha_channel", f"{alpha} is not -1 or the last of {nch} channel(s) (bundles store alpha last)")
    c.string(m, "tool", optional=True)
    src = c.table(m, "source")
    for k in ("path", "sha256", "colorspace", "alpha", "format"):
        c.string(src, k, "source.", optional=True)
    params_raw = c.table(m, "params")
    try:
        params = PreprocessParams.from_dict(params_raw)
    except (ValueError, TypeError) as e:
        c.fail("params", str(e))
    # Levels: exactly the rule of every pyramid.
    sizes = level_sizes(w, h)
    levels = c.array(m, "levels", max_len=len(sizes))
    if len(levels) != len(sizes):
        c.fail("levels", f"{len(levels)} levels, a {w}x{h} texture has {len(sizes)}")
    for i, lv in enumerate(levels):
        pre = f"levels[{i}]."
        got = (c.integer(lv, "level", 0, 64, pre), c.integer(lv, "width", 1, MAX_SIDE, pre),
               c.integer(lv, "height", 1, MAX_SIDE, pre))
        if got != (i, *sizes[i]):
            c.fail(f"levels[{i}]", f"expected level {i} of {sizes[i][0]}x{sizes[i][1]}, got level {got[0]} "
                                   f"of {got[1]}x{got[2]}")
    if params.scheme == "spline":
        bins, counts = _validate_spline(c, m, params, len(sizes), nch)
        _validate_tail(c, m, len(sizes))
        return params, sizes, bins, counts
    # Frequency sets: the bin list the parameters produce, in row order.
    fs = c.table(m, "freqsets")
    tpf = texels_per_frequency(nch)
    if c.integer(fs, "texels_per_frequency", 1, 3, "freqsets.") != tpf:
        c.fail("freqsets.texels_per_frequency", f"{fs['texels_per_frequency']} for {nch} channel(s), expected {tpf}")
    cap = c.integer(fs, "capacity", 0, w * h, "freqsets.")
    expect = [(a, L, S) for L in range(params.fourier_from_level, len(sizes)) for S in range(L + 1)
              for a in range(params.angles)]
    bins_raw = c.array(fs, "bins", "freqsets.", max_len=len(expect))
    if len(bins_raw) != len(expect):
        c.fail("freqsets.bins", f"{len(bins_raw)} bins, the parameters give {len(expect)}")
    counts = []
    for r, b in enumerate(bins_raw):
        pre = f"freqsets.bins[{r}]."
        got = (c.integer(b, "row", 0, len(expect), pre), c.integer(b, "angle_sector", 0, params.angles - 1, pre),
               c.integer(b, "level", 0, len(sizes) - 1, pre), c.integer(b, "sub_level", 0, len(sizes) - 1, pre))
        if got != (r, *expect[r]):
            c.fail(f"freqsets.bins[{r}]", f"expected row {r} = (angle_sector, level, sub_level) {expect[r]}, "
                                          f"got row {got[0]} = {got[1:]}")
        counts.append(c.integer(b, "count", 0, cap, pre))
    size = c.array(fs, "image_size", "freqsets.")
    want = [cap * tpf, len(expect)]
    if size != want:
        c.fail("freqsets.image_size", f"expected {want} (capacity x texels, bins), got {_show(size)}")
    _validate_tail(c, m, len(sizes))
    return params, sizes, expect, counts


def _validate_tail(c: _Check, m: dict, n_levels: int) -> None:
    """The memory report, the files, the storage and the identity (both schemes)."""
    mem = c.table(m, "memory")
    for k in ("original_bytes", "mip_bytes", "sets_bytes", "mip_multiple", "sets_multiple", "total_multiple"):
        c.number(mem, k, "memory.", lo=0)
    files = c.table(m, "files")
    names = [c.file_name(files, "mip", "files."), c.file_name(files, "freqsets", "files.")]
    for key in sorted(files):
        if key not in ("mip", "freqsets"):
            names.append(c.file_name(files, key, "files."))
    if len(set(names)) != len(names) or "manifest.json" in names:
        c.fail("files", f"names {', '.join(map(_show, names))} repeat a file (each part is its own file beside "
                        f"manifest.json)")
    c.table(m, "identity", optional=True)
    store = c.table(m, "storage", optional=True)  # absent: float32 throughout (bundles before issue 21)
    for part in ("mip", "freqsets") if store else ():
        rec = c.table(store, part, "storage.")
        kind = c.string(rec, "type", f"storage.{part}.")
        if kind not in ("half", "float"):
            c.fail(f"storage.{part}.type", f"expected 'half' or 'float', got {_show(kind)}")
    _validate_residual(c, m, store, files, n_levels)


def _validate_residual(c: _Check, m: dict, store: dict, files: dict, n_levels: int) -> None:
    """A split pyramid (docs/formats.md, "Storage precision"): ``storage.mip.residual`` and
    ``files.mip_residual`` together, in a format-3 manifest, the residual's levels in range."""
    res = (store.get("mip") or {}).get("residual") if store else None
    if res is None:
        if RESIDUAL_FILE_KEY in files:
            c.fail(f"files.{RESIDUAL_FILE_KEY}", "listed, but storage.mip has no residual")
        return
    pre = "storage.mip.residual."
    if not isinstance(res, dict):
        c.fail(pre.rstrip("."), f"expected an object, got {_show(res)}")
    if store["mip"]["type"] != "half" or c.string(res, "type", pre) != "half":
        c.fail(pre.rstrip("."), "a residual needs storage.mip.type and its own type 'half'")
    if c.string(res, "file", pre) != RESIDUAL_FILE_KEY or RESIDUAL_FILE_KEY not in files:
        c.fail(pre + "file", f"expected {RESIDUAL_FILE_KEY!r}, a key of files")
    first = c.integer(res, "from_level", 0, min(1, n_levels - 1), pre)
    level0_bits = store["mip"].get("level0_significant_bits", store["mip"].get("significant_bits"))
    if (first == 0) != (isinstance(level0_bits, int) and level0_bits > 11):
        c.fail(pre + "from_level", f"{first}, but level 0 has {level0_bits!r} significant bits (a residual holds "
                                   f"level 0 exactly when it has more than half's 11)")
    c.integer(res, "bytes", 0, 1 << 62, pre)
    if c.number(res, "scale", pre) != RESIDUAL_SCALE:
        c.fail(pre + "scale", f"{res['scale']!r}, this fourtex reads residuals scaled by {RESIDUAL_SCALE:g}")
    if m.get("format_version", 1) < 3:
        c.fail("format_version", f"{m.get('format_version')!r}, but a residual file needs format 3 (a reader "
                                 f"of format 2 would not add it)")


def _validate_spline(c: _Check, m: dict, params, n_levels: int, nch: int) -> tuple:
    """A spline manifest's ``spline`` and ``freqsets`` sections; returns ``(bins [(a, L, E)], counts)``."""
    sp = c.table(m, "spline")
    gammas = c.array(sp, "gammas", "spline.", max_len=n_levels)
    if len(gammas) != n_levels:
        c.fail("spline.gammas", f"{len(gammas)} values, the texture has {n_levels} levels")
    for i in range(n_levels):
        g = c.number({"g": gammas[i]}, "g", f"spline.gammas[{i}]", lo=GAMMA_RANGE[0])
        if g > GAMMA_RANGE[1]:
            c.fail(f"spline.gammas[{i}]", f"must be in [{GAMMA_RANGE[0]:g}, {GAMMA_RANGE[1]:g}], got {g!r}")
    shift = c.number(sp, "lod_shift", "spline.", lo=LOD_SHIFT_RANGE[0])
    aniso = c.number(sp, "anisotropy", "spline.", lo=ANISOTROPY_RANGE[0])
    probes = c.integer(sp, "probes", 1, MAX_PROBES, "spline.")
    if shift > LOD_SHIFT_RANGE[1] or aniso > ANISOTROPY_RANGE[1]:
        c.fail("spline", f"lod_shift {shift!r} or anisotropy {aniso!r} out of range")
    if c.integer(sp, "elongations", 1, 64, "spline.") != SPLINE_ELONGATIONS:
        c.fail("spline.elongations", f"{sp['elongations']}, this fourtex reads {SPLINE_ELONGATIONS} classes")
    budget = c.get(sp, "budget", "spline.")
    if budget != "all":
        c.number(sp, "budget", "spline.", lo=BUDGET_RANGE[0])
    terms = c.get(sp, "terms", "spline.")
    if terms != "all":
        c.integer(sp, "terms", 1, MAX_STORED_ENTRIES, "spline.")
    for name, got in (("lod_shift", shift), ("anisotropy", aniso), ("probes", probes)):
        want = getattr(params, name)
        if want != "auto" and got != want:
            c.fail(f"spline.{name}", f"{got!r} differs from params.{name} {want!r}")
    fs = c.table(m, "freqsets")
    tpf = texels_per_frequency(nch)
    if c.integer(fs, "texels_per_frequency", 1, 3, "freqsets.") != tpf:
        c.fail("freqsets.texels_per_frequency", f"{fs['texels_per_frequency']} for {nch} channel(s), expected {tpf}")
    expect = spline_bins(n_levels, params.angles, SPLINE_ELONGATIONS)
    bins_raw = c.array(fs, "bins", "freqsets.", max_len=len(expect))
    if len(bins_raw) != len(expect):
        c.fail("freqsets.bins", f"{len(bins_raw)} bins, the parameters give {len(expect)}")
    entries = c.integer(fs, "entries", 0, MAX_STORED_ENTRIES, "freqsets.")
    counts, offset = [], 0
    for r, b in enumerate(bins_raw):
        pre = f"freqsets.bins[{r}]."
        got = (c.integer(b, "row", 0, len(expect), pre), c.integer(b, "angle_sector", 0, params.angles - 1, pre),
               c.integer(b, "level", 0, n_levels - 1, pre),
               c.integer(b, "elongation", 0, SPLINE_ELONGATIONS - 1, pre))
        if got != (r, *expect[r]):
            c.fail(f"freqsets.bins[{r}]", f"expected row {r} = (angle_sector, level, elongation) {expect[r]}, "
                                          f"got row {got[0]} = {got[1:]}")
        if c.integer(b, "offset", 0, entries, pre) != offset:
            c.fail(pre + "offset", f"expected {offset} (the counts of the bins before), got {b['offset']}")
        counts.append(c.integer(b, "count", 0, entries - offset, pre))
        offset += counts[-1]
    if offset != entries:
        c.fail("freqsets.entries", f"{entries}, the bins' counts add up to {offset}")
    per_row, rows = row_layout(entries)
    if c.integer(fs, "entries_per_row", 1, MAX_ENTRIES_PER_ROW, "freqsets.") != per_row:
        c.fail("freqsets.entries_per_row", f"{fs['entries_per_row']}, {entries} entries are packed {per_row} a row")
    if c.array(fs, "image_size", "freqsets.") != [per_row * tpf, rows]:
        c.fail("freqsets.image_size", f"expected {[per_row * tpf, rows]} (entries per row x texels, rows), "
                                      f"got {_show(fs['image_size'])}")
    return expect, counts


def validate_spline_values(kx, ky, coef, image, entries: int, tpf: int, width: int, height: int, path) -> None:
    """Packed spline entries: integer frequencies of the signed range, finite coefficients, zero padding."""
    if not np.all(np.isfinite(image)):
        raise FormatError("non-finite values", path)
    if np.any(np.abs(kx) > width // 2) or np.any(np.abs(ky) > height // 2):
        raise FormatError(f"frequencies outside the signed range of a {width}x{height} texture", path)
    flat = np.asarray(image).reshape(-1, 4 * tpf)
    if np.any(flat[entries:]) or np.any(flat[:entries, 2 + 2 * coef.shape[1]:]):
        raise FormatError("non-zero padding after the last entry or after an entry's channels", path)
    if np.any(np.rint(flat[:entries, :2]) != flat[:entries, :2]):
        raise FormatError("non-integer frequencies", path)


_HEX64 = re.compile(r"[0-9a-f]{64}")


def validate_records(m: dict, path) -> dict | None:
    """The integrity records of a manifest (format 2 on), checked against its ``files``; None for format 1.

    Every file the manifest lists has exactly one record ``{size, sha256}`` and there is
    no record of anything else; a format-2 manifest without records is damaged (every
    format-2 writer wrote them).
    """
    c = _Check(path)
    if m.get("format_version", 1) < 2 and "integrity" not in m:
        return None
    records = c.table(m, "integrity")
    listed = sorted(m["files"].values())
    for name in listed:
        rec = c.table(records, name, "integrity.") if name in records else c.fail(
            "integrity", f"no record of {name!r}, which files lists")
        c.integer(rec, "size", 0, 1 << 62, f"integrity.{name}.")
        if not _HEX64.fullmatch(c.string(rec, "sha256", f"integrity.{name}.")):
            c.fail(f"integrity.{name}.sha256", f"expected 64 lowercase hex digits, got {_show(rec['sha256'])}")
    extra = sorted(set(records) - set(listed), key=str)
    if extra:
        c.fail("integrity", f"records {', '.join(map(_show, extra[:4]))}, which files does not list")
    return records


def validate_mip_levels(specs: list, sizes: list, channels: int, path) -> None:
    """Check the MIP levels' headers of ``mip.exr`` (``specs``: one ImageSpec a level) against the manifest."""
    if len(specs) != len(sizes):
        raise FormatError(f"{len(specs)} MIP levels, the manifest lists {len(sizes)}", path)
    for i, (spec, (w, h)) in enumerate(zip(specs, sizes, strict=True)):
        if (spec.width, spec.height, spec.nchannels) != (w, h, channels):
            raise FormatError(f"{spec.width}x{spec.height} with {spec.nchannels} channel(s), the manifest says "
                              f"{w}x{h} with {channels}", path, f"level {i}")


def validate_freqsets_spec(spec, rows: int, texels: int, path) -> None:
    """Check ``freqsets.exr``'s header: ``rows`` x ``texels`` RGBA (one row per bin)."""
    if (spec.width, spec.height, spec.nchannels) != (texels, rows, 4):
        raise FormatError(f"{spec.width}x{spec.height} with {spec.nchannels} channel(s), expected {texels}x{rows} "
                          f"RGBA (capacity x texels per frequency, one row per bin)", path)


def validate_freqsets_values(kx, ky, coef, counts, width: int, height: int, path) -> None:
    """Stored frequencies are integers of the signed range, coefficients finite, padding zero."""
    if not np.all(np.isfinite(coef)):
        raise FormatError("non-finite coefficients", path)
    used = np.arange(kx.shape[1])[None, :] < np.asarray(counts)[:, None]
    if np.any(np.abs(kx[used]) > width // 2) or np.any(np.abs(ky[used]) > height // 2):
        raise FormatError(f"frequencies outside the signed range of a {width}x{height} texture", path)
    if np.any(kx[~used]) or np.any(ky[~used]) or np.any(coef[~used]):
        raise FormatError("non-zero padding after a row's count of entries", path)


# --------------------------------------------------------------------------- SBM files

SBM_ARRAYS = {"direction": 3, "weight": None, "spread": None, "covariance": 3}


def validate_sbm_header(header: dict, path, file_size: int, data_start: int, *, versions=(1, 2)) -> list:
    """Check an SBM header against the file: returns, per level, ``{name: (offset, shape)}``.

    Raises
    ------
    FormatError
        Naming ``path``, the key and the reason.
    """
    c = _Check(path)
    if c.string(header, "format") != "fourtex-sbm":
        c.fail("format", f"expected 'fourtex-sbm', got {_show(header['format'])}")
    version = c.integer(header, "version", 0, 1 << 30)
    if version not in versions:
        c.fail("version", f"{version} not supported (this reads {', '.join(map(str, versions))})")
    if c.string(header, "byte_order", optional=True) not in (None, "little"):
        c.fail("byte_order", "only 'little' is supported")
    if "alignment" in header:
        c.integer(header, "alignment", 1, 1 << 20)
    c.table(header, "source", optional=True)
    params = c.table(header, "params", optional=True)
    if "vectors" in params:
        v = params["vectors"]
        if v != "auto" and (isinstance(v, bool) or not isinstance(v, int) or not 1 <= v <= MAX_VECTORS):
            c.fail("params.vectors", f"expected 'auto' or 1..{MAX_VECTORS}, got {_show(v)}")
    levels = c.array(header, "levels", max_len=64)
    if not levels:
        c.fail("levels", "no levels")
    w0 = c.integer(levels[0], "width", 1, MAX_SIDE, "levels[0].")
    h0 = c.integer(levels[0], "height", 1, MAX_SIDE, "levels[0].")
    if w0 * h0 > default_max_pixels():
        c.fail("levels[0]", f"{w0}x{h0} exceeds the pixel limit of {default_max_pixels():,}")
    for key, val in (("width", w0), ("height", h0)):
        if key in header and header[key] != val:
            c.fail(key, f"{_show(header[key])} differs from level 0's {val}")
    sizes = level_sizes(w0, h0)
    if len(levels) > len(sizes):
        c.fail("levels", f"{len(levels)} levels, a {w0}x{h0} map has at most {len(sizes)}")
    names = [n for n in SBM_ARRAYS if version >= 2 or n != "covariance"]
    out, spans = [], []
    for i, lv in enumerate(levels):
        pre = f"levels[{i}]."
        if c.integer(lv, "level", 0, 64, pre) != i:
            c.fail(pre + "level", f"expected {i}, got {lv['level']}")
        wl, hl = c.integer(lv, "width", 1, MAX_SIDE, pre), c.integer(lv, "height", 1, MAX_SIDE, pre)
        if (wl, hl) != sizes[i]:
            c.fail(f"levels[{i}]", f"{wl}x{hl}, level {i} of a {w0}x{h0} map is {sizes[i][0]}x{sizes[i][1]}")
        k = c.integer(lv, "k", 1, MAX_VECTORS, pre)
        arrays = c.table(lv, "arrays", pre)
        got = {}
        for name in names:
            ap = f"{pre}arrays.{name}."
            spec = c.table(arrays, name, f"{pre}arrays.")
            if c.string(spec, "dtype", ap) != "<f4":
                c.fail(ap + "dtype", f"expected '<f4', got {_show(spec['dtype'])}")
            shape = [hl, wl, k] + ([SBM_ARRAYS[name]] if SBM_ARRAYS[name] else [])
            if c.array(spec, "shape", ap, max_len=4) != shape:
                c.fail(ap + "shape", f"expected {shape}, got {_show(spec['shape'])}")
            nbytes = 4 * math.prod(shape)
            if c.integer(spec, "nbytes", 0, file_size, ap) != nbytes:
                c.fail(ap + "nbytes", f"expected {nbytes} for shape {shape}, got {spec['nbytes']}")
            off = c.integer(spec, "offset", data_start, file_size, ap)
            if off + nbytes > file_size:
                c.fail(ap + "offset", f"array ends at byte {off + nbytes:,}, past the end of the "
                                      f"{file_size:,}-byte file (truncated?)")
            spans.append((off, off + nbytes, ap.rstrip(".")))
            got[name] = (off, tuple(shape))
        out.append(got)
    spans.sort()
    for (_, a1, an), (b0, b1, bn) in pairwise(spans):
        if b0 < a1 and b1 > b0:
            c.fail(bn, f"overlaps {an}")
    return out


def validate_sbm_level(i: int, direction, weight, spread, covariance, path) -> None:
    """Values of one SBM level: finite, unit directions, weights in [0, 1] summing to 1, spreads in [0, 1]."""
    key = f"levels[{i}]"
    for name, a in (("direction", direction), ("weight", weight), ("spread", spread), ("covariance", covariance)):
        if a is not None and not np.all(np.isfinite(a)):
            raise FormatError(f"non-finite {name} values", path, key)
    norm = np.sqrt(np.sum(np.asarray(direction, np.float64) ** 2, axis=-1))
    if np.any(np.abs(norm - 1.0) > UNIT_TOLERANCE):
        raise FormatError("direction vectors are not unit length", path, key)
    if np.any(weight < 0) or np.any(weight > 1 + WEIGHT_SUM_TOLERANCE):
        raise FormatError("weights outside [0, 1]", path, key)
    if np.any(np.abs(np.sum(weight, axis=-1, dtype=np.float64) - 1.0) > WEIGHT_SUM_TOLERANCE):
        raise FormatError("a texel's weights do not sum to 1", path, key)
    if np.any(spread < 0) or np.any(spread > 1 + UNIT_TOLERANCE):
        raise FormatError("spreads outside [0, 1]", path, key)
