"""The depth-of-field compare suite: registration, rows, metrics over the frame and the see-through mask, sweeps
and report files."""

import json

import numpy as np
import pytest
from click.testing import CliRunner

from fourtex.analysis.dof_compare import compare_dof_scene, dof_rows, is_dof_scene, with_dof, write_dof_report
from fourtex.analysis.metrics import rmse
from fourtex.analysis.suites import SUITES, suite_for
from fourtex.cli.compare import compare
from fourtex.core.errors import FourtexError
from fourtex.preview.scene import load_scene
from helpers import SAMPLES

SCENES = SAMPLES / "scenes"


def test_the_suite_is_registered_above_bump_and_applies_only_with_a_lens():
    dof = SUITES.get("dof")
    assert dof.priority > SUITES.get("bump").priority > SUITES.get("texture").priority
    fence = load_scene(SCENES / "dof_fence.toml")
    assert is_dof_scene(fence) and suite_for(fence).name == "dof"
    assert not is_dof_scene(with_dof(fence, aperture=0.0))
    assert suite_for(with_dof(fence, aperture=0.0)).name == "texture"
    assert suite_for(load_scene(SCENES / "bump_grid.toml")).name == "bump"
    with pytest.raises(FourtexError, match="aperture"):
        compare_dof_scene(with_dof(fence, aperture=0.0), runs=1, frames=1)
    labels = [r.label for r in dof_rows()]
    assert labels[:6] == ["pinhole", "gather", "layered 1", "layered 2", "layered 4", "layered 8"]


@pytest.fixture(scope="module")
def fence_result():
    sc = with_dof(load_scene(SCENES / "dof_fence.toml", size=(40, 40)), dof_samples=32)
    return compare_dof_scene(sc, runs=1, frames=2, apertures=(0.5, 1.0), sweep_size=24)


def test_rows_metrics_and_mask(fence_result):
    res = fence_result
    labels = [r.label for r in res.rows]
    assert labels[0] == "reference" and labels[1:] == [r.label for r in dof_rows()]
    ref = res.rows[0]
    assert ref.rmse == 0.0 and ref.extra["convergence"]["samples"] == 32
    assert res.mask.shape == (40, 40) and res.mask.sum() > 30
    by = {r.label: r for r in res.rows}
    for r in res.rows:
        assert r.image.shape == (40, 40, 3) and r.seconds > 0
        assert r.rmse == pytest.approx(rmse(r.image, ref.image))
        assert r.extra["rmse_mask"] == pytest.approx(rmse(r.image, ref.image, mask=res.mask))
        assert r.extra["mask_pixels"] == int(res.mask.sum())
        assert r.flicker >= 0
    assert by["pinhole"].extra["dof_seconds"] == 0.0 and by["layered 4"].extra["dof_seconds"] > 0
    assert by["layered 4"].extra["rmse_mask"] < 0.5 * by["gather"].extra["rmse_mask"]
    assert by["layered 2"].rmse < by["layered 1"].rmse
    assert [d["layers"] for d in res.layer_sweep] == [1, 2, 4, 8]
    assert {(d["scale"], d["label"]) for d in res.aperture_sweep} == {
        (s, lab) for s in (0.5, 1.0) for lab in ("gather", "layered 4")}
    # The wider the aperture, the worse the single layer does; layered stays ahead.
    g = {d["scale"]: d["rmse"] for d in res.aperture_sweep if d["label"] == "gather"}
    lay = {d["scale"]: d["rmse"] for d in res.aperture_sweep if d["label"] == "layered 4"}
    assert g[1.0] > g[0.5] and lay[1.0] < g[1.0] and lay[0.5] < g[0.5]


def test_report_files(fence_result, tmp_path):
    written = write_dof_report(fence_result, tmp_path, scene_name="dof_fence.toml", runs=1, frames=2)
    names = {p.name for p in written}
    assert {"results.json", "results.md", "contact_sheet.png", "pareto.png", "dof_sweeps.json",
            "see_through_mask.png", "error_vs_layers.png", "error_vs_aperture.png"} <= names
    assert sum(n.startswith("error_0") for n in names) == len(fence_result.rows)
    rows = json.loads((tmp_path / "results.json").read_text())
    assert [r["label"] for r in rows] == [r.label for r in fence_result.rows]
    assert rows[0]["extra"]["psnr_mask"] is None  # the reference against itself
    md = (tmp_path / "results.md").read_text()
    assert "RMSE mask" in md and "see-through mask" in md and "layered 4" in md
    sweeps = json.loads((tmp_path / "dof_sweeps.json").read_text())
    assert sweeps["mask_pixels"] == int(fence_result.mask.sum())
    assert not list(tmp_path.glob(".*tmp*"))


def test_cli_compare_picks_the_dof_suite(tmp_path):
    out = tmp_path / "cmp"
    res = CliRunner().invoke(compare, [str(SCENES / "dof_far.toml"), "-o", str(out), "--quick", "--size", "24x24",
                                       "--frames", "1"])
    assert res.exit_code == 0, res.output
    assert "layered 4" in res.output and (out / "error_vs_layers.png").exists()
    data = json.loads((out / "results.json").read_text())
    assert data[0]["extra"]["convergence"]["samples"] == 64  # quick caps the reference's samples
    assert np.isfinite([r["rmse"] for r in data]).all()
