"""fourtex: Fourier texture filtering and Super Bump Mapping toolchain."""

__version__ = "0.2.0"

from fourtex.errors import FourtexError  # noqa: E402

__all__ = ["__version__", "FourtexError"]


def load_bundle(path):
    """Read a ``.ftex`` bundle: see :func:`fourtex.bundle.load_bundle`."""
    from fourtex.bundle import load_bundle as _load

    return _load(path)


def preprocess_image(image, **params):
    """Pre-process an array in memory: see :func:`fourtex.pipeline.preprocess_image`."""
    from fourtex.pipeline import preprocess_image as _pre

    return _pre(image, **params)


def load_sbm(path):
    """Read an SBM file: see :func:`fourtex.sbmfile.load_sbm`."""
    from fourtex.sbmfile import load_sbm as _load

    return _load(path)


__all__ += ["load_bundle", "preprocess_image", "load_sbm"]
