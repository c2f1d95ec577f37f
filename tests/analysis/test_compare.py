"""Tests for fourtex.analysis.compare and the ``fourtex compare`` command (docs/design.md §9)."""

import json
import math

import numpy as np
import pytest
from click.testing import CliRunner
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import fourtex.sampling.filters as F
from fourtex.analysis.compare import (
    BANDLIMITED_ROW,
    REFERENCE_ROW,
    RowSpec,
    compare_scene,
    default_rows,
    flicker,
    heat_filename,
    max_error,
    psnr,
    register_rows,
    rmse,
    ties,
    truth_metrics,
    unregister_rows,
    write_texture_report,
)
from fourtex.cli.compare import compare
from fourtex.core.errors import FourtexError
from fourtex.preview.pipeline import trace_scene
from fourtex.preview.scene import load_scene, loads_scene
from helpers import GROUND_PLANE, SAMPLES, plane_scene

SCENES = SAMPLES / "scenes"
SLOPE = SCENES / "slope.toml"
SIZE = (48, 48)
REQUIRED_KEYS = {"filter", "params", "seconds", "rmse", "psnr", "max_error", "flicker", "label", "pixels",
                 "rmse_bandlimited", "psnr_bandlimited", "max_error_bandlimited", "flicker_bandlimited"}

SLOPE_ROWS = [
    RowSpec("trilinear", "trilinear"),
    RowSpec("ewa", "ewa"),
    RowSpec("fourier n=8", "fourier", {"frequencies": 8}),
    RowSpec("fourier n=64", "fourier", {"frequencies": 64}),
    RowSpec("fourier n=256", "fourier", {"frequencies": 256}),
    RowSpec("fourier n=64 f32", "fourier", {"frequencies": 64}, "float32"),
    RowSpec("oiio-trilinear", "oiio-trilinear", precision="float32"),
]


# --------------------------------------------------------------------------- metrics


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("shape", [(1, 1, 1), (5, 7, 3), (4, 1, 4), (13,)])
def test_rmse_psnr_max_of_known_difference(dtype, shape):
    ref = np.linspace(0.0, 1.0, int(np.prod(shape))).reshape(shape).astype(dtype)
    img = ref + dtype(0.1)
    assert rmse(img, ref) == pytest.approx(0.1, rel=1e-6)
    assert psnr(img, ref) == pytest.approx(20.0, rel=1e-5)  # 20 log10(1 / 0.1)
    assert psnr(img, ref, peak=2.0) == pytest.approx(20.0 + 20 * math.log10(2.0), rel=1e-5)
    assert max_error(img, ref) == pytest.approx(0.1, rel=1e-6)
    # Errors 0.3 and -0.4 alternating: RMS = sqrt((k 0.09 + m 0.16) / (k + m)), max 0.4.
    d = np.where(np.arange(ref.size) % 2 == 0, 0.3, -0.4).reshape(shape)
    k = (ref.size + 1) // 2
    m = ref.size - k
    assert rmse(ref + d, ref) == pytest.approx(math.sqrt((k * 0.09 + m * 0.16) / ref.size), rel=1e-6)
    assert max_error(ref + d, ref) == pytest.approx(0.4 if m else 0.3, rel=1e-6)


def test_metrics_identical_and_masked():
    ref = np.random.default_rng(1).random((6, 5, 3))
    assert rmse(ref, ref) == 0.0 and max_error(ref, ref) == 0.0
    assert psnr(ref, ref) == math.inf
    img = ref.copy()
    img[0, 0] += 0.5  # outside the mask
    mask = np.ones((6, 5), bool)
    mask[0, 0] = False
    assert rmse(img, ref, mask=mask) == 0.0
    assert rmse(img, ref, mask=~mask) == pytest.approx(0.5)
    with pytest.raises(ValueError, match="shapes differ"):
        rmse(ref, ref[:, :4])
    with pytest.raises(ValueError, match="no pixels"):
        rmse(ref, ref, mask=np.zeros((6, 5), bool))
    with pytest.raises(ValueError, match="mask shape"):
        rmse(ref, ref, mask=np.ones((5, 6), bool))
    with pytest.raises(ValueError, match="peak"):
        psnr(ref, ref, peak=0.0)


@pytest.mark.parametrize("frames", [2, 4, 6])
@pytest.mark.parametrize("shape", [(1, 1, 1), (4, 3, 3), (9, 1)])
def test_flicker_constant_offset_is_zero_alternating_is_e(frames, shape):
    rng = np.random.default_rng(frames)
    refs = rng.random((frames,) + shape)  # the reference itself changes per frame
    assert flicker(refs + 0.25, refs) == pytest.approx(0.0, abs=1e-12)
    e = 0.03
    sign = np.where(np.arange(frames) % 2 == 0, 1.0, -1.0).reshape((frames,) + (1,) * len(shape))
    assert flicker(refs + e * sign, refs) == pytest.approx(e, rel=1e-9)
    assert flicker(refs + 0.7 + e * sign, refs) == pytest.approx(e, rel=1e-9)


def test_flicker_single_frame_and_errors():
    a = np.random.default_rng(0).random((1, 4, 4, 3))
    assert flicker(a + 1.0, a) == 0.0
    with pytest.raises(ValueError, match="shapes differ"):
        flicker(a, a[:, :3])
    with pytest.raises(ValueError, match="no pixels"):
        flicker(a, a, mask=np.zeros((4, 4), bool))


@settings(max_examples=40, deadline=None)
@given(hnp.arrays(np.float64, hnp.array_shapes(min_dims=2, max_dims=4, max_side=5),
                  elements=st.floats(-10, 10)),
       hnp.arrays(np.float64, 1, elements=st.floats(-1, 1)))
def test_flicker_matches_explicit_formula(d, c):
    """Cross-check against a direct loop: sqrt(mean over pixels of var over frames)."""
    ref = np.zeros_like(d)
    f = d.shape[0]
    flat = (d + c[0]).reshape(f, -1)
    want = []
    for p in range(flat.shape[1]):
        m = sum(flat[:, p]) / f
        want.append(sum((x - m) ** 2 for x in flat[:, p]) / f)
    assert flicker(d + c[0], ref) == pytest.approx(math.sqrt(sum(want) / len(want)), rel=1e-7, abs=1e-9)


# --------------------------------------------------------------------------- rows


def test_default_rows_cover_the_sweeps():
    rows = default_rows()
    labels = [r.label for r in rows]
    assert len(set(labels)) == len(labels)
    four = [r for r in rows if r.filter == "fourier"]
    assert sorted({r.options["frequencies"] for r in four if r.options.keys() == {"frequencies"}}) == \
        [8, 16, 32, 64, 128, 256]
    assert {r.options.get("harshness", 0.8) for r in four} == {0.5, 0.65, 0.8, 1.0}
    assert {r.options.get("fourier_from_level", 1) for r in four} == {0, 1}
    assert {r.options.get("rank", "footprint") for r in four} == {"footprint", "magnitude"}
    for name, opts in [("trilinear", {}), ("ewa", {}), ("fourier", {"frequencies": 64})]:
        precs = {r.precision for r in rows if r.filter == name and r.options == opts}
        assert precs == {"float32", "float64"}, name
    assert {"oiio-trilinear", "oiio-aniso"} <= {r.filter for r in rows}
    assert all(r.filter != "reference" for r in rows)  # compare_scene adds it


def _thesis_fourier(rows):
    """The thesis scheme's Fourier rows (the spline scheme's rows size their sets by a budget, not by ``stored``)."""
    return [r for r in rows if r.filter == "fourier" and r.options.get("scheme", "thesis") == "thesis"]


def test_default_rows_capped_by_stored():
    rows = default_rows(stored=64)
    ns = {r.options["frequencies"] for r in _thesis_fourier(rows)}
    assert ns == {8, 16, 32, 64}
    assert {r.options["frequencies"] for r in _thesis_fourier(default_rows(stored=20))} == {8, 16}
    with pytest.raises(ValueError):
        default_rows(stored=0)


def test_row_registry_adds_and_removes_rows():
    extra = RowSpec("bump test", "bilinear", {}, sweeps=("bump",))
    register_rows("test-bump", lambda ctx: [extra])
    try:
        assert default_rows()[-1] == extra
        assert extra in default_rows(quick=True)
        with pytest.raises(ValueError, match="already registered"):
            register_rows("test-bump", lambda ctx: [])
    finally:
        unregister_rows("test-bump")
    assert extra not in default_rows()


# --------------------------------------------------------------------------- slope scene


@pytest.fixture(scope="module")
def slope_rows():
    return compare_scene(load_scene(SLOPE), rows=SLOPE_ROWS, runs=1, frames=2, size=SIZE)


def test_rows_reference_first_and_exact(slope_rows):
    ref, bl = slope_rows[0], slope_rows[1]
    assert ref.spec == REFERENCE_ROW and bl.spec == BANDLIMITED_ROW
    assert ref.rmse == 0.0 and ref.max_error == 0.0 and ref.flicker == 0.0 and ref.psnr == math.inf
    m = bl.truths["bandlimited"]
    assert m.rmse == 0.0 and m.max_error == 0.0 and m.flicker == 0.0 and m.psnr == math.inf
    assert [r.label for r in slope_rows[2:]] == [r.label for r in SLOPE_ROWS]
    # The two truths differ (the reconstruction between texels) and each is measured against the other.
    assert bl.rmse > 0 and ref.truths["bandlimited"].rmse == pytest.approx(bl.rmse, rel=1e-12)
    for r in slope_rows:
        assert list(r.truths) == ["bilinear", "bandlimited"]
        assert r.truths["bandlimited"].rmse == pytest.approx(rmse(r.image, bl.image, mask=r.mask), rel=1e-12)
        assert r.truths["bandlimited"].max_error == pytest.approx(float(r.errors["bandlimited"].max()), rel=1e-12)
        assert r.image.shape == (SIZE[1], SIZE[0], 3) and np.isfinite(r.image).all()
        assert r.pixels == int(r.mask.sum()) > 0
        assert np.all(r.error[~r.mask] == 0)
        assert r.seconds > 0 and np.isfinite([r.rmse, r.max_error, r.flicker]).all()
        # The metrics are exactly those of the stored images.
        assert r.rmse == pytest.approx(rmse(r.image, ref.image, mask=r.mask), rel=1e-12)
        assert r.max_error == pytest.approx(float(r.error.max()), rel=1e-12)


def test_rows_match_an_independent_filter_call(slope_rows):
    """Compare filters exactly the renderer's lookups: redo one row by hand."""
    tr = trace_scene(load_scene(SLOPE, size=SIZE))
    lk = tr.lookups[0]
    out = F.sample("ewa", lk.texture, lk.s, lk.t, lk.J, sigma=tr.scene.sigma)
    ewa = next(r for r in slope_rows if r.label == "ewa")
    np.testing.assert_array_equal(tr.compose({lk.object: out}), ewa.image)


def test_slope_fourier_error_falls_with_n_and_ewa_beats_trilinear(slope_rows):
    by = {r.label: r for r in slope_rows}
    assert by["fourier n=8"].rmse > by["fourier n=64"].rmse > by["fourier n=256"].rmse
    assert by["ewa"].rmse < by["trilinear"].rmse
    # float32 costs almost nothing in accuracy here.
    assert abs(by["fourier n=64 f32"].rmse - by["fourier n=64"].rmse) < 1e-4


def test_slope_reference_is_converged(slope_rows):
    """Doubling the reference's sample density changes it by < 1e-3 RMS."""
    ref = slope_rows[0]
    tr = trace_scene(load_scene(SLOPE, size=SIZE))
    lk = tr.lookups[0]
    with pytest.warns(F.SampleCapWarning):
        dense = F.sample("reference", lk.texture, lk.s, lk.t, lk.J, sigma=tr.scene.sigma, density=2.0)
    assert rmse(tr.compose({lk.object: dense}), ref.image, mask=ref.mask) < 1e-3
    # Pixels at the sample cap are not really doubled above; on a spread of rows
    # (grazing ones included) double the density *and* quadruple the cap, so capped
    # pixels too get twice the samples per axis.
    rows = np.linspace(0, len(lk) - 1, 48).astype(int)
    with pytest.warns(F.SampleCapWarning):
        base = F.sample("reference", lk.texture, lk.s[rows], lk.t[rows], lk.J[rows], sigma=tr.scene.sigma)
    st = {}
    with pytest.warns(F.SampleCapWarning):
        fine = F.sample("reference", lk.texture, lk.s[rows], lk.t[rows], lk.J[rows], sigma=tr.scene.sigma,
                        density=2.0, max_samples=4 * 65536, stats=st)
    assert st["max_samples_per_pixel"] > 65536  # grazing pixels were in the spread
    assert np.sqrt(np.mean((fine - base) ** 2)) < 1e-3


def test_write_report_writes_every_file(slope_rows, tmp_path):
    out = tmp_path / "report"
    written = write_texture_report(slope_rows, out, scene_name="slope.toml", runs=1, frames=2)
    names = {p.name for p in written}
    want = {"results.json", "results.md", "contact_sheet.png", "pareto.png"}
    want |= {heat_filename(i, r) for i, r in enumerate(slope_rows)}
    assert want <= names
    assert {p.name for p in out.iterdir()} == names  # no temporary files left behind
    data = json.loads((out / "results.json").read_text())
    assert isinstance(data, list) and len(data) == len(slope_rows)
    for row in data:
        assert REQUIRED_KEYS <= row.keys()
    assert data[0]["filter"] == "reference" and data[0]["rmse"] == 0.0
    md = (out / "results.md").read_text()
    assert "one Python call per pixel" in md and "float32" in md and "0.1" in md
    for r in slope_rows:
        assert f"| {r.label} |" in md
    from PIL import Image

    sheet = Image.open(out / "contact_sheet.png")
    assert sheet.mode == "RGB" and sheet.size[0] >= 4 * SIZE[0]
    from fourtex.analysis.plots import BAR_HEIGHT, BAR_LABELS, BAR_MIN_WIDTH, heat_bar, heat_image

    with Image.open(out / heat_filename(2, slope_rows[2])) as im:
        heat = np.asarray(im.convert("RGB"))
    # One panel per truth, 4 px apart, their labels under them (13 px), then the colour scale.
    width = max(2 * SIZE[0] + 4, BAR_MIN_WIDTH)
    assert heat.shape == (SIZE[1] + 13 + 4 + BAR_HEIGHT + BAR_LABELS, width, 3)
    # The right panel is the band-limited error, the left the bilinear one, each whole.
    assert np.array_equal(heat[:SIZE[1], :SIZE[0]], heat_image(slope_rows[2].errors["bilinear"]))
    assert np.array_equal(heat[:SIZE[1], SIZE[0] + 4: 2 * SIZE[0] + 4],
                          heat_image(slope_rows[2].errors["bandlimited"]))
    bar = heat[SIZE[1] + 13 + 4:]
    assert np.array_equal(bar, heat_bar(width))
    # The ramp is the colour map from 0 to the scale, left to right.
    ramp = heat_image(np.linspace(0.0, 0.1, width)[None, :])[0]
    assert np.array_equal(bar[0], ramp) and np.array_equal(bar[BAR_HEIGHT - 1], ramp)
    assert "Noise floor (bilinear)" in md and "Noise floor (bandlimited)" in md and "**Conclusions**" in md
    assert data[1]["label"] == "reference bandlimited" and data[1]["rmse_bandlimited"] == 0.0
    # Heat maps and contact sheet do not depend on timings: same rows, same bytes.
    again = write_texture_report(slope_rows, tmp_path / "again", scene_name="slope.toml", runs=1, frames=2)
    for p in again:
        if p.suffix == ".png" and p.name != "pareto.png":
            assert p.read_bytes() == (out / p.name).read_bytes(), p.name


def test_compare_is_deterministic_except_timings():
    sc = load_scene(SLOPE)
    rows = [RowSpec("fourier n=16", "fourier", {"frequencies": 16}), RowSpec("ewa", "ewa")]
    a = compare_scene(sc, rows=rows, runs=1, frames=2, size=(12, 10))
    b = compare_scene(sc, rows=rows, runs=2, frames=2, size=(12, 10))
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x.image, y.image)
        assert (x.rmse, x.max_error, x.flicker) == (y.rmse, y.max_error, y.flicker)
    # The truths are timed once (reference_runs=1), the other rows ``runs`` times.
    assert len(b[2].run_seconds) == 2 and len(a[0].run_seconds) == 1 and len(b[1].run_seconds) == 1


def test_compare_bad_arguments():
    sc = load_scene(SLOPE)
    with pytest.raises(ValueError, match="runs"):
        compare_scene(sc, rows=[], runs=0)
    with pytest.raises(ValueError, match="frames"):
        compare_scene(sc, rows=[], frames=0)
    with pytest.raises(ValueError, match="unknown filter"):
        compare_scene(sc, rows=[RowSpec("x", "no-such-filter")], runs=1, frames=1, size=(4, 4))
    with pytest.raises(ValueError, match="labelled"):
        compare_scene(sc, rows=[RowSpec("x", "ewa"), RowSpec("x", "trilinear")], size=(4, 4))


NO_TEXTURE_IN_VIEW = plane_scene(camera={"position": (0.0, 1.0, 0.0), "look_at": (0.0, 5.0, 0.0),
                                         "up": (0.0, 0.0, -1.0), "fov": 40.0},
                                 **GROUND_PLANE, texture=(SCENES.parent / "textures" / "brick.png").as_posix())


def test_compare_nothing_textured_in_view_is_an_error():
    sc = loads_scene(NO_TEXTURE_IN_VIEW)
    with pytest.raises(FourtexError, match="no textured pixels"):
        compare_scene(sc, rows=[], runs=1, frames=1)


# --------------------------------------------------------------------------- CLI


def test_cli_quick_writes_report(tmp_path):
    out = tmp_path / "out"
    res = CliRunner().invoke(compare, [str(SLOPE), "-o", str(out), "--size", "16x12", "--quick"])
    assert res.exit_code == 0, res.output
    data = json.loads((out / "results.json").read_text())
    assert [r["filter"] for r in data][:4] == ["reference", "reference", "trilinear", "ewa"]
    assert data[1]["params"]["reconstruction"] == "bandlimited"
    assert {"oiio-trilinear", "oiio-aniso"} <= {r["filter"] for r in data}
    for name in ("results.md", "contact_sheet.png", "pareto.png"):
        assert (out / name).is_file()
    assert len(list(out.glob("error_*.png"))) == len(data)
    assert "reference" in res.output
    assert "noise floor" in res.output and "bandlimited" in res.output
    assert "%|" not in res.output  # no progress bar off a terminal


@pytest.mark.parametrize("scene_text", [None, "[camera]\nposition = 1\n", "not = [toml"])
def test_cli_bad_scene_exits_2(tmp_path, scene_text):
    path = tmp_path / "bad.toml"
    if scene_text is not None:
        path.write_text(scene_text)
    res = CliRunner().invoke(compare, [str(path), "-o", str(tmp_path / "out")])
    assert res.exit_code == 2, res.output
    assert "error:" in res.output
    assert not (tmp_path / "out" / "results.json").exists()


def test_cli_nothing_in_view_exits_2(tmp_path):
    path = tmp_path / "up.toml"
    path.write_text(NO_TEXTURE_IN_VIEW)
    res = CliRunner().invoke(compare, [str(path), "-o", str(tmp_path / "out"), "--runs", "1", "--frames", "1"])
    assert res.exit_code == 2 and "no textured pixels" in res.output


def test_cli_bad_usage_exits_2(tmp_path):
    for args in (["--size", "12"], ["--runs", "0"], []):
        cmd = [str(SLOPE)] + (["-o", str(tmp_path / "o")] if args else []) + args
        res = CliRunner().invoke(compare, cmd)
        assert res.exit_code == 2, (args, res.output)


def test_cli_other_failure_exits_1(tmp_path, monkeypatch):
    def boom(*a, **k):
        raise RuntimeError("kaboom")

    monkeypatch.setattr("fourtex.analysis.texture_compare.compare_scene", boom)
    res = CliRunner().invoke(compare, [str(SLOPE), "-o", str(tmp_path / "o"), "--size", "8x8"])
    assert res.exit_code == 1 and "error: compare failed: RuntimeError: kaboom" in res.output


def test_truth_rows_report_their_noise_floor(slope_rows):
    for r, name in zip(slope_rows[:2], ("bilinear", "bandlimited"), strict=True):
        assert r.extra["truth"] == name
        fl = r.extra["noise_floor"]
        assert 0 < fl <= r.extra["max_error_estimate"]
    assert slope_rows[1].extra["noise_floor"] <= 1e-6  # the band-limited bound
    assert slope_rows[1].extra["unconverged"] == 0
    assert slope_rows[0].extra["noise_floor"] <= 1e-3  # the bilinear tolerance bounds converged pixels


def test_ties_flag_rows_closer_than_twice_the_floor():
    rng = np.random.default_rng(3)
    ref = rng.random((1, 6, 6, 1))
    mask = np.ones((6, 6), bool)

    def row(label, img, truth=None):
        from fourtex.analysis.results import Row

        m, err = truth_metrics(img, ref, mask, mask)
        r = Row(RowSpec(label, "ewa"), 1.0, [1.0], m.rmse, m.psnr, m.max_error, m.flicker, 36, img[0], err, mask,
                extra={"truth": truth, "noise_floor": 0.01} if truth else {}, truths={"bilinear": m},
                errors={"bilinear": err})
        return r

    rows = [row("ref", ref, "bilinear"), row("a", ref + 0.100), row("b", ref + 0.115), row("c", ref + 0.3)]
    assert ties(rows, "bilinear", 0.01) == {1: [2], 2: [1]}  # |0.1 - 0.115| < 0.02; c is far
    assert ties(rows, "bilinear", 0.005) == {}


# --------------------------------------------------------------------------- rows, quiet, ties, notes


def test_cli_rows_picks_by_glob_from_the_whole_table(tmp_path):
    out = tmp_path / "out"
    # --quick's rows hold no fourier n=16 and no ewa f32: --rows chooses from every row of the suite.
    res = CliRunner().invoke(compare, [str(SLOPE), "-o", str(out), "--size", "12x10", "--quick",
                                       "--rows", "ewa,fourier n=16"])
    assert res.exit_code == 0, res.output
    got = json.loads((out / "results.json").read_text())
    labels = [r["label"] for r in got]
    # The truths first, then every row whose label or filter the globs match: the built-in ones
    # named here, and any row a module registers whose filter is ewa (none is left out or added).
    assert labels[:2] == ["reference", "reference bandlimited"]
    assert {"ewa", "ewa f32", "fourier n=16"} <= set(labels[2:])
    assert all(r["label"] in ("fourier n=16",) or r["filter"] == "ewa" for r in got[2:]), labels
    assert "OpenImageIO peers" not in (out / "results.md").read_text()  # notes follow the rows run
    page = (out / "report.html").read_text(encoding="utf-8")
    assert page.count('<tr id="r-') == len(labels)


@pytest.mark.parametrize("patterns, named", [("ewa,lanczos*", "'lanczos*'"),
                                             ("nope, fourier n=9", "'nope', 'fourier n=9'")])
def test_cli_rows_unknown_pattern_exits_2_naming_it(tmp_path, patterns, named):
    out = tmp_path / "out"
    res = CliRunner().invoke(compare, [str(SLOPE), "-o", str(out), "--size", "8x8", "--rows", patterns])
    assert res.exit_code == 2, res.output
    assert f"error: --rows: {named} match(es) no row of the texture suite; its rows are: trilinear," in res.output
    assert not out.exists()


def test_cli_quiet_prints_nothing_and_writes_everything(tmp_path):
    out = tmp_path / "out"
    res = CliRunner().invoke(compare, [str(SLOPE), "-o", str(out), "--size", "10x8", "--quick",
                                       "-q", "--rows", "ewa"])
    assert res.exit_code == 0, res.stderr
    assert res.stdout == "" and res.stderr == ""
    assert (out / "report.html").is_file() and (out / "results.json").is_file()


def test_stdout_table_marks_the_ties_results_md_marks(slope_rows):
    from fourtex.analysis.report import markdown, text_table

    lines = text_table(slope_rows)
    md = markdown(slope_rows)
    floors = {r.extra["truth"]: r.extra["noise_floor"] for r in slope_rows[:2]}
    tied = ties(slope_rows, "bilinear", floors["bilinear"])
    assert tied, "the slope rows at 48x48 have ties under the bilinear truth"
    for i, r in enumerate(slope_rows):
        near = tied.get(i)
        row_line = lines[1 + i]
        assert row_line.split()[0] == str(i)
        if near:
            mark = f"bil: {','.join(map(str, near))}"
            assert f"≈ {mark}" in row_line
            assert f" {mark}" in next(ln for ln in md.splitlines() if ln.startswith(f"| {i} | {r.label} |"))
        elif i not in ties(slope_rows, "bandlimited", floors["bandlimited"]):
            assert "≈" not in row_line


def test_fourier_rows_above_the_stored_frequencies_are_noted(tmp_path):
    from fourtex.cli.main import main

    res = CliRunner().invoke(main, ["preprocess", str(SAMPLES / "textures" / "brick.png"), "-o", str(tmp_path / "b"),
                                    "--frequencies", "64", "-q"])
    assert res.exit_code == 0, res.output
    scene = tmp_path / "scene.toml"
    scene.write_text(plane_scene(camera={"size": (12, 10)}, texture=(tmp_path / "b" / "brick.ftex").as_posix()))
    out = tmp_path / "out"
    res = CliRunner().invoke(compare, [str(scene), "-o", str(out), "--quick", "--rows", "fourier*"])
    assert res.exit_code == 0, res.output
    labels = {r["label"] for r in json.loads((out / "results.json").read_text())}
    assert "fourier n=64" in labels and not {"fourier n=128", "fourier n=256"} & labels
    assert "note: fourier n=128, n=256 not run: the scene's textures store 64 frequencies per bin" in res.output
    md = (out / "results.md").read_text()
    assert "**Fourier rows capped**: the scene's textures store 64 frequencies per bin" in md
    assert "Fourier rows capped" in (out / "report.html").read_text(encoding="utf-8")
    res = CliRunner().invoke(compare, [str(scene), "-o", str(tmp_path / "o2"), "--rows", "fourier n=256"])
    assert res.exit_code == 2 and "'fourier n=256' match(es) no row" in res.output
