"""The committed sample textures are exactly what samples/make_samples.py generates."""

import importlib.util

import numpy as np
import pytest

from fourtex.io.images import read_image
from fourtex.preprocess.spectrum import dft2, full_spectrum
from helpers import ROOT

TEXTURES = ROOT / "samples" / "textures"


def _load_generator():
    spec = importlib.util.spec_from_file_location("make_samples", ROOT / "samples" / "make_samples.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


ms = _load_generator()

EXPECTED = {
    # name: (height, width, channels, stored type)
    "brick.png": (256, 256, 3, np.uint8),
    "fence.png": (256, 256, 3, np.uint8),
    "text.png": (256, 256, 3, np.uint8),
    "grass.png": (256, 256, 3, np.uint8),
    "hex.png": (256, 256, 3, np.uint8),
    "metal.png": (256, 256, 3, np.uint8),
    "zoneplate.png": (256, 256, 1, np.uint8),
    "rock_383x191.png": (191, 383, 3, np.uint8),
    "extra/marble_16bit.tif": (96, 160, 3, np.uint16),
    "extra/lava_hdr.exr": (128, 128, 3, np.float32),
    "extra/leaves_rgba.png": (128, 128, 4, np.uint8),
}


@pytest.fixture(scope="module")
def generated():
    return ms.generate()


def test_file_list_is_the_documented_one():
    assert set(ms.FILES) == set(EXPECTED)
    on_disk = {p.relative_to(TEXTURES).as_posix() for p in TEXTURES.rglob("*") if p.is_file()}
    assert on_disk == set(EXPECTED)


def test_total_size_is_small():
    total = sum((TEXTURES / n).stat().st_size for n in EXPECTED)
    assert total < 2_000_000


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_committed_file_matches_generator(name, generated):
    h, w, c, dtype = EXPECTED[name]
    stored = ms.read_codes(TEXTURES / name)
    assert stored.shape == (h, w, c)
    assert stored.dtype == dtype
    fresh = generated[name]
    fresh = fresh if fresh.ndim == 3 else fresh[:, :, None]
    assert fresh.dtype == dtype
    np.testing.assert_array_equal(stored, fresh)


def test_generation_is_deterministic_within_a_process(generated):
    again = ms.generate(["grass.png", "text.png", "extra/leaves_rgba.png"])
    for name, arr in again.items():
        np.testing.assert_array_equal(arr, generated[name])


def test_write_samples_round_trips(tmp_path, generated):
    ms.write_samples(tmp_path)
    for name in EXPECTED:
        fresh = generated[name]
        fresh = fresh if fresh.ndim == 3 else fresh[:, :, None]
        np.testing.assert_array_equal(ms.read_codes(tmp_path / name), fresh)


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_samples_read_through_fourtex_io(name):
    img = read_image(TEXTURES / name)
    h, w, c, dtype = EXPECTED[name]
    assert img.pixels.shape == (h, w, c)
    assert np.all(np.isfinite(img.pixels))
    if dtype == np.float32:
        assert img.colorspace == "linear"
        # HDR range: dark crust to bright emission.
        assert img.pixels.min() >= 1e-4 and img.pixels.max() > 10.0
    else:
        assert img.colorspace == "srgb"
        assert 0.0 <= img.pixels.min() and img.pixels.max() <= 1.0


def test_rgba_alpha_varies_and_is_straight():
    codes = ms.read_codes(TEXTURES / "extra/leaves_rgba.png")
    alpha = codes[:, :, 3]
    assert alpha.min() == 0 and alpha.max() == 255
    # Soft edges and the veil: many distinct partial-coverage values.
    assert np.unique(alpha[(alpha > 0) & (alpha < 255)]).size > 50
    img = read_image(TEXTURES / "extra/leaves_rgba.png")
    assert img.alpha == "premultiplied-by-fourtex"
    assert np.all(img.pixels[:, :, :3] <= img.pixels[:, :, 3:] + 1e-12)


def test_sixteen_bit_uses_more_than_eight_bits():
    codes = ms.read_codes(TEXTURES / "extra/marble_16bit.tif").astype(np.int64)
    assert np.any(codes % 257 != 0)  # not an 8-bit image widened


def test_zoneplate_matches_its_analytic_spectrum():
    """DFT2(Z) = N^2/2 [k=0] + N/2 (-1)^(kx+ky) sin(pi (kx^2+ky^2)/N), to 8-bit quantisation."""
    n = 256
    z = read_image(TEXTURES / "zoneplate.png", colorspace="linear").pixels
    f = full_spectrum(dft2(z), n)[:, :, 0]
    ky, kx = np.mgrid[0:n, 0:n]
    analytic = (n / 2) * (-1.0) ** (kx + ky) * np.sin(np.pi * ((kx * kx + ky * ky) % (2 * n)) / n)
    analytic[0, 0] += n * n / 2
    err = f - analytic
    # Quantisation error e per texel is <= 1/510, so by Parseval the RMS spectral
    # error is <= N / 510 and every coefficient's error is <= N^2 / 510.
    assert np.sqrt(np.mean(np.abs(err) ** 2)) <= n / 510
    assert np.abs(err).max() <= n * n / 510
    # ... and the analytic part really is there: the error is far below the signal.
    assert np.sqrt(np.mean(np.abs(err) ** 2)) < 0.01 * np.sqrt(np.mean(analytic[1:, 1:] ** 2))


@pytest.mark.parametrize("name", ["brick.png", "grass.png", "rock_383x191.png", "metal.png"])
def test_textures_tile_without_seams(name):
    """Wrap = repeat: the step across the seam is no larger than steps inside the texture."""
    t = read_image(TEXTURES / name).pixels
    inner_x = np.abs(np.diff(t, axis=1)).mean()
    seam_x = np.abs(t[:, 0] - t[:, -1]).mean()
    inner_y = np.abs(np.diff(t, axis=0)).mean()
    seam_y = np.abs(t[0] - t[-1]).mean()
    assert seam_x < 2.0 * inner_x and seam_y < 2.0 * inner_y
