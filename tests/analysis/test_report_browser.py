"""report.html in a real browser (headless Chromium through Playwright) for the texture, bump and DoF suites.

Skipped with the reason when Chromium or the playwright package is missing; with
``FOURTEX_REQUIRE_BROWSER=1`` (CI) they fail instead. Pages come from ``--quick`` runs
at small sizes so the whole module takes well under a minute.
"""

import dataclasses
import json

import pytest
from click.testing import CliRunner

import fourtex.analysis.report_page as page_mod
from fourtex.analysis.bump_compare import compare_bump_scene, write_bump_report
from fourtex.cli.compare import compare
from fourtex.preview.scene import load_scene
from helpers import SAMPLES, BrowserPage, browser_or_skip, screenshot_is_varied

SCENES = SAMPLES / "scenes"
#: suite -> (scene, size): the smallest runs that still have rows, ties and sweeps.
RUNS = {"texture": ("slope.toml", "16x12"), "bump": ("bump_grid.toml", "12x12"), "dof": ("dof_fence.toml", "20x20")}


@pytest.fixture(scope="module")
def browser():
    yield from browser_or_skip()


def _run(out, scene, size, *extra):
    res = CliRunner().invoke(compare, [str(SCENES / scene), "-o", str(out), "--quick", "--size", size, "-q", *extra])
    assert res.exit_code == 0, res.output
    return out


@pytest.fixture(scope="module", params=sorted(RUNS))
def report(request, tmp_path_factory):
    scene, size = RUNS[request.param]
    out = tmp_path_factory.mktemp(request.param) / "out"
    if request.param != "bump":
        return request.param, _run(out, scene, size)
    # The bump suite's --quick scale sweep goes to 16 repeats (a minute of reference here): sweep 1 and 2.
    # At 12x12 every plate pixel covers thousands of texels, so quick's reference (converged,
    # capped at 2^20 samples per pixel) would take minutes a render: the scene caps it at 2^14
    # (a key the scene sets wins over QUICK_REFERENCE); the page, not the reference, is tested here.
    w, h = map(int, size.split("x"))
    sc = load_scene(SCENES / scene, size=(w, h))
    sc = dataclasses.replace(sc, objects=tuple(
        dataclasses.replace(o, extra={**o.extra, "bump_max_samples": 1 << 14}) if "normal_map" in o.extra else o
        for o in sc.objects))
    res = compare_bump_scene(sc, runs=1, frames=2, quick=True, scales=(1, 2))
    write_bump_report(res, out, scene_name=scene, runs=1, frames=2)
    return request.param, out


@pytest.fixture
def opened(browser, report):
    suite, out = report
    page = BrowserPage(browser, out / "report.html")
    yield suite, out, page
    page.close()


def test_the_page_loads_clean_and_offline(opened):
    suite, out, page = opened
    images = page.images()
    assert len(images) > 3 * 2
    assert [name for name, w in images if not w > 0] == []  # every image decodes
    assert page.errors == []
    assert page.blocked == [] and all(u.startswith(("file:", "data:")) for u in page.requests), page.requests
    rows = json.loads((out / "results.json").read_text())
    assert page.page.locator("#rows tbody tr").count() == len(rows)
    assert page.column(1) == [r["label"] for r in rows]
    assert page.page.evaluate("document.documentElement.scrollHeight") > 2000  # every section is laid out
    assert screenshot_is_varied(page.page), "blank or uniform screenshot"


def test_clicking_a_heading_sorts_the_rows(opened):
    suite, out, page = opened
    headings = page.page.locator("#rows thead th")
    rmse = next(i for i in range(headings.count()) if headings.nth(i).inner_text().startswith("RMSE"))
    before = [float(v) for v in page.column(rmse)]
    headings.nth(rmse).click()
    up = [float(v) for v in page.column(rmse)]
    assert up == sorted(before) and headings.nth(rmse).get_attribute("aria-sort") == "ascending"
    headings.nth(rmse).click()
    assert [float(v) for v in page.column(rmse)] == sorted(before, reverse=True)
    headings.nth(1).click()  # the labels, as text
    labels = page.column(1)
    assert labels == sorted(labels, key=str.lower)
    headings.nth(0).click()  # back to the run's order
    assert [int(v) for v in page.column(0)] == list(range(len(before)))


def test_the_viewer_zooms_and_follows_the_chosen_row(opened):
    suite, out, page = opened
    p = page.page
    page.images()
    p.click('button[data-z="4"]')
    natural, shown = p.eval_on_selector("#v-row", "i => [i.naturalWidth, i.getBoundingClientRect().width]")
    assert shown == pytest.approx(4 * natural)
    assert p.eval_on_selector("#v-row", "i => getComputedStyle(i).imageRendering") == "pixelated"
    last = p.locator("#pick option").count() - 1
    p.select_option("#pick", str(last))
    frame = p.eval_on_selector(f"#g-{last} img.frame", "i => i.src")
    assert p.eval_on_selector("#v-row", "i => i.src") == frame
    assert p.eval_on_selector("#v-ref", "i => i.src") == p.eval_on_selector("#g-0 img.frame", "i => i.src")
    assert p.locator(f"#r-{last}.picked").count() == 1


def test_a_page_linking_its_images_loads_them_from_beside_it(browser, tmp_path, monkeypatch):
    monkeypatch.setattr(page_mod, "EMBED_LIMIT", 0)
    out = _run(tmp_path / "out", "slope.toml", "8x8", "--rows", "ewa")
    page = BrowserPage(browser, out / "report.html")
    try:
        images = page.images()
        assert images and all(w > 0 for _, w in images)
        assert page.errors == [] and page.blocked == []
        assert any(u.endswith("/pareto.png") for u in page.requests)
    finally:
        page.close()
