"""report.html without a browser: markup, self-containment and the linked fallback (fourtex.analysis.report_page)."""

import base64
import json
import re

import pytest
from click.testing import CliRunner

import fourtex.analysis.report_page as page_mod
from fourtex.analysis.report_page import md_inline, md_lines
from fourtex.cli.compare import compare
from helpers import SAMPLES

SLOPE = SAMPLES / "scenes" / "slope.toml"


@pytest.mark.parametrize("text, html", [
    ("plain <b> & 'q'", "plain &lt;b&gt; &amp; &#x27;q&#x27;"),
    ("**bold** and *em* and `co*de* <x>`", "<strong>bold</strong> and <em>em</em> and <code>co*de* &lt;x&gt;</code>"),
    ("2 * 3 * 4 and a*b", "2 * 3 * 4 and a*b"),
    ("|render − reference|", "|render − reference|"),
    ("`unclosed", "`unclosed"),
])
def test_md_inline(text, html):
    assert md_inline(text) == html


def test_md_lines_nests_lists_and_keeps_paragraphs():
    got = md_lines(["- a", "  - a1", "  - a2", "- b", "", "Values are given as x.", "- c"])
    assert got.replace("\n", "") == ('<ul class="notes"><li>a<ul class="notes"><li>a1</li><li>a2</li></ul></li>'
                                     '<li>b</li></ul><p>Values are given as x.</p><ul class="notes"><li>c</li></ul>')


@pytest.fixture(scope="module")
def texture_page(tmp_path_factory):
    out = tmp_path_factory.mktemp("page") / "out"
    res = CliRunner().invoke(compare, [str(SLOPE), "-o", str(out), "--size", "12x10", "--quick", "-q"])
    assert res.exit_code == 0, res.output
    return out


def _srcs(text):
    return re.findall(r'\bsrc="([^"]*)"', text)


def test_the_page_is_self_contained(texture_page):
    text = (texture_page / "report.html").read_text(encoding="utf-8")
    rows = json.loads((texture_page / "results.json").read_text())
    assert text.count('<tr id="r-') == len(rows)
    srcs = _srcs(text)
    assert srcs and all(s.startswith("data:image/png;base64,") for s in srcs)
    # Every row's frame and heat map is in the page, byte for byte.
    for r in rows:
        for name in (r["frame"], r["heat_map"]):
            data = "data:image/png;base64," + base64.b64encode((texture_page / name).read_bytes()).decode()
            assert data in srcs, name
    # No URL outside the page: no http(s), no protocol-relative link, no external stylesheet or script.
    assert not re.search(r"(https?:)?//[A-Za-z]", re.sub(r"data:[^\"]*", "", text))
    assert "<link rel=\"stylesheet\"" not in text and "<script src" not in text
    assert "default-src 'none'" in text  # the CSP forbids any fetch the page does not embed


def test_the_page_names_the_machine_and_both_truths(texture_page):
    text = (texture_page / "report.html").read_text(encoding="utf-8")
    meta = json.loads((texture_page / "results_meta.json").read_text())
    m = meta["machine"]
    assert m["cpus"] >= 1 and len(m["load_average"]) == 3 and m["versions"]["numpy"]
    for fact in (f"{m['cpus']} ({m['usable_cpus']} usable)", m["versions"]["numpy"], "GL renderer",
                 "RMSE bil", "RMSE bl", "noise floor (bilinear)", "Conclusions", "Frequencies n"):
        assert fact in text, fact


def test_too_large_to_embed_links_the_files_beside_it(tmp_path, monkeypatch):
    monkeypatch.setattr(page_mod, "EMBED_LIMIT", 0)
    out = tmp_path / "out"
    res = CliRunner().invoke(compare, [str(SLOPE), "-o", str(out), "--size", "8x8", "--quick", "-q", "--rows", "ewa"])
    assert res.exit_code == 0, res.output
    text = (out / "report.html").read_text(encoding="utf-8")
    srcs = _srcs(text)
    assert srcs and not any(s.startswith("data:") for s in srcs)
    for s in srcs:
        assert "/" not in s and (out / s).is_file(), s  # beside the page, relative
    assert "not embedded" in text
