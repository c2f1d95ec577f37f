"""Spectrum pictures and radial profiles (fourtex.analysis.spectrum_view) and `fourtex spectrum`."""

import json

import numpy as np
import pytest
from click.testing import CliRunner
from hypothesis import given, settings
from hypothesis import strategies as st

from fourtex.analysis.approximate import frequency_count
from fourtex.analysis.spectrum_view import frequency_pixel, log_magnitude, radial_profile, strongest_frequencies
from fourtex.cli.spectrum import channel_labels
from fourtex.cli.spectrum import spectrum as spectrum_cmd
from fourtex.io.images import write_image
from helpers import ROOT, cosine_texture

TEXTURES = ROOT / "samples" / "textures"

COSINES = [(16, 16, 3, 2), (16, 16, 0, 5), (16, 16, -8, 3), (15, 17, 4, -6), (15, 17, 8, 7),
           (8, 5, -2, -4), (1, 9, 4, 0), (9, 1, 0, -4), (12, 10, -5, 6)]


@pytest.mark.parametrize("h,w,kx,ky", COSINES)
@pytest.mark.parametrize("method", ["fft", "direct"])
def test_cosine_peaks_at_its_pixels(h, w, kx, ky, method):
    t = cosine_texture(h, w, kx, ky, amp=0.3, phase=0.4, dc=0.0, channels=2)
    img = log_magnitude(t, method=method)
    assert img.shape == (h, w, 2)
    expect = {frequency_pixel(kx, ky, h, w), frequency_pixel(-kx, -ky, h, w)}
    for c in range(2):
        bright = {tuple(p) for p in np.argwhere(img[:, :, c] > 0.5)}
        assert bright == expect
        assert img[:, :, c].max() == 1.0
        # Everything else is FFT round-off: log(1 + 1e-13) ~ 1e-13.
        rest = img[:, :, c].copy()
        for p in expect:
            rest[p] = 0.0
        assert rest.max() < 1e-9


def test_frequency_pixel_matches_fftshift_convention():
    for h, w in [(4, 4), (5, 7), (1, 6), (6, 1)]:
        fy = np.fft.fftshift(np.fft.fftfreq(h) * h)
        fx = np.fft.fftshift(np.fft.fftfreq(w) * w)
        for r in range(h):
            for c in range(w):
                assert frequency_pixel(int(round(fx[c])), int(round(fy[r])), h, w) == (r, c)
        assert frequency_pixel(0, 0, h, w) == (h // 2, w // 2)


@pytest.mark.parametrize("shape", [(1, 1), (1, 6), (7, 1), (9, 8), (13, 17)])
@pytest.mark.parametrize("channels", [1, 3, 4])
def test_log_magnitude_matches_numpy_fftshift(shape, channels):
    t = np.random.default_rng(1).random(shape + (channels,))
    ref = np.log1p(np.abs(np.fft.fftshift(np.fft.fft2(t, axes=(0, 1)), axes=(0, 1))))
    ref /= ref.max(axis=(0, 1), keepdims=True)
    np.testing.assert_allclose(log_magnitude(t), ref, rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("shape", [(1, 1), (5, 7), (16, 16), (191, 383)])
def test_constant_image_has_all_energy_at_dc(shape):
    h, w = shape
    t = np.full((h, w, 3), [0.25, 0.5, 0.75])
    img = log_magnitude(t)
    dc = (h // 2, w // 2)
    np.testing.assert_array_equal(img[dc], 1.0)
    rest = img.copy()
    rest[dc] = 0.0
    assert rest.max() < 1e-12
    prof = radial_profile(t)
    assert prof.counts[0] == 1  # DC alone in bin 0
    np.testing.assert_allclose(prof.mean_amplitude[0], [0.25, 0.5, 0.75], rtol=1e-12)
    np.testing.assert_allclose(prof.power[0], [0.0625, 0.25, 0.5625], rtol=1e-12)
    assert np.all(prof.power[1:] < 1e-25)
    assert np.all(np.nan_to_num(prof.mean_amplitude[1:]) < 1e-13)


def test_all_zero_image_is_all_zero():
    img = log_magnitude(np.zeros((4, 6)))
    np.testing.assert_array_equal(img, 0.0)
    assert np.all(radial_profile(np.zeros((4, 6))).power == 0.0)


@pytest.mark.parametrize("n,kx,ky,bin_", [(32, 3, 4, 5), (32, 0, 7, 7), (32, -16, 0, 16), (32, 12, -5, 13),
                                           (31, 8, 6, 10)])
def test_cosine_lands_in_the_right_radial_bin(n, kx, ky, bin_):
    t = cosine_texture(n, n, kx, ky, amp=0.3, phase=1.1, dc=0.0)
    prof = radial_profile(t)
    assert prof.bin_width == 1.0 / n
    assert prof.centres[bin_] == pytest.approx(bin_ / n)
    assert prof.edges[bin_] <= np.hypot(kx, ky) / n < prof.edges[bin_ + 1]
    power = prof.power[:, 0]
    assert np.argmax(power) == bin_
    # A cosine of amplitude a has mean square a^2 / 2.
    # At Nyquist the texture is a cos(phase) (-1)^x, whose mean square is (a cos(phase))^2.
    nyquist = (kx, ky) == (-16, 0)
    a = 0.3 * abs(np.cos(1.1)) if nyquist else 0.3
    assert power[bin_] == pytest.approx(a * a if nyquist else a * a / 2, rel=1e-10)
    assert power.sum() - power[bin_] < 1e-25
    assert prof.mean_amplitude[bin_, 0] * prof.counts[bin_] == pytest.approx(a, rel=1e-10)


@settings(max_examples=30, deadline=None)
@given(h=st.integers(1, 12), w=st.integers(1, 12), c=st.integers(1, 4), seed=st.integers(0, 2**31))
def test_property_profile_partitions_frequencies_and_energy(h, w, c, seed):
    t = np.random.default_rng(seed).normal(size=(h, w, c))
    prof = radial_profile(t)
    assert prof.counts.sum() == frequency_count(h, w)
    np.testing.assert_allclose(prof.power.sum(axis=0), np.mean(t * t, axis=(0, 1)), rtol=1e-10)
    assert np.all(np.diff(prof.edges) > 0) and prof.edges[0] == 0.0
    assert prof.edges[-2] <= np.sqrt(0.5) and prof.counts[-1] > 0  # no bin beyond the corners


def test_custom_bin_width_and_bad_values():
    t = np.random.default_rng(2).random((16, 16))
    prof = radial_profile(t, bin_width=0.1)
    assert len(prof.counts) == 8  # round(0.707 / 0.1) + 1
    assert prof.counts.sum() == frequency_count(16, 16)
    for bad in [0.0, -1.0, float("nan"), "x"]:
        with pytest.raises(ValueError, match="bin_width"):
            radial_profile(t, bin_width=bad)
    with pytest.raises(ValueError):
        log_magnitude(np.full((2, 2), np.inf))
    with pytest.raises(ValueError, match="spectrum must have shape"):
        log_magnitude(t, spectrum=np.zeros((16, 16, 1), complex))


def test_direct_and_fft_profiles_agree():
    t = np.random.default_rng(4).random((9, 14, 3))
    a, b = radial_profile(t, method="fft"), radial_profile(t, method="direct")
    np.testing.assert_allclose(a.mean_amplitude, b.mean_amplitude, rtol=1e-10)


def test_strongest_frequencies_of_two_cosines():
    t = (cosine_texture(16, 16, 3, -2, amp=0.3, dc=0.5) + cosine_texture(16, 16, 0, 5, amp=0.1, dc=0.0))
    peaks = strongest_frequencies(t, 3)
    assert [(p["kx"], p["ky"]) for p in peaks[:2]] == [(3, -2), (0, 5)]
    assert peaks[0]["amplitude"] == pytest.approx(0.3, rel=1e-12)
    assert peaks[2]["amplitude"] < 1e-14
    assert strongest_frequencies(t, 1, include_dc=True)[0]["kx"] == 0


def test_channel_labels():
    assert channel_labels(("R", "G", "B", "A"), 4) == ["R", "G", "B", "A"]
    assert channel_labels(None, 2) == ["c0", "c1"]
    assert channel_labels(("a/b", "a/b", ""), 3) == ["a_b", "a_b_1", "c2"]


# ---------------------------------------------------------------------------------- CLI

def _codes(path):
    import OpenImageIO as oiio

    inp = oiio.ImageInput.open(str(path))
    spec = inp.spec()
    px = np.asarray(inp.read_image(0, 0, 0, spec.nchannels, "uint8")).reshape(spec.height, spec.width, -1)
    inp.close()
    return px


def test_cli_writes_spectra_and_profile(tmp_path):
    h, w, kx, ky = 24, 20, 5, -3
    src = tmp_path / "cos.exr"
    write_image(src, cosine_texture(h, w, kx, ky, amp=0.3, dc=0.0, channels=3))
    out = tmp_path / "out"
    r = CliRunner().invoke(spectrum_cmd, [str(src), "-o", str(out)])
    assert r.exit_code == 0, r.output + str(r.exception)
    # piped: no table on stdout, the one summary line on stderr (issue 22: every run has one unless -q)
    assert r.stdout == "" and r.stderr.startswith("spectrum: ") and r.stderr.count("\n") == 1
    assert not [p for p in out.iterdir() if p.name.startswith(".")]
    for label in ["R", "G", "B"]:
        codes = _codes(out / f"spectrum_{label}.png")[:, :, 0]
        assert codes.shape == (h, w)
        bright = {tuple(p) for p in np.argwhere(codes > 128)}
        assert bright == {frequency_pixel(kx, ky, h, w), frequency_pixel(-kx, -ky, h, w)}
    doc = json.loads((out / "radial_profile.json").read_text())
    assert doc["width"] == w and doc["height"] == h and doc["channels"] == ["R", "G", "B"]
    assert (doc["strongest"][0]["kx"], doc["strongest"][0]["ky"]) == (kx, ky)
    prof = doc["radial_profile"]
    assert sum(prof["counts"]) == frequency_count(h, w)
    peak_bin = int(np.nanargmax([p or 0.0 for p in prof["power"]["R"]]))
    assert peak_bin == round(np.hypot(kx / w, ky / h) * max(w, h))
    assert (out / "radial_profile.png").stat().st_size > 0


def test_cli_on_a_sample_and_single_channel(tmp_path):
    r = CliRunner().invoke(spectrum_cmd, [str(TEXTURES / "zoneplate.png"), "-o", str(tmp_path), "--method", "fft"])
    assert r.exit_code == 0, r.output
    assert sorted(p.name for p in tmp_path.iterdir()) == ["radial_profile.json", "radial_profile.png",
                                                         "spectrum_Y.png"]


def test_cli_bad_image_exit_1_names_the_file(tmp_path):
    bad = tmp_path / "junk.exr"
    bad.write_text("hello")
    r = CliRunner().invoke(spectrum_cmd, [str(bad), "-o", str(tmp_path / "o")])
    assert r.exit_code == 1
    assert r.stderr.startswith("error: ") and str(bad) in r.stderr
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("args", [["--method", "slow"], ["--bin-width", "0"], ["--bin-width", "x"]])
def test_cli_usage_errors_exit_2(tmp_path, args):
    r = CliRunner().invoke(spectrum_cmd, [str(TEXTURES / "zoneplate.png"), "-o", str(tmp_path)] + args)
    assert r.exit_code == 2
