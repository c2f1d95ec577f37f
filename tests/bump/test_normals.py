import hashlib

import numpy as np
import OpenImageIO as oiio
import pytest
from scipy import ndimage

from fourtex.bump.normals import (
    ZERO_LENGTH,
    clean_normals,
    decode_normals,
    encode_normals,
    height_to_normals,
    load_normal_input,
    read_data_image,
)
from fourtex.core.errors import FourtexError
from fourtex.io.hashing import sha256_file
from helpers import SAMPLES


def write_oiio(path, arr, dtype):
    h, w, c = arr.shape
    spec = oiio.ImageSpec(w, h, c, dtype)
    out = oiio.ImageOutput.create(str(path))
    assert out is not None and out.open(str(path), spec), oiio.geterror()
    assert out.write_image(np.ascontiguousarray(arr))
    out.close()


def random_unit(rng, shape):
    v = rng.normal(size=shape + (3,))
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


# ----------------------------------------------------------------- decoding

@pytest.mark.parametrize("channels", [3, 4])
def test_decode_is_2c_minus_1_renormalised(rng, channels):
    c = rng.uniform(0, 1, (6, 5, channels))
    got = decode_normals(c)
    n = 2 * c[:, :, :3] - 1
    expect = n / np.linalg.norm(n, axis=2, keepdims=True)
    ok = np.linalg.norm(n, axis=2) >= ZERO_LENGTH
    np.testing.assert_allclose(got.normals[ok], expect[ok], atol=1e-14)
    np.testing.assert_array_equal(got.replaced, ~ok)


def test_decode_ignores_alpha(rng):
    c = rng.uniform(0, 1, (4, 4, 3))
    a = np.concatenate([c, rng.uniform(0, 1, (4, 4, 1))], axis=2)
    np.testing.assert_array_equal(decode_normals(a).normals, decode_normals(c).normals)


def test_two_channel_reconstructs_z(rng):
    n = random_unit(rng, (5, 7))
    n[..., 2] = np.abs(n[..., 2])
    got = decode_normals(encode_normals(n)[:, :, :2])
    np.testing.assert_allclose(got.normals, n, atol=1e-12)


@pytest.mark.parametrize("shape", [(1, 1), (1, 9), (7, 13), (16, 16)])
def test_encode_decode_roundtrip(rng, shape):
    n = random_unit(rng, shape)
    np.testing.assert_allclose(decode_normals(encode_normals(n)).normals, n, atol=1e-12)
    # 8-bit quantisation moves a unit vector by at most about sqrt(3)/255.
    q = np.rint(encode_normals(n) * 255) / 255
    assert np.max(np.linalg.norm(decode_normals(q).normals - n, axis=-1)) < 2 * np.sqrt(3) / 255


def test_zero_and_nonfinite_vectors_are_replaced_and_counted():
    c = np.full((3, 4, 3), 0.75)
    c[0, 0] = 0.5  # exactly zero after 2c - 1
    c[1, 2] = 128 / 255  # 8-bit mid-grey: length sqrt(3)/255 < ZERO_LENGTH
    c[2, 1, 1] = np.nan
    c[2, 3, 0] = np.inf
    got = decode_normals(c)
    bad = np.zeros((3, 4), bool)
    bad[0, 0] = bad[1, 2] = bad[2, 1] = bad[2, 3] = True
    np.testing.assert_array_equal(got.replaced, bad)
    assert got.n_replaced == 4
    np.testing.assert_array_equal(got.normals[bad], np.tile([0.0, 0.0, 1.0], (4, 1)))
    np.testing.assert_allclose(got.normals[~bad], np.full((8, 3), 1 / np.sqrt(3)), atol=1e-15)
    assert np.all(np.isfinite(got.normals))


def test_clean_normals_huge_and_tiny_finite_values():
    v = np.array([[1e300, 1e300, 0.0], [3e-3, 4e-3, 0.0], [-2.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    got = clean_normals(v)
    np.testing.assert_allclose(got.normals[0], [2 ** -0.5, 2 ** -0.5, 0], atol=1e-15)
    assert got.replaced.tolist() == [False, True, False, True]  # |(3e-3, 4e-3)| = 5e-3 < 0.01
    np.testing.assert_array_equal(got.normals[2], [-1.0, 0.0, 0.0])


def _numpy_clean(v):
    """The numpy formulation clean_normals had before its kernel (issue 24): the bits it must keep."""
    finite = np.all(np.isfinite(v), axis=-1)
    safe = np.where(finite[..., None], v, 0.0)
    big = np.max(np.abs(safe), axis=-1, keepdims=True)
    scaled = safe / np.where(big > 0, big, 1.0)
    with np.errstate(over="ignore"):  # sqrt(3) * 1.7e308 is inf: long, not zero
        length = np.sqrt(np.sum(scaled * scaled, axis=-1)) * big[..., 0]
    bad = ~finite | (length < ZERO_LENGTH)
    with np.errstate(invalid="ignore", divide="ignore"):
        unit = scaled / np.linalg.norm(scaled, axis=-1, keepdims=True)
    return np.where(bad[..., None], [0.0, 0.0, 1.0], unit), bad


def _hard_vectors(rng, n):
    v = rng.normal(size=(n, 3)) * rng.choice([5e-324, 1e-300, 1e-5, 4e-3, 1.0, 1e5, 1e300], size=(n, 1))
    for value, share in ((-0.0, 0.02), (0.0, 0.02), (np.nan, 0.002), (np.inf, 0.002), (-np.inf, 0.002),
                         (5e-324, 0.002), (1.7e308, 0.002)):
        v[rng.random((n, 3)) < share] = value
    near = rng.normal(size=(n // 4, 3))
    near *= (ZERO_LENGTH * (1 + rng.uniform(-1e-15, 1e-15, (n // 4, 1)))) / np.linalg.norm(near, axis=1)[:, None]
    v[: n // 4] = near  # lengths within rounding of the zero threshold
    return v


@pytest.mark.parametrize("shape", [(200_003,), (317, 631), (1, 1)])
def test_clean_normals_kernel_keeps_the_numpy_bits(rng, shape):
    v = _hard_vectors(rng, int(np.prod(shape))).reshape(*shape, 3)
    unit, bad = _numpy_clean(v)
    got = clean_normals(v)
    assert got.normals.shape == v.shape and got.replaced.shape == shape
    assert got.normals.tobytes() == unit.tobytes()
    np.testing.assert_array_equal(got.replaced, bad)


@pytest.mark.parametrize("channels", [3, 4])
def test_decode_kernel_keeps_the_numpy_bits(rng, channels):
    c = np.concatenate([rng.integers(0, 256, (301, 257, 3)) / 255.0, rng.random((301, 257, 1))], axis=2)
    c[5:9, 7:11, :3] = 0.5  # 2c - 1 exactly zero
    c[20, 20, 1] = np.nan
    c = c[:, :, :channels]
    unit, bad = _numpy_clean(2.0 * c[:, :, :3] - 1.0)
    got = decode_normals(c)
    assert got.normals.tobytes() == unit.tobytes()
    np.testing.assert_array_equal(got.replaced, bad)
    strided = decode_normals(np.asfortranarray(c))  # any memory layout, same bits
    assert strided.normals.tobytes() == unit.tobytes()


def test_clean_normals_does_not_depend_on_thread_count(rng):
    import numba

    v = _hard_vectors(rng, 100_000)
    old = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        one = clean_normals(v)
        numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
        many = clean_normals(v)
    finally:
        numba.set_num_threads(old)
    assert one.normals.tobytes() == many.normals.tobytes()
    np.testing.assert_array_equal(one.replaced, many.replaced)


def test_clean_normals_rejects_bad_shape():
    with pytest.raises(ValueError):
        clean_normals(np.zeros((4, 2)))
    with pytest.raises(ValueError):
        decode_normals(np.zeros((4, 4, 1)))


# ----------------------------------------------------------------- height maps

@pytest.mark.parametrize("shape", [(1, 1), (1, 6), (6, 1), (2, 2), (7, 13), (32, 24)])
@pytest.mark.parametrize("scale", [0.0, 1.0, 37.5])
def test_height_to_normals_matches_scipy_wrapped_central_differences(rng, shape, scale):
    h = rng.uniform(0, 1, shape)
    k = np.array([-0.5, 0.0, 0.5])  # correlate: out[i] = (h[i+1] - h[i-1]) / 2
    dx = ndimage.correlate1d(h, k, axis=1, mode="wrap")
    d_row = ndimage.correlate1d(h, k, axis=0, mode="wrap")
    n = np.stack([-scale * dx, scale * d_row, np.ones(shape)], axis=2)  # y up = -row
    n /= np.linalg.norm(n, axis=2, keepdims=True)
    np.testing.assert_allclose(height_to_normals(h, scale), n, atol=1e-14)


def test_height_slope_directions():
    # Height rising to the right tilts the normal to -x; rising toward the top row tilts it to -y.
    w = 16
    ramp_x = np.sin(2 * np.pi * np.arange(w) / w)[None, :].repeat(4, 0)
    n = height_to_normals(ramp_x, 5.0)
    assert n[0, 0, 0] < 0 and abs(n[0, 0, 1]) < 1e-15  # dh/dx > 0 at x = 0
    rows = np.sin(2 * np.pi * np.arange(w) / w)[:, None].repeat(4, 1)  # rises with row = downward
    n = height_to_normals(rows, 5.0)
    assert n[0, 0, 1] > 0  # rising downward = falling upward: normal leans up (+y)
    np.testing.assert_allclose(np.linalg.norm(height_to_normals(rows, 5.0), axis=2), 1.0, atol=1e-15)


def test_height_to_normals_bad_arguments():
    with pytest.raises(ValueError):
        height_to_normals(np.zeros((3, 3)), -1.0)
    with pytest.raises(ValueError):
        height_to_normals(np.array([[0.0, np.nan]]))
    with pytest.raises(ValueError):
        height_to_normals(np.zeros((3, 3, 2)))


# ----------------------------------------------------------------- files

@pytest.mark.parametrize("dtype,top", [("uint8", 255), ("uint16", 65535)])
@pytest.mark.parametrize("ext", [".png", ".tif"])
def test_integer_normal_maps_are_data_not_srgb(tmp_path, rng, dtype, top, ext):
    codes = rng.integers(0, top + 1, (5, 7, 3)).astype(np.uint8 if top == 255 else np.uint16)
    codes[0, 0] = [round(top * 0.75)] * 3
    p = tmp_path / f"n{ext}"
    write_oiio(p, codes, dtype)
    px, fmt = read_data_image(p)
    assert fmt == dtype
    np.testing.assert_allclose(px, codes / top, atol=1e-7)  # read as float32 in [0, 1]
    got = load_normal_input(p)
    assert got.kind == "normal" and got.channels == 3
    np.testing.assert_allclose(got.normals, decode_normals(codes / top).normals, atol=1e-6)
    assert got.sha256 == hashlib.sha256(p.read_bytes()).hexdigest() == sha256_file(p)


def test_float_normal_map_with_nan_is_replaced_and_reported(tmp_path, rng):
    n = random_unit(rng, (4, 6))
    c = encode_normals(n).astype(np.float32)
    c[1, 1, 0] = np.nan
    c[2, 3] = 0.5
    p = tmp_path / "n.exr"
    write_oiio(p, c, "float")
    got = load_normal_input(p)
    assert got.kind == "normal" and got.n_replaced == 2
    np.testing.assert_array_equal(got.normals[1, 1], [0, 0, 1])
    np.testing.assert_array_equal(got.normals[2, 3], [0, 0, 1])
    assert np.all(np.isfinite(got.normals))


def test_one_channel_is_height(tmp_path, rng):
    h = rng.integers(0, 65536, (9, 11, 1)).astype(np.uint16)
    p = tmp_path / "h.png"
    write_oiio(p, h, "uint16")
    got = load_normal_input(p, height_scale=20.0)
    assert got.kind == "height" and got.n_replaced == 0
    np.testing.assert_allclose(got.normals, height_to_normals(h[:, :, 0] / 65535.0, 20.0), atol=1e-5)


def test_height_input_from_rgb_uses_channel_mean(tmp_path, rng):
    g = rng.integers(0, 256, (6, 6, 1)).astype(np.uint8)
    p = tmp_path / "h.png"
    write_oiio(p, np.repeat(g, 3, axis=2), "uint8")
    got = load_normal_input(p, input="height", height_scale=3.0)
    np.testing.assert_allclose(got.normals, height_to_normals(g[:, :, 0] / 255.0, 3.0), atol=1e-6)


def test_two_channels_need_explicit_input(tmp_path, rng):
    n = random_unit(rng, (5, 5))
    n[..., 2] = np.abs(n[..., 2]) + 0.2
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    p = tmp_path / "rg.tif"
    write_oiio(p, encode_normals(n)[:, :, :2].astype(np.float32), "float")
    with pytest.raises(FourtexError, match="ambiguous") as e:
        load_normal_input(p)
    assert str(p) in str(e.value)
    np.testing.assert_allclose(load_normal_input(p, input="normal").normals, n, atol=1e-6)
    assert load_normal_input(p, input="height").kind == "height"


def test_nan_height_is_an_error(tmp_path):
    h = np.zeros((4, 4, 1), np.float32)
    h[2, 2] = np.nan
    p = tmp_path / "h.exr"
    write_oiio(p, h, "float")
    with pytest.raises(FourtexError, match="non-finite") as e:
        load_normal_input(p)
    assert e.value.path == str(p)


@pytest.mark.parametrize("case", ["missing", "empty", "text", "five_channels", "one_channel_normal"])
def test_bad_files_raise_fourtex_error_naming_the_file(tmp_path, case):
    p = tmp_path / "bad.png"
    kwargs = {}
    if case == "empty":
        p.write_bytes(b"")
    elif case == "text":
        p.write_text("this is not an image\n" * 10)
    elif case == "five_channels":
        p = tmp_path / "bad.tif"
        write_oiio(p, np.zeros((3, 3, 5), np.float32), "float")
    elif case == "one_channel_normal":
        write_oiio(p, np.zeros((3, 3, 1), np.uint8), "uint8")
        kwargs["input"] = "normal"
    with pytest.raises(FourtexError) as e:
        load_normal_input(p, **kwargs)
    assert e.value.path == str(p)


def test_load_normal_input_bad_kind(tmp_path):
    with pytest.raises(ValueError):
        load_normal_input(tmp_path / "x.png", input="colour")


# ----------------------------------------------------------------- shipped samples

def test_shipped_normal_samples_match_their_generator(tmp_path):
    import importlib.util

    root = SAMPLES
    spec = importlib.util.spec_from_file_location("make_normals", root / "make_normals.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    written = mod.main(tmp_path)
    names = sorted(p.name for p in written)
    assert names == sorted(p.name for p in (root / "normals").iterdir() if p.is_file())
    total = 0
    for p in written:
        shipped = root / "normals" / p.name
        total += shipped.stat().st_size
        a, fa = read_data_image(p)
        b, fb = read_data_image(shipped)
        assert fa == fb and a.shape == b.shape and a.shape[:2] == (256, 256)
        np.testing.assert_array_equal(a, b)
    assert total < 600_000
    # The height-derived normal map is what fourtex derives from the shipped height map.
    derived = load_normal_input(root / "normals" / "frosted_height.png", height_scale=mod.FROSTED_SCALE)
    shipped = load_normal_input(root / "normals" / "frosted_normal.png")
    assert np.max(np.linalg.norm(derived.normals - shipped.normals, axis=-1)) < 2 * np.sqrt(3) / 255
    grid = load_normal_input(root / "normals" / "grid_normal.png").normals
    assert len(np.unique(grid.reshape(-1, 3), axis=0)) == 5
