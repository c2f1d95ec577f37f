"""The GLSL files shipped with fourtex: reading, assembling into programs, compile logs with line numbers, export.

The shaders live in ``fourtex/gpu/shaders/`` (package data). Two are libraries an
engine includes (``fourtex_fourier.glsl``, ``fourtex_trilinear.glsl``); the others are
fourtex's own deferred-texturing pass (``fullscreen.vert``, ``deferred_fourier.frag``,
``deferred_box.frag``). A program is assembled as a ``#version`` line, defines, then
the parts, each preceded by ``#line 1 <part number>`` so that a compiler's log names
the part and the line inside it (:func:`format_log` turns it back into file names).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from fourtex.io.atomic import atomic_write

__all__ = ["LIBRARY_FILES", "PASS_FILES", "SHADER_FILES", "shader_source", "layout_version", "Assembled",
           "assemble", "format_log", "write_shaders", "VERSIONS"]

#: Shaders an engine includes.
LIBRARY_FILES = ("fourtex_fourier.glsl", "fourtex_trilinear.glsl", "fourtex_spline.glsl")
#: fourtex's deferred-texturing pass (also examples of using the libraries).
PASS_FILES = ("fullscreen.vert", "deferred_fourier.frag", "deferred_box.frag", "deferred_spline.frag")
SHADER_FILES = LIBRARY_FILES + PASS_FILES

#: ``#version`` lines: OpenGL 4.5 core, and OpenGL ES 3.0 (the same sources compile as both).
VERSIONS = {"450": "#version 450 core", "es300": "#version 300 es"}


def _folder():
    return resources.files("fourtex.gpu").joinpath("shaders")


def shader_source(name: str) -> str:
    """The text of a shipped shader file (ValueError for an unknown name)."""
    if name not in SHADER_FILES:
        raise ValueError(f"unknown shader {name!r}; shipped: {', '.join(SHADER_FILES)}")
    return _folder().joinpath(name).read_text(encoding="utf-8")


def layout_version() -> int:
    """The bundle layout version the shaders read (``FOURTEX_LAYOUT_VERSION`` in fourtex_fourier.glsl)."""
    m = re.search(r"^#define FOURTEX_LAYOUT_VERSION (\d+)\s*$", shader_source("fourtex_fourier.glsl"), re.M)
    if m is None:
        raise RuntimeError("fourtex_fourier.glsl does not define FOURTEX_LAYOUT_VERSION")
    return int(m.group(1))


@dataclass(frozen=True)
class Assembled:
    """One shader stage's source and the parts it was made of (part ``i`` is source string ``i + 1``)."""

    source: str
    parts: tuple


def assemble(parts, *, version: str = "450", defines: dict | None = None) -> Assembled:
    """Concatenate shipped shader files into one compilable stage.

    Parameters
    ----------
    parts : sequence of str
        File names from :data:`SHADER_FILES`, in order (libraries before the main file).
    version : {"450", "es300"}
        Which ``#version`` line to put first.
    defines : dict, optional
        ``NAME -> value`` written as ``#define NAME value`` before the parts (value
        None: ``#define NAME``).
    """
    if version not in VERSIONS:
        raise ValueError(f"version must be one of {', '.join(VERSIONS)}, got {version!r}")
    lines = [VERSIONS[version]]
    for k, v in (defines or {}).items():
        if not re.fullmatch(r"[A-Za-z_]\w*", str(k)):
            raise ValueError(f"bad define name {k!r}")
        lines.append(f"#define {k}" + ("" if v is None else f" {v}"))
    for i, name in enumerate(parts, 1):
        lines.append(f"#line 1 {i}")
        lines.append(shader_source(name).rstrip("\n"))
    return Assembled("\n".join(lines) + "\n", tuple(parts))


# "0:12(3): error" (Mesa), "0(12) : error" (NVIDIA), "ERROR: 0:12:" (AMD, glslang).
_LOC = re.compile(r"(?<![\w.])(\d+)(?::|\()(\d+)(?:\(\d+\))?\)?")


def format_log(log: str, stage: Assembled, *, context: int = 1) -> str:
    """A compiler log with every ``part:line`` location turned into ``file:line`` and the source line shown.

    Locations are the ``#line 1 <i>`` strings of :func:`assemble`; string 0 (the
    version and defines) is named ``<preamble>``.
    """
    texts = {i: shader_source(name).splitlines() for i, name in enumerate(stage.parts, 1)}
    names = {i: name for i, name in enumerate(stage.parts, 1)}
    out = []
    for raw in log.strip().splitlines():
        m = _LOC.search(raw)
        if not m or int(m.group(1)) not in names:
            out.append(raw)
            continue
        part, line = int(m.group(1)), int(m.group(2))
        out.append(f"{names[part]}:{line}: {raw[m.end():].lstrip(' :')}")
        src = texts[part]
        for n in range(max(1, line - context), min(len(src), line + context) + 1):
            out.append(f"  {'>' if n == line else ' '}{n:5d} | {src[n - 1]}")
    return "\n".join(out)


def write_shaders(out_dir) -> list[Path]:
    """Write every shipped shader file into ``out_dir`` (created if needed), each atomically."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for name in SHADER_FILES:
        atomic_write(out / name, shader_source(name))
        written.append(out / name)
    return written
