"""Every shader ``fourtex shader`` writes, and every GLSL example in the docs, compiles under glslang (issue 22).

The cases are generated from ``fourtex.gpu.source``'s file lists, so a shader added to
them (the spline scheme's ``fourtex_spline.glsl``, ``deferred_spline.frag``) is covered
without editing this file:

- each library, alone and all together, for OpenGL 4.5, OpenGL ES 3.0 and Vulkan (``-V``),
  followed by a minimal ``main``;
- each pass file, after the libraries its first line says to include first, for OpenGL 4.5
  and ES 3.0 (the pass is OpenGL's: docs/gpu.md), once plain and once with each macro it
  tests with ``#ifdef``;
- each complete ```` ```glsl ```` example of docs/ (it has a ``#version`` line) as written,
  with glslang resolving its ``#include`` in the folder ``fourtex shader`` wrote (Vulkan,
  and OpenGL with ``-l``), and as an OpenGL driver gets it, the library pasted in place of
  the ``#extension``/``#include`` lines; every other ```` ```glsl ```` block is a signature
  whose function a library declares.
"""

import re
import subprocess

import pytest

from fourtex.gpu.source import LIBRARY_FILES, PASS_FILES, SHADER_FILES, assemble, shader_source, write_shaders
from helpers import ROOT, glslang_or_skip

#: target -> (``assemble`` version, glslangValidator arguments before the file).
TARGETS = {"gl450": ("450", []), "es300": ("es300", []), "vulkan": ("450", ["-V", "-o", "/dev/null"])}
#: What follows a library alone: a fragment shader that uses nothing of it (glslang still checks every body).
MINIMAL_MAIN = "layout(location = 0) out vec4 ftx_test_out;\nvoid main()\n{\n    ftx_test_out = vec4(0.0);\n}\n"
_INCLUDE_FIRST = re.compile(r"\(include ((?:\S+\.glsl(?:,? (?:and )?)?)+) first\)")
_GLSL_BLOCK = re.compile(r"^```glsl\n(.*?)^```", re.S | re.M)


def compile_glsl(tmp_path, name: str, text: str, args=()) -> None:
    """Write ``text`` as ``tmp_path/name`` (the extension names the stage) and compile it; fail with glslang's log."""
    path = tmp_path / name
    path.write_text(text)
    r = subprocess.run([glslang_or_skip(), *args, str(path)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, f"{name} ({' '.join(args) or 'OpenGL'}):\n{r.stdout}{r.stderr}\n--- source ---\n{text}"


def libraries_of(pass_file: str) -> tuple:
    """The libraries a pass file's first line says to include first ("(include x.glsl first)")."""
    first = shader_source(pass_file).splitlines()[0]
    m = _INCLUDE_FIRST.search(first)
    return tuple(re.findall(r"\S+\.glsl", m.group(1))) if m else ()


def variants_of(pass_file: str) -> list:
    """``{}`` and one ``{MACRO: None}`` per macro the pass file itself tests with ``#ifdef``/``#if defined``."""
    text = shader_source(pass_file)
    macros = sorted(set(re.findall(r"^\s*#\s*(?:ifdef|ifndef)\s+(\w+)", text, re.M))
                    | set(re.findall(r"defined\s*\(?\s*(\w+)", text)))
    return [{}] + [{m: None} for m in macros if not m.startswith("GL_")]


def docs_examples() -> list:
    """``(page name, index, text)`` of every ```` ```glsl ```` block in docs/ and the README."""
    pages = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
    return [(p.name, i, m.group(1)) for p in pages for i, m in enumerate(_GLSL_BLOCK.finditer(p.read_text()))]


def test_the_lists_cover_every_shipped_file():
    folder = ROOT / "fourtex" / "gpu" / "shaders"
    shipped = {p.name for p in folder.iterdir() if p.suffix in (".glsl", ".vert", ".frag")}
    assert shipped == set(SHADER_FILES)
    for name in PASS_FILES:
        if name.endswith(".frag"):  # every fragment pass calls a library, and says which
            assert libraries_of(name) and set(libraries_of(name)) <= set(LIBRARY_FILES), name


@pytest.mark.parametrize("target", sorted(TARGETS))
@pytest.mark.parametrize("library", [*LIBRARY_FILES, "all"])
def test_library_compiles(tmp_path, library, target):
    version, args = TARGETS[target]
    parts = LIBRARY_FILES if library == "all" else (library,)
    compile_glsl(tmp_path, "library.frag", assemble(parts, version=version).source + MINIMAL_MAIN, args)


@pytest.mark.parametrize("target", ["gl450", "es300"])
@pytest.mark.parametrize("pass_file", PASS_FILES)
def test_pass_compiles(tmp_path, pass_file, target):
    version, args = TARGETS[target]
    stage = pass_file.rsplit(".", 1)[1]
    for defines in variants_of(pass_file):
        text = assemble((*libraries_of(pass_file), pass_file), version=version, defines=defines).source
        compile_glsl(tmp_path, f"pass.{stage}", text, args)


@pytest.mark.parametrize("page, index, text", docs_examples(), ids=lambda v: str(v)[:24])
def test_docs_glsl_example(tmp_path, page, index, text):
    if "#version" not in text:  # a signature: a library declares the function
        names = re.findall(r"^\s*\w+\s+(\w+)\s*\(", text, re.M)
        assert names, f"{page} block {index} is neither a shader nor a signature"
        libraries = "\n".join(shader_source(n) for n in LIBRARY_FILES)
        for name in names:
            declared = re.search(rf"^\s*(?:highp\s+)?\w+\s+{name}\s*\(", libraries, re.M)
            assert declared, f"{page}: no library declares {name}"
        return
    stage = "vert" if "gl_Position" in text else "frag"
    write_shaders(tmp_path)  # the folder `fourtex shader -o` writes: the example's #include resolves there
    compile_glsl(tmp_path, f"example.{stage}", text, ["-V", "-o", "/dev/null"])
    compile_glsl(tmp_path, f"example.{stage}", text, ["-l"])
    # What an OpenGL driver compiles: the library pasted where the example includes it.
    pasted = re.sub(r"^#extension GL_GOOGLE_include_directive.*\n", "", text, flags=re.M)
    pasted, n = re.subn(r'^#include "([^"]+)".*$', lambda m: shader_source(m.group(1)), pasted, flags=re.M)
    assert n >= 1, f"{page} block {index} includes no library"
    compile_glsl(tmp_path, f"pasted.{stage}", pasted)
    compile_glsl(tmp_path, f"pasted.{stage}", pasted, ["-V", "-o", "/dev/null"])
