"""Scene files: a documented TOML schema, strict validation and frozen dataclasses.

A scene is parsed with :mod:`tomllib`, checked key by key, and every problem raises
:class:`SceneError` (a :class:`~fourtex.core.errors.FourtexError`) naming the file, the key
path (``object[2].uv_scale``, ``camera.fov``) and the reason; the checks themselves are
:mod:`fourtex.preview.keys`, shared with every stage's keys. Relative paths resolve
against the folder of the TOML file. Textures are loaded while parsing, so a missing
or unreadable texture is a scene error too.

Schema (see ``samples/scenes/slope.toml`` for a commented example)::

    description = "free text"                  # optional
    sigma = 0.5                                # Gaussian pixel filter, pixels, 0.01..16
    background = 0.0                           # linear grey or [r, g, b], 0..1e30

    [camera]
    position = [x, y, z]                       # required; every coordinate, length and
                                               # angle of a scene is within +-1e12
    look_at  = [x, y, z]                       # required, != position
    up       = [0, 1, 0]                       # not parallel to the view direction
    fov      = 45.0                            # vertical, degrees, in (0, 180)
    size     = [512, 512]                      # [W, H] pixels, 1..65536 a side, W H within memory

    [[object]]                                 # any number, in order: object[0], ...
    type = "plane" | "box" | "sphere"          # required
    name = "floor"                             # optional label
    texture = "../textures/brick.png"          # image (pre-processed in memory) or *.ftex bundle
    colorspace = "auto" | "srgb" | "linear"    # how an image's values are read
    color = 1.0                                # linear tint (grey or [r, g, b], 0..1e30); the
                                               # whole colour when there is no texture
    uv_scale = 1.0                             # number or [su, sv], != 0, within +-1e6
    uv_offset = 0.0                            # number or [s0, t0], within +-1e6
    filter = "fourier"                         # any registered filter name
    [object.options.<filter>]                  # keyword options per filter name, e.g.
    frequencies = 64                           #   [object.options.fourier]

    # plane (a parallelogram origin + a*edge_u + b*edge_v, a, b in [0, 1]):
    origin = [x, y, z]; edge_u = [x, y, z]; edge_v = [x, y, z]
    infinite = false                           # true: the whole plane (reaches the horizon)
    # box:    center = [x, y, z]; size = 1.0 or [sx, sy, sz]; rotate = [rx, ry, rz] degrees
    # sphere: center = [x, y, z]; radius = 1.0; rotate = [rx, ry, rz] degrees

Texture coordinates are ``(s, t) = uv_offset + uv_scale * (a, b)`` with ``(a, b)`` the
primitive's surface parameters in [0, 1] (:mod:`fourtex.preview.geometry`).

Extensions: later stages (bump shading, lighting, depth of field) add their keys
with :func:`register_key` instead of editing this parser; parsed values land in the
``extra`` mapping of the scene, the camera or the object.
"""

from __future__ import annotations

import sys
import tomllib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from fourtex.core.constants import COLORSPACES
from fourtex.core.errors import FourtexError
from fourtex.core.limits import RENDER_BYTES_PER_PIXEL, max_render_pixels
from fourtex.core.params import SIGMA_RANGE
from fourtex.core.types import PathLike, Size
from fourtex.formats.bundle import load_bundle
from fourtex.io.images import read_image
from fourtex.preview.geometry import Box, Camera, Plane, Sphere
from fourtex.preview.keys import (
    MAX_COORDINATE,
    ParseContext,
    SceneError,
    boolean,
    choice,
    color,
    number,
    pair,
    show,
    string,
    table,
    type_name,
    vector,
)
from fourtex.sampling.filters import FILTERS, OptionError, check_filter_name
from fourtex.sampling.texture import Texture

__all__ = [
    "SceneError",
    "CameraSpec",
    "ObjectSpec",
    "Scene",
    "load_scene",
    "loads_scene",
    "parse_scene",
    "register_key",
    "unregister_key",
    "DEFAULT_FILTER",
    "MAX_SIZE",
]

DEFAULT_FILTER = "fourier"
#: Largest accepted image side; the pixel count is bounded as well, by what the machine's
#: memory holds (:func:`fourtex.core.limits.max_render_pixels`, ~1 KiB a pixel).
MAX_SIZE = 1 << 16
#: Largest |value| of a filter option number, and most entries of an option array: filter
#: options are counts and scales, and a larger integer overflows the kernels' int64.
MAX_OPTION_NUMBER = 2.0 ** 53
MAX_OPTION_ITEMS = 1024
OBJECT_TYPES = ("plane", "box", "sphere")


# --------------------------------------------------------------------------- extensions

#: section -> key -> parser(value, key_path, ctx) for keys added by later stages.
_EXTENSIONS: dict[str, dict[str, Callable]] = {"scene": {}, "camera": {}, "object": {}}


def register_key(section: str, key: str, parse: Callable[[Any, str, ParseContext], Any]) -> None:
    """Accept an extra key in a scene section.

    Parameters
    ----------
    section : {"scene", "camera", "object"}
    key : str
        The TOML key (e.g. ``"normal_map"`` in ``object``, ``"lens"`` in ``camera``).
    parse : callable
        ``parse(value, key_path, ctx) -> parsed``; check the value with the validators of
        :mod:`fourtex.preview.keys` (each raises a SceneError naming ``key_path``);
        ``ctx.resolve(value, key_path)`` resolves a path against the scene's folder. The
        result is stored in ``extra[key]`` of that section.
    """
    if section not in _EXTENSIONS:
        raise ValueError(f"section must be one of {tuple(_EXTENSIONS)}, got {section!r}")
    _EXTENSIONS[section][key] = parse


def unregister_key(section: str, key: str) -> None:
    """Remove a key added with :func:`register_key` (no error if absent)."""
    _EXTENSIONS.get(section, {}).pop(key, None)


# --------------------------------------------------------------------------- dataclasses


@dataclass(frozen=True)
class CameraSpec:
    """The ``[camera]`` table."""

    position: tuple
    look_at: tuple
    up: tuple = (0.0, 1.0, 0.0)
    fov: float = 45.0
    size: tuple = (512, 512)
    extra: Mapping = field(default_factory=dict)

    def camera(self, size=None, shift=(0.0, 0.0)) -> Camera:
        """The geometric camera, optionally at another size or with a sub-pixel shift."""
        return Camera.look_at(self.position, self.look_at, self.up, self.fov,
                              self.size if size is None else size, shift)


@dataclass(frozen=True)
class ObjectSpec:
    """One ``[[object]]``: its primitive (with the uv transform), texture and filter."""

    index: int
    type: str
    primitive: Any
    texture: Texture | None = None
    texture_path: Path | None = None
    color: tuple = (1.0,)
    filter: str = DEFAULT_FILTER
    options: Mapping = field(default_factory=dict)
    name: str = ""
    extra: Mapping = field(default_factory=dict)

    @property
    def key(self) -> str:
        """The key path prefix, ``object[i]``."""
        return f"object[{self.index}]"

    @property
    def label(self) -> str:
        return self.name or f"{self.key} ({self.type})"

    def filter_options(self, name: str) -> dict:
        """This object's options for filter ``name`` (empty if none were given)."""
        return dict(self.options.get(name, {}))


@dataclass(frozen=True)
class Scene:
    """A validated scene.

    Attributes
    ----------
    camera : CameraSpec
    sigma : float
        Gaussian pixel-filter standard deviation in pixels.
    background : tuple of float
        Linear colour, 1 or 3 values.
    objects : tuple of ObjectSpec
    channels : int
        Output channels: 1 when the background, every colour and every texture are
        grey (1 or 2 channels), else 3. Texture alpha composites over the background.
    path : Path or None
        The TOML file.
    """

    camera: CameraSpec
    sigma: float = 0.5
    background: tuple = (0.0,)
    objects: tuple = ()
    channels: int = 1
    path: Path | None = None
    description: str = ""
    extra: Mapping = field(default_factory=dict)

    @property
    def size(self) -> tuple[int, int]:
        """Image size ``(W, H)``."""
        return self.camera.size

    @property
    def primitives(self) -> tuple:
        return tuple(o.primitive for o in self.objects)

    def with_size(self, size) -> Scene:
        """The same scene rendered at ``size = (W, H)``."""
        w, h = _size(list(size), "size")
        return replace(self, camera=replace(self.camera, size=(w, h)))

    def background_color(self, channels: int | None = None) -> np.ndarray:
        """The background as a (C,) linear colour for ``channels`` (default: the scene's)."""
        return _expand(np.asarray(self.background, dtype=np.float64), channels or self.channels)


def _expand(c: np.ndarray, channels: int) -> np.ndarray:
    if c.shape[-1] == channels:
        return c
    if c.shape[-1] == 1:
        return np.repeat(c, channels, axis=-1)
    raise ValueError(f"cannot expand a {c.shape[-1]}-channel colour to {channels} channels")


# --------------------------------------------------------------------------- loading


def load_scene(path: PathLike, *, size: Size | None = None) -> Scene:
    """Read and validate a scene file.

    Parameters
    ----------
    path : str or Path
        A TOML scene; relative paths inside resolve against its folder.
    size : (W, H), optional
        Override ``camera.size``.

    Raises
    ------
    SceneError
        Unreadable file, TOML syntax error, unknown key, wrong type, value out of
        range, missing or unreadable texture; names the file and the key path.

    Examples
    --------
    >>> import pathlib, tempfile
    >>> from fourtex.preview.scene import load_scene
    >>> tmp = tempfile.TemporaryDirectory()
    >>> path = pathlib.Path(tmp.name) / "sky.toml"
    >>> _ = path.write_text("[camera]\\nposition = [0, 1, 0]\\nlook_at = [0, 0, -4]\\nsize = [4, 4]\\n")
    >>> load_scene(path).camera.size
    (4, 4)
    >>> _ = path.write_text("[camera]\\nsize = [4, 4]\\n")
    >>> load_scene(path)
    Traceback (most recent call last):
    ...
    fourtex.preview.keys.SceneError: ...sky.toml: camera.position: missing required key
    >>> tmp.cleanup()
    """
    path = Path(path)
    try:
        text = path.read_bytes().decode("utf-8")
    except FileNotFoundError:
        raise SceneError("scene file not found", "<file>", file=path) from None
    except (OSError, UnicodeDecodeError) as e:
        raise SceneError(f"cannot read scene file ({e})", "<file>", file=path) from None
    return loads_scene(text, base_dir=path.resolve().parent, size=size, file=path)


def loads_scene(text: str, *, base_dir: PathLike = ".", size: Size | None = None,
                file: PathLike | None = None) -> Scene:
    """Parse a scene from TOML text (paths resolve against ``base_dir``).

    Examples
    --------
    >>> from fourtex.preview.scene import loads_scene
    >>> scene = loads_scene('''
    ... camera = {position = [0, 2, 0], look_at = [0, 0, -1], size = [8, 6]}
    ... object = [{type = "sphere", center = [0, 0, -3], radius = 1, color = [1, 0, 0]}]
    ... ''')
    >>> scene.camera.size, [o.type for o in scene.objects]
    ((8, 6), ['sphere'])
    """
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise SceneError(f"TOML syntax error: {e}", "<toml>", file=file) from None
    except ValueError:  # Python refuses to read an integer literal this long
        raise SceneError(f"an integer of more than {sys.get_int_max_str_digits()} digits: out of any key's range",
                         "<toml>", file=file) from None
    except RecursionError:
        raise SceneError("arrays or tables nested too deeply", "<toml>", file=file) from None
    return parse_scene(data, base_dir=base_dir, size=size, file=file)


def parse_scene(data: Mapping, *, base_dir=".", size=None, file=None) -> Scene:
    """Validate an already-decoded scene mapping (what :func:`tomllib.loads` returns)."""
    ctx = ParseContext(Path(base_dir).resolve())
    try:
        try:
            scene = _parse(data, ctx)
            if size is not None:
                scene = scene.with_size(size)
        except RecursionError:
            raise SceneError("arrays or tables nested too deeply", "<scene>") from None
    except SceneError as e:
        if file is None or e.file is not None:
            raise
        raise SceneError(e.reason, e.key, file=file) from None
    return replace(scene, path=None if file is None else Path(file))


_TOP_KEYS = ("description", "sigma", "background", "camera", "object")
_CAMERA_KEYS = ("position", "look_at", "up", "fov", "size")
_OBJECT_KEYS = ("type", "name", "texture", "colorspace", "color", "uv_scale", "uv_offset",
                "filter", "options")
_TYPE_KEYS = {
    "plane": ("origin", "edge_u", "edge_v", "infinite"),
    "box": ("center", "size", "rotate"),
    "sphere": ("center", "radius", "rotate"),
}


def _parse(data: Mapping, ctx: ParseContext) -> Scene:
    table(data, "<scene>")
    _check_keys(data, "", _TOP_KEYS, "scene")
    description = string(data.get("description", ""), "description")
    sigma = number(data.get("sigma", 0.5), "sigma", ge=SIGMA_RANGE[0], le=SIGMA_RANGE[1])
    background = color(data.get("background", 0.0), "background")
    if "camera" not in data:
        raise SceneError("missing required table [camera]", "camera")
    camera = _parse_camera(data["camera"], ctx)
    raw_objects = data.get("object", [])
    if not isinstance(raw_objects, list):
        raise SceneError(f"expected an array of tables [[object]], got {show(raw_objects)}", "object")
    objects = tuple(_parse_object(o, i, ctx) for i, o in enumerate(raw_objects))
    grey = len(background) == 1 and all(
        len(o.color) == 1 and (o.texture is None or o.texture.colour_channels <= 1) for o in objects
    )
    extra = _extras(data, "", "scene", ctx)
    return Scene(camera, sigma, background, objects, 1 if grey else 3, None, description, extra)


def _parse_camera(raw, ctx) -> CameraSpec:
    table(raw, "camera")
    _check_keys(raw, "camera.", _CAMERA_KEYS, "camera")
    for req in ("position", "look_at"):
        if req not in raw:
            raise SceneError("missing required key", f"camera.{req}")
    position = vector(raw["position"], "camera.position")
    look_at = vector(raw["look_at"], "camera.look_at")
    up = vector(raw.get("up", [0.0, 1.0, 0.0]), "camera.up")
    fov = number(raw.get("fov", 45.0), "camera.fov", gt=0.0, lt=180.0)
    size = _size(raw.get("size", [512, 512]), "camera.size")
    if position == look_at:
        raise SceneError("must differ from camera.position", "camera.look_at")
    fwd = np.subtract(look_at, position)
    if not np.linalg.norm(fwd) > 0:  # the squared distance underflows: no direction to look in
        raise SceneError("too close to camera.position to give a view direction", "camera.look_at")
    fwd /= np.linalg.norm(fwd)
    upv = np.asarray(up)
    if not np.linalg.norm(np.cross(fwd, upv)) > 1e-9 * max(float(np.linalg.norm(upv)), 1e-300):
        raise SceneError("must not be zero or parallel to the view direction", "camera.up")
    return CameraSpec(position, look_at, up, fov, size, _extras(raw, "camera.", "camera", ctx))


def _parse_object(raw, i: int, ctx: ParseContext) -> ObjectSpec:
    key = f"object[{i}]"
    table(raw, key)
    if "type" not in raw:
        raise SceneError("missing required key (one of: " + ", ".join(OBJECT_TYPES) + ")", f"{key}.type")
    typ = raw["type"]
    if typ not in OBJECT_TYPES:
        raise SceneError(f"unknown object type {show(typ)} (one of: {', '.join(OBJECT_TYPES)})",
                         f"{key}.type")
    _check_keys(raw, f"{key}.", _OBJECT_KEYS + _TYPE_KEYS[typ], "object")
    name = string(raw.get("name", ""), f"{key}.name")
    uv_scale = pair(raw.get("uv_scale", 1.0), f"{key}.uv_scale", nonzero=True)
    uv_offset = pair(raw.get("uv_offset", 0.0), f"{key}.uv_offset")
    tint = color(raw.get("color", 1.0), f"{key}.color")
    # Only an explicit name is checked: the default may be overridden at render time.
    filt = _filter_name(raw["filter"], f"{key}.filter") if "filter" in raw else DEFAULT_FILTER
    options = _options(raw.get("options", {}), f"{key}.options")
    colorspace = choice(raw.get("colorspace", "auto"), f"{key}.colorspace", COLORSPACES)
    texture = path = None
    if "texture" in raw:
        path = ctx.resolve(raw["texture"], f"{key}.texture", folder_suffixes=(".ftex",))
        texture = _load_texture(path, colorspace, f"{key}.texture", ctx)
    prim = _parse_primitive(typ, raw, key, uv_scale, uv_offset)
    extra = _extras(raw, f"{key}.", "object", ctx)
    return ObjectSpec(i, typ, prim, texture, path, tint, filt, options, name, extra)


def _parse_primitive(typ, raw, key, uv_scale, uv_offset):
    def req(k):
        if k not in raw:
            raise SceneError("missing required key", f"{key}.{k}")
        return raw[k]

    if typ == "plane":
        origin = vector(req("origin"), f"{key}.origin")
        eu = vector(req("edge_u"), f"{key}.edge_u")
        ev = vector(req("edge_v"), f"{key}.edge_v")
        infinite = boolean(raw.get("infinite", False), f"{key}.infinite")
        for k, v in (("edge_u", eu), ("edge_v", ev)):
            if not np.any(v):
                raise SceneError("must be a non-zero vector", f"{key}.{k}")
        try:
            return Plane(origin, eu, ev, infinite, uv_scale, uv_offset)
        except ValueError:
            raise SceneError("parallel to edge_u (the plane is degenerate)", f"{key}.edge_v") from None
    rotate = vector(raw.get("rotate", [0.0, 0.0, 0.0]), f"{key}.rotate")
    center = vector(req("center"), f"{key}.center")
    if typ == "box":
        sv = raw.get("size", 1.0)
        size = vector(sv, f"{key}.size") if isinstance(sv, list) else (
            number(sv, f"{key}.size", gt=0.0, le=MAX_COORDINATE),) * 3
        if min(size) <= 0:
            raise SceneError(f"edge lengths must be > 0, got {list(size)}", f"{key}.size")
        return Box(center, size, rotate, uv_scale, uv_offset)
    radius = number(raw.get("radius", 1.0), f"{key}.radius", gt=0.0, le=MAX_COORDINATE)
    return Sphere(center, radius, rotate, uv_scale, uv_offset)


def _load_texture(path: Path, colorspace: str, key: str, ctx: ParseContext) -> Texture:
    cache_key = (str(path), colorspace)
    if cache_key in ctx.textures:
        return ctx.textures[cache_key]
    try:
        if path.suffix.lower() == ".ftex":
            tex = _bundle_texture(path)
        else:

            img = read_image(path, colorspace=colorspace)
            tex = Texture(img.pixels, name=str(path), alpha_channel=img.alpha_channel)
    except FourtexError as e:
        raise SceneError(f"cannot read texture {path}: {e.reason}", key) from None
    except (OSError, ValueError) as e:
        raise SceneError(f"cannot read texture {path}: {e}", key) from None
    ctx.textures[cache_key] = tex
    return tex


def _bundle_texture(path: Path) -> Texture:
    """A :class:`Texture` whose Fourier data comes from a ``.ftex`` bundle.

    The level-0 texels (for trilinear, EWA, reference) are the bundle's level 0 when it
    keeps the full band there (``fourier_from_level >= 1``: the original texture, stored
    as float32); with ``fourier_from_level = 0`` level 0 is band-limited, so the source
    image named in the manifest is read instead when it still exists.
    """
    bundle = load_bundle(path)
    pixels = bundle.levels[0]
    if bundle.params.fourier_from_level < 1:
        src = (bundle.manifest.get("source") or {}).get("path")
        if src:
            sp = Path(src)
            sp = sp if sp.is_absolute() else (path.parent / sp)
            if sp.is_file():

                cs = (bundle.manifest.get("source") or {}).get("colorspace", "auto")
                img = read_image(sp, colorspace=cs if cs in COLORSPACES else "auto")
                if img.pixels.shape == pixels.shape:
                    pixels = img.pixels
    return Texture(pixels, name=str(path), bundle=bundle, alpha_channel=bundle.alpha_channel)


# --------------------------------------------------------------------------- validators


def _check_keys(raw: Mapping, prefix: str, allowed, section: str):
    known = set(allowed) | set(_EXTENSIONS[section])
    for k in raw:
        if k not in known:
            raise SceneError(f"unknown key (expected one of: {', '.join(sorted(known))})", f"{prefix}{k}")


def _extras(raw: Mapping, prefix: str, section: str, ctx) -> Mapping:
    out = {k: p(raw[k], f"{prefix}{k}", ctx) for k, p in _EXTENSIONS[section].items() if k in raw}
    return out


def _size(v, key) -> tuple[int, int]:
    if not isinstance(v, (list, tuple)) or len(v) != 2 or not all(
        isinstance(x, (int, np.integer)) and not isinstance(x, bool) for x in v
    ):
        raise SceneError(f"expected [W, H] integers, got {type_name(v)} {show(v)}", key)
    w, h = int(v[0]), int(v[1])
    if w < 1 or h < 1:
        raise SceneError(f"must be at least 1x1 pixels, got {w}x{h}", key)
    if w > MAX_SIZE or h > MAX_SIZE:
        raise SceneError(f"must be at most {MAX_SIZE} pixels per side, got {show(w)} x {show(h)}", key)
    if w * h > max_render_pixels():
        raise SceneError(f"{w}x{h} = {w * h:,} pixels needs about {w * h * RENDER_BYTES_PER_PIXEL / 2**30:.0f} GiB; "
                         f"at most {max_render_pixels():,} pixels fit this machine's memory", key)
    return w, h


def _filter_name(v, key) -> str:
    name = string(v, key)
    try:
        return check_filter_name(name)
    except ValueError as e:
        raise SceneError(str(e), key) from None


def _options(v, key) -> Mapping:
    table(v, key)
    out = {}
    for fname, opts in v.items():
        k = f"{key}.{fname}"
        _filter_name(fname, k)
        if not isinstance(opts, Mapping):
            raise SceneError(f"expected a table of options for filter {fname!r}, got {type_name(opts)}"
                             f" (write [{key}.{fname}] then key = value)", k)
        for name, value in opts.items():
            _option_value(value, f"{k}.{name}")
        _typed_options(fname, opts, k)
        out[fname] = dict(opts)
    return out


def _typed_options(fname: str, opts: Mapping, key: str) -> None:
    """Parse a filter's table through its options class (sampling.filters.contract), so a bad or
    unknown option is a scene error naming its key; an untyped filter, or one whose extra is not
    installed (its render then fails with the reason), is not checked here."""
    try:
        record = FILTERS.get(fname)
    except ValueError:
        return
    if record.options is None:
        return
    try:
        record.parse(opts)
    except OptionError as e:
        raise SceneError(str(e), f"{key}.{e.option}" if e.option else key) from None


def _option_value(v, key, depth=0):
    """Filter option values: booleans, strings, finite numbers within MAX_OPTION_NUMBER, short flat arrays."""
    if isinstance(v, (bool, str)):
        return
    if isinstance(v, (int, float)):
        # abs(v) <= bound compares exactly for integers of any size and is false for NaN.
        if not abs(v) <= MAX_OPTION_NUMBER:
            raise SceneError(f"must be finite and at most {MAX_OPTION_NUMBER:g} in magnitude, got {show(v)}", key)
        return
    if isinstance(v, list) and depth == 0:
        if len(v) > MAX_OPTION_ITEMS:
            raise SceneError(f"at most {MAX_OPTION_ITEMS} entries, got {len(v)}", key)
        for x in v:
            _option_value(x, key, 1)
        return
    raise SceneError(f"expected a boolean, string, number or array of them, got {type_name(v)} {show(v)}", key)
