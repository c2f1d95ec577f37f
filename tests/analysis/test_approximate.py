"""Top-n frequency approximation (fourtex.analysis.approximate) and `fourtex approximate`."""

import json
import math
from itertools import pairwise

import numpy as np
import pytest
from click.testing import CliRunner
from hypothesis import given, settings
from hypothesis import strategies as st

from fourtex.analysis.approximate import ApproxResult, approximate, frequency_count, rank_frequencies, reconstruct
from fourtex.cli.approximate import approximate as approximate_cmd
from fourtex.cli.approximate import parse_counts, parse_crop
from fourtex.io.images import write_image
from helpers import ROOT, cosine_texture

BRICK = ROOT / "samples" / "textures" / "brick.png"
LUMA = np.array([0.2126, 0.7152, 0.0722])

SHAPES = [(1, 1), (1, 7), (7, 1), (2, 2), (5, 6), (6, 5), (13, 17), (16, 16), (4, 9)]


def _texture(shape, channels, dtype, seed=0):
    rng = np.random.default_rng(seed)
    t = rng.random(shape + (channels,))
    if dtype == np.uint8:
        return (t * 255).astype(np.uint8).astype(np.float64) / 255.0
    return t.astype(dtype)


# ----------------------------------------------------------------- brute-force references

def _brute_ranking(t, alpha_channel=-1):
    """Distinct frequencies by an independent route: the full numpy FFT, pairs {k, -k} by hand.

    Returns a list of (kx, ky, coef (C,)) in rank order, coef = factor F_k / (W H).
    """
    h, w, nch = t.shape
    full = np.fft.fft2(t, axes=(0, 1))
    weights = np.zeros(nch)
    colour = [c for c in range(nch) if c != alpha_channel]
    weights[colour] = LUMA if len(colour) == 3 else 1.0 / len(colour)
    seen, entries = set(), []
    for iy in range(h):
        for ix in range(w):
            if (ix, iy) in seen:
                continue
            partner = ((-ix) % w, (-iy) % h)
            seen.add((ix, iy))
            seen.add(partner)
            # Canonical member in the docs/design.md §1 range, preferring the rfft half (kx >= 0 column).
            kx = ix if ix <= (w + 1) // 2 - 1 else ix - w
            ky = iy if iy <= (h + 1) // 2 - 1 else iy - h
            pkx = partner[0] if partner[0] <= (w + 1) // 2 - 1 else partner[0] - w
            pky = partner[1] if partner[1] <= (h + 1) // 2 - 1 else partner[1] - h
            factor = 1.0 if partner == (ix, iy) else 2.0
            coef = factor * full[iy, ix] / (w * h)
            amp = float(np.abs(coef) @ weights)
            entries.append((amp, kx, ky, pkx, pky, coef))
    return entries


def _trig_sum(entries, h, w, nch):
    """Sum of the chosen real cosines, Re(coef e^{i phi}), phi = 2 pi (kx u / W + ky v / H)."""
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    out = np.zeros((h, w, nch))
    for _, kx, ky, _, _, coef in entries:
        phi = 2 * np.pi * (kx * u / w + ky * v / h)
        out += (coef[None, None, :] * np.exp(1j * phi)[:, :, None]).real
    return out


# ------------------------------------------------------------------------------ library

@pytest.mark.parametrize("shape", SHAPES)
def test_frequency_count_matches_pairs(shape):
    h, w = shape
    brute = _brute_ranking(np.zeros((h, w, 1)))
    assert frequency_count(h, w) == len(brute)
    ranked = rank_frequencies(np.zeros((h, w)))
    assert ranked.total == len(brute)
    assert ranked.coefficients[-1] == w * h  # every complex coefficient is some pair's member


@pytest.mark.parametrize("dtype", [np.float64, np.float32, np.uint8])
@pytest.mark.parametrize("channels", [1, 2, 3, 4])
@pytest.mark.parametrize("shape", SHAPES)
def test_all_frequencies_reconstruct_exactly(shape, channels, dtype):
    t = _texture(shape, channels, dtype)
    total = frequency_count(*shape)
    res = approximate(t, [total, total + 1000])
    for r in res:
        assert r.n == total
        np.testing.assert_allclose(r.image, t.astype(np.float64), rtol=0, atol=1e-10)
        assert r.rmse < 1e-10 and r.psnr > 180
        assert r.coefficients == shape[0] * shape[1]
        assert r.fraction == 1.0 and r.coefficient_fraction == 1.0
    assert not res[0].capped and res[1].capped and res[1].requested == total + 1000


@pytest.mark.parametrize("shape", [(5, 6), (6, 5), (8, 8), (7, 9)])
@pytest.mark.parametrize("channels", [1, 3, 4])
def test_rmse_is_the_parseval_residual_and_non_increasing(shape, channels):
    t = _texture(shape, channels, np.float64, seed=3)
    h, w = shape
    total = frequency_count(h, w)
    res = approximate(t, range(total + 1))
    rmse = np.array([r.rmse for r in res])
    assert np.all(np.diff(rmse) <= 1e-15)
    assert rmse[0] == pytest.approx(np.sqrt(np.mean(t * t)), rel=1e-12)
    # Independent check: the squared error is the energy of the dropped frequencies.
    ranked = rank_frequencies(t)
    full = np.fft.fft2(t, axes=(0, 1))
    energy = np.abs(full) ** 2 / (w * h) ** 2  # per complex coefficient, per channel
    kept = np.zeros((h, w), dtype=bool)
    for n in range(total + 1):
        expect = np.sqrt(np.sum(energy[~kept]) / channels)  # Parseval, mean over texels
        assert rmse[n] == pytest.approx(expect, rel=1e-9, abs=1e-13)
        if n < total:
            kept[ranked.rows[n], ranked.cols[n] % w] = True
            kept[(-ranked.rows[n]) % h, (-ranked.cols[n]) % w] = True


@pytest.mark.parametrize("shape,channels,alpha", [((6, 7), 3, -1), ((7, 6), 1, -1), ((5, 8), 4, 3),
                                                  ((8, 5), 2, 1), ((1, 9), 3, -1), ((4, 4), 4, -1)])
def test_ranking_and_reconstruction_match_brute_force(shape, channels, alpha):
    t = _texture(shape, channels, np.float64, seed=7)
    h, w = shape
    entries = _brute_ranking(t, alpha)
    entries.sort(key=lambda e: (-e[0], e[1] ** 2 + e[2] ** 2, e[1], e[2]))
    ranked = rank_frequencies(t, alpha_channel=alpha)
    # The same frequency up to the choice of member of the pair.
    for i, e in enumerate(entries):
        got = (int(ranked.kx[i]), int(ranked.ky[i]))
        assert got in {(e[1], e[2]), (e[3], e[4])}, i
        assert ranked.amplitude[i] == pytest.approx(e[0], rel=1e-10, abs=1e-15)
    for n in [0, 1, 2, 3, len(entries) // 2, len(entries)]:
        np.testing.assert_allclose(reconstruct(ranked, n), _trig_sum(entries[:n], h, w, channels), atol=1e-12)


def test_exact_ties_break_by_smaller_k_then_kx_then_ky():
    # A delta texel: |F_k| = 1 exactly for every k, so all pairs tie at 2/(WH) and
    # the self-conjugate ones (DC, Nyquist) at 1/(WH).
    h, w = 6, 8
    t = np.zeros((h, w))
    t[0, 0] = 1.0
    r = rank_frequencies(t)
    keys = list(zip(r.kx.tolist(), r.ky.tolist(), strict=True))
    selfconj = {(0, 0), (-4, 0), (0, -3), (-4, -3)}
    pairs = [k for k in keys if k not in selfconj]
    assert keys[: len(pairs)] == sorted(pairs, key=lambda k: (k[0] ** 2 + k[1] ** 2, k[0], k[1]))
    assert keys[len(pairs):] == sorted(selfconj, key=lambda k: (k[0] ** 2 + k[1] ** 2, k[0], k[1]))
    assert np.all(r.amplitude[: len(pairs)] == 2.0 / (w * h))


@pytest.mark.parametrize("h,w,kx,ky", [
    (16, 16, 3, 2), (16, 16, 0, 5),     # column 0: both rows of the pair are in the half spectrum
    (16, 16, 8, 3), (16, 16, -8, -3),   # column W/2 (even width): likewise
    (15, 17, 4, -6), (15, 17, 8, 7),    # odd sizes, highest frequencies
    (1, 9, 2, 0), (9, 1, 0, 4), (12, 10, -3, 6),
])
@pytest.mark.parametrize("channels", [1, 3])
def test_single_cosine_is_one_frequency(h, w, kx, ky, channels):
    zero_mean = cosine_texture(h, w, kx, ky, amp=0.3, phase=0.4, dc=0.0, channels=channels)
    r1 = approximate(zero_mean, [1])[0]
    np.testing.assert_allclose(r1.image, zero_mean, atol=1e-12)
    # DC is a frequency too: with an offset the cosine needs n = 2.
    with_dc = cosine_texture(h, w, kx, ky, amp=0.3, phase=0.4, dc=0.5, channels=channels)
    r1, r2 = approximate(with_dc, [1, 2])
    np.testing.assert_allclose(r1.image, 0.5, atol=1e-12)  # DC (0.5) outranks the cosine (0.3)
    assert r1.rmse == pytest.approx(np.sqrt(np.mean((with_dc - 0.5) ** 2)), rel=1e-9)
    np.testing.assert_allclose(r2.image, with_dc, atol=1e-12)
    assert r2.rmse < 1e-12


def test_nyquist_checkerboard_is_one_self_conjugate_coefficient():
    h, w = 8, 10
    y, x = np.mgrid[0:h, 0:w]
    t = np.where((x + y) % 2 == 0, 1.0, -1.0)  # all energy at (W/2, H/2)
    r = approximate(t, [1])[0]
    np.testing.assert_allclose(r.image[:, :, 0], t, atol=1e-12)
    assert r.coefficients == 1


def test_results_follow_the_order_of_counts():
    t = _texture((9, 11), 3, np.float64)
    res = approximate(t, [30, 0, 5, 30])
    assert [r.requested for r in res] == [30, 0, 5, 30]
    assert res[0].rmse == res[3].rmse
    np.testing.assert_array_equal(res[1].image, 0.0)
    assert res[1].coefficients == 0


def test_keep_images_false_and_to_dict():
    t = _texture((8, 8), 1, np.float64)
    r = approximate(t, [3, 0, 100], keep_images=False)
    assert all(x.image is None for x in r)
    d = r[2].to_dict()
    assert d["capped"] is True and d["n"] == 34 and d["requested"] == 100
    assert d["psnr"] is None or math.isfinite(d["psnr"])
    json.dumps(d)
    exact = ApproxResult(1, 1, 1, 1, 1, 1, 0.0, math.inf, 0.0, 0.0)
    assert exact.to_dict()["psnr"] is None


@pytest.mark.parametrize("bad", [[-1], [1.5], [True], ["3"]])
def test_bad_counts_raise(bad):
    with pytest.raises(ValueError, match="frequency counts"):
        approximate(np.zeros((4, 4)), bad)


@pytest.mark.parametrize("bad", [np.zeros((0, 4)), np.zeros((4, 4, 5)), np.zeros(4), np.full((3, 3), np.nan)])
def test_bad_images_raise(bad):
    with pytest.raises(ValueError):
        approximate(bad, [1])


@settings(max_examples=40, deadline=None)
@given(h=st.integers(1, 9), w=st.integers(1, 9), c=st.integers(1, 4),
       n=st.integers(0, 60), seed=st.integers(0, 2**32 - 1))
def test_property_reconstruction_is_the_sum_of_the_chosen_cosines(h, w, c, n, seed):
    t = np.random.default_rng(seed).normal(size=(h, w, c)) * 10.0 ** np.random.default_rng(seed).integers(-6, 7)
    ranked = rank_frequencies(t)
    rec = reconstruct(ranked, n)
    assert rec.shape == t.shape and np.isrealobj(rec)
    # Adding the remaining frequencies' reconstruction gives back the texture.
    full = reconstruct(ranked, ranked.total)
    np.testing.assert_allclose(full, t, atol=1e-10 * max(1.0, np.abs(t).max()))
    assert np.all(np.diff(ranked.amplitude) <= 0)
    res = approximate(t, [n, n + 1])
    assert res[1].rmse <= res[0].rmse * (1 + 1e-12) + 1e-300


def test_brick_at_128_follows_the_thesis_trend():
    from fourtex.io.images import read_image

    t = read_image(BRICK).pixels[:128, :128]
    counts = [10, 25, 50, 100, 250, 500, 1000, 2500, 5000]
    res = approximate(t, counts)
    assert res[0].total == 8194
    rmse = [r.rmse for r in res]
    assert all(a > b for a, b in pairwise(rmse))
    assert res[-1].psnr > res[0].psnr + 10  # 5000 frequencies are far better than 10


# ---------------------------------------------------------------------------------- CLI

def test_parsers():
    assert parse_counts("10, 25,50") == [10, 25, 50]
    assert parse_crop("128x64") == (128, 64, 0, 0)
    assert parse_crop("8X8+3+4") == (8, 8, 3, 4)
    for bad in ["", "1,-2", "a", "1.5"]:
        with pytest.raises(ValueError):
            parse_counts(bad)
    for bad in ["128", "0x4", "4x4+1"]:
        with pytest.raises(ValueError):
            parse_crop(bad)


def test_cli_writes_reports(tmp_path):
    out = tmp_path / "out"
    r = CliRunner().invoke(approximate_cmd, [str(BRICK), "--crop", "32x24+8+4", "--frequencies", "1,10,100000",
                                             "-o", str(out), "--images"])
    assert r.exit_code == 0, r.output + str(r.exception)
    # piped: no table on stdout, the one summary line on stderr (issue 22: every run has one unless -q)
    assert r.stdout == "" and r.stderr.startswith("approximate: ") and r.stderr.count("\n") == 1
    for name in ["contact_sheet.png", "approximate.json", "approximate.md", "error_vs_n.png",
                 "approx_n00001.png", "approx_n00010.png", "approx_n00386.png"]:
        assert (out / name).stat().st_size > 0, name
    assert not [p for p in out.iterdir() if p.name.startswith(".")]  # no temp files left
    doc = json.loads((out / "approximate.json").read_text())
    assert (doc["width"], doc["height"], doc["frequencies_total"]) == (32, 24, 386)
    rows = doc["results"]
    assert [x["requested"] for x in rows] == [1, 10, 100000]
    assert [x["n"] for x in rows] == [1, 10, 386]
    assert rows[2]["capped"] is True and rows[2]["rmse"] < 1e-10
    assert rows[0]["rmse"] > rows[1]["rmse"] > rows[2]["rmse"]
    md = (out / "approximate.md").read_text()
    assert "| 386 (capped from 100000) |" in md and "| 10 |" in md
    from PIL import Image

    sheet = Image.open(out / "contact_sheet.png")
    assert sheet.mode == "RGB" and sheet.size[0] >= 4 * 150


def test_cli_matches_library(tmp_path):
    from fourtex.io.images import read_image

    CliRunner().invoke(approximate_cmd, [str(BRICK), "--crop", "16x16", "--frequencies", "7", "-o", str(tmp_path)])
    doc = json.loads((tmp_path / "approximate.json").read_text())
    lib = approximate(read_image(BRICK).pixels[:16, :16], [7])[0]
    assert doc["results"][0]["rmse"] == pytest.approx(lib.rmse, rel=1e-15)


def test_cli_rgba_and_float_inputs(tmp_path):
    rng = np.random.default_rng(5)
    px = rng.random((12, 10, 4))
    px[:, :, :3] *= px[:, :, 3:]
    write_image(tmp_path / "a.exr", px * 100.0)  # float, linear, > 1
    r = CliRunner().invoke(approximate_cmd, [str(tmp_path / "a.exr"), "--frequencies", "3,1000", "-o",
                                             str(tmp_path / "o")])
    assert r.exit_code == 0, r.output
    doc = json.loads((tmp_path / "o" / "approximate.json").read_text())
    assert doc["channels"] == 4 and doc["frequencies_total"] == (12 * 10 + 4) // 2
    assert doc["results"][1]["capped"] and doc["results"][1]["rmse"] < 1e-6


def test_cli_bad_image_exit_1_names_the_file(tmp_path):
    bad = tmp_path / "broken.png"
    bad.write_bytes(b"\x89PNG\r\n\x1a\nnot really")
    r = CliRunner().invoke(approximate_cmd, [str(bad), "-o", str(tmp_path / "o")])
    assert r.exit_code == 1
    assert r.stderr.startswith("error: ") and str(bad) in r.stderr
    assert not (tmp_path / "o").exists()
    missing = tmp_path / "missing.png"
    r = CliRunner().invoke(approximate_cmd, [str(missing), "-o", str(tmp_path / "o")])
    assert r.exit_code == 1 and str(missing) in r.stderr


@pytest.mark.parametrize("args", [["--frequencies", "10,x"], ["--frequencies", "-3"], ["--crop", "999x999"],
                                  ["--crop", "12"], []])
def test_cli_usage_errors_exit_2(tmp_path, args):
    base = [str(BRICK)] + (["-o", str(tmp_path / "o")] if args else [])  # [] -> missing -o
    r = CliRunner().invoke(approximate_cmd, base + args)
    assert r.exit_code == 2, r.output
