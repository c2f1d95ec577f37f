"""Compare rows join each suite from one module (fourtex.analysis.rows): registered here, measured by the suite."""

import math

import numpy as np
import pytest

import fourtex.sampling.filters as F
from fourtex.analysis.bump_compare import BUMP_ROWS, BumpRow, compare_bump_scene, crop_scene, with_bump
from fourtex.analysis.dof_compare import DOF_ROWS, DofRow, with_dof
from fourtex.analysis.rows import (
    ROW_TABLES,
    RowContext,
    RowSpec,
    RowTable,
    dedupe,
    register_rows,
    select_rows,
    unregister_rows,
)
from fourtex.analysis.suites import SUITES
from fourtex.analysis.texture_compare import TEXTURE_ROWS
from fourtex.preview.pipeline import render, trace_scene
from fourtex.preview.scene import load_scene
from helpers import SAMPLES

SCENES = SAMPLES / "scenes"


@pytest.fixture
def registered():
    """Register providers for the test's duration: ``registered(name, provider, suite=..., notes=...)``."""
    names = []

    def add(name, provider, *, suite="texture", notes=None):
        register_rows(name, provider, suite=suite, notes=notes)
        names.append((name, suite))

    yield add
    for name, suite in names:
        unregister_rows(name, suite=suite)


def test_each_suite_has_its_table_and_it_is_what_the_suite_runs():
    for name, table in (("texture", TEXTURE_ROWS), ("bump", BUMP_ROWS), ("dof", DOF_ROWS)):
        assert ROW_TABLES.get(name) is table and SUITES.get(name).rows is table
        assert table.names()[0] == "builtin"
    with pytest.raises(ValueError, match="unknown compare row table 'nope'"):
        register_rows("x", lambda ctx: [], suite="nope")


def test_texture_row_from_a_test_module_is_measured(registered, tmp_path):
    seen = []

    def provider(ctx):
        seen.append(ctx)
        return [RowSpec("test bilinear", "bilinear", sweeps=("test",))]

    registered("test-bilinear", provider, notes=lambda rows, ctx: [f"- test note on {len(rows)} rows"])
    scene = load_scene(SCENES / "slope.toml", size=(12, 10))
    suite = SUITES.get("texture")
    result = suite.run(scene, runs=1, frames=1, quick=True)
    assert seen and seen[0].quick and seen[0].stored == 256 and seen[0].scene is scene
    by = {r.label: r for r in result.rows}
    row = by["test bilinear"]
    # Measured like the built-in rows: the same lookups, composed the same way.
    tr = trace_scene(scene)
    lk = tr.lookups[0]
    want = tr.compose({lk.object: F.sample("bilinear", lk.texture, lk.s, lk.t, lk.J, sigma=tr.scene.sigma)})
    np.testing.assert_array_equal(row.image, want)
    ref = result.rows[0]
    assert row.rmse == pytest.approx(math.sqrt(np.mean((want - ref.image)[ref.mask] ** 2)), rel=1e-12)
    assert list(row.truths) == ["bilinear", "bandlimited"]
    assert "- test note on" in "\n".join(result.notes)
    written = suite.write(result, tmp_path, scene_name="slope", runs=1, frames=1)
    assert "- test note on" in (tmp_path / "results.md").read_text()
    assert any("test_bilinear" in p.name for p in written)


def test_bump_row_from_a_test_module_is_measured(registered):
    registered("test-sbm3", lambda ctx: [BumpRow("sbm k=3", "sbm", 3, ("k",))], suite="bump")
    assert SUITES.get("bump").run.func is compare_bump_scene  # what the suite runs, rows from its table
    scene = crop_scene(load_scene(SCENES / "bump_grid.toml"), 10)
    res = compare_bump_scene(scene, runs=1, frames=1, quick=True, scales=())
    by = {r.label: r for r in res.rows}
    np.testing.assert_array_equal(by["sbm k=3"].image, render(with_bump(scene, "sbm", 3), progress=False).image)
    assert by["sbm k=3"].rmse > 0 and by["sbm k=3"].spec.filter_name == "bump-sbm"
    # The row joined the k sweep it names, in order of k.
    assert [d["k"] for d in res.k_sweep] == [1, 3, 4, 16]


def test_dof_row_from_a_test_module_is_measured(registered):
    registered("test-layered3", lambda ctx: [DofRow("layered 3", "layered", 3, sweeps=("layers",))], suite="dof")
    scene = with_dof(load_scene(SCENES / "dof_fence.toml", size=(16, 16)), dof_samples=8)
    res = SUITES.get("dof").run(scene, runs=1, frames=1, quick=True)
    by = {r.label: r for r in res.rows}
    np.testing.assert_array_equal(by["layered 3"].image,
                                  render(with_dof(scene, dof="layered", dof_layers=3), progress=False).image)
    assert [d["layers"] for d in res.layer_sweep] == [1, 2, 3, 4, 8]
    assert by["layered 3"].extra["mask_pixels"] == int(res.mask.sum())


def test_a_table_checks_its_row_type_and_names():
    table = RowTable("demo", BumpRow)
    table.register("builtin", lambda ctx: [BumpRow("a", "average")])
    assert [r.label for r in table.rows(RowContext())] == ["a"]
    with pytest.raises(ValueError, match="already registered"):
        table.register("builtin", lambda ctx: [])
    table.register("bad", lambda ctx: [RowSpec("x", "ewa")])
    with pytest.raises(ValueError, match="demo rows must be BumpRow instances"):
        table.rows(RowContext())
    with pytest.raises(ValueError, match="provider must be callable"):
        table.register("y", 3)
    with pytest.raises(ValueError, match="labelled 'a'"):
        dedupe([BumpRow("a", "average"), BumpRow("a", "toksvig")])
    # The same filter, options and precision twice: the first is kept.
    assert dedupe([RowSpec("ewa", "ewa"), RowSpec("ewa again", "ewa")]) == [RowSpec("ewa", "ewa")]
    with pytest.raises(ValueError, match="rows must be RowSpec instances"):
        dedupe([object()])


ROWS = [RowSpec("trilinear", "trilinear"), RowSpec("ewa", "ewa"), RowSpec("ewa f32", "ewa", precision="float32"),
        RowSpec("fourier n=8", "fourier", {"frequencies": 8}), RowSpec("fourier n=64", "fourier", {"frequencies": 64}),
        RowSpec("oiio-aniso", "oiio-aniso", precision="float32")]


@pytest.mark.parametrize("patterns, labels, unknown", [
    (["ewa", "fourier*"], ["ewa", "ewa f32", "fourier n=8", "fourier n=64"], []),
    (["EWA F32"], ["ewa f32"], []),
    (["fourier n=6?", "oiio-*", "lanczos", "n=256"], ["fourier n=64", "oiio-aniso"], ["lanczos", "n=256"]),
    ([" trilinear ", ""], ["trilinear"], []),
    (["*"], [r.label for r in ROWS], []),
])
def test_select_rows_globs_labels_and_filter_names(patterns, labels, unknown):
    got, missing = select_rows(ROWS, patterns)
    assert [r.label for r in got] == labels and missing == unknown
    bump = [BumpRow("sbm k=4", "sbm", 4), BumpRow("average", "average")]
    assert [r.label for r in select_rows(bump, ["bump-sbm"])[0]] == ["sbm k=4"]
