"""SBM files: the multi-vector normal pyramid on disk (binary layout and plain-text export).

Binary layout (version 2), all integers and arrays little-endian::

    offset   size   content
    0        8      magic  b"\\x89FTXSBM\\n"  (89 46 54 58 53 42 4D 0A)
    8        4      uint32 header length N in bytes
    12       N      UTF-8 JSON header, padded with spaces (0x20) so that 12 + N is a
                    multiple of 64
    ...             the arrays, each starting at the absolute byte offset its header entry
                    gives (a multiple of 64), zero bytes between them, C (row-major) order

The JSON header (keys sorted)::

    {"format": "fourtex-sbm", "version": 2, "byte_order": "little", "alignment": 64,
     "width": W, "height": H,                        # level-0 size
     "source": {"name": ..., "sha256": ..., "kind": "normal"|"height", ...},
     "params": {...},                                # the pre-processing parameters
     "fourtex_version": "...",
     "levels": [{"level": L, "width": W_L, "height": H_L, "k": k_L,
                 "arrays": {"direction": {"dtype": "<f4", "shape": [H_L, W_L, k_L, 3],
                                          "offset": o, "nbytes": n},
                            "weight":    {"dtype": "<f4", "shape": [H_L, W_L, k_L], ...},
                            "spread":    {"dtype": "<f4", "shape": [H_L, W_L, k_L], ...},
                            "covariance": {"dtype": "<f4", "shape": [H_L, W_L, k_L, 3], ...}}},
                ...]}

Per texel ``[y, x]`` (row y from the top) slot ``j``: ``direction`` is the unit mean
direction of exemplar group j (x right, y up, z out), ``weight`` its share of the
texel's level-0 normals (slots sum to 1), ``spread`` its ``Q = 1 - |mean|``, and
``covariance`` the members' covariance in the plane across the direction,
``(c_tt, c_tb, c_bb) = (E[(n.t)^2], E[(n.t)(n.b)], E[(n.b)^2])`` in the basis
``t, b`` of :func:`fourtex._kernels.frames.frame` (Duff et al. 2017: for ``d = (x, y, z)``,
``s = sign(z)`` (+1 at 0), ``a = -1 / (s + z)``, ``c = x y a``, ``t = (1 + s x^2 a, s c,
-s x)``, ``b = (c, s + y^2 a, -y)``). It tells the shape of the group (a 1-D arc of
normals has one non-zero eigenvalue); zeros mean one direction or, for the unused slots,
nothing. Live groups come first, by decreasing weight; unused slots have weight 0,
spread 0, covariance 0 and direction (0, 0, 1). Version-1 files (no ``covariance``)
still load, with ``covariance = None`` (isotropic lobes). Reading needs only numpy::

    magic = f.read(8); n = struct.unpack("<I", f.read(4))[0]; hdr = json.loads(f.read(n))
    a = hdr["levels"][L]["arrays"]["direction"]
    f.seek(a["offset"]); d = np.frombuffer(f.read(a["nbytes"]), a["dtype"]).reshape(a["shape"])

The text export (``.sbm.txt``) has ``#`` comment lines (format, source, parameters, level
sizes) and then one line per exemplar (slots with weight 0 are left out)::

    level x y slot dir_x dir_y dir_z weight spread cov_tt cov_tb cov_bb

with the float32 values printed to 9 significant digits, so they read back bit for bit.

Integrity (docs/batch.md, "Integrity records"): the header's ``integrity`` holds
``arrays_sha256`` (every array's bytes in header order, padding excluded) and, since
issue 23, ``header_sha256`` (the header's canonical JSON without that one entry), and
the file ends where its last array ends. :func:`check_sbm` checks all of it -- the
same check for ``fourtex verify``, incremental runs and :func:`load_sbm`.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import struct
from dataclasses import dataclass
from typing import Any

import numpy as np

from fourtex.core.errors import FourtexError
from fourtex.core.types import PathLike
from fourtex.formats.validate import (
    MAX_JSON_BYTES,
    Check,
    FormatError,
    canonical_sha256,
    parse_json,
    validate_sbm_header,
    validate_sbm_level,
)
from fourtex.io.atomic import atomic_open
from fourtex.io.files import open_regular

MAGIC = b"\x89FTXSBM\n"
VERSION = 2
#: Versions this module reads (1: no covariance).
READ_VERSIONS = (1, 2)
ALIGN = 64
ARRAY_NAMES = ("direction", "weight", "spread", "covariance")
_DTYPE = np.dtype("<f4")
#: Header key of the records and the names of its two digests.
INTEGRITY_KEY = "integrity"
NO_RECORD = "no integrity record (written before fourtex 0.2.0 recorded one)"
NO_DIGEST = "no header digest (written before issue 23)"
_HEX64 = re.compile(r"[0-9a-f]{64}")
_CHUNK = 1 << 20


@dataclass
class SBMLevel:
    """One level of a Super Bump Mapping pyramid.

    Attributes
    ----------
    level : int
    direction : ndarray, shape (H, W, k, 3), float32
        Unit group directions; (0, 0, 1) in unused slots.
    weight : ndarray, shape (H, W, k), float32
        Group weights (members / block size), summing to 1 per texel; 0 in unused slots.
    spread : ndarray, shape (H, W, k), float32
        ``Q = 1 - |mean of members|`` in [0, 1]; 0 in unused slots.
    covariance : ndarray, shape (H, W, k, 3), float32, or None
        The members' covariance in the tangent plane of ``direction``, as
        ``(c_tt, c_tb, c_bb)`` in the basis ``t, b`` of :func:`fourtex._kernels.frames.frame`
        (radians squared, to first order); 0 for single-direction groups and unused
        slots. None for version-1 files (isotropic lobes).
    """

    level: int
    direction: np.ndarray
    weight: np.ndarray
    spread: np.ndarray
    covariance: np.ndarray | None = None

    def __post_init__(self):
        d, w, q, c = self.direction, self.weight, self.spread, self.covariance
        if d.ndim != 4 or d.shape[3] != 3 or w.shape != d.shape[:3] or q.shape != d.shape[:3]:
            raise ValueError(f"inconsistent SBM level shapes {d.shape}, {w.shape}, {q.shape}")
        if c is not None and c.shape != d.shape:
            raise ValueError(f"inconsistent SBM covariance shape {c.shape} (directions {d.shape})")

    @property
    def height(self) -> int:
        return self.direction.shape[0]

    @property
    def width(self) -> int:
        return self.direction.shape[1]

    @property
    def k(self) -> int:
        """Slots per texel."""
        return self.direction.shape[2]

    @property
    def live(self) -> np.ndarray:
        """Live groups (weight > 0) per texel, shape (H, W), int."""
        return np.count_nonzero(self.weight > 0, axis=2)


def write_sbm(path, levels: list[SBMLevel], meta: dict) -> None:
    """Write levels in the binary layout above, atomically.

    Parameters
    ----------
    path : str or Path
    levels : list of SBMLevel
        Level 0 first.
    meta : dict
        JSON-serialisable entries added to the header (``source``, ``params``, ...).
    """
    arrays = []
    level_entries = []
    for lv in levels:
        entry: dict[str, Any] = {"level": int(lv.level), "width": lv.width, "height": lv.height, "k": lv.k,
                                 "arrays": {}}
        for name in ARRAY_NAMES:
            a = getattr(lv, name)
            if a is None:  # no covariance: isotropic lobes, stored as zeros
                a = np.zeros(lv.direction.shape, _DTYPE)
            a = np.ascontiguousarray(a, dtype=_DTYPE)
            entry["arrays"][name] = {"dtype": _DTYPE.str, "shape": list(a.shape), "offset": 0,
                                     "nbytes": int(a.nbytes)}
            arrays.append((entry["arrays"][name], a))
        level_entries.append(entry)
    header = dict(meta)
    header.update({"format": "fourtex-sbm", "version": VERSION, "byte_order": "little",
                   "alignment": ALIGN, "levels": level_entries})
    if levels:
        header.setdefault("width", levels[0].width)
        header.setdefault("height", levels[0].height)
    # The digests: arrays first; the header's own once the offsets are final (same length: 64 hex digits).
    header[INTEGRITY_KEY] = {**(header.get(INTEGRITY_KEY) or {}), "arrays_sha256": sbm_arrays_sha256(levels),
                             "header_sha256": "0" * 64}
    # Offsets depend on the header length, which depends on the offsets' digits:
    # iterate until the padded length stops changing (two or three passes).
    hlen = 0
    while True:
        pos = _align(12 + hlen)
        for spec, a in arrays:
            spec["offset"] = pos
            pos = _align(pos + a.nbytes)
        text = json.dumps(header, sort_keys=True, separators=(",", ":"), ensure_ascii=True).encode("utf-8")
        need = _align(12 + len(text)) - 12
        if need == hlen:
            break
        hlen = need
    header[INTEGRITY_KEY]["header_sha256"] = header_digest(header)
    sealed = json.dumps(header, sort_keys=True, separators=(",", ":"), ensure_ascii=True).encode("utf-8")
    assert len(sealed) == len(text)  # only the 64 placeholder digits changed
    text = sealed
    blob = text + b" " * (hlen - len(text))
    with atomic_open(path) as f:
        f.write(MAGIC)
        f.write(struct.pack("<I", hlen))
        f.write(blob)
        pos = 12 + hlen
        for spec, a in arrays:
            f.write(b"\0" * (spec["offset"] - pos))
            f.write(a.data)  # the array's own buffer: no copy of up to hundreds of MB
            pos = spec["offset"] + a.nbytes


def read_sbm_header(path) -> dict:
    """The JSON header of an SBM file (see the module docstring), validated against the file.

    The header length is checked against the file's size before it is read, and the
    header against the schema of :func:`fourtex.formats.validate.validate_sbm_header`
    (types, level sizes, array shapes, offsets inside the file).

    Raises
    ------
    FormatError
        Not an SBM file, truncated, an unsupported version or a header that does not
        follow the format; names the file and the key.
    """
    header, _, _ = _read_header(str(path))
    return header


def _read_header(path: str):
    """``(header, layout, file size)``; FormatError for anything the format does not allow."""
    try:
        with open_regular(path) as f:
            size = os.fstat(f.fileno()).st_size
            head = f.read(12)
            if len(head) < 12 or head[:8] != MAGIC:
                raise FormatError("not an SBM file (bad magic)", path)
            (n,) = struct.unpack("<I", head[8:12])
            if n > min(size - 12, MAX_JSON_BYTES):
                raise FormatError(f"header length {n:,} exceeds the {size:,}-byte file (truncated or corrupt)",
                                  path)
            raw = f.read(n)
    except FourtexError as e:  # missing, a FIFO, a device: open_regular's reason
        raise FormatError(e.reason, path) from None
    except OSError as e:
        raise FormatError(f"cannot read ({e.strerror or e})", path) from None
    if len(raw) != n:
        raise FormatError("truncated SBM header", path)
    header = parse_json(raw, path, "SBM header")
    layout = validate_sbm_header(header, path, size, 12 + n, versions=READ_VERSIONS)
    return header, layout, size


def header_digest(header: dict) -> str:
    """SHA-256 of a header's canonical JSON without ``integrity.header_sha256`` (what that entry records)."""
    records = {k: v for k, v in (header.get(INTEGRITY_KEY) or {}).items() if k != "header_sha256"}
    return canonical_sha256({**header, INTEGRITY_KEY: records})


def sbm_arrays_sha256(levels) -> str:
    """SHA-256 of the arrays of an SBM pyramid as :func:`write_sbm` stores them.

    ``levels`` are `SBMLevel` objects, level 0 first; a missing covariance counts as the
    zeros the writer stores.
    """
    h = hashlib.sha256()
    for lv in levels:
        for name in ARRAY_NAMES:
            a = getattr(lv, name)
            if a is None:
                a = np.zeros(lv.direction.shape, "<f4")
            h.update(np.ascontiguousarray(a, dtype="<f4").data)
    return h.hexdigest()


def check_sbm(path, *, hashes: bool = True) -> Check:
    """Check an SBM file: its header (schema), the header's digest, the file's size and (``hashes``) the arrays' hash.

    What :func:`load_sbm` checks before reading arrays, and ``fourtex verify`` and
    incremental runs call valid or damaged.
    """
    path = str(path)
    check = Check(path, "sbm")
    try:
        header, layout, size = _read_header(path)
    except FormatError as e:
        check.errors.append(e)
        return check
    check.header, check.layout = header, layout
    end = max((off + _DTYPE.itemsize * int(np.prod(shape)) for lv in layout for off, shape in lv.values()),
              default=0)
    if size != end:
        check.fail(f"{size} bytes, the header's arrays end at byte {end}" + (" (truncated)" if size < end else ""),
                   path)
        return check
    records = header.get(INTEGRITY_KEY)
    if records is None:
        check.verified, check.unverified = False, NO_RECORD
        return check
    if not isinstance(records, dict):
        check.fail(f"expected an object, got {type(records).__name__}", path, INTEGRITY_KEY)
        return check
    for key in ("arrays_sha256", "header_sha256"):
        if key in records and not (isinstance(records[key], str) and _HEX64.fullmatch(records[key])):
            check.fail("expected 64 lowercase hex digits", path, f"{INTEGRITY_KEY}.{key}")
            return check
    if "header_sha256" in records and records["header_sha256"] != header_digest(header):
        check.fail("content differs from its recorded SHA-256 (edited or damaged)", path,
                   f"{INTEGRITY_KEY}.header_sha256")
        return check
    if "arrays_sha256" not in records:
        check.verified, check.unverified = False, NO_RECORD
    elif "header_sha256" not in records:
        check.verified, check.unverified = False, NO_DIGEST
    if hashes and "arrays_sha256" in records:
        h = hashlib.sha256()
        try:
            with open_regular(path) as f:
                for lv in layout:
                    for off, shape in lv.values():
                        f.seek(off)
                        left = _DTYPE.itemsize * int(np.prod(shape))
                        while left > 0:
                            chunk = f.read(min(left, _CHUNK))
                            if not chunk:
                                break
                            h.update(chunk)
                            left -= len(chunk)
        except (OSError, FourtexError) as e:
            check.fail(f"cannot read ({getattr(e, 'reason', None) or getattr(e, 'strerror', None) or e})", path)
            return check
        if h.hexdigest() != records["arrays_sha256"]:
            check.fail("arrays differ from their recorded SHA-256", path)
    return check


def load_sbm(path: PathLike, *, verify: bool = True) -> list[SBMLevel]:
    """Load an SBM file: one `SBMLevel` per level, level 0 first (float32 arrays).

    Runs :func:`check_sbm` first (header schema and digest, file size) and refuses what
    it calls damaged; with ``verify`` (the default: hashing costs a few per cent of the
    read) the arrays' bytes are hashed as they are read and compared with the record.
    Every level's values are checked after (finite, unit directions, weights in [0, 1]
    summing to 1, spreads in [0, 1]).

    Raises
    ------
    FormatError
        Not an SBM file, corrupt, truncated, with bytes appended or arrays that differ
        from their recorded hash (names the file and the key).

    Examples
    --------
    >>> import pathlib, tempfile
    >>> import numpy as np
    >>> from fourtex import load_sbm
    >>> from fourtex.formats.sbmfile import SBMLevel, write_sbm
    >>> tmp = tempfile.TemporaryDirectory()
    >>> up = np.zeros((2, 2, 1, 3), np.float32)
    >>> up[..., 2] = 1.0  # one flat lobe per texel
    >>> flat = SBMLevel(0, up, np.ones((2, 2, 1), np.float32), np.zeros((2, 2, 1), np.float32))
    >>> write_sbm(pathlib.Path(tmp.name) / "flat.sbm", [flat], {})
    >>> levels = load_sbm(pathlib.Path(tmp.name) / "flat.sbm")
    >>> len(levels), levels[0].direction.shape, levels[0].direction[0, 0, 0].tolist()
    (1, (2, 2, 1, 3), [0.0, 0.0, 1.0])
    >>> tmp.cleanup()
    """
    path = str(path)
    check = check_sbm(path, hashes=False)
    check.raise_first()
    assert check.header is not None and check.layout is not None  # raise_first() refused the rest
    want = (check.header.get(INTEGRITY_KEY) or {}).get("arrays_sha256") if verify else None
    h = hashlib.sha256()
    out = []
    with open_regular(path) as f:
        for i, arrays in enumerate(check.layout):
            got: dict[str, Any] = {"covariance": None}
            for name, (off, shape) in arrays.items():
                f.seek(off)
                nbytes = _DTYPE.itemsize * int(np.prod(shape))
                buf = f.read(nbytes)
                if len(buf) != nbytes:
                    raise FormatError(f"truncated array {name}", path, f"levels[{i}]")
                h.update(buf)
                got[name] = np.frombuffer(buf, dtype=_DTYPE).reshape(shape).copy()
            out.append((i, got))
    if want is not None and h.hexdigest() != want:
        raise FormatError("arrays differ from their recorded SHA-256", path)
    levels = []
    for i, got in out:
        validate_sbm_level(i, got["direction"], got["weight"], got["spread"], got["covariance"], path)
        levels.append(SBMLevel(i, got["direction"], got["weight"], got["spread"], got["covariance"]))
    return levels


def write_sbm_text(path, levels: list[SBMLevel], meta: dict) -> None:
    """Write the plain-text export (see the module docstring), atomically."""
    with atomic_open(path) as f:
        f.write(f"# fourtex SBM text export, format version {VERSION}\n".encode())
        src = meta.get("source", {})
        # a source name that is not UTF-8 is written as its own bytes (incremental runs compare them so)
        line = f"# source: {src.get('name', '?')} sha256 {src.get('sha256', '?')}\n"
        f.write(line.encode("utf-8", "surrogateescape"))
        params = json.dumps(meta.get("params", {}), sort_keys=True, separators=(",", ":"))
        f.write(f"# params: {params}\n".encode())
        for lv in levels:
            f.write(f"# level {lv.level}: {lv.width}x{lv.height} texels, {lv.k} slots\n".encode())
        f.write(b"# one line per exemplar (weight-0 slots omitted); y = row from the top:\n")
        f.write(b"# level x y slot dir_x dir_y dir_z weight spread cov_tt cov_tb cov_bb\n")
        for lv in levels:
            y, x, j = np.nonzero(lv.weight > 0)
            if y.size == 0:
                continue
            d = lv.direction[y, x, j].astype(np.float64)
            cols = np.column_stack([np.full(y.size, lv.level), x, y, j]).astype(np.int64)
            cov = np.zeros((y.size, 3)) if lv.covariance is None else lv.covariance[y, x, j]
            vals = np.column_stack([d, lv.weight[y, x, j], lv.spread[y, x, j], cov]).astype(np.float64)
            # Row chunks keep memory bounded; '%.9g' round-trips float32 exactly.
            for s in range(0, y.size, 1 << 16):
                e = min(y.size, s + (1 << 16))
                lines = [f"{a} {b} {c} {dd} " + " ".join(f"{v:.9g}" for v in vs)
                         for (a, b, c, dd), vs in zip(cols[s:e].tolist(), vals[s:e].tolist(), strict=True)]
                f.write(("\n".join(lines) + "\n").encode())


def _align(n: int) -> int:
    return -(-n // ALIGN) * ALIGN
