"""What fourtex's self-contained HTML pages share: the document head and its policy, the CSS, sortable tables, images.

Two pages use it: a compare report's ``report.html`` (:mod:`fourtex.analysis.report_page`)
and a batch run's ``--report *.html`` (:mod:`fourtex.analysis.batch_page`). Each page is
one file that makes no request: the Content-Security-Policy allows only inline style and
script and images from ``data:`` URIs or files beside the page, so a page opened from a
CI artefact cannot reach the network even if a name in it looked like a URL.
"""

from __future__ import annotations

import base64
import html
import math
import struct
import zlib

import numpy as np

__all__ = ["BASE_CSS", "SORT_JS", "escape", "sort_key", "td", "document", "encode_png", "png_data_uri"]

#: The look both pages share: type, headings, the key-value facts, the sortable data tables, figures.
BASE_CSS = """
:root { --ink: #1d1f23; --muted: #5b616b; --line: #d8dbe0; --tie: #fff3c4; --accent: #2f5fb3; --bad: #b3261e; }
* { box-sizing: border-box; }
body { font: 14px/1.45 system-ui, -apple-system, "Segoe UI", Roboto, sans-serif; color: var(--ink);
       margin: 0 auto; padding: 1rem 1.5rem 3rem; max-width: 1500px; }
h1 { font-size: 1.5rem; margin: 0.2rem 0 0.4rem; } h2 { font-size: 1.15rem; margin: 2rem 0 0.6rem;
  border-bottom: 1px solid var(--line); padding-bottom: 0.2rem; } h3 { font-size: 1rem; margin: 1.2rem 0 0.4rem; }
.sub { color: var(--muted); margin: 0 0 1rem; }
nav a { margin-right: 0.9rem; color: var(--accent); text-decoration: none; }
.facts { display: flex; flex-wrap: wrap; gap: 1rem 3rem; }
.facts table td:first-child { color: var(--muted); padding-right: 1rem; }
table { border-collapse: collapse; font-variant-numeric: tabular-nums; }
table.data { font-size: 13px; }
table.data th, table.data td { border-bottom: 1px solid var(--line); padding: 0.2rem 0.5rem; text-align: right;
  white-space: nowrap; }
table.data th { position: sticky; top: 0; background: #f4f5f7; cursor: pointer; user-select: none; }
table.data th[aria-sort="ascending"]::after { content: " \\25B2"; font-size: 0.7em; }
table.data th[aria-sort="descending"]::after { content: " \\25BC"; font-size: 0.7em; }
table.data td.t, table.data th.t { text-align: left; }
table.data tbody tr:hover td { background: #eef3fb; }
.scroll { overflow-x: auto; max-width: 100%; }
figure { margin: 0; } figcaption { color: var(--muted); font-size: 12px; margin-top: 0.2rem; }
img.plot { max-width: 100%; height: auto; }
ul.notes li { margin-bottom: 0.35rem; } code { font-size: 0.92em; background: #f0f1f3; padding: 0 0.2em; }
footer { margin-top: 2.5rem; color: var(--muted); font-size: 12px; }
"""

#: Every ``table.sortable``: a click (or Enter) on a heading sorts by that column, again reverses. Cells
#: sort by their ``data-v`` (numbers for ``data-type="num"`` headings; empty last either way), else text;
#: ties keep the order they had, so sorting by a second column refines the first.
SORT_JS = """
(function () {
  "use strict";
  function value(cell, numeric) {
    var v = cell.getAttribute("data-v");
    if (v === null) { v = cell.textContent; }
    if (!numeric) { return v.toLowerCase(); }
    return v === "" ? NaN : Number(v);
  }
  function sortBy(table, index, th) {
    var asc = th.getAttribute("aria-sort") !== "ascending";
    var numeric = th.getAttribute("data-type") === "num";
    Array.prototype.forEach.call(table.tHead.rows[0].cells, function (h) { h.removeAttribute("aria-sort"); });
    th.setAttribute("aria-sort", asc ? "ascending" : "descending");
    var body = table.tBodies[0];
    var rows = Array.prototype.slice.call(body.rows);
    rows.forEach(function (r, i) { r.setAttribute("data-pos", String(i)); });
    rows.sort(function (a, b) {
      var x = value(a.cells[index], numeric), y = value(b.cells[index], numeric);
      var nx = numeric && isNaN(x), ny = numeric && isNaN(y);
      var pos = a.getAttribute("data-pos") - b.getAttribute("data-pos");
      var c;
      if (nx || ny) { c = nx && ny ? 0 : (nx ? 1 : -1); return c || pos; }  // no value: last either way
      c = x < y ? -1 : (x > y ? 1 : 0);
      return (asc ? c : -c) || pos;
    });
    var frag = document.createDocumentFragment();
    rows.forEach(function (r) { frag.appendChild(r); });
    body.appendChild(frag);
  }
  Array.prototype.forEach.call(document.querySelectorAll("table.sortable"), function (table) {
    Array.prototype.forEach.call(table.tHead.rows[0].cells, function (th, i) {
      th.tabIndex = 0;
      th.title = "sort by " + th.textContent;
      th.addEventListener("click", function () { sortBy(table, i, th); });
      th.addEventListener("keydown", function (e) {
        if (e.key === "Enter" || e.key === " ") { e.preventDefault(); sortBy(table, i, th); }
      });
    });
  });
})();
"""

#: Nothing but inline style and script, and images inline or beside the page: no request can leave it.
_CSP = "default-src 'none'; img-src data: 'self'; style-src 'unsafe-inline'; script-src 'unsafe-inline'"


def escape(x) -> str:
    """``x`` as HTML text or attribute value (quotes escaped too)."""
    return html.escape(str(x), quote=True)


def sort_key(x) -> str:
    """A numeric cell's ``data-v``: the number as JavaScript reads it (``""`` for none or NaN)."""
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return ""
    if isinstance(x, float) and math.isinf(x):
        return "Infinity" if x > 0 else "-Infinity"
    return repr(float(x))


def td(value, text: str, cls: str = "", extra: str = "") -> str:
    """A numeric cell: shows ``text`` (escaped; ``extra`` is raw HTML after it), sorts by ``value``."""
    c = f' class="{cls}"' if cls else ""
    return f'<td{c} data-v="{sort_key(value)}">{escape(text)}{extra}</td>'


def document(title: str, body: str, *, css: str = "", script: str = "", data: str = "") -> str:
    """A whole page: the head (charset, viewport, the policy, no favicon request), ``BASE_CSS + css``, ``body``.

    ``script`` runs after :data:`SORT_JS`; ``data`` (JSON text) is put in
    ``<script type="application/json" id="page-data">`` for tests and tools that read the page.
    """
    data_tag = f'<script type="application/json" id="page-data">{data}</script>\n' if data else ""
    return f"""<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<meta http-equiv="Content-Security-Policy"
 content="{_CSP}">
<link rel="icon" href="data:,">
<title>{escape(title)}</title>
<style>{BASE_CSS}{css}</style>
</head>
<body>
{body}
{data_tag}<script>{SORT_JS}{script}</script>
</body>
</html>
"""


def _chunk(kind: bytes, payload: bytes) -> bytes:
    return struct.pack(">I", len(payload)) + kind + payload + struct.pack(">I", zlib.crc32(kind + payload))


def encode_png(pixels: np.ndarray) -> bytes:
    """An 8-bit PNG of ``pixels`` (H, W) or (H, W, 1..4) ``uint8``, made in memory; same pixels, same bytes.

    zlib level 9 with the "up" filter on every row: thumbnails are small, and this needs
    neither a file nor an imaging library.
    """
    px = np.asarray(pixels)
    if px.dtype != np.uint8:
        raise ValueError(f"encode_png takes uint8 pixels, got {px.dtype}")
    if px.ndim == 2:
        px = px[:, :, None]
    h, w, c = px.shape
    if h < 1 or w < 1 or c not in (1, 2, 3, 4):
        raise ValueError(f"encode_png takes (H, W, 1..4) pixels, got shape {px.shape}")
    colour_type = {1: 0, 2: 4, 3: 2, 4: 6}[c]
    rows = px.reshape(h, w * c).astype(np.int16)
    up = (rows - np.vstack([np.zeros((1, w * c), np.int16), rows[:-1]])) % 256  # filter 2, "up"
    raw = np.hstack([np.full((h, 1), 2, np.uint8), up.astype(np.uint8)]).tobytes()
    header = struct.pack(">IIBBBBB", w, h, 8, colour_type, 0, 0, 0)
    return (b"\x89PNG\r\n\x1a\n" + _chunk(b"IHDR", header) + _chunk(b"IDAT", zlib.compress(raw, 9))
            + _chunk(b"IEND", b""))


def png_data_uri(png: bytes) -> str:
    """``data:image/png;base64,...`` of PNG bytes."""
    return "data:image/png;base64," + base64.b64encode(png).decode("ascii")
