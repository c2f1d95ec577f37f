"""``report.html``: one self-contained page of a compare report, readable offline and as a CI artefact.

Plain HTML and CSS with a little inline JavaScript (sorting, the image viewer's row and
zoom); no network, no CDN, no external file: every image is embedded as a ``data:`` URI
unless together they exceed :data:`EMBED_LIMIT`, in which case the page refers to the
PNG files beside it by relative path. The page shows the scene and machine, the
conclusion, the rows table (every truth's metrics side by side, ties within the noise
floor marked ``≈``, sortable by any column), the Pareto plot, each row's frame next to the
reference's at full resolution with its heat map and a zoom, the contact sheet, the
suite's sweeps and the notes.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

from fourtex.analysis.html_page import document, png_data_uri, td
from fourtex.analysis.html_page import escape as _e
from fourtex.analysis.plots import HEAT_GAP
from fourtex.analysis.results import SHORT, TIE_FLOORS, Row, fmt, noise_floors, ties, truth_names
from fourtex.io.atomic import atomic_path, written

__all__ = ["EMBED_LIMIT", "md_inline", "md_lines", "write_page"]

#: Largest page of embedded images (base64 counted). At 512x512 a row's frame and heat map
#: take 0.8 to 1.3 MB of PNG (slope.toml), so the default 30-row texture run embeds ~40 MiB;
#: above 64 MiB (1024x1024 runs) the page links the PNGs beside it instead.
EMBED_LIMIT = 64 << 20
#: Zoom factors offered for the frames (besides "fit").
ZOOMS = (1, 2, 4, 8, 16)

#: The compare page's own rules, after html_page.BASE_CSS.
_CSS = """
table.data tr.truth td { color: var(--muted); }
table.data tr.picked td { background: #e2ebfa; }
td.tie { background: var(--tie); } .tie sup { color: #8a6d00; font-weight: 600; }
.conclusion { background: #f4f5f7; border-left: 4px solid var(--accent); padding: 0.6rem 0.9rem; }
.controls { display: flex; flex-wrap: wrap; gap: 0.5rem; align-items: center; margin: 0.4rem 0 0.8rem; }
.controls button { border: 1px solid var(--line); background: #fff; padding: 0.15rem 0.55rem; border-radius: 3px;
  cursor: pointer; } .controls button[aria-pressed="true"] { background: var(--accent); color: #fff; }
.stage { display: flex; flex-wrap: wrap; gap: 1rem; align-items: flex-start; overflow-x: auto; }
.stage img, .gallery img { image-rendering: pixelated; background: #222; }
.stage.fit figure { max-width: 32%; } .stage.fit img { max-width: 100%; height: auto; }
.gallery { display: grid; grid-template-columns: repeat(auto-fill, minmax(190px, 1fr)); gap: 0.8rem; }
.gallery figure { cursor: pointer; border: 1px solid var(--line); padding: 0.3rem; border-radius: 3px; }
.gallery figure.picked { border-color: var(--accent); box-shadow: 0 0 0 2px #c9d8f5; }
.gallery img { width: 100%; height: auto; display: block; margin-bottom: 0.2rem; }
"""

#: The image viewer (row, zoom), after html_page.SORT_JS.
_JS = """
(function () {
  "use strict";
  var stage = document.getElementById("stage");
  if (!stage) { return; }
  var pick = document.getElementById("pick");
  var vRow = document.getElementById("v-row"), vHeat = document.getElementById("v-heat");
  var capRow = document.getElementById("v-row-cap");
  var zoom = stage.getAttribute("data-zoom");
  function applyZoom() {
    var fit = zoom === "fit";
    stage.classList.toggle("fit", fit);
    Array.prototype.forEach.call(stage.querySelectorAll("img"), function (img) {
      var z = Number(zoom), panels = Number(img.getAttribute("data-panels") || 0);
      if (panels && img.naturalWidth > panels) {
        // A heat map wider than its panels (its colour scale): enlarge the panels at most as much as the frames.
        z = Math.max(1, Math.floor(z * panels / img.naturalWidth));
      }
      img.style.width = fit || !img.naturalWidth ? "" : (img.naturalWidth * z) + "px";
      img.style.height = "auto";
    });
    Array.prototype.forEach.call(document.querySelectorAll("[data-z]"), function (b) {
      b.setAttribute("aria-pressed", b.getAttribute("data-z") === zoom ? "true" : "false");
    });
  }
  function show(i) {
    var fig = document.getElementById("g-" + i);
    if (!fig) { return; }
    vRow.src = fig.querySelector("img.frame").src;
    vHeat.src = fig.querySelector("img.heat").src;
    capRow.textContent = fig.getAttribute("data-caption");
    pick.value = String(i);
    Array.prototype.forEach.call(document.querySelectorAll(".picked"), function (e) { e.classList.remove("picked"); });
    fig.classList.add("picked");
    var tr = document.getElementById("r-" + i);
    if (tr) { tr.classList.add("picked"); }
  }
  Array.prototype.forEach.call(stage.querySelectorAll("img"), function (img) {
    img.addEventListener("load", applyZoom);
  });
  Array.prototype.forEach.call(document.querySelectorAll("[data-z]"), function (b) {
    b.addEventListener("click", function () { zoom = b.getAttribute("data-z"); applyZoom(); });
  });
  pick.addEventListener("change", function () { show(pick.value); });
  Array.prototype.forEach.call(document.querySelectorAll(".gallery figure"), function (fig) {
    fig.addEventListener("click", function () {
      show(fig.getAttribute("data-i"));
      document.getElementById("viewer").scrollIntoView();
    });
  });
  Array.prototype.forEach.call(document.querySelectorAll("#rows tbody tr"), function (tr) {
    tr.addEventListener("dblclick", function () {
      show(tr.getAttribute("data-i"));
      document.getElementById("viewer").scrollIntoView();
    });
  });
  show(pick.value);
  applyZoom();
})();
"""


def md_inline(text: str) -> str:
    """One line of the reports' markdown as HTML: ``code``, **bold**, *emphasis*; everything else escaped."""
    out = []
    for i, part in enumerate(re.split(r"(`[^`]*`)", text)):
        if i % 2 == 1:
            out.append(f"<code>{_e(part[1:-1])}</code>")
            continue
        part = _e(part)
        part = re.sub(r"\*\*(.+?)\*\*", r"<strong>\1</strong>", part)
        part = re.sub(r"(?<![\w*])\*(?!\s)(.+?)(?<!\s)\*(?![\w*])", r"<em>\1</em>", part)
        out.append(part)
    return "".join(out)


def md_lines(lines) -> str:
    """Markdown note lines (``- item``, ``  - sub-item``, plain paragraphs) as HTML lists and paragraphs."""
    out, depth = [], 0
    for line in lines:
        if not line.strip():
            continue
        m = re.match(r"( *)- (.*)", line)
        level = (len(m.group(1)) // 2 + 1) if m else 0
        while depth > level:
            out.append("</li></ul>")
            depth -= 1
        if m is None:
            out.append(f"<p>{md_inline(line.strip())}</p>")
            continue
        if depth == level:
            out.append("</li>")
        while depth < level:
            out.append('<ul class="notes">')
            depth += 1
        out.append(f"<li>{md_inline(m.group(2))}")
    out += ["</li></ul>"] * depth
    return "\n".join(out)


def _td(x, digits: int = 5, cls: str = "", extra: str = "") -> str:
    return td(x, fmt(x, digits), cls, extra)


class _Images:
    """The page's image sources: data URIs, or relative paths when they would be too large together."""

    def __init__(self, out: Path, names):
        """``names``: every use of an image on the page (a name used twice is embedded twice)."""
        self.out = out
        names = [n for n in names if n]
        # Inside an atomic group the images are still temporaries: read those.
        self.files = {n: written(out / n) for n in dict.fromkeys(names)}
        total = sum(self.files[n].stat().st_size for n in names)
        self.embed = total * 4 / 3 <= EMBED_LIMIT  # base64
        self._cache: dict[str, str] = {}

    def src(self, name: str) -> str:
        if not self.embed:
            return _e(name)
        if name not in self._cache:
            self._cache[name] = png_data_uri(self.files[name].read_bytes())
        return self._cache[name]


def _facts(rows: list[Row], meta: dict, suite) -> str:
    W, H = meta["size"]
    floors = meta.get("noise_floors", {})
    scene = [("scene", meta.get("scene", "")), ("suite", suite.title), ("image", f"{W} x {H} pixels"),
             (suite.measured, rows[0].pixels), ("rows", f"{len(rows)} (the truths first)"),
             ("timed runs per row", f"{meta.get('runs')} (truths: {meta.get('reference_runs')})"),
             ("frames of the pan", meta.get("frames")),
             ("truths", ", ".join(meta.get("truths", [])) or "—")]
    scene += [(f"noise floor ({t})", f"{fmt(v, 3)} RMS") for t, v in floors.items()]
    m = meta.get("machine", {})
    load = m.get("load_average")
    machine = [("cores", f"{m.get('cpus')} ({m.get('usable_cpus')} usable)"),
               ("load average", " / ".join(f"{x:.2f}" for x in load) + " (1, 5, 15 min, when written)"
                if load else "—"),
               ("platform", m.get("platform", "—")), ("Python", m.get("python", "—"))]
    machine += [(k, v or "not installed") for k, v in (m.get("versions") or {}).items()]
    machine.append(("GL renderer", m.get("gl_renderer") or f"none ({m.get('gl_unavailable', 'not probed')})"))

    def table(title, items):
        body = "".join(f"<tr><td>{_e(k)}</td><td>{_e(v)}</td></tr>" for k, v in items)
        return f'<div><h3>{_e(title)}</h3><table class="kv">{body}</table></div>'

    return f'<div class="facts">{table("Scene", scene)}{table("Machine", machine)}</div>'


def _rows_table(rows: list[Row], suite) -> str:
    names = truth_names(rows)
    floors = noise_floors(rows)
    tied = {t: ties(rows, t, floors.get(t, math.nan)) for t in names}
    ref = rows[0]
    metrics = (("rmse", "RMSE", 5), ("psnr", "PSNR dB", 4), ("max_error", "max error", 5), ("flicker", "flicker", 5))
    head = ['<th data-type="num">#</th>', '<th class="t">row</th>', '<th class="t">filter</th>',
            '<th class="t">params</th>', '<th data-type="num">seconds</th>', '<th data-type="num">×ref time</th>']
    for _, title, _ in metrics:
        for t in names:
            sh = f" {SHORT.get(t, t)}" if len(names) > 1 else ""
            head.append(f'<th data-type="num" title="against the {_e(t)} truth">{_e(title + sh)}</th>')
    head += [f'<th data-type="num">{_e(c.title)}</th>' for c in suite.columns]
    if floors:
        head.append('<th class="t">≈ tied with</th>')
    body = []
    for i, r in enumerate(rows):
        is_truth = "truth" in r.extra
        params = ", ".join(f"{k}={v}" for k, v in r.spec.params().items())
        rel = r.seconds / ref.seconds if ref.seconds > 0 else math.nan
        cells = [f'<td data-v="{i}">{i}</td>', f'<td class="t">{_e(r.label)}</td>',
                 f'<td class="t">{_e(r.spec.filter_name)}</td>', f'<td class="t">{_e(params)}</td>',
                 _td(r.seconds, 4), _td(rel, 3)]
        for key, _, digits in metrics:
            for t in names:
                near = tied[t].get(i)
                if key == "rmse" and near:
                    why = (f"within {TIE_FLOORS:g}x the {t} noise floor ({fmt(floors.get(t), 3)}) of rows "
                           + ", ".join(f"#{j}" for j in near))
                    cells.append(_td(r.metric(key, t), digits, "tie", f' <sup title="{_e(why)}">≈</sup>'))
                else:
                    cells.append(_td(r.metric(key, t), digits))
        for c in suite.columns:
            cells.append(_td(c.value(r), c.digits))
        if floors:
            marks = "; ".join(f"{SHORT.get(t, t)}: " + ", ".join(f"#{j}" for j in tied[t][i])
                              for t in names if i in tied[t])
            cells.append(f'<td class="t">{_e(marks)}</td>')
        cls = ' class="truth"' if is_truth else ""
        body.append(f'<tr id="r-{i}" data-i="{i}"{cls}>' + "".join(cells) + "</tr>")
    return ('<div class="scroll"><table id="rows" class="data sortable"><thead><tr>' + "".join(head)
            + "</tr></thead><tbody>" + "\n".join(body) + "</tbody></table></div>")


def _viewer(rows: list[Row], images: _Images, heat_maps: list, frames: list) -> str:
    H, W = rows[0].image.shape[:2]
    # Small renders start enlarged: the largest zoom that keeps a frame within 512 pixels.
    zoom = str(max([z for z in ZOOMS if z * max(W, H) <= 512] or [1]))
    first = next((i for i, r in enumerate(rows) if "truth" not in r.extra), 0)
    panels = len(truth_names(rows)) or 1
    panels_width = panels * W + (panels - 1) * HEAT_GAP
    options = "".join(f'<option value="{i}"{" selected" if i == first else ""}>#{i} {_e(r.label)}</option>'
                      for i, r in enumerate(rows))
    buttons = "".join(f'<button type="button" data-z="{z}">{z}×</button>' for z in ZOOMS)
    buttons += '<button type="button" data-z="fit">fit</button>'
    gallery = []
    for i, r in enumerate(rows):
        cap = f"#{i} {r.label} — RMSE {fmt(r.rmse, 4)}"
        gallery.append(f'<figure id="g-{i}" data-i="{i}" data-caption="{_e(cap)}">'
                       f'<img class="frame" alt="frame of {_e(r.label)}" src="{images.src(frames[i])}">'
                       f'<img class="heat" alt="heat map of {_e(r.label)}" src="{images.src(heat_maps[i])}">'
                       f"<figcaption>{_e(cap)}</figcaption></figure>")
    return f"""<div class="controls"><label>row <select id="pick">{options}</select></label>
<span>zoom</span>{buttons}<span class="sub">(double-click a table row or click a tile to show it here)</span></div>
<div id="stage" class="stage" data-zoom="{zoom}">
<figure><img id="v-row" alt="the chosen row's frame" src="{images.src(frames[first])}">
<figcaption id="v-row-cap">#{first} {_e(rows[first].label)}</figcaption></figure>
<figure><img id="v-ref" alt="the reference's frame" src="{images.src(frames[0])}">
<figcaption>#0 {_e(rows[0].label)} (the reference)</figcaption></figure>
<figure><img id="v-heat" alt="the chosen row's heat map" src="{images.src(heat_maps[first])}"
 data-panels="{panels_width}">
<figcaption>heat map: max over channels of |row − truth|, one panel per truth, colour scale below</figcaption></figure>
</div>
<noscript><p>JavaScript is off: the viewer shows row #{first}; every row is in the tiles below.</p></noscript>
<h3>Every row: frame and heat map</h3>
<div class="gallery">{"".join(gallery)}</div>"""


def _sweeps(sweeps, images: _Images) -> str:
    out = []
    for sw in sweeps:
        numeric = [any(isinstance(r[j], (int, float)) and not isinstance(r[j], bool) for r in sw.rows)
                   for j in range(len(sw.columns))]
        head = "".join(f'<th data-type="num">{_e(c)}</th>' if numeric[j] else f'<th class="t">{_e(c)}</th>'
                       for j, c in enumerate(sw.columns))
        body = []
        for r in sw.rows:
            cells = [_td(v, 4) if numeric[j] and isinstance(v, (int, float)) else
                     f'<td class="t">{_e(v)}</td>' for j, v in enumerate(r)]
            body.append("<tr>" + "".join(cells) + "</tr>")
        fig = (f'<figure><img class="plot" alt="{_e(sw.title)}" src="{images.src(sw.figure)}">'
               f"<figcaption>{_e(sw.figure)}</figcaption></figure>" if sw.figure else "")
        summary = f"<p>{md_inline(sw.summary)}</p>" if sw.summary else ""
        out.append(f"<h3>{_e(sw.title)}</h3>{fig}"
                   f'<div class="scroll"><table class="data sortable"><thead><tr>{head}</tr></thead>'
                   f"<tbody>{''.join(body)}</tbody></table></div>{summary}")
    return "\n".join(out)


def write_page(path: Path, rows: list[Row], meta: dict, suite, *, heat_maps: list, frames: list,
               notes: list) -> Path:
    """Write ``report.html`` for measured ``rows`` whose images are already in ``path``'s folder.

    Parameters
    ----------
    path : Path
        The page; every image it shows is in its folder.
    rows : list of Row
        The truths first.
    meta : dict
        What ``results_meta.json`` holds (scene, size, counts, truths, noise floors, machine).
    suite : SuiteReport
        Title, notes, conclusion, sweeps, columns and figures of the suite.
    heat_maps, frames : list of str
        Per row, the file names of its heat map and frame.
    notes : list of str
        The notes, markdown lines (those of ``results.md``).

    Returns
    -------
    Path
    """
    # Over 80 lines on purpose: most of it is the page's HTML, kept in one template so the
    # page reads top to bottom; every section's content is built by its own function above.
    path = Path(path)
    out = path.parent
    extra_figs = list(suite.figures)
    first = next((i for i, r in enumerate(rows) if "truth" not in r.extra), 0)
    images = _Images(out, ["pareto.png", "contact_sheet.png", frames[0], frames[first], heat_maps[first],
                           *heat_maps, *frames,
                           *(sw.figure for sw in suite.sweeps), *(f for f, _ in extra_figs)])
    title = f"{suite.title}: {meta.get('scene', '')}"
    W, H = meta["size"]
    figures = "".join(f'<figure><img class="plot" alt="{_e(cap)}" src="{images.src(f)}">'
                      f"<figcaption>{md_inline(cap)}</figcaption></figure>" for f, cap in extra_figs)
    notes = md_lines(notes)
    linked = "" if images.embed else (" The images are the PNG files beside this page (together larger than "
                                      f"{EMBED_LIMIT >> 20} MiB, so not embedded).")
    sweeps = (f'<h2 id="sweeps">Sweeps</h2>{_sweeps(suite.sweeps, images)}' if suite.sweeps else "")
    data = json.dumps({"rows": len(rows), "embedded": images.embed})
    body = f"""<header>
<h1>{_e(title)}</h1>
<p class="sub">{W} x {H} pixels, {len(rows)} rows against {len(meta.get('truths', [])) or 1} truth(s);
files beside this page: results.json, results.md, results_meta.json, the PNGs.{linked}</p>
<nav><a href="#facts">scene and machine</a><a href="#rows-section">rows</a><a href="#pareto">accuracy versus time</a>
<a href="#viewer">images</a><a href="#sheet">contact sheet</a>{'<a href="#sweeps">sweeps</a>' if sweeps else ''}
<a href="#notes">notes</a></nav>
</header>
<main>
<section id="facts"><h2>Scene and machine</h2>{_facts(rows, meta, suite)}</section>
{f'<section id="conclusion"><h2>Conclusion</h2><p class="conclusion">{md_inline(suite.conclusion)}</p></section>'
 if suite.conclusion else ''}
<section id="rows-section"><h2>Rows</h2>
<p class="sub">Click a column heading to sort (again to reverse). Plain columns are against the first truth;
“≈”: the RMSEs of the rows named differ by less than {TIE_FLOORS:g}x that truth's noise floor, so their order
under it is not measured.</p>
{_rows_table(rows, suite)}</section>
<section id="pareto"><h2>Accuracy versus time</h2>
<figure><img class="plot" alt="RMSE versus seconds, log axes" src="{images.src('pareto.png')}">
<figcaption>RMSE against time, log axes, every row labelled; the truths are the vertical lines.</figcaption></figure>
</section>
<section id="viewer"><h2>Images</h2>{_viewer(rows, images, heat_maps, frames)}{figures}</section>
<section id="sheet"><h2>Contact sheet</h2>
<figure><img class="plot" alt="contact sheet of every row" src="{images.src('contact_sheet.png')}"></figure></section>
{sweeps}
<section id="notes"><h2>Notes</h2>{notes}</section>
</main>
<footer>fourtex {_e((meta.get('machine', {}).get('versions') or {}).get('fourtex') or '')} compare report.</footer>
"""
    page = document(title, body, css=_CSS, script=_JS, data=data)
    with atomic_path(path) as tmp:
        tmp.write_text(page, encoding="utf-8")
    return path
