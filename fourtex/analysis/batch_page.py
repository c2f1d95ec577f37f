"""A batch run's ``--report *.html`` (``fourtex preprocess``, ``fourtex sbm``): one self-contained page.

The page shows the run's summary first (counts by status, seconds, bytes written, the
machine, the parameters), then the failures, then one sortable table row per texture,
failures first: status, reason, seconds per stage, bytes per part and how each is
stored, memory multiples, warnings, and for bundles two thumbnails made from the bundle
itself: level 0 box-averaged to at most :data:`THUMB` pixels, and the harsh pyramid's
levels of at most :data:`PYRAMID_MAX` pixels side by side, both sRGB-encoded for display
(data textures as their codes). The data is the report document the JSON report holds
(:func:`fourtex.batch.report.report_document`), so both describe the same rows.

It scales to thousands of textures: thumbnails are a few hundred bytes to a few KiB of
PNG each, made by reading two or three levels of each bundle (level 0 and the small
ones; no hash); they are embedded as ``data:`` URIs unless together they exceed
:data:`EMBED_LIMIT`, in which case they go into a folder beside the page
(``<page stem>_files/``) and the page names them by relative path. docs/batch.md
("The report page") has the figures.
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fourtex.analysis.html_page import document, encode_png, png_data_uri, td
from fourtex.analysis.html_page import escape as _e
from fourtex.analysis.machine import machine_info
from fourtex.batch.report import ignored_text
from fourtex.core.errors import FourtexError, show_bytes, show_path
from fourtex.formats.bundle import read_mip_levels
from fourtex.io.atomic import atomic_dir, atomic_write
from fourtex.io.colour import linear_to_srgb

__all__ = ["THUMB", "PYRAMID_MAX", "EMBED_LIMIT", "PageStats", "write_batch_page"]

#: Longest side of the level-0 thumbnail, and the largest harsh level the pyramid strip shows.
THUMB = 64
PYRAMID_MAX = 32
#: Most bytes of embedded thumbnails (base64 counted); a larger batch's go beside the page.
EMBED_LIMIT = 32 << 20
#: Stage columns, in pipeline order (preprocess: read..write; sbm: read, learn, write).
STAGES = ("read", "transform", "pyramid", "sets", "learn", "write")
#: Row order on the page: failures first, then what was interrupted, then the work done.
STATUS_ORDER = {"failed": 0, "interrupted": 1, "rebuilt": 2, "ok": 3, "skipped": 4}
#: The parts of a bundle, by manifest ``files`` key, and their storage record key.
PARTS = (("mip", "mip"), ("freqsets", "freqsets"), ("normals", None))
#: Grey the thumbnails composite alpha over, and fill the pyramid strip with (linear 0.5 in sRGB).
GREY = 0.5

_CSS = """
.facts > div { max-width: 46rem; } table.kv td { vertical-align: top; }
.counts td { padding: 0.1rem 0.8rem 0.1rem 0; } .counts td.n { text-align: right; font-weight: 600; }
tr.failed td { background: #fdecea; } tr.interrupted td { background: #fff3c4; }
table.data td.err { color: var(--bad); white-space: normal; min-width: 18rem; text-align: left; }
table.data td.warn { white-space: normal; min-width: 12rem; text-align: left; }
table.data td.thumbs { text-align: left; } td.thumbs img { image-rendering: pixelated; background: #777;
  vertical-align: middle; margin-right: 0.4rem; }
ul.failures li { margin-bottom: 0.3rem; } ul.failures code { white-space: pre-wrap; }
"""


@dataclass(frozen=True)
class PageStats:
    """What making the page cost: rows, page bytes, thumbnail bytes, CPU seconds, whether embedded."""

    rows: int
    page_bytes: int
    image_bytes: int
    cpu_seconds: float
    embedded: bool


def _display(px: np.ndarray, manifest: dict) -> np.ndarray:
    """Linear, premultiplied texels as uint8 RGB for a screen: over grey, sRGB-encoded unless data."""
    px = np.asarray(px, dtype=np.float64)
    nch = px.shape[2]
    alpha = manifest.get("alpha_channel", -1)
    if alpha == nch - 1 and nch in (2, 4):
        colour, a = px[:, :, :-1], np.clip(px[:, :, -1:], 0.0, 1.0)
        px = colour + (1.0 - a) * GREY  # premultiplied: over the grey background
    if px.shape[2] == 1:
        px = np.repeat(px, 3, axis=2)
    elif px.shape[2] == 2:  # U, V (a normal map's slopes): shown as red and green
        px = np.concatenate([px, np.zeros_like(px[:, :, :1])], axis=2)
    elif px.shape[2] == 4:  # R, G, B, Z: the colour
        px = px[:, :, :3]
    px = np.clip(np.nan_to_num(px), 0.0, 1.0)
    if (manifest.get("source") or {}).get("colorspace") != "data":
        px = linear_to_srgb(px)
    return np.rint(px * 255.0).astype(np.uint8)


def _box(level0: np.ndarray, longest: int) -> np.ndarray:
    """Level 0 averaged over ``f x f`` blocks, ``f`` the smallest integer that brings it to ``longest`` or less."""
    h, w = level0.shape[:2]
    f = max(1, -(-max(h, w) // longest))
    h2, w2 = max(1, h // f), max(1, w // f)
    fy, fx = min(f, h), min(f, w)  # a thin texture keeps its short side
    return level0[: h2 * fy, : w2 * fx].reshape(h2, fy, w2, fx, -1).mean(axis=(1, 3))


def _strip(levels: list, manifest: dict) -> np.ndarray:
    """The levels side by side, top-aligned, one grey column between them."""
    shown = [_display(lv, manifest) for lv in levels]
    height = max(s.shape[0] for s in shown)
    width = sum(s.shape[1] for s in shown) + len(shown) - 1
    grey = int(round(float(linear_to_srgb(np.array(GREY))) * 255))
    out = np.full((height, width, 3), grey, np.uint8)
    x = 0
    for s in shown:
        out[: s.shape[0], x : x + s.shape[1]] = s
        x += s.shape[1] + 1
    return out


def _wanted(sizes: list) -> list:
    """Level 0 and every level from 1 of at most PYRAMID_MAX pixels: what the thumbnails read."""
    return [0] + [i for i, (w, h) in enumerate(sizes) if i > 0 and max(w, h) <= PYRAMID_MAX]


def bundle_thumbnails(bundle_dir) -> tuple:
    """``(manifest, level-0 PNG, harsh-pyramid PNG or None)`` of a bundle: what its page row shows."""
    manifest, read = read_mip_levels(bundle_dir, _wanted)
    level0 = _display(_box(read[0], THUMB), manifest)
    pyramid = encode_png(_strip(read[1:], manifest)) if len(read) > 1 else None
    return manifest, encode_png(level0), pyramid


def _parts(manifest: dict) -> dict:
    """Per part present: ``(file name, bytes on disk, how it is stored)``; a split pyramid's bytes are both files'."""
    records = manifest.get("integrity") or {}
    store = manifest.get("storage") or {}
    out = {}
    for part, key in PARTS:
        name = manifest["files"].get(part)
        if not name:
            continue
        rec = (store.get(key) or {}) if key else {}
        kind = ("half" if rec.get("type") == "half" else "float32") if key else "SBM"
        bits = rec.get("significant_bits")
        size = (records.get(name) or {}).get("size")
        res = rec.get("residual")
        if res:  # a split pyramid: mip.exr's halfs and the residual file make the part
            kind = "half + residual"
            extra = (records.get(manifest["files"].get(res.get("file"), "")) or {}).get("size")
            size = None if size is None or extra is None else size + extra
        if bits is not None and (kind, bits) not in (("half", 11), ("float32", 24)):
            kind += f", {bits} bits"
        out[part] = (name, size, kind)
    return out


@dataclass
class _Facts:
    """What a row shows besides the report row: the output's parts, memory, thumbnails, or why none."""

    parts: dict
    memory: dict
    size: tuple | None
    images: dict  # "level_0", "harsh_levels" -> PNG bytes
    note: str


def _facts(row: dict, command: str) -> _Facts:
    """Read what the page shows of a row's output (its manifest and two levels; an SBM file's size)."""
    out = row.get("output")
    if row["status"] in ("failed", "interrupted") or not out:
        return _Facts({}, {}, None, {}, "")
    if command == "sbm":
        try:
            size = os.stat(out).st_size
        except OSError as e:
            return _Facts({}, {}, None, {}, f"{show_path(out)}: {e.strerror or e}")
        return _Facts({"normals": (Path(out).name, size, "SBM")}, {}, None, {}, "")
    try:
        m, level0, pyramid = bundle_thumbnails(out)
    except (FourtexError, OSError, ValueError) as e:
        return _Facts({}, {}, None, {}, f"no preview: {e}")
    images = {"level_0": level0, **({"harsh_levels": pyramid} if pyramid else {})}
    return _Facts(_parts(m), m["memory"], (m["width"], m["height"], m["channels"]), images, "")


class _Images:
    """Thumbnail sources: data URIs, or files in a folder beside the page when they are too large together."""

    def __init__(self, page: Path, pngs: dict):
        self.pngs = pngs  # name -> bytes
        self.bytes = sum(len(b) for b in pngs.values())
        self.embed = self.bytes * 4 / 3 <= EMBED_LIMIT
        self.folder = page.with_name(page.stem + "_files")

    def src(self, name: str) -> str:
        return png_data_uri(self.pngs[name]) if self.embed else f"{self.folder.name}/{name}"

    def write_beside(self) -> None:
        """The folder of thumbnails, complete or absent (:func:`fourtex.io.atomic.atomic_dir`)."""
        with atomic_dir(self.folder) as tmp:
            for name, data in self.pngs.items():
                (tmp / name).write_bytes(data)


def _summary(doc: dict, facts: list, stats_note: str) -> str:
    counts = doc["summary"]
    rows = "".join(f'<tr><td class="n">{n}</td><td>{_e(s)}</td></tr>' for s, n in counts.items())
    on_disk = sum(b for f in facts for _, b, _ in f.parts.values() if b)
    m = machine_info(gl=False)
    load = m.get("load_average")
    versions = ", ".join(f"{k} {v}" for k, v in (m.get("versions") or {}).items() if v)
    shard = "/".join(map(str, doc["shard"])) if doc.get("shard") else "all"
    run = [("command", f"fourtex {doc['command']}"), ("output", show_path(doc["output"])),
           ("executor", doc.get("executor")), ("shard", shard),
           ("seconds", f"{doc['seconds']:.2f} (wall, the whole run)"),
           ("written", f"{show_bytes(on_disk)} on disk"),
           ("params", ", ".join(f"{k}={v}" for k, v in (doc.get("params") or {}).items()))]
    machine = [("cores", f"{m.get('cpus')} ({m.get('usable_cpus')} usable)"),
               ("load average",
                " / ".join(f"{x:.2f}" for x in load) + " (1, 5, 15 min, when written)" if load else "—"),
               ("platform", m.get("platform")), ("Python", m.get("python")), ("versions", versions)]

    def table(title, items):
        body = "".join(f"<tr><td>{_e(k)}</td><td>{_e(v)}</td></tr>" for k, v in items)
        return f'<div><h3>{_e(title)}</h3><table class="kv">{body}</table></div>'

    return (f'<div class="facts"><div><h3>Outputs</h3><table class="counts">{rows}</table></div>'
            f'{table("Run", run)}{table("Machine", machine)}</div><p class="sub">{_e(stats_note)}</p>')


#: Most paths a section lists (the JSON report has them all).
LISTED = 200


def _listing(section: str, title: str, head: str, items: list, what: str) -> str:
    """A section: ``head``, then the first :data:`LISTED` of ``items`` (HTML ``<li>`` bodies) folded away."""
    more = f"<p>… and {len(items) - LISTED} more (the JSON report lists them all).</p>" if len(items) > LISTED else ""
    body = "".join(f"<li>{item}</li>" for item in items[:LISTED])
    return (f'<section id="{section}"><h2>{_e(title)}</h2><p>{_e(head)}</p>'
            f'<details><summary>{_e(what)}</summary><ul class="notes">{body}</ul>{more}</details></section>')


def _ignored(doc: dict) -> str:
    """What discovery ignored in the input folders, counted by why, and their paths."""
    ignored = doc.get("ignored") or []
    if not ignored:
        return ""
    items = [f"<code>{_e(show_path(x['path']))}</code>: {_e(x['reason'])}" for x in ignored]
    head = ignored_text((x["path"], x["reason"]) for x in ignored)
    return _listing("ignored", "Ignored in the input folders", head, items, "the paths")


def _orphans(doc: dict) -> str:
    """The outputs under OUT whose sources are not inputs: pruned, or what --prune would remove."""
    orphans = doc.get("orphans") or []
    if not orphans:
        return ""
    pruned = sum(1 for o in orphans if o["pruned"])
    items = [f"<code>{_e(show_path(o['output']))}</code>{' (pruned)' if o['pruned'] else ''}" for o in orphans]
    head = (f"{len(orphans)} outputs of sources that are not inputs of this run; {pruned} pruned"
            + ("" if pruned == len(orphans) else "; --prune removes the others"))
    return _listing("orphans", "Orphans", head, items, "the outputs")


def _failures(rows: list) -> str:
    bad = [(i, r) for i, r in enumerate(rows) if r["status"] in ("failed", "interrupted")]
    if not bad:
        return "<p>None: every texture was done or skipped as up to date.</p>"
    items = "".join(f'<li><a href="#t-{i}">#{i}</a> {_e(r["status"])}: <code>{_e(r.get("error") or r.get("reason"))}'
                    f"</code></li>" for i, r in bad[:LISTED])
    more = f"<p>… and {len(bad) - LISTED} more, first in the table below.</p>" if len(bad) > LISTED else ""
    return f'<ul class="failures">{items}</ul>{more}'


def _row(i: int, row: dict, f: _Facts, images: _Images, stages: list) -> str:
    t = row.get("timings") or {}
    w, h, c = f.size if f.size else (row.get("width"), row.get("height"), row.get("channels"))
    thumbs = "".join(f'<img alt="{kind.replace("_", " ")} of #{i}" src="{images.src(f"{i:06d}_{kind}.png")}" '
                     f'width="{2 * _png_size(png)[0]}" height="{2 * _png_size(png)[1]}">'
                     for kind, png in f.images.items())
    cells = [f'<td data-v="{i}">{i}</td>', f'<td class="t">{_e(show_path(row.get("source", "")))}</td>',
             f'<td class="thumbs">{thumbs}</td>',
             f'<td class="t" data-v="{STATUS_ORDER.get(row["status"], 9)}">{_e(row["status"])}</td>',
             f'<td class="t">{_e(row.get("reason") or "")}</td>',
             td(row.get("seconds"), f"{row.get('seconds') or 0:.3f}")]
    cells += [td(t.get(s), f"{t[s]:.3f}" if s in t else "") for s in stages]
    cells.append(td(w * h if w and h else None, f"{w}x{h}" if w and h else ""))
    cells.append(td(c, str(c) if c else ""))
    for part, _ in PARTS:
        name, size, kind = f.parts.get(part, ("", None, ""))
        cells.append(td(size, f"{size:,} ({kind})" if size is not None else ""))
    for key in ("mip_multiple", "sets_multiple", "total_multiple"):
        v = f.memory.get(key)
        cells.append(td(v, f"{v:.3f}" if v is not None else ""))
    warns = row.get("warnings") or []
    cells.append(f'<td class="warn" data-v="{len(warns)}">{"<br>".join(_e(x) for x in warns)}</td>')
    cells.append(f'<td class="err">{_e(row.get("error") or f.note)}</td>')
    return f'<tr id="t-{i}" data-i="{i}" class="{_e(row["status"])}">' + "".join(cells) + "</tr>"


def _png_size(png: bytes) -> tuple:
    """``(width, height)`` of a PNG, from its IHDR chunk."""
    return int.from_bytes(png[16:20], "big"), int.from_bytes(png[20:24], "big")


def write_batch_page(path, doc: dict) -> PageStats:
    """Write the page of a batch run's report document ``doc`` (what the JSON report holds) atomically.

    Parameters
    ----------
    path : str or Path
        The page (``*.html``); a large batch's thumbnails go into ``<stem>_files/`` beside it.
    doc : dict
        :func:`fourtex.batch.report.report_document`.

    Returns
    -------
    PageStats
    """
    start = time.process_time()
    path = Path(path)
    rows = doc["textures"]
    facts = [_facts(r, doc["command"]) for r in rows]
    pngs = {f"{i:06d}_{kind}.png": png for i, f in enumerate(facts) for kind, png in f.images.items()}
    images = _Images(path, pngs)
    stages = [s for s in STAGES if any(s in (r.get("timings") or {}) for r in rows)]
    order = sorted(range(len(rows)), key=lambda i: (STATUS_ORDER.get(rows[i]["status"], 9), i))
    head = (['<th data-type="num">#</th>', '<th class="t">source</th>', '<th class="t">level 0 · harsh levels</th>',
             '<th class="t" data-type="num">status</th>',
             '<th class="t">reason</th>', '<th data-type="num">seconds</th>']
            + [f'<th data-type="num">{_e(s)} s</th>' for s in stages]
            + ['<th data-type="num">size</th>', '<th data-type="num">channels</th>', '<th data-type="num">mip B</th>',
               '<th data-type="num">freqsets B</th>', '<th data-type="num">sbm B</th>',
               '<th data-type="num">MIP ×</th>',
               '<th data-type="num">sets ×</th>', '<th data-type="num">total ×</th>',
               '<th class="t" data-type="num">warnings</th>', '<th class="t">error</th>'])
    body = "\n".join(_row(i, rows[i], facts[i], images, stages) for i in order)
    cpu = time.process_time() - start
    note = (f"This page: {len(rows)} rows, {show_bytes(images.bytes)} of thumbnails "
            + ("embedded" if images.embed else f"in {images.folder.name}/ beside it")
            + f", made in {cpu:.2f} s of CPU.")
    title = f"fourtex {doc['command']}: {show_path(doc['output'])}"
    page_body = f"""<header><h1>{_e(title)}</h1>
<nav><a href="#summary">summary</a><a href="#failures">failures</a><a href="#textures">textures</a></nav></header>
<main>
<section id="summary"><h2>Summary</h2>{_summary(doc, facts, note)}</section>
<section id="failures"><h2>Failures</h2>{_failures(rows)}</section>
{_ignored(doc)}
{_orphans(doc)}
<section id="textures"><h2>Textures</h2>
<p class="sub">Failures first. Click a heading to sort (again to reverse; # restores the run's order). Seconds per
stage are wall seconds in the worker; bytes are on disk, with how each part stores its numbers; × is memory
as float32 against the source's texels. Thumbnails (shown at 2×) come from the bundle: level 0 box-averaged to
{THUMB} pixels, and the harsh pyramid's levels of {PYRAMID_MAX} pixels or less.</p>
<div class="scroll"><table id="rows" class="data sortable"><thead><tr>{"".join(head)}</tr></thead>
<tbody>{body}</tbody></table></div></section>
</main>
<footer>fourtex {_e(doc.get('fourtex_version', ''))} batch report; the same rows as the JSON report.</footer>"""
    data = json.dumps({"rows": len(rows), "embedded": images.embed, "summary": doc["summary"]})
    page = document(title, page_body, css=_CSS, data=data)
    if not images.embed:
        images.write_beside()
    atomic_write(path, page)
    return PageStats(len(rows), len(page.encode("utf-8")), images.bytes, time.process_time() - start, images.embed)
