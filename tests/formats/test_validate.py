"""Loaders validate what they read back: every corrupt bundle or SBM file raises FormatError naming the file.

The named cases are the defects found by the fuzzing pass of issue 14; the hypothesis
properties mutate manifests, ``freqsets.exr`` / ``mip.exr`` shapes and values, and SBM
headers and arrays: every mutant either loads and renders finite output, or raises
:class:`FormatError` naming one of the files -- never another exception.
"""

import json
import shutil
import struct
import warnings

import numpy as np
import OpenImageIO as oiio
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fourtex.bump.sbm import sbm_pyramid
from fourtex.core.errors import FourtexError
from fourtex.formats.bundle import load_bundle, read_manifest, write_bundle
from fourtex.formats.sbmfile import load_sbm, read_sbm_header, write_sbm
from fourtex.formats.validate import FormatError
from fourtex.io.images import write_levels
from fourtex.preprocess.pipeline import preprocess_image
from fourtex.preview.pipeline import render
from fourtex.preview.scene import SceneError, loads_scene
from helpers import cosine_texture, plane_scene, reseal_bundle, reseal_sbm

FUZZ = settings(max_examples=40, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])


# --------------------------------------------------------------------------- fixtures


@pytest.fixture(scope="module")
def bundle_dir(tmp_path_factory):
    """A small RGB bundle: 12x8, 2 angle sectors, 28 frequencies a bin (level-0 rows padded).

    Level 0 has 27 out-of-band candidates (18 cosine pairs and 9 split Nyquist halves,
    docs/ground-truths.md), so 28 leaves its rows one entry short.
    """
    d = tmp_path_factory.mktemp("bundle")
    t = cosine_texture(8, 12, 3, 1, channels=3) + cosine_texture(8, 12, 1, 2, amp=0.1, channels=3)
    r = preprocess_image(t, angles=2, frequencies=28, fourier_from_level=0)
    write_bundle(r, d / "t.ftex", source={"path": str(d / "t.png"), "sha256": "0" * 64, "colorspace": "linear",
                                          "alpha": "none", "format": "float"})
    return d / "t.ftex"


@pytest.fixture(scope="module")
def sbm_file(tmp_path_factory):
    d = tmp_path_factory.mktemp("sbm")
    rng = np.random.default_rng(3)
    n = rng.normal(size=(8, 8, 3)) * [0.3, 0.3, 0.0] + [0.0, 0.0, 1.0]
    n /= np.linalg.norm(n, axis=2, keepdims=True)
    res = sbm_pyramid(n)
    write_sbm(d / "n.sbm", res.levels, {"source": {"name": "n.png"}, "params": res.params.to_dict()})
    return d / "n.sbm"


def _copy(src, dst):
    shutil.copytree(src, dst)
    return dst


def _bundle_scene(bundle, size=4):
    return plane_scene(camera={"size": (size, size)}, texture=bundle, filter="fourier")


def _sbm_scene(sbm, size=4):
    return plane_scene(top='shading = "phong"', camera={"size": (size, size)}, normal_map=sbm, bump="sbm")


def _renders_finite(text):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a filter's non-finite pixels warn: fail on them too
        res = render(loads_scene(text))
    assert np.all(np.isfinite(res.image))
    assert res.stats.filter_nonfinite == 0


def _names_a_file(err, folder):
    assert isinstance(err, FormatError)
    assert err.path is not None and str(folder) in err.path, err


# --------------------------------------------------------------------------- named defects


@pytest.mark.parametrize("mutate, key", [
    (lambda m: m.update(format_version=None), "format_version"),
    (lambda m: m.pop("levels"), "levels"),
    (lambda m: m.update(width=0), "width"),
    (lambda m: m.update(channels=5), "channels"),
    (lambda m: m["freqsets"]["bins"][1].update(angle_sector=7), "freqsets.bins[1]"),
    (lambda m: m["freqsets"]["bins"].append(dict(m["freqsets"]["bins"][-1])), "freqsets.bins"),
    (lambda m: m["freqsets"].update(capacity=10**30), "freqsets.capacity"),
    (lambda m: m["levels"][2].update(height=0), "levels[2]"),
    (lambda m: m["params"].update(sigma="nan"), "params"),
    (lambda m: m["files"].update(mip="../../etc/passwd"), "files.mip"),
    (lambda m: m.update(memory=[]), "memory"),
])
def test_manifest_mutations_name_file_and_key(bundle_dir, tmp_path, mutate, key):
    b = _copy(bundle_dir, tmp_path / "b.ftex")
    m = json.loads((b / "manifest.json").read_text())
    mutate(m)
    (b / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(FormatError) as e:
        load_bundle(b)
    assert e.value.path == str(b / "manifest.json") and e.value.key.startswith(key), str(e.value)
    with pytest.raises(FormatError):
        read_manifest(b)  # inspect's reader validates the same way


def test_manifest_byte_flip_and_deep_nesting_name_the_file(bundle_dir, tmp_path):
    b = _copy(bundle_dir, tmp_path / "b.ftex")
    raw = bytearray((b / "manifest.json").read_bytes())
    raw[10] = 0xFF  # not UTF-8
    (b / "manifest.json").write_bytes(bytes(raw))
    with pytest.raises(FormatError, match="not UTF-8") as e:
        load_bundle(b)
    assert e.value.path == str(b / "manifest.json")
    (b / "manifest.json").write_text("[" * 5000 + "]" * 5000)
    with pytest.raises(FormatError, match="nested too deeply"):
        load_bundle(b)
    (b / "manifest.json").write_text('{"format": "fourtex-bundle", "format_version": 1, "width": NaN}')
    with pytest.raises(FormatError, match="NaN is not valid JSON"):
        load_bundle(b)


def _write_exr(path, arr, *, levels=None):
    arr = np.ascontiguousarray(arr, np.float32)
    out = oiio.ImageOutput.create(str(path))
    spec = oiio.ImageSpec(arr.shape[1], arr.shape[0], arr.shape[2], "float")
    assert out.open(str(path), spec) and out.write_image(arr)
    out.close()


def _freqsets(b):
    inp = oiio.ImageInput.open(str(b / "freqsets.exr"))
    px = inp.read_image(0, 0, 0, 4, "float")
    inp.close()
    return np.asarray(px)


@pytest.mark.parametrize("damage", ["5 channels", "more bins than rows", "fewer rows", "inf coefficient",
                                    "kx out of range", "nonzero padding"])
def test_freqsets_mutations_are_refused(bundle_dir, tmp_path, damage):
    b = _copy(bundle_dir, tmp_path / "b.ftex")
    px = _freqsets(b)
    if damage == "5 channels":
        px = np.concatenate([px, px[:, :, :1]], axis=2)
    elif damage == "more bins than rows":
        px = px[:-1]
    elif damage == "fewer rows":
        px = np.concatenate([px, px[:1]])
    elif damage == "inf coefficient":
        px[0, 0, 2] = np.inf
    elif damage == "kx out of range":
        px[0, 0, 0] = 1000
    else:
        fs = read_manifest(b)["freqsets"]
        short = [r["row"] for r in fs["bins"] if r["count"] < fs["capacity"]]
        assert short, "the fixture needs a row with padding"
        px[short[0], -1, 2] = 0.5
    _write_exr(b / "freqsets.exr", px)
    with pytest.raises(FormatError, match="differs from its recorded SHA-256|bytes, the manifest records") as e:
        load_bundle(b)  # the records already refuse it (issue 23) ...
    assert e.value.path == str(b / "freqsets.exr"), str(e.value)
    reseal_bundle(b)  # ... and so does the header or value check behind them, with records that agree
    with pytest.raises(FormatError) as e:
        load_bundle(b)
    assert e.value.path == str(b / "freqsets.exr") and "SHA-256" not in str(e.value), str(e.value)


def _mip_specs(levels):
    specs = []
    for a in levels:
        s = oiio.ImageSpec(a.shape[1], a.shape[0], a.shape[2], "float")
        s.tile_width = s.tile_height = 64
        s.attribute("textureformat", "Plain Texture")
        specs.append(s)
    return specs


def test_mip_with_wrong_levels_or_nonfinite_texels_is_refused(bundle_dir, tmp_path):
    b = _copy(bundle_dir, tmp_path / "b.ftex")
    _write_exr(b / "mip.exr", np.zeros((8, 12, 3)))  # one level only
    reseal_bundle(b)  # records that agree: the header check is what refuses it
    with pytest.raises(FormatError, match="MIP levels") as e:
        load_bundle(b)
    assert e.value.path == str(b / "mip.exr")
    lv = [a.astype(np.float32) for a in load_bundle(bundle_dir).levels]
    lv[1][0, 0, 0] = np.inf
    write_levels(b / "mip.exr", _mip_specs(lv), lv)
    reseal_bundle(b)
    with pytest.raises(FormatError, match="non-finite texels"):
        load_bundle(b)


def test_sbm_named_defects(sbm_file, tmp_path):
    raw = sbm_file.read_bytes()
    p = tmp_path / "x.sbm"
    # A header length of 0xFFFFFFFF: refused from the file size, never a 4 GiB read.
    p.write_bytes(raw[:8] + struct.pack("<I", 0xFFFFFFFF) + raw[12:])
    with pytest.raises(FormatError, match="header length") as e:
        load_sbm(p)
    assert e.value.path == str(p)
    # Inf weights: refused after reading, naming the level.
    hdr = read_sbm_header(sbm_file)
    off = hdr["levels"][1]["arrays"]["weight"]["offset"]
    b = bytearray(raw)
    b[off:off + 4] = struct.pack("<f", np.inf)
    p.write_bytes(bytes(b))
    with pytest.raises(FormatError, match="arrays differ from their recorded SHA-256"):
        load_sbm(p)  # the record refuses it first (issue 23) ...
    reseal_sbm(p)  # ... and the value check behind it, with a record that agrees
    with pytest.raises(FormatError, match="non-finite weight") as e:
        load_sbm(p)
    assert e.value.key == "levels[1]"
    # A zero-height level.
    n = struct.unpack("<I", raw[8:12])[0]
    h = json.loads(raw[12:12 + n])
    h["levels"][2]["height"] = 0
    text = json.dumps(h, separators=(",", ":")).encode()
    assert len(text) <= n
    p.write_bytes(raw[:12] + text + b" " * (n - len(text)) + raw[12 + n:])
    with pytest.raises(FormatError) as e:
        load_sbm(p)
    assert e.value.key == "levels[2].height"
    # Deep nesting and a non-object header.
    for body in (b"[" * 5000 + b"]" * 5000, b"[]"):
        p.write_bytes(raw[:8] + struct.pack("<I", len(body)) + body)
        with pytest.raises(FormatError):
            read_sbm_header(p)


# --------------------------------------------------------------------------- property fuzzers

_RAW = "\x00raw:"
_HOSTILE = st.sampled_from([
    None, True, False, 0, -1, 1, 2, 3, 5, 64, 2**31, 2**63, 10**30, -10**30, 0.5, 1e300, -0.0, "", "x", "auto",
    "../../etc/passwd", "/dev/zero", [], {}, [1, 2], {"a": 1},
    _RAW + "1e400", _RAW + "NaN", _RAW + "-Infinity", _RAW + "[" * 3000 + "]" * 3000,
])


def _paths(doc, prefix=()):
    out = [prefix] if prefix else []
    if isinstance(doc, dict):
        for k, v in doc.items():
            out += _paths(v, prefix + (k,))
    elif isinstance(doc, list):
        for i, v in enumerate(doc[:6]):  # the first few entries of long lists (bins) suffice
            out += _paths(v, prefix + (i,))
    return out


def _mutate(doc, data):
    """One hostile edit of a JSON document: replace a value, delete a key or entry, or duplicate an entry."""
    doc = json.loads(json.dumps(doc))
    path = data.draw(st.sampled_from(_paths(doc)))
    parent = doc
    for k in path[:-1]:
        parent = parent[k]
    action = data.draw(st.sampled_from(["replace", "replace", "delete", "duplicate"]))
    k = path[-1]
    if action == "delete":
        del parent[k]
    elif action == "duplicate" and isinstance(parent, list):
        parent.insert(k, json.loads(json.dumps(parent[k])))
    else:
        parent[k] = data.draw(_HOSTILE)
    text = json.dumps(doc)
    for raw in ("1e400", "NaN", "-Infinity", "[" * 3000 + "]" * 3000):
        text = text.replace(json.dumps(_RAW + raw), raw)
    return text


@FUZZ
@given(data=st.data())
def test_fuzz_manifest_mutants_load_and_render_finite_or_name_the_file(bundle_dir, tmp_path_factory, data):
    b = _copy(bundle_dir, tmp_path_factory.mktemp("m") / "b.ftex")
    manifest = json.loads((b / "manifest.json").read_text())
    if data.draw(st.booleans()):
        (b / "manifest.json").write_text(_mutate(manifest, data))
    else:  # a byte flip anywhere
        raw = bytearray((b / "manifest.json").read_bytes())
        i = data.draw(st.integers(0, len(raw) - 1))
        raw[i] ^= data.draw(st.integers(1, 255))
        (b / "manifest.json").write_bytes(bytes(raw))
    if data.draw(st.booleans()):
        try:
            reseal_bundle(b)  # a digest that agrees: the schema and consistency checks must refuse it
        except (ValueError, TypeError, AttributeError, RecursionError):
            pass  # no longer JSON, or not a manifest: nothing to reseal
    try:
        load_bundle(b)
    except FormatError as e:
        _names_a_file(e, b)
        return
    _renders_finite(_bundle_scene(b))


@FUZZ
@given(rows=st.sampled_from([-2, -1, 0, 0, 1, 5]), texels=st.sampled_from([-2, 0, 0, 1, 6]),
       channels=st.sampled_from([1, 2, 3, 4, 4, 4, 5]),
       poison=st.sampled_from(["none", "inf", "nan", "3e38", "kx", "ky", "fraction"]),
       where=st.integers(0, 10**6))
def test_fuzz_freqsets_shapes_and_values(bundle_dir, tmp_path_factory, rows, texels, channels, poison, where):
    b = _copy(bundle_dir, tmp_path_factory.mktemp("f") / "b.ftex")
    px = _freqsets(b)
    nr, nt = px.shape[:2]
    out = np.zeros((max(1, nr + rows), max(1, nt + texels), channels), np.float32)
    r, t, c = min(nr, out.shape[0]), min(nt, out.shape[1]), min(4, channels)
    out[:r, :t, :c] = px[:r, :t, :c]
    flat = out.reshape(-1)
    i = where % flat.size
    flat[i] = {"none": flat[i], "inf": np.inf, "nan": np.nan, "3e38": 3e38, "kx": 999, "ky": -999,
               "fraction": 0.5}[poison]
    _write_exr(b / "freqsets.exr", out)
    if where % 2:
        reseal_bundle(b)  # records that agree: the deeper checks must refuse it
    try:
        load_bundle(b)
    except FormatError as e:
        _names_a_file(e, b)
        return
    _renders_finite(_bundle_scene(b))


@FUZZ
@given(levels=st.sampled_from([1, 2, 3, 4, 5]), grow=st.sampled_from([0, 0, 1, -1]),
       channels=st.sampled_from([1, 3, 3, 4]), poison=st.sampled_from(["none", "inf", "nan", "3e38"]))
def test_fuzz_mip_shapes_and_values(bundle_dir, tmp_path_factory, levels, grow, channels, poison):
    b = _copy(bundle_dir, tmp_path_factory.mktemp("p") / "b.ftex")
    src = load_bundle(bundle_dir).levels
    data = []
    for i in range(levels):
        h, w = src[min(i, len(src) - 1)].shape[:2]
        data.append(np.full((max(1, h + grow * (i == 1)), max(1, w), channels), 0.25, np.float32))
    data[-1].reshape(-1)[0] = {"none": 0.25, "inf": np.inf, "nan": np.nan, "3e38": 3e38}[poison]
    try:
        write_levels(b / "mip.exr", _mip_specs(data), data)
    except FourtexError:
        return  # OpenEXR refuses this level chain (a level larger than the one before): nothing to read
    if poison != "none" or grow:
        reseal_bundle(b)  # records that agree: the deeper checks must refuse it
    try:
        load_bundle(b)
    except FormatError as e:
        _names_a_file(e, b)
        return
    _renders_finite(_bundle_scene(b))


@FUZZ
@given(data=st.data())
def test_fuzz_sbm_mutants_load_and_render_finite_or_name_the_file(sbm_file, tmp_path_factory, data):
    raw = sbm_file.read_bytes()
    n = struct.unpack("<I", raw[8:12])[0]
    kind = data.draw(st.sampled_from(["header", "header", "length", "array", "truncate", "flip"]))
    if kind == "header":
        text = _mutate(json.loads(raw[12:12 + n]), data).encode()
        pad = max(n, -(-(12 + len(text)) // 64) * 64 - 12)
        out = raw[:8] + struct.pack("<I", pad) + text + b" " * (pad - len(text)) + raw[12 + n:]
    elif kind == "length":
        v = data.draw(st.sampled_from([0, 1, n - 1, n + 1, n + 64, len(raw), 0xFFFFFFFF]))
        out = raw[:8] + struct.pack("<I", v) + raw[12:]
    elif kind == "array":
        b = bytearray(raw)
        i = 12 + n + 4 * data.draw(st.integers(0, (len(raw) - 12 - n) // 4 - 1))
        b[i:i + 4] = struct.pack("<f", data.draw(st.sampled_from([np.inf, np.nan, 1e30, -1.0, 0.0, 2.0, 0.5])))
        out = bytes(b)
    elif kind == "truncate":
        out = raw[:data.draw(st.integers(0, len(raw) - 1))]
    else:
        b = bytearray(raw)
        i = data.draw(st.integers(0, len(raw) - 1))
        b[i] ^= data.draw(st.integers(1, 255))
        out = bytes(b)
    folder = tmp_path_factory.mktemp("s")
    p = folder / "m.sbm"
    p.write_bytes(out)
    if data.draw(st.booleans()):
        reseal_sbm(p)  # records that agree: the deeper checks must refuse it
    try:
        levels = load_sbm(p)
    except FormatError as e:
        _names_a_file(e, folder)
        return
    assert all(np.all(np.isfinite(lv.weight)) and np.all(np.isfinite(lv.direction)) for lv in levels)
    try:
        _renders_finite(_sbm_scene(p))
    except SceneError as e:  # the scene names the key; the reason is the file's FormatError
        assert "normal_map" in str(e) and str(p) in str(e)
