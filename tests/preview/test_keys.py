"""Scene key validators (fourtex.preview.keys) and hostile scene values: every bad value is a SceneError naming its key.

Issue 23 item 8: 400-digit integers, ``radius = 1e300``, symlink loops and over-long
path components used to end in ``render failed: OverflowError`` (exit 1) or a traceback
in compare. A hypothesis fuzzer (fixed seed; ``FOURTEX_FUZZ_RANDOM=1`` for a random
one) checks the rule over many values: a scene either loads and renders a finite image,
or raises SceneError naming the fuzzed key (or the key it is checked against).
"""

import json
import math
import os
import warnings
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fourtex.cli.compare import compare
from fourtex.cli.render import render_preview
from fourtex.core.constants import COLORSPACES
from fourtex.io.images import write_image
from fourtex.preview import keys, scene
from fourtex.preview.keys import (
    MAX_COORDINATE,
    MAX_RADIANCE,
    MAX_UV,
    ParseContext,
    SceneError,
    boolean,
    choice,
    choice_parser,
    color,
    integer,
    integer_or,
    number,
    pair,
    show,
    vector,
)
from fourtex.preview.pipeline import render
from fourtex.preview.scene import loads_scene
from helpers import ROOT

BIG = int("9" * 400)

FUZZ = settings(max_examples=int(os.environ.get("FOURTEX_FUZZ_EXAMPLES", "300")), deadline=None,
                derandomize=os.environ.get("FOURTEX_FUZZ_RANDOM") != "1", database=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])


# --------------------------------------------------------------------------- validators


def _raises(fn, key="k", match=None):
    with pytest.raises(SceneError, match=match) as e:
        fn()
    assert e.value.key == key
    return e.value


def test_number_accepts_ints_and_floats_and_checks_bounds():
    assert number(3, "k") == 3.0 and isinstance(number(3, "k"), float)
    assert number(-2.5, "k", gt=-3, lt=0) == -2.5
    assert number(10 ** 300, "k") == 1e300  # an integer a float holds
    _raises(lambda: number(True, "k"), match="expected a number, got boolean True")
    _raises(lambda: number("1", "k"), match="expected a number, got string '1'")
    _raises(lambda: number(float("nan"), "k"), match="must be finite")
    _raises(lambda: number(float("-inf"), "k"), match="must be finite")
    _raises(lambda: number(BIG, "k"), match="must be finite, got an integer of 400 digits")
    _raises(lambda: number(-BIG, "k"), match="must be finite, got an integer of 400 digits")
    _raises(lambda: number(0, "k", gt=0), match="must be > 0, got 0")
    _raises(lambda: number(-1, "k", ge=0), match="must be >= 0, got -1")
    _raises(lambda: number(180, "k", lt=180), match="must be < 180, got 180")
    _raises(lambda: number(17, "k", le=16), match="must be <= 16, got 17")
    _raises(lambda: number(-2e12, "k", max_abs=1e12), match=r"must be within \+-1e\+12, got -2e\+12")


def test_integers_booleans_choices():
    assert integer(4, "k", 1, 16) == 4
    for bad in (0, 17, 2.0, True, "4", BIG, None):
        _raises(lambda bad=bad: integer(bad, "k", 1, 16), match="expected an integer in 1..16")
    assert integer_or("auto", "k", ("auto",), 1, 32) == "auto" and integer_or(5, "k", ("auto",), 1, 32) == 5
    _raises(lambda: integer_or("Auto", "k", ("auto",), 1, 32), match='expected "auto" or an integer in 1..32')
    _raises(lambda: integer_or(False, "k", ("auto",), 1, 32), match='expected "auto" or an integer')
    assert boolean(False, "k") is False
    _raises(lambda: boolean(0, "k"), match="expected true or false, got integer 0")
    assert choice("b", "k", ("a", "b")) == "b" and choice_parser(("a",))("a", "k", None) == "a"
    _raises(lambda: choice(["a"], "k", ("a", "b")), match="expected one of a, b, got array")
    _raises(lambda: choice_parser(("a",))("c", "k.x", None), key="k.x")


def test_vectors_pairs_colours():
    assert vector([1, 2.5, -3], "k") == (1.0, 2.5, -3.0)
    _raises(lambda: vector([1, 2], "k"), match=r"expected 3 numbers \[x, y, z\], got array \[1, 2\]")
    _raises(lambda: vector([1, True, 2], "k"), match="expected 3 numbers")
    _raises(lambda: vector([1, BIG, 2], "k"), match="an integer of 400 digits")
    _raises(lambda: vector([0, 0, 2 * MAX_COORDINATE], "k"), match="must be within")
    assert pair(2, "k") == (2.0, 2.0) and pair([1, -2], "k") == (1.0, -2.0)
    _raises(lambda: pair([1, 0], "k", nonzero=True), match="must be non-zero")
    _raises(lambda: pair(BIG, "k"), match="an integer of 400 digits")
    _raises(lambda: pair([1, 2 * MAX_UV], "k"), match="must be within")
    assert color(0.5, "k") == (0.5,) and color([0, 1, 2], "k") == (0.0, 1.0, 2.0)
    _raises(lambda: color([1, 2], "k"), match=r"\[r, g, b\]")
    _raises(lambda: color(-0.1, "k"), match=">= 0")
    _raises(lambda: color(2 * MAX_RADIANCE, "k"), match="must be <= 1e\\+30")
    _raises(lambda: color(BIG, "k"), match="an integer of 400 digits")


def test_show_never_raises_and_stays_short():
    assert show(10 ** 5000 - 1) == "an integer of 5000 digits"
    assert show(list(range(40))) == "array of 40 entries"
    assert len(show("x" * 500)) == 60
    deep: list = []
    cur = deep
    for _ in range(100000):
        cur.append([])
        cur = cur[0]
    assert "nested" in show(deep)


def test_one_colorspace_list_and_one_parser_module():
    assert scene.COLORSPACES is COLORSPACES
    assert scene.SceneError is keys.SceneError
    # No stage or scene module defines its own number/colour/integer validator any more.
    for path in sorted((ROOT / "fourtex" / "preview").rglob("*.py")):
        text = path.read_text()
        for name in ("def number(", "def _num(", "def _color(", "def _int(", "def _parse_vectors(",
                     "def choice_parser(", "COLORSPACES = "):
            assert path.name == "keys.py" or name not in text, f"{path.relative_to(ROOT)} defines {name}"


# --------------------------------------------------------------------------- paths


@pytest.fixture
def hostile(tmp_path):
    d = tmp_path / "scene"
    d.mkdir()
    write_image(d / "tex.png", np.random.default_rng(1).uniform(0, 1, (8, 8, 3)))
    write_image(d / "env.exr", np.full((8, 16, 3), 0.5))
    (d / "loop_a").symlink_to("loop_b")
    (d / "loop_b").symlink_to("loop_a")
    (d / "to_dir").symlink_to(d)
    return d


def _ctx(d):
    return ParseContext(Path(d))


def test_resolve_refuses_loops_long_names_and_non_files(hostile):
    ctx = _ctx(hostile)
    assert ctx.resolve("tex.png", "k") == (hostile / "tex.png").resolve()
    _raises(lambda: ctx.resolve("loop_a", "k"), match="symlink loop|cannot look up")
    _raises(lambda: ctx.resolve("a" * 300 + ".png", "k"), match="cannot look up .*: File name too long")
    _raises(lambda: ctx.resolve("x/" * 3000 + "t.png", "k"), match="cannot look up|file not found")
    _raises(lambda: ctx.resolve("to_dir", "k"), match="not a file")
    _raises(lambda: ctx.resolve("missing.png", "k"), match="file not found")
    _raises(lambda: ctx.resolve("te\x00x.png", "k"), match="NUL")
    _raises(lambda: ctx.resolve("", "k"), match="expected a file path")
    _raises(lambda: ctx.resolve(7, "k"), match="expected a file path")
    assert ctx.resolve(str(hostile), "k", folder_suffixes=("",)) == hostile.resolve()


# --------------------------------------------------------------------------- hostile scenes

TEMPLATE = """
sigma = {sigma}
background = {background}
{top}
[camera]
position = {position}
look_at = [0.0, 0.0, 0.0]
up = {up}
fov = {fov}
size = [6, 5]
{camera}
[[object]]
type = "sphere"
center = [0.0, 0.0, 0.0]
radius = {radius}
texture = {texture}
uv_scale = {uv_scale}
uv_offset = {uv_offset}
color = {color}
filter = {filter}
{object}
[[object]]
type = "plane"
origin = [-2.0, -1.0, -2.0]
edge_u = {edge_u}
edge_v = [0.0, 0.0, 4.0]
[[object]]
type = "box"
center = [1.0, 0.0, 0.0]
size = {box_size}
rotate = {rotate}
"""

DEFAULTS = {
    "sigma": "0.5", "background": "0.1", "top": "", "position": "[0.0, 1.0, 3.0]", "up": "[0.0, 1.0, 0.0]",
    "fov": "45.0", "camera": "", "radius": "1.0", "texture": '"tex.png"', "uv_scale": "1.0", "uv_offset": "0.0",
    "color": "1.0", "filter": '"ewa"', "object": "", "edge_u": "[4.0, 0.0, 0.0]", "box_size": "0.5",
    "rotate": "[0.0, 30.0, 0.0]",
}


def scene_text(**fields) -> str:
    return TEMPLATE.format(**{**DEFAULTS, **fields})


#: (fields, key path named): the defects of issue 23 item 8 and their neighbours.
HOSTILE = [
    ({"fov": str(BIG)}, "camera.fov"),
    ({"sigma": str(BIG)}, "sigma"),
    ({"position": f"[{BIG}, 1.0, 3.0]"}, "camera.position"),
    ({"uv_scale": str(BIG)}, "object[0].uv_scale"),
    ({"uv_offset": f"[0.0, {-BIG}]"}, "object[0].uv_offset"),
    ({"background": str(BIG)}, "background"),
    ({"background": f"[0.1, {BIG}, 0.2]"}, "background"),
    ({"color": str(BIG)}, "object[0].color"),
    ({"radius": "1e300"}, "object[0].radius"),
    ({"radius": str(BIG)}, "object[0].radius"),
    ({"box_size": "1e300"}, "object[2].size"),
    ({"rotate": f"[0.0, {BIG}, 0.0]"}, "object[2].rotate"),
    ({"edge_u": "[1e300, 0.0, 0.0]"}, "object[1].edge_u"),
    ({"up": "[0.0, 1e300, 1e300]"}, "camera.up"),
    ({"uv_scale": "1e300"}, "object[0].uv_scale"),
    ({"texture": '"loop_a"'}, "object[0].texture"),
    ({"texture": json.dumps("a" * 300 + ".png")}, "object[0].texture"),
    ({"texture": json.dumps("sub/" + "b" * 256 + "/tex.png")}, "object[0].texture"),
    ({"object": 'normal_map = "loop_a"'}, "object[0].normal_map"),
    ({"object": f'normal_map = {json.dumps("n" * 300 + ".png")}'}, "object[0].normal_map"),
    ({"top": 'shading = "envmap"\nenvironment = "loop_a"'}, "environment"),
    ({"top": f'shading = "envmap"\nenvironment = {json.dumps("e" * 300 + ".exr")}'}, "environment"),
    ({"top": f"[light]\ndirection = [{BIG}, 1.0, 0.0]"}, "light.direction"),
    ({"top": "[light]\ndirection = [1e300, 1e300, 0.0]"}, "light.direction"),
    ({"top": f"[light]\ncolor = {BIG}"}, "light.color"),
    ({"top": f"[light]\nexponent = {BIG}"}, "light.exponent"),
    ({"camera": f"aperture = {BIG}\nfocus_distance = 2.0"}, "camera.aperture"),
    ({"camera": f"aperture = 0.1\nfocus_distance = {BIG}"}, "camera.focus_distance"),
    ({"camera": "aperture = 1e300\nfocus_distance = 2.0"}, "camera.aperture"),
    ({"camera": f'aperture = 0.1\nfocus_distance = 2.0\ndof = "layered"\ndof_layers = {BIG}'}, "camera.dof_layers"),
    ({"camera": f"aperture = 0.1\nfocus_distance = 2.0\ndof_seed = {BIG}"}, "camera.dof_seed"),
    ({"object": f'normal_map = "tex.png"\nbump_scale = {BIG}'}, "object[0].bump_scale"),
    ({"object": f'normal_map = "tex.png"\nvectors = {BIG}'}, "object[0].vectors"),
    ({"object": f'normal_map = "tex.png"\nbump_taps = {BIG}'}, "object[0].bump_taps"),
    ({"object": f"[object.options.ewa]\nmax_anisotropy = {BIG}"}, "object[0].options.ewa.max_anisotropy"),
]


@pytest.mark.parametrize("fields, key", HOSTILE, ids=[k for _, k in HOSTILE])
def test_hostile_values_are_scene_errors_naming_the_key(hostile, fields, key):
    with pytest.raises(SceneError) as e:
        loads_scene(scene_text(**fields), base_dir=hostile)
    assert e.value.key == key, e.value
    assert "Error" not in e.value.reason  # a reason, not an exception class


def test_integers_past_python_s_printing_limit_are_a_toml_error(hostile):
    with pytest.raises(SceneError, match="integer of more than 4300 digits") as e:
        loads_scene(scene_text(fov="9" * 5000), base_dir=hostile)
    assert e.value.key == "<toml>"


@pytest.mark.parametrize("fields, key", [HOSTILE[i] for i in (0, 2, 8, 15, 16, 20)],
                         ids=[HOSTILE[i][1] for i in (0, 2, 8, 15, 16, 20)])
def test_render_preview_and_compare_exit_2_naming_the_key(hostile, fields, key):
    path = hostile / "bad.toml"
    path.write_text(scene_text(**fields))
    res = CliRunner().invoke(render_preview, [str(path), "-o", str(hostile / "out.exr")])
    assert res.exit_code == 2, res.output
    assert f"{path}: {key}:" in res.output and "Traceback" not in res.output
    assert not (hostile / "out.exr").exists()
    res = CliRunner().invoke(compare, [str(path), "-o", str(hostile / "cmp"), "--quick"])
    assert res.exit_code == 2, res.output
    assert key in res.output and "Traceback" not in res.output
    assert not (hostile / "cmp").exists()


# --------------------------------------------------------------------------- fuzzing

_INTS = st.one_of(st.integers(-1000, 1000), st.integers(1, 1300).map(lambda d: 10 ** d),
                  st.integers(1, 1300).map(lambda d: -(10 ** d)))
_EDGES = [0.0, -0.0, 5e-324, -5e-324, 1e-300, -1e-300, 1e-150, 1e-12, 1e6, 1.5e6, 1e12, 1.0000001e12, -1e12, 1e30,
          1e150, 1e300, -1e300, 179.999999, 1e-7, 16.0, 0.01, 0.009]
_FLOATS = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.sampled_from(_EDGES),
                    st.floats(-1e13, 1e13), st.floats(-1e-6, 1e-6))
_NUMBERS = st.one_of(_INTS, _FLOATS)
_SCALARS = st.one_of(_NUMBERS, st.booleans(), st.sampled_from(["", "x", "tex.png", "auto", "ewa"]))
_ANY = st.one_of(_SCALARS, st.lists(_NUMBERS, min_size=0, max_size=4), st.lists(_SCALARS, max_size=3))


def _shaped(n: int):
    """Mostly well-typed values (n numbers; 0: one number) with hostile magnitudes, sometimes anything."""
    typed = _NUMBERS if n == 0 else st.lists(_NUMBERS, min_size=n, max_size=n)
    return st.one_of(typed, typed, typed, _ANY)


#: Fuzzed field -> (the key paths its error may name, where it is written, its shape).
FIELDS = {
    "sigma": ({"sigma"}, None, 0),
    "background": ({"background"}, None, 3),
    "position": ({"camera.position", "camera.look_at", "camera.up"}, None, 3),
    "up": ({"camera.up"}, None, 3),
    "fov": ({"camera.fov"}, None, 0),
    "radius": ({"object[0].radius"}, None, 0),
    "uv_scale": ({"object[0].uv_scale"}, None, 2),
    "uv_offset": ({"object[0].uv_offset"}, None, 2),
    "color": ({"object[0].color"}, None, 3),
    "edge_u": ({"object[1].edge_u", "object[1].edge_v"}, None, 3),
    "box_size": ({"object[2].size"}, None, 3),
    "rotate": ({"object[2].rotate"}, None, 3),
    "aperture": ({"camera.aperture"}, "camera", 0),
    "focus_distance": ({"camera.focus_distance"}, "camera", 0),
    "light.direction": ({"light.direction"}, "light", 3),
    "light.color": ({"light.color"}, "light", 3),
    "light.exponent": ({"light.exponent"}, "light", 0),
    "bump_scale": ({"object[0].bump_scale"}, "bump", 0),
}


def toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    return "[" + ", ".join(toml_value(x) for x in v) + "]"


def _fuzz_fields(field: str, value) -> dict:
    text = toml_value(value)
    where = FIELDS[field][1]
    if where == "camera":
        other = "focus_distance = 2.0" if field == "aperture" else "aperture = 0.05"
        return {"camera": f"{field} = {text}\n{other}\ndof_samples = 2"}
    if where == "light":
        return {"top": f'shading = "phong"\n[light]\n{field.split(".")[1]} = {text}'}
    if where == "bump":
        return {"object": f'normal_map = "tex.png"\nbump = "average"\nbump_scale = {text}'}
    return {field: text}


@FUZZ
@given(data=st.data(), field=st.sampled_from(sorted(FIELDS)), filt=st.sampled_from(["ewa", "trilinear", "fourier"]))
def test_fuzzed_values_render_finite_or_name_their_key(hostile, data, field, filt):
    value = data.draw(_shaped(FIELDS[field][2]), label=field)
    text = scene_text(filter=json.dumps(filt), **_fuzz_fields(field, value))
    try:
        sc = loads_scene(text, base_dir=hostile)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            r = render(sc, progress=False)
    except SceneError as e:
        assert e.key in FIELDS[field][0], (field, value, e)
        return
    assert np.all(np.isfinite(r.image)), (field, value)
