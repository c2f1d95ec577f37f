"""fourtex: Fourier texture filtering and Super Bump Mapping toolchain.

The public API at the top level:

* :func:`load_bundle` -- read a ``.ftex`` bundle (:mod:`fourtex.formats.bundle`);
* :func:`preprocess_image` -- pre-process an array in memory (:mod:`fourtex.preprocess.pipeline`);
* :func:`load_sbm` -- read an SBM file (:mod:`fourtex.formats.sbmfile`);
* :class:`FourtexError` -- the one error type for bad input.

The three functions are imported on first use (PEP 562), so that ``import fourtex``
-- which every command and every batch worker does -- stays cheap.
"""

__version__ = "0.2.0"

from typing import TYPE_CHECKING

from fourtex.core.errors import FourtexError

if TYPE_CHECKING:  # the lazy names, typed for type checkers (fourtex ships py.typed)
    from fourtex.formats.bundle import load_bundle
    from fourtex.formats.sbmfile import load_sbm
    from fourtex.preprocess.pipeline import preprocess_image

_LAZY = {
    "load_bundle": ("fourtex.formats.bundle", "load_bundle"),
    "preprocess_image": ("fourtex.preprocess.pipeline", "preprocess_image"),
    "load_sbm": ("fourtex.formats.sbmfile", "load_sbm"),
}

__all__ = ["__version__", "FourtexError", "load_bundle", "preprocess_image", "load_sbm"]


def __getattr__(name: str) -> object:
    if name in _LAZY:
        import importlib  # deferred: the public API loads its module on first use (see above)

        module, attr = _LAZY[name]
        return getattr(importlib.import_module(module), attr)
    raise AttributeError(f"module 'fourtex' has no attribute {name!r}")
