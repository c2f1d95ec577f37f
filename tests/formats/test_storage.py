"""Storage precision (issue 21): the half-code-value bound on real photographs, the rounding, the files and the
manifest."""

import functools
import json
import math
from pathlib import Path

import numpy as np
import OpenImageIO as oiio
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fourtex import load_bundle
from fourtex.analysis.reconstruct import reconstruct
from fourtex.core.errors import FourtexError
from fourtex.formats.bundle import projected_bytes, write_bundle
from fourtex.formats.integrity import DIGEST_KEY, record_files, seal_manifest
from fourtex.formats.storage import (
    FLOAT,
    HALF,
    RESIDUAL_SCALE,
    SRGB_LEVEL_STEP,
    PartStorage,
    Storage,
    choose_storage,
    half_values,
    join_half,
    round_significant,
    split_half,
    stored,
)
from fourtex.formats.validate import FormatError
from fourtex.io.colour import linear_to_srgb, srgb_to_linear
from fourtex.io.images import read_image
from fourtex.preprocess.pipeline import preprocess_image

PHOTOS = sorted((Path(__file__).resolve().parents[1] / "data" / "photos").glob("*.png"))


def codes_of(path) -> np.ndarray:
    inp = oiio.ImageInput.open(str(path))
    spec = inp.spec()
    out = inp.read_image(0, 0, 0, spec.nchannels, "uint8").reshape(spec.height, spec.width, spec.nchannels)
    inp.close()
    return out.astype(np.float64)


@functools.cache
def every_frequency(path, colorspace: str, scheme: str = "thesis"):
    """The image and its pre-processing with every frequency (shared by the storages)."""
    image = read_image(path, colorspace=colorspace)
    if scheme == "spline":  # every entry of every bin kept: reconstruct is then exact (docs/spline.md §1)
        return image, preprocess_image(image.pixels, scheme="spline", budget="all", terms="all")
    return image, preprocess_image(image.pixels, frequencies="all", scheme="thesis")


def worst_code_error(path, tmp_path, *, colorspace: str, storage: str, scheme: str = "thesis") -> float:
    """Largest |reconstruction - source| in 8-bit code values of the source's encoding, over every
    texel of every level of a bundle of every frequency, written and read back with ``storage``."""
    image, res = every_frequency(path, colorspace, scheme)
    store = choose_storage(storage, source_format=image.source_format, colorspace=image.colorspace,
                           width=res.width, height=res.height, level0_is_source=res.params.level0_is_source,
                           spline=scheme == "spline")
    out = tmp_path / f"{path.stem}_{colorspace}_{storage}_{scheme}.ftex"
    write_bundle(res, out, source={"path": str(path)}, storage=store)
    bundle = load_bundle(out)
    encode = linear_to_srgb if colorspace == "srgb" else (lambda x: x)
    codes = codes_of(path)
    return max(float(np.max(np.abs(encode(reconstruct(bundle, level)) * 255 - codes)))
               for level in range(len(bundle.levels)))


def test_the_photographs_are_there():
    assert len(PHOTOS) == 4


@pytest.mark.parametrize("path", PHOTOS, ids=lambda p: p.stem)
@pytest.mark.parametrize("colorspace", ["srgb", "linear"])
def test_auto_storage_keeps_every_level_of_real_photographs_within_half_a_code_value(path, colorspace, tmp_path):
    assert worst_code_error(path, tmp_path, colorspace=colorspace, storage="auto") < 0.5


@pytest.mark.parametrize("path", PHOTOS, ids=lambda p: p.stem)
@pytest.mark.parametrize("colorspace", ["srgb", "linear"])
def test_auto_storage_keeps_every_level_of_a_spline_bundle_within_half_a_code_value(path, colorspace, tmp_path):
    # The spline scheme's levels are full float32 under auto (reconstruct divides them by responses
    # down to 1e-3); measured at most 0.06 code values on these photographs.
    assert worst_code_error(path, tmp_path, colorspace=colorspace, storage="auto", scheme="spline") < 0.5


def test_spline_levels_rounded_as_the_thesis_scheme_would_miss_the_bound(tmp_path):
    # why auto keeps a spline bundle's levels full float32: half levels (linear sources) miss the bound
    errors = [worst_code_error(p, tmp_path, colorspace="linear", storage="half", scheme="spline") for p in PHOTOS]
    assert max(errors) > 0.5, errors


@pytest.mark.parametrize("colorspace", ["srgb", "linear"])
def test_float_storage_is_exact_to_float32(colorspace, tmp_path):
    assert worst_code_error(PHOTOS[0], tmp_path, colorspace=colorspace, storage="float") < 1e-3


def test_half_levels_miss_the_bound_for_srgb_photographs(tmp_path):
    # why auto adds a residual file to an sRGB source's half pyramid: half alone (mip.exr as
    # OpenImageIO reads it) misses the bound near black
    errors = [worst_code_error(p, tmp_path, colorspace="srgb", storage="half") for p in PHOTOS]
    assert max(errors) > 0.5, errors


def test_level_zero_rounded_to_half_precision_is_exact_for_every_8bit_code():
    # level 0 is the source itself: all 256 codes, both encodings, enumerated
    q = np.arange(256.0)
    srgb = linear_to_srgb(round_significant(srgb_to_linear(q / 255), 11).astype(np.float64)) * 255
    assert np.max(np.abs(srgb - q)) < 0.04  # 0.037 code values
    lin = np.float16(q / 255).astype(np.float64) * 255
    assert np.max(np.abs(lin - q)) < 0.07


def _rounded(x: float, bits: int) -> float:
    """An independent rounding to ``bits`` significant bits: frexp, and Python's round (ties to even)."""
    if x == 0 or not math.isfinite(x):
        return x
    m, e = math.frexp(x)  # x = m 2^e, 0.5 <= |m| < 1
    return math.ldexp(round(math.ldexp(m, bits)), e - bits)


@settings(max_examples=300, deadline=None)
@given(x=st.floats(width=32, allow_nan=False, allow_infinity=False, allow_subnormal=False,
                   min_value=-(2.0 ** 120), max_value=2.0 ** 120), bits=st.sampled_from([11, 13, 16, 20, 23]))
def test_round_significant_rounds_to_nearest_even(x, bits):
    got = float(round_significant(np.array([x], np.float64), bits)[0])
    assert got == _rounded(float(np.float32(x)), bits)


def test_round_significant_agrees_with_half_in_its_normal_range(rng):
    x = rng.uniform(2.0 ** -14, 60000.0, 100_000) * rng.choice([-1.0, 1.0], 100_000)
    assert np.array_equal(round_significant(x, 11), x.astype(np.float16).astype(np.float32))
    assert np.array_equal(round_significant(x, 24), x.astype(np.float32))


@pytest.mark.parametrize("bits", [11, 16])
def test_round_significant_across_blocks_and_layouts(rng, bits):
    # rounded a block at a time (ROUND_BLOCK values): sizes across block edges, strided and
    # float32 inputs, each value as the independent rounding gives it, in the input's shape
    from fourtex.formats.storage import ROUND_BLOCK

    n = ROUND_BLOCK + 7
    x = rng.standard_normal(2 * n) * 10.0 ** rng.uniform(-30, 30, 2 * n)
    for a in (x[:n], x[::2], x[:n].reshape(-1, 1), x[: ROUND_BLOCK - 1], x[:1], x[:0],
              x[:n].astype(np.float32), x[: 3 * 100 * 7].reshape(3, 100, 7)[:, ::3]):
        got = round_significant(a, bits)
        assert got.dtype == np.float32 and got.shape == a.shape and got.flags.c_contiguous
        want = [_rounded(float(np.float64(v)), bits) for v in np.ravel(a)]
        assert np.array_equal(got.ravel(), np.array(want, np.float32))


def test_storage_choices():
    def pick(option, fmt="uint8", space="srgb", side=256, k0=True):
        s = choose_storage(option, source_format=fmt, colorspace=space, width=side, height=side // 2,
                           level0_is_source=k0)
        return s.mip.record(), s.freqsets.record()

    float_rec, half_rec = FLOAT.record(), HALF.record()
    assert pick("float") == (float_rec, float_rec)
    assert pick("half") == (half_rec, half_rec)
    assert pick("half", side=8192) == (half_rec, float_rec)  # frequencies above 2048 are not halfs
    assert pick("auto", space="linear") == pick("auto", space="data") == (half_rec, half_rec)
    bits16 = {"type": "float", "significant_bits": 16}
    split = {"type": "half", "significant_bits": 16, "absolute_step": 2.0 ** -16}  # half plus a residual file
    assert pick("auto", space="srgb") == ({**split, "level0_significant_bits": 11}, bits16)
    assert pick("auto", space="srgb", k0=False) == (split, bits16)
    for space in ("srgb", "linear", "data"):  # the spline scheme's levels stay full float32 under auto
        s = choose_storage("auto", source_format="uint8", colorspace=space, width=256, height=128,
                           level0_is_source=False, spline=True)
        assert s.mip == FLOAT and s.freqsets == choose_storage(
            "auto", source_format="uint8", colorspace=space, width=256, height=128, level0_is_source=False).freqsets
    assert pick("auto", space="srgb", side=2**18)[1] == float_rec  # frequencies above 2^16 need 17 bits
    for fmt in ("uint16", "half", "float", "uint32", "int8"):
        assert pick("auto", fmt=fmt, space="linear") == (float_rec, float_rec), fmt
    with pytest.raises(ValueError, match="storage must be one of"):
        choose_storage("small", source_format="uint8", colorspace="srgb", width=1, height=1, level0_is_source=True)


def test_values_that_do_not_fit_are_refused_naming_the_file():
    with pytest.raises(FourtexError, match=r"x\.exr: values up to 7e\+04 overflow half-float storage"):
        stored(np.array([1.0, 70000.0]), HALF, "x.exr")
    with pytest.raises(FourtexError, match=r"y\.exr: values up to 1e\+39 overflow float32 storage"):
        stored(np.array([1e39]), FLOAT, "y.exr")


def _compression(path) -> str:
    inp = oiio.ImageInput.open(str(path))
    out = inp.spec().get_string_attribute("compression")
    inp.close()
    return out


@pytest.mark.parametrize("space,storage", [("srgb", "auto"), ("linear", "auto"), ("srgb", "half"),
                                           ("srgb", "float")])
def test_bundles_store_what_the_manifest_says_and_read_back_exactly(space, storage, tmp_path):
    image = read_image(PHOTOS[1], colorspace=space)
    res = preprocess_image(image.pixels, frequencies=16)
    store = choose_storage(storage, source_format="uint8", colorspace=image.colorspace, width=128, height=128,
                           level0_is_source=True)
    out = tmp_path / "b.ftex"
    m = write_bundle(res, out, source={"path": "x"}, storage=store)
    b = load_bundle(out)
    mip_half = store.mip.pixel_type == "half"
    for level, (got, want) in enumerate(zip(b.levels, res.levels, strict=True)):
        if store.mip.split and level > 0:  # the coarser of 16 bits and 2^-16, independently
            expect = np.where(np.abs(want) < 0.5, np.rint(want * 65536) / 65536, round_significant(want, 16))
        else:
            expect = want.astype(np.float16) if mip_half else round_significant(
                want, store.mip.level0_bits if level == 0 else store.mip.bits)
        assert np.array_equal(got, expect.astype(np.float32).astype(np.float64)), level
    assert np.array_equal(b.sets.kx, res.sets.kx) and np.array_equal(b.sets.ky, res.sets.ky)
    if store.freqsets.pixel_type == "half":
        want = res.sets.coef.real.astype(np.float16)
    else:
        want = round_significant(res.sets.coef.real, store.freqsets.bits)
    assert np.array_equal(b.sets.coef.real, want.astype(np.float64))
    types = {"half": oiio.HALF, "float": oiio.FLOAT}
    names = [("mip.exr", store.mip.pixel_type), ("freqsets.exr", store.freqsets.pixel_type)]
    assert (out / "mip_residual.exr").exists() == store.mip.split == ((space, storage) == ("srgb", "auto"))
    if store.mip.split:
        names.append(("mip_residual.exr", "half"))
    for name, kind in names:
        inp = oiio.ImageInput.open(str(out / name))
        assert inp.spec().format.basetype == types[kind], name
        inp.close()
    # auto: the 16-bit-rounded sets in pxr24, a half pyramid in PIZ (its residual in zip:1), a float32
    # one in zip:1; float storage in the tiles of every bundle before issue 21, the others in 256-texel tiles
    assert _compression(out / "freqsets.exr") == ("pxr24" if (space, storage) == ("srgb", "auto") else "zip")
    assert _compression(out / "mip.exr") == ("piz" if mip_half else "zip")
    if store.mip.split:
        assert _compression(out / "mip_residual.exr") == "zip"
    inp = oiio.ImageInput.open(str(out / "mip.exr"))
    assert (inp.spec().tile_width, inp.spec().tile_height) == ((64, 64) if store.mip.full_float else (256, 256))
    inp.close()
    if storage == "float":
        assert "storage" not in m and m["format_version"] == 2  # exactly the manifest of a bundle before issue 21
    else:
        rec = json.loads((out / "manifest.json").read_text())["storage"]
        assert rec["option"] == storage
        assert rec["mip"]["bytes"] == sum(lv.size for lv in res.levels) * store.mip.itemsize
        assert rec["mip"]["type"] == store.mip.pixel_type and rec["freqsets"]["type"] == store.freqsets.pixel_type
        assert m["format_version"] == (3 if store.mip.split else 2)
        if store.mip.split:
            assert rec["mip"]["residual"] == {"file": "mip_residual", "type": "half", "from_level": 1,
                                              "scale": RESIDUAL_SCALE,
                                              "bytes": 2 * sum(lv.size for lv in res.levels[1:])}


def _split_model(x: float, step: float) -> float:
    """Independent: ``x`` rounded to the coarser of 16 significant bits and a multiple of ``step``."""
    if step and abs(x) < step * 2 ** 15:
        return round(x / step) * step  # Python's round: ties to even
    return _rounded(x, 16)


@settings(max_examples=400, deadline=None)
@given(x=st.floats(min_value=-60000.0, max_value=60000.0, allow_nan=False, allow_subnormal=False)
       | st.floats(min_value=-1.0, max_value=1.0, allow_subnormal=False))
def test_a_split_value_reads_back_as_its_rounding(x):
    # mip.exr's half plus the residual file's half, scaled and added in float32, give exactly the
    # value rounded to the coarser of 16 bits and 2^-16; both are exact halfs
    part = PartStorage("half", 16, 11, SRGB_LEVEL_STEP)
    high, low = split_half(np.array([x]), part, "x.exr")
    want = _split_model(x, SRGB_LEVEL_STEP)
    assert float(join_half(high, low)[0]) == want
    assert float(high[0]) == float(np.float16(want))
    assert float(np.float16(low[0])) == float(low[0]) == (want - float(high[0])) * RESIDUAL_SCALE
    high0, low0 = split_half(np.array([x]), part, "x.exr", level0=True)  # level 0, the source: half alone
    assert low0 is None and float(high0[0]) == float(np.float16(x))


def test_rounding_with_a_step_across_blocks_of_mixed_magnitudes(rng):
    # blocks all below, all above and mixed around the step's threshold, signed zeros and
    # negative values among them: half's grid bit for bit, and the split levels' rule
    from fourtex.formats.storage import ROUND_BLOCK

    n = 3 * ROUND_BLOCK + 11
    x = rng.standard_normal(n) * 2.0 ** rng.uniform(-30, 15, n)
    x[:ROUND_BLOCK] = rng.uniform(-2.0 ** -15, 2.0 ** -15, ROUND_BLOCK)  # a block of subnormal halfs
    x[ROUND_BLOCK:2 * ROUND_BLOCK] = rng.uniform(1.0, 60000.0, ROUND_BLOCK)  # a block above both thresholds
    x[5], x[ROUND_BLOCK + 7], x[-3] = -0.0, 0.0, -1e-12
    x = np.clip(x, -65504, 65504)
    got = half_values(x, "x.exr").astype(np.float16)
    assert np.array_equal(got.view(np.uint16), x.astype(np.float16).view(np.uint16))
    want = np.where(np.abs(x) < 0.5, np.rint(x * 65536) / 65536, round_significant(x, 16))
    got16 = round_significant(x, 16, SRGB_LEVEL_STEP)
    assert np.array_equal(got16.view(np.uint32), want.astype(np.float32).view(np.uint32))


def test_a_split_part_needs_a_step():
    with pytest.raises(ValueError, match="needs a step"):
        PartStorage("half", 16, 11)


@settings(max_examples=500, deadline=None)
@given(x=st.floats(min_value=-65504.0, max_value=65504.0, allow_nan=False)
       | st.floats(min_value=-2.0 ** -13, max_value=2.0 ** -13)
       | st.sampled_from([0.0, -0.0, 2.0 ** -25, -(2.0 ** -25), 3 * 2.0 ** -25, 2.0 ** -14 - 2.0 ** -26,
                          65504.0, 1 + 2.0 ** -11, 1 + 3 * 2.0 ** -11]))
def test_half_values_are_numpys_float16_bit_for_bit(x):
    # half's grid (11 bits, multiples of 2^-24 below 2^-14): ties to even, signed zeros, subnormals
    got = half_values(np.array([x]), "x.exr")
    assert got.dtype == np.float32
    assert got.astype(np.float16).view(np.uint16)[0] == np.array([x]).astype(np.float16).view(np.uint16)[0]
    assert float(got[0]) == float(np.float16(x))  # the float32 holds the half exactly


def _split_bundle(tmp_path, rng):
    res = preprocess_image(rng.random((24, 40, 3)), frequencies=6)
    store = choose_storage("auto", source_format="uint8", colorspace="srgb", width=40, height=24,
                           level0_is_source=True)
    write_bundle(res, tmp_path / "s.ftex", source={"path": "x"}, storage=store)
    return tmp_path / "s.ftex", res


def _reseal(bundle: Path, m: dict) -> None:
    m.pop(DIGEST_KEY, None)
    m["integrity"] = record_files(bundle, sorted(set(m["files"].values())))
    (bundle / "manifest.json").write_text(json.dumps(seal_manifest(m)))


@pytest.mark.parametrize("edit, key", [
    (lambda m: m["storage"]["mip"].pop("residual"), "files.mip_residual"),
    (lambda m: m["files"].pop("mip_residual"), "storage.mip.residual.file"),
    (lambda m: m.__setitem__("format_version", 2), "format_version"),
    (lambda m: m["storage"]["mip"]["residual"].__setitem__("scale", 1024.0), "storage.mip.residual.scale"),
    (lambda m: m["storage"]["mip"]["residual"].__setitem__("from_level", 2), "storage.mip.residual.from_level"),
    (lambda m: m["storage"]["mip"].__setitem__("type", "float"), "storage.mip.residual"),
    (lambda m: m["storage"]["mip"]["residual"].__setitem__("from_level", 0), "storage.mip.residual.from_level"),
])
def test_an_inconsistent_residual_record_is_refused_naming_the_key(edit, key, tmp_path, rng):
    bundle, _ = _split_bundle(tmp_path, rng)
    m = json.loads((bundle / "manifest.json").read_text())
    edit(m)
    _reseal(bundle, m)
    with pytest.raises(FormatError) as e:
        load_bundle(bundle)
    assert e.value.key == key, str(e.value)


def test_a_residual_file_of_other_levels_is_refused_naming_it(tmp_path, rng):
    bundle, _ = _split_bundle(tmp_path, rng)
    (bundle / "mip_residual.exr").write_bytes((bundle / "mip.exr").read_bytes())  # one level too many
    _reseal(bundle, json.loads((bundle / "manifest.json").read_text()))
    with pytest.raises(FormatError, match=r"mip_residual\.exr: 6 MIP levels, the manifest lists 5"):
        load_bundle(bundle)


def test_a_residual_file_of_another_pixel_type_is_refused(tmp_path, rng):
    # the scale applies to half values: a uint16 file would read back normalised, silently wrong
    bundle, res = _split_bundle(tmp_path, rng)
    inp = oiio.ImageInput.open(str(bundle / "mip_residual.exr"))
    specs, data = [], []
    level = 0
    while inp.seek_subimage(0, level):
        spec = inp.spec().copy()
        spec.set_format(oiio.FLOAT)
        specs.append(spec)
        data.append(inp.read_image(0, level, 0, spec.nchannels, "float"))
        level += 1
    inp.close()
    from fourtex.io.images import write_levels

    write_levels(bundle / "mip_residual.exr", specs, data)  # the same values, as float32
    _reseal(bundle, json.loads((bundle / "manifest.json").read_text()))
    with pytest.raises(FormatError, match=r"mip_residual\.exr: pixel type float, a residual file is half"):
        load_bundle(bundle)


def test_read_mip_levels_of_a_split_bundle_in_any_order_and_repeated(tmp_path, rng):
    from fourtex.formats.bundle import read_mip_levels

    bundle, _ = _split_bundle(tmp_path, rng)
    every = load_bundle(bundle).levels
    _, got = read_mip_levels(bundle, lambda sizes: [2, 0, 2, 1, 1])
    for level, lv in zip([2, 0, 2, 1, 1], got, strict=True):
        assert np.array_equal(lv, every[level]), level


def test_a_format_2_bundle_of_rounded_float32_levels_still_loads(tmp_path, rng):
    # auto storage before the split pyramid: float32 rounded to 16 bits (level 0: 11), format 2
    res = preprocess_image(rng.random((24, 40, 3)), frequencies=6)
    old = Storage("auto", PartStorage("float", 16, 11), PartStorage("float", 16, 16))
    m = write_bundle(res, tmp_path / "o.ftex", source={"path": "x"}, storage=old)
    assert m["format_version"] == 2 and "mip_residual" not in m["files"]
    b = load_bundle(tmp_path / "o.ftex")
    for level, (got, want) in enumerate(zip(b.levels, res.levels, strict=True)):
        assert np.array_equal(got, round_significant(want, 11 if level == 0 else 16).astype(np.float64))


def test_a_grey_image_stored_as_rgb_is_zip_compressed(tmp_path, rng):
    # zip finds equal channels as repeats, PIZ does not; any other image gets PIZ
    grey = np.repeat(rng.random((32, 48, 1)), 3, axis=2)
    for name, image, codec in (("grey", grey, "zip"), ("colour", rng.random((32, 48, 3)), "piz")):
        res = preprocess_image(image, frequencies=4)
        store = choose_storage("auto", source_format="uint8", colorspace="srgb", width=48, height=32,
                               level0_is_source=True)
        write_bundle(res, tmp_path / f"{name}.ftex", source={"path": "x"}, storage=store)
        assert _compression(tmp_path / f"{name}.ftex" / "mip.exr") == codec, name


def test_projected_bytes_are_the_parts_bytes(tmp_path, rng):
    res = preprocess_image(rng.random((40, 24, 3)), frequencies=5)
    for store in (choose_storage(o, source_format="uint8", colorspace="linear", width=24, height=40,
                                 level0_is_source=True) for o in ("float", "half")):
        proj = projected_bytes(24, 40, 3, res.params, store)
        m = write_bundle(res, tmp_path / f"{store.option}.ftex", source={"path": "x"}, storage=store)
        fs = m["freqsets"]["image_size"]
        assert proj["mip"] == m["memory"]["mip_bytes"] * store.mip.itemsize // 4
        assert proj["sets"] == fs[0] * fs[1] * 4 * store.freqsets.itemsize
        assert proj["original"] == m["memory"]["original_bytes"]
    split = choose_storage("auto", source_format="uint8", colorspace="srgb", width=24, height=40,
                           level0_is_source=True)
    m = write_bundle(res, tmp_path / "split.ftex", source={"path": "x"}, storage=split)
    rec = m["storage"]["mip"]
    assert projected_bytes(24, 40, 3, res.params, split)["mip"] == rec["bytes"] + rec["residual"]["bytes"]
    assert rec["residual"]["bytes"] == 2 * sum(lv.size for lv in res.levels[1:])


def test_compression_and_tiles_per_part():
    rounded = PartStorage("float", 16, 11)
    assert rounded.compression("auto") == "pxr24"  # the sets (a scanline file)
    assert rounded.compression("auto", tiled=True) == "zip:1"  # a pyramid
    assert HALF.compression("auto") == HALF.compression("auto", tiled=True, grey=True) == "zip:1"
    assert HALF.compression("auto", tiled=True) == "piz"
    assert FLOAT.compression("auto", tiled=True) == FLOAT.compression("auto") == "zip:1"
    assert PartStorage("float", 17, 17).compression("auto") == "zip:1"  # pxr24 would drop bits
    assert rounded.compression("piz", tiled=True) == "piz"  # an explicit choice is kept
    assert FLOAT.full_float and not rounded.full_float and not HALF.full_float
    assert (FLOAT.mip_tile, HALF.mip_tile, rounded.mip_tile) == (64, 256, 256)


# The write on two threads (fourtex.formats.bundle.write_bundle): the sets file and the residual
# are written on a side thread while mip.exr is; a failure of either leaves no bundle, keeps the
# one before, and is the error raised -- mip.exr's when both fail.
@pytest.mark.parametrize("failing", ["freqsets.exr", "mip_residual.exr", "mip.exr", "both"])
def test_a_failed_write_on_either_thread_keeps_the_bundle_before(failing, tmp_path, rng, monkeypatch):
    import fourtex.formats.bundle as bundle_module

    res = preprocess_image(rng.random((24, 40, 3)), frequencies=6)
    store = choose_storage("auto", source_format="uint8", colorspace="srgb", width=40, height=24,
                           level0_is_source=True)
    out = tmp_path / "s.ftex"
    write_bundle(res, out, source={"path": "before"}, storage=store)
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    real = bundle_module.write_levels
    names = {"mip.exr", "mip_residual.exr"} if failing == "both" else {failing}

    def failing_write(path, specs, levels, **kw):
        if Path(path).name in names:
            if Path(path).name == "mip_residual.exr" and failing == "both":
                raise FourtexError("residual failed", str(path))
            raise FourtexError("disk full?", str(path))
        return real(path, specs, levels, **kw)

    monkeypatch.setattr(bundle_module, "write_levels", failing_write)
    with pytest.raises(FourtexError) as caught:
        write_bundle(res, out, source={"path": "after"}, storage=store)
    assert Path(caught.value.path).name == ("mip.exr" if failing == "both" else failing)
    assert "disk full?" in str(caught.value)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before  # the old bundle, whole
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.ftex"]  # no temporary left


def test_the_two_thread_write_gives_the_bytes_of_one_thread(tmp_path, rng, monkeypatch):
    import fourtex.formats.bundle as bundle_module

    res = preprocess_image(rng.random((48, 64, 3)), frequencies=8)
    store = choose_storage("auto", source_format="uint8", colorspace="srgb", width=64, height=48,
                           level0_is_source=True)
    write_bundle(res, tmp_path / "two.ftex", source={"path": "x"}, storage=store)

    class InThisThread:  # write_bundle's side executor, replaced by one that runs each call at once
        def __init__(self, *args, **kwargs):
            pass

        def __enter__(self):
            return bundle_module._NOW

        def __exit__(self, *exc):
            return False

    monkeypatch.setattr(bundle_module, "SideThread", InThisThread)
    write_bundle(res, tmp_path / "one.ftex", source={"path": "x"}, storage=store)
    for name in ("mip.exr", "mip_residual.exr", "freqsets.exr", "manifest.json"):
        assert (tmp_path / "two.ftex" / name).read_bytes() == (tmp_path / "one.ftex" / name).read_bytes(), name
