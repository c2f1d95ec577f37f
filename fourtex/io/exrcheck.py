"""Is a just-written OpenEXR file whole? Its chunk table checked against the file, without decoding a pixel.

A bundle's EXR files used to be read back in full and compared after writing, because
neither OpenImageIO nor OpenEXR reports every failed write: OpenEXR writes a file's
chunk offset table when it closes the file, in a destructor that swallows errors, so a
full disk or a file-size limit at that moment leaves a file whose table is zeros or whose
last chunks are missing, and ``close`` says nothing. Decoding the whole file again cost as
much as writing it (issue 21). What such a failure leaves is visible in the file's
structure alone, so :func:`check_exr_chunks` reads only the header, the offset table and
each chunk's small header:

- every offset points past the table and inside the file;
- the chunk there is the one the table says (scanline: its first line; tiled: its tile
  and level), with a positive size that ends inside the file;
- the chunks do not overlap and the last one ends exactly at the end of the file.

It handles what :mod:`fourtex.formats.bundle` writes -- single-part scanline files and
single-part tiled files of one level or MIP-mapped (rounding down or up) -- in every
lossless or lossy compression; anything else (deep, multi-part, ripmaps) is refused as
unexpected. The file's bytes can still be wrong where a disk corrupts them silently; that
is what the integrity records of the manifest catch later (docs/batch.md).
"""

from __future__ import annotations

import itertools
import math
import mmap
import struct

from fourtex.core.errors import FourtexError

_MAGIC = 20000630
#: Scanlines per chunk of each compression (OpenEXR's ``Compression`` enum, in order).
_LINES_PER_CHUNK = {0: 1, 1: 1, 2: 1, 3: 16, 4: 32, 5: 16, 6: 32, 7: 32, 8: 32, 9: 256}


def check_exr_chunks(path, *, name: str | None = None) -> None:
    """Raise FourtexError unless ``path``'s chunk table describes exactly the chunks in the file.

    Parameters
    ----------
    path : str or Path
        A single-part scanline or tiled OpenEXR file just written.
    name : str, optional
        The name errors give (default ``path``).
    """
    name = str(path) if name is None else name
    with open(path, "rb") as f:
        size = f.seek(0, 2)
        if size < 8:
            raise FourtexError(f"written file is {size} bytes long (disk full?)", name)
        with mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as data:
            header, end = _header(data, name)
            expect = _expected_chunks(header, name)
            _check_table(data, end, expect, header["tiled"], name)


def _header(data, name: str):
    magic, version = struct.unpack_from("<iI", data, 0)
    if magic != _MAGIC:
        raise FourtexError("written file is not OpenEXR (disk full?)", name)
    if version & 0x1800:  # deep data or multi-part: fourtex writes neither
        raise FourtexError("written file is a deep or multi-part OpenEXR file, not what fourtex writes", name)
    header = {"tiled": bool(version & 0x200)}
    pos = 8
    while True:
        key, pos = _cstring(data, pos, name)
        if not key:
            return header, pos
        kind, pos = _cstring(data, pos, name)
        if pos + 4 > len(data):
            raise FourtexError("written file ends inside its header (disk full?)", name)
        (n,) = struct.unpack_from("<i", data, pos)
        pos += 4
        if n < 0 or pos + n > len(data):
            raise FourtexError("written file ends inside its header (disk full?)", name)
        if key == "dataWindow" and kind == "box2i":
            header["window"] = struct.unpack_from("<4i", data, pos)
        elif key == "compression" and kind == "compression":
            header["compression"] = data[pos]
        elif key == "tiles" and kind == "tiledesc":
            header["tiles"] = struct.unpack_from("<IIB", data, pos)
        pos += n


def _cstring(data, pos: int, name: str):
    end = data.find(b"\0", pos, pos + 256)
    if end < 0:
        raise FourtexError("written file ends inside its header (disk full?)", name)
    return data[pos:end].decode("latin-1"), end + 1


def _expected_chunks(header: dict, name: str) -> list:
    """What each entry of the offset table must point at: ``(y,)`` or ``(tx, ty, lx, ly)``."""
    if "window" not in header or "compression" not in header:
        raise FourtexError("written file lacks its data window or compression (disk full?)", name)
    x0, y0, x1, y1 = header["window"]
    w, h = x1 - x0 + 1, y1 - y0 + 1
    if not header["tiled"]:
        step = _LINES_PER_CHUNK.get(header["compression"])
        if step is None:
            raise FourtexError(f"written file has unknown compression {header['compression']}", name)
        return [(y0 + y,) for y in range(0, h, step)]
    if "tiles" not in header:
        raise FourtexError("written tiled file lacks its tile description (disk full?)", name)
    tw, th, mode = header["tiles"]
    level_mode, rounding = mode & 0xF, mode >> 4
    if level_mode == 0:
        sizes = [(w, h)]
    elif level_mode == 1:
        top = max(w, h)
        count = (top.bit_length() if rounding == 0 else math.ceil(math.log2(top)) + 1) if top > 1 else 1
        rnd = (lambda n, lv: max(1, n >> lv)) if rounding == 0 else (lambda n, lv: max(1, -(-n >> lv)))
        sizes = [(rnd(w, lv), rnd(h, lv)) for lv in range(count)]
    else:
        raise FourtexError("written file is a ripmap, not what fourtex writes", name)
    return [(tx, ty, lv, lv) for lv, (lw, lh) in enumerate(sizes)
            for ty in range(-(-lh // th)) for tx in range(-(-lw // tw))]


def _check_table(data, start: int, expect: list, tiled: bool, name: str) -> None:
    n = len(expect)
    table_end = start + 8 * n
    if table_end > len(data):
        raise FourtexError("written file ends inside its chunk table (disk full?)", name)
    offsets = struct.unpack_from(f"<{n}Q", data, start)
    head = 20 if tiled else 8
    spans = []
    for i, (off, want) in enumerate(zip(offsets, expect, strict=True)):
        if off < table_end or off + head > len(data):
            raise FourtexError(f"written file's chunk {i} of {n} is missing (offset {off}; disk full?)", name)
        fields = struct.unpack_from("<4ii" if tiled else "<ii", data, off)
        got, nbytes = fields[:-1], fields[-1]
        if tuple(got) != want or nbytes <= 0 or off + head + nbytes > len(data):
            raise FourtexError(f"written file's chunk {i} of {n} is damaged or cut short (disk full?)", name)
        spans.append((off, off + head + nbytes))
    spans.sort()
    for (_, a_end), (b_start, _) in itertools.pairwise(spans):
        if b_start < a_end:
            raise FourtexError("written file's chunks overlap (disk full?)", name)
    if spans and spans[-1][1] != len(data):
        raise FourtexError(f"written file is {len(data)} bytes, its chunks end at byte {spans[-1][1]} (disk full?)",
                           name)
