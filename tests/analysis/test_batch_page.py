"""The batch run's ``--report *.html`` (issue 22): its parts against independent code, and the page in a real browser.

The browser tests are skipped with the reason when Chromium or Playwright is missing;
with ``FOURTEX_REQUIRE_BROWSER=1`` (CI) they fail instead.
"""

import io
import json
import re

import numpy as np
import pytest
from click.testing import CliRunner
from hypothesis import given
from hypothesis import strategies as st
from PIL import Image

import fourtex.analysis.batch_page as batch_page
from fourtex.analysis.batch_page import PYRAMID_MAX, THUMB, bundle_thumbnails
from fourtex.analysis.html_page import encode_png
from fourtex.cli.main import main
from fourtex.formats.bundle import load_bundle, read_manifest
from fourtex.io.colour import linear_to_srgb
from fourtex.io.images import write_image
from helpers import SAMPLES, BrowserPage, browser_or_skip, fuzz, screenshot_is_varied


def invoke(*args):
    return CliRunner().invoke(main, [str(a) for a in args], catch_exceptions=False)


@fuzz(60)
@given(h=st.integers(1, 40), w=st.integers(1, 40), c=st.integers(1, 4), seed=st.integers(0, 2**32 - 1))
def test_encode_png_decodes_to_the_same_pixels(h, w, c, seed):
    px = np.random.default_rng(seed).integers(0, 256, (h, w, c), dtype=np.uint8)
    back = np.asarray(Image.open(io.BytesIO(encode_png(px))))
    assert back.reshape(h, w, c).tolist() == px.tolist()  # Pillow's decoder, not ours
    assert encode_png(px) == encode_png(px.copy())  # deterministic


def test_encode_png_refuses_what_is_not_8_bit_pixels():
    with pytest.raises(ValueError, match="encode_png takes uint8 pixels, got float64"):
        encode_png(np.zeros((2, 2, 3)))
    with pytest.raises(ValueError, match=r"encode_png takes \(H, W, 1..4\) pixels, got shape \(2, 2, 5\)"):
        encode_png(np.zeros((2, 2, 5), np.uint8))


@pytest.mark.parametrize("shape", [(256, 256, 3), (61, 127, 3), (3, 200, 1), (40, 40, 4)])
def test_thumbnails_are_the_bundle_box_averaged_and_its_small_levels(tmp_path, rng, shape):
    src = tmp_path / ("t.exr" if shape[2] != 3 else "t.png")
    write_image(src, rng.random(shape))
    assert invoke("preprocess", src, "-o", tmp_path / "o", "-q").exit_code == 0
    bundle = tmp_path / "o" / "t.ftex"
    m, level0_png, pyramid_png = bundle_thumbnails(bundle)
    assert m == read_manifest(bundle)
    levels = load_bundle(bundle).levels
    # Level 0: f x f block means, f = ceil(longest / THUMB), computed here with loops.
    h, w = shape[:2]
    f = -(-max(h, w) // THUMB)
    fy, fx = min(f, h), min(f, w)
    expect = np.array([[levels[0][y * fy:(y + 1) * fy, x * fx:(x + 1) * fx].mean(axis=(0, 1))
                        for x in range(max(1, w // f))] for y in range(max(1, h // f))])
    if shape[2] == 4:  # premultiplied over grey
        expect = expect[..., :3] + (1 - np.clip(expect[..., 3:], 0, 1)) * 0.5
    elif shape[2] == 1:
        expect = np.repeat(expect, 3, axis=2)
    codes = np.rint(linear_to_srgb(np.clip(expect, 0, 1)) * 255)
    got = np.asarray(Image.open(io.BytesIO(level0_png)).convert("RGB")).astype(float)
    assert got.shape == codes.shape and max(got.shape[:2]) <= THUMB
    assert np.abs(got - codes).max() <= 1
    # The harsh pyramid: every level 1.. of at most PYRAMID_MAX pixels, side by side with one-pixel gaps.
    small = [lv for k, lv in enumerate(levels) if k > 0 and max(lv.shape[:2]) <= PYRAMID_MAX]
    strip = np.asarray(Image.open(io.BytesIO(pyramid_png)).convert("RGB"))
    assert strip.shape[:2] == (max(lv.shape[0] for lv in small), sum(lv.shape[1] for lv in small) + len(small) - 1)


def make_batch(folder, rng):
    """Five textures, one unreadable (sorted first by name so that failures-first is a real reorder)."""
    folder.mkdir(parents=True)
    write_image(folder / "b_rgb.png", rng.random((40, 56, 3)))
    write_image(folder / "c_gray.exr", rng.random((9, 33, 1)))
    write_image(folder / "d_rgba.exr", rng.random((16, 16, 4)))
    (folder / "e_bad.png").write_bytes(b"not a png")
    write_image(folder / "a_tiny.png", rng.random((1, 1, 3)))
    (folder / "notes.txt").write_text("not an input")
    return folder


@pytest.fixture(scope="module")
def browser():
    yield from browser_or_skip()


@pytest.fixture(scope="module")
def batch(tmp_path_factory):
    root = tmp_path_factory.mktemp("batch")
    src = make_batch(root / "in", np.random.default_rng(7))
    r = invoke("preprocess", src, "-o", root / "out", "--report", root / "r.json", "--report", root / "r.html")
    assert r.exit_code == 1, r.output  # the bad file failed; the others are written
    assert invoke("preprocess", src / "b_rgb.png", "-o", root / "out", "-q").exit_code == 0  # an up-to-date one
    return root


def test_page_in_a_browser_clean_offline_failures_first_and_sortable(browser, batch):
    rows = json.loads((batch / "r.json").read_text())["textures"]
    page = BrowserPage(browser, batch / "r.html")
    try:
        images = page.images()
        ok = [r for r in rows if r["status"] != "failed"]
        assert len(images) == 2 * len(ok) - 1  # level 0 and the harsh levels each; a 1x1 texture has no level 1
        assert [name for name, w in images if not w > 0] == []
        assert page.errors == []
        assert page.blocked == [] and all(u.startswith(("file:", "data:")) for u in page.requests), page.requests
        assert page.page.locator("#rows tbody tr").count() == len(rows)
        statuses = page.page.eval_on_selector_all("#rows tbody tr", "rs => rs.map(r => r.className)")
        failed = sum(r["status"] == "failed" for r in rows)
        assert failed == 1 and statuses[:failed] == ["failed"] and "failed" not in statuses[failed:]
        assert [int(v) for v in page.column(0)][failed:] == sorted(int(v) for v in page.column(0)[failed:])
        headings = page.page.locator("#rows thead th")
        seconds = next(i for i in range(headings.count()) if headings.nth(i).inner_text() == "seconds")
        before = [float(v) for v in page.column(seconds)]
        headings.nth(seconds).click()
        assert [float(v) for v in page.column(seconds)] == sorted(before)
        headings.nth(seconds).click()
        assert [float(v) for v in page.column(seconds)] == sorted(before, reverse=True)
        headings.nth(1).click()  # the sources, as text
        sources = page.page.eval_on_selector_all("#rows tbody tr", "rs => rs.map(r => r.cells[1].textContent)")
        assert sources == sorted((r["source"] for r in rows), key=str.lower)
        headings.nth(0).click()
        assert [int(v) for v in page.column(0)] == list(range(len(rows)))
        assert screenshot_is_varied(page.page), "blank or uniform screenshot"
        text = page.page.inner_text("#summary")
        assert re.search(r"4\s+ok", text) and re.search(r"1\s+failed", text) and "cores" in text
        assert "e_bad.png: not a readable image" in page.page.inner_text("#failures")
        assert "1 not an image extension" in page.page.inner_text("#ignored")
    finally:
        page.close()


def test_page_rows_carry_what_the_json_rows_and_manifests_say(batch):
    text = (batch / "r.html").read_text()
    rows = json.loads((batch / "r.json").read_text())["textures"]
    data = json.loads(re.search(r'<script type="application/json" id="page-data">(.*?)</script>', text).group(1))
    assert data["rows"] == len(rows) and data["summary"]["failed"] == 1 and data["embedded"] is True
    for i, r in enumerate(rows):
        row = re.search(rf'<tr id="t-{i}" data-i="{i}" class="{r["status"]}">(.*?)</tr>', text, re.S).group(1)
        if r["status"] == "failed":
            continue
        m = read_manifest(r["output"])
        sizes = {n: rec["size"] for n, rec in m["integrity"].items()}
        split = "mip_residual.exr" in sizes  # the 8-bit sRGB ones but the 1x1 (no level to refine)
        assert split == (r["source"].endswith("b_rgb.png")), r["source"]
        mip = sizes["mip.exr"] + sizes.get("mip_residual.exr", 0)
        assert f'{mip:,} ({"half + residual, 16" if split else ""}' in row
        assert f'{sizes["freqsets.exr"]:,} (' in row
        assert f'data-v="{float(m["memory"]["total_multiple"])!r}"' in row
        assert f'data-v="{float(r["timings"]["write"])!r}"' in row


def test_a_large_batch_puts_its_thumbnails_beside_the_page(browser, tmp_path, rng, monkeypatch):
    monkeypatch.setattr(batch_page, "EMBED_LIMIT", 0)
    src = tmp_path / "in"
    src.mkdir()
    for k in range(3):
        write_image(src / f"t{k}.png", rng.random((20 + k, 24, 3)))
    r = invoke("preprocess", src, "-o", tmp_path / "out", "-q", "--report", tmp_path / "rep.html")
    assert r.exit_code == 0, r.output
    files = sorted(p.name for p in (tmp_path / "rep_files").iterdir())
    assert files == [f"{k:06d}_{kind}.png" for k in range(3) for kind in ("harsh_levels", "level_0")]
    assert "data:image/png" not in (tmp_path / "rep.html").read_text()
    page = BrowserPage(browser, tmp_path / "rep.html")
    try:
        images = page.images()
        assert len(images) == 6 and all(w > 0 for _, w in images)
        assert page.errors == [] and page.blocked == []
    finally:
        page.close()


def test_sbm_report_page_and_bad_report_extension(tmp_path):
    r = invoke("sbm", SAMPLES / "normals" / "grid_normal.png", "-o", tmp_path / "s", "--vectors", "2", "-q",
               "--report", tmp_path / "s.html", "--report", tmp_path / "s.json")
    assert r.exit_code == 0, r.output
    text = (tmp_path / "s.html").read_text()
    size = (tmp_path / "s" / "grid_normal.sbm").stat().st_size
    assert f"{size:,} (SBM)" in text and "learn s" in text and text.count('<tr id="t-') == 1
    r = invoke("preprocess", SAMPLES / "textures" / "brick.png", "-o", tmp_path / "o", "--report", tmp_path / "r.txt")
    assert r.exit_code == 2 and "unsupported extension '.txt' (use .json, .html)" in r.output
    assert not (tmp_path / "o").exists()
