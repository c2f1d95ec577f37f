import os
import subprocess
import sys

import numpy as np
import pytest

from fourtex.core.errors import FourtexError
from fourtex.core.limits import MAX_PIXELS_ENV
from fourtex.io.colour import linear_to_srgb, srgb_to_linear
from fourtex.io.hashing import sha256_file
from fourtex.io.images import read_image, write_image
from helpers import bad_files, write_raw


def test_srgb_transfer_inverse_and_knee():
    x = np.linspace(0, 1, 1001)
    np.testing.assert_allclose(linear_to_srgb(srgb_to_linear(x)), x, atol=1e-12)
    assert srgb_to_linear(0.04045) == pytest.approx(0.04045 / 12.92)
    assert srgb_to_linear(1.0) == pytest.approx(1.0)


@pytest.mark.parametrize("dtype,top", [("uint8", 255), ("uint16", 65535)])
@pytest.mark.parametrize("ext", [".png", ".tif"])
def test_integer_inputs_are_srgb_decoded(tmp_path, dtype, top, ext, rng):
    codes = rng.integers(0, top + 1, (5, 9, 3)).astype(np.uint8 if top == 255 else np.uint16)
    p = tmp_path / f"a{ext}"
    write_raw(p, codes, dtype)
    im = read_image(p)
    assert im.colorspace == "srgb" and im.pixels.dtype == np.float64
    np.testing.assert_allclose(im.pixels, srgb_to_linear(codes / top), atol=1e-15)
    lin = read_image(p, colorspace="linear")
    np.testing.assert_allclose(lin.pixels, codes / top, atol=1e-15)


@pytest.mark.parametrize("dtype", ["half", "float"])
def test_float_exr_is_linear_and_keeps_range(tmp_path, dtype, rng):
    a = (rng.random((6, 4, 3)) * 10.0 ** rng.uniform(-6, 4, (6, 4, 3))).astype(np.float32)
    p = tmp_path / "a.exr"
    write_raw(p, a, dtype)
    im = read_image(p)
    assert im.colorspace == "linear"
    expect = a.astype(np.float16).astype(np.float64) if dtype == "half" else a
    np.testing.assert_allclose(im.pixels, expect, rtol=1e-7)


def test_rgba_png_premultiplied_after_decoding(tmp_path, rng):
    codes = rng.integers(0, 256, (4, 5, 4)).astype(np.uint8)
    p = tmp_path / "a.png"
    write_raw(p, codes, "uint8", alpha=True)
    im = read_image(p)
    alpha = codes[:, :, 3:] / 255.0
    np.testing.assert_allclose(im.pixels[:, :, 3:], alpha, atol=1e-15)  # alpha never colour-converted
    np.testing.assert_allclose(im.pixels[:, :, :3], srgb_to_linear(codes[:, :, :3] / 255.0) * alpha, atol=1e-15)
    assert im.alpha == "premultiplied-by-fourtex"


def test_rgba_exr_is_already_associated(tmp_path, rng):
    a = rng.random((4, 5, 4)).astype(np.float32)
    p = tmp_path / "a.exr"
    write_raw(p, a, "float", alpha=True, unassociated=False)
    im = read_image(p)
    assert im.alpha == "associated-in-file"
    np.testing.assert_allclose(im.pixels, a)


@pytest.mark.parametrize("ext", [".png", ".exr", ".tif"])
@pytest.mark.parametrize("channels", [1, 3, 4])
def test_write_read_round_trip(tmp_path, ext, channels, rng):
    a = rng.random((7, 3, channels))
    if channels == 4:
        a[:, :, :3] *= a[:, :, 3:]
    p = tmp_path / f"x{ext}"
    write_image(p, a)
    back = read_image(p).pixels
    tol = 5e-3 if ext == ".png" else 1e-6
    np.testing.assert_allclose(back, a, atol=tol)
    assert not list(tmp_path.glob(".*tmp*"))  # no temporary left behind


@pytest.mark.parametrize("kind", ["truncated", "not an image", "empty", "5 channels", "nan", "inf", "missing"])
def test_bad_input_raises_naming_the_file(tmp_path, kind):
    path = bad_files(tmp_path)[kind]
    with pytest.raises(FourtexError) as e:
        read_image(path)
    assert str(path) in str(e.value)
    assert e.value.path == str(path)


@pytest.mark.parametrize("dtype, codes, expect", [
    # 32-bit unsigned: data, linear code / (2^32 - 1) -- never sRGB-decoded as 8-bit codes would be.
    ("uint", np.array([0, 1, 2**31, 2**32 - 1], np.uint32), np.array([0, 1, 2**31, 2**32 - 1]) / (2**32 - 1)),
    # Signed integers: OpenImageIO's code / (2^(n-1) - 1), linear.
    ("int16", np.array([-32768, -1, 0, 32767], np.int16), np.array([-32768, -1, 0, 32767]) / 32767),
    ("int8", np.array([-128, -1, 0, 127], np.int8), np.array([-128, -1, 0, 127]) / 127),
    ("int", np.array([-2**31 + 1, -1, 0, 2**31 - 1], np.int32), np.array([-2**31 + 1, -1, 0, 2**31 - 1]) / (2**31 - 1)),
])
def test_wide_and_signed_integer_tiffs_are_linear(tmp_path, dtype, codes, expect):
    p = tmp_path / "a.tif"
    write_raw(p, codes.reshape(1, 4, 1), dtype)
    im = read_image(p)
    assert im.colorspace == "linear"
    np.testing.assert_allclose(im.pixels.ravel(), expect, rtol=1e-7, atol=1e-9)
    if dtype.startswith("int"):
        with pytest.raises(FourtexError, match="signed integer pixels cannot be sRGB-decoded"):
            read_image(p, colorspace="srgb")
    else:
        forced = read_image(p, colorspace="srgb").pixels.ravel()
        np.testing.assert_allclose(forced, srgb_to_linear(expect), rtol=1e-7)


def test_non_regular_files_fail_before_reading(tmp_path):
    fifo = tmp_path / "x.png"
    os.mkfifo(fifo)
    for path, kind in ((fifo, "a FIFO"), ("/dev/zero", "a character device"), (tmp_path, "a folder")):
        with pytest.raises(FourtexError, match=f"not a regular file \\({kind}\\)"):
            read_image(path)
        if path != tmp_path:
            with pytest.raises(FourtexError, match="not a regular file"):
                sha256_file(path)


def test_pixel_limit_is_checked_from_the_header(tmp_path, monkeypatch, rng):
    p = tmp_path / "a.png"
    write_image(p, rng.random((20, 30, 3)))
    assert read_image(p, max_pixels=600).pixels.shape == (20, 30, 3)
    with pytest.raises(FourtexError, match="30x20 is 600 pixels, above the limit of 599"):
        read_image(p, max_pixels=599)
    monkeypatch.setenv(MAX_PIXELS_ENV, "100")
    with pytest.raises(FourtexError, match="above the limit of 100"):
        read_image(p)


def test_write_stops_at_the_first_failed_block_and_leaves_nothing(tmp_path):
    # A file-size limit makes every write past it fail: the writer must stop, raise and clean up.
    code = ("import resource, numpy as np\n"
            "resource.setrlimit(resource.RLIMIT_FSIZE, (50000, 50000))\n"
            "from fourtex.io.images import write_image\n"
            "from fourtex.core.errors import FourtexError\n"
            "for ext in ('.exr', '.png', '.tif'):\n"
            "    try:\n"
            f"        write_image('{tmp_path}/x' + ext, np.random.default_rng(0).random((256, 256, 3)))\n"
            "    except FourtexError as e:\n"
            "        print('refused', ext, e.reason)\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.stdout.count("refused") == 3, r.stdout + r.stderr
    assert list(tmp_path.iterdir()) == []
