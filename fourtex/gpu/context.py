"""A headless OpenGL context for the GL filters: made once per process, or the reason it cannot be.

:func:`gl_context` returns the process's context (EGL, no display server: on this
project's machines Mesa's llvmpipe, on a machine with a GPU the vendor's driver). When
none can be made -- moderngl missing, no EGL, no OpenGL 4.5 -- it raises
:class:`GLUnavailable` with a one-line reason, remembered so later calls fail at once.
:func:`build_program` compiles fourtex's shaders and raises
:class:`ShaderBuildError` with the compiler's log, every location turned into the
shader file and line (:func:`fourtex.gpu.source.format_log`).
"""

from __future__ import annotations

from dataclasses import dataclass

from fourtex.gpu.source import Assembled, assemble, format_log

__all__ = ["GLUnavailable", "ShaderBuildError", "GLInfo", "gl_context", "gl_info", "probe", "build_program",
           "reset_context", "context_cache", "REQUIRED_GL", "INSTALL_HINT"]

#: OpenGL version the shaders need (4.5 core: texelFetch on every level, fma, precise).
REQUIRED_GL = 450
INSTALL_HINT = "pip install 'fourtex[gpu]'"


class GLUnavailable(RuntimeError):
    """No OpenGL context can be made; the message is one line saying why."""


class ShaderBuildError(RuntimeError):
    """A shader failed to compile or link; the message holds the log with file names and line numbers."""


@dataclass(frozen=True)
class GLInfo:
    """What the context runs on: ``renderer`` (e.g. ``llvmpipe (LLVM 15.0.6, 256 bits)``), ``version``, ``vendor``."""

    renderer: str
    version: str
    vendor: str
    max_anisotropy: float
    max_texture_size: int

    def __str__(self) -> str:
        return f"{self.renderer} ({self.version})"


_STATE: dict = {}


def _create():
    try:
        import moderngl  # deferred: the optional extra fourtex[gpu]; only the GL filters need it
    except ImportError:
        raise GLUnavailable(f"no OpenGL context: moderngl is not installed ({INSTALL_HINT})") from None
    errors = []
    for kwargs in ({"backend": "egl"}, {}):
        try:
            return moderngl.create_standalone_context(require=REQUIRED_GL, **kwargs)
        except Exception as e:  # noqa: BLE001 - moderngl raises plain Exceptions for every backend problem
            errors.append(f"{kwargs.get('backend', 'default')}: {' '.join(str(e).split())}")
    raise GLUnavailable("no OpenGL context: " + "; ".join(errors))


def gl_context():
    """The process's moderngl context (created on first call).

    Raises
    ------
    GLUnavailable
        None can be made; the one-line reason is remembered and raised again.
    """
    if "ctx" not in _STATE:
        if "error" in _STATE:
            raise GLUnavailable(_STATE["error"])
        try:
            _STATE["ctx"] = _create()
        except GLUnavailable as e:
            _STATE["error"] = str(e)
            raise
    return _STATE["ctx"]


def gl_info() -> GLInfo:
    """Renderer, version and vendor strings of :func:`gl_context` (raises :class:`GLUnavailable`)."""
    ctx = gl_context()
    info = ctx.info
    return GLInfo(str(info.get("GL_RENDERER", "?")), str(info.get("GL_VERSION", "?")),
                  str(info.get("GL_VENDOR", "?")), float(getattr(ctx, "max_anisotropy", 1.0)),
                  int(info.get("GL_MAX_TEXTURE_SIZE", 0)))


def probe() -> tuple[GLInfo | None, str]:
    """``(info, "")`` when a context can be made, else ``(None, reason)``; never raises."""
    try:
        return gl_info(), ""
    except GLUnavailable as e:
        return None, str(e)


def context_cache() -> dict:
    """A dict for GL objects that live as long as the current context (emptied by :func:`reset_context`)."""
    gl_context()
    return _STATE.setdefault("objects", {})


def reset_context() -> None:
    """Forget the context (or the remembered failure); the next :func:`gl_context` tries again."""
    ctx = _STATE.pop("ctx", None)
    _STATE.clear()
    if ctx is not None:
        ctx.release()


def build_program(vertex: Assembled | tuple, fragment: Assembled | tuple, *, version: str = "450",
                  defines: dict | None = None):
    """Compile and link a program from shipped shader files, cached per context.

    ``vertex`` and ``fragment`` are :class:`~fourtex.gpu.source.Assembled` stages or
    tuples of file names (assembled with ``version`` and ``defines``).

    Raises
    ------
    ShaderBuildError
        Compilation or linking failed: the message is the driver's log with each
        location given as ``file:line`` and the offending source line.
    GLUnavailable
        No context.
    """
    ctx = gl_context()
    stages = [s if isinstance(s, Assembled) else assemble(s, version=version, defines=defines)
              for s in (vertex, fragment)]
    cache = _STATE.setdefault("programs", {})
    key = (stages[0].source, stages[1].source)
    if key not in cache:
        try:
            cache[key] = ctx.program(vertex_shader=stages[0].source, fragment_shader=stages[1].source)
        except Exception as e:  # noqa: BLE001 - moderngl.Error carries the GLSL log as its message
            raise ShaderBuildError(_explain(str(e), stages)) from None
    return cache[key]


def _explain(log: str, stages) -> str:
    """moderngl's message names the failing stage ("vertex_shader" / "fragment_shader") or linking."""
    which = 0 if "vertex_shader" in log else 1
    stage = stages[which]
    kind = "link" if "Linker" in log or "link" in log.split("\n", 1)[0].lower() else "compile"
    head = f"GLSL {kind} failed ({' + '.join(stage.parts)}):"
    body = "\n".join(ln for ln in log.splitlines() if ln.strip() and set(ln.strip()) != {"="}
                     and ln.strip() not in ("vertex_shader", "fragment_shader")
                     and not ln.startswith("GLSL Compiler failed") and not ln.startswith("GLSL Linker failed"))
    return head + "\n" + format_log(body, stage)
