"""A texture as the samplers see it: level-0 texels plus an explicit cache of what filters derive from them.

Every filter takes a :class:`Texture`. The conventional (box) pyramid is built on
first use by :func:`fourtex.preprocess.boxpyramid.box_pyramid`; the Fourier data (harsh
pyramid and frequency sets) comes from a bundle on disk or is pre-processed in
memory by :func:`fourtex.preprocess.pipeline.preprocess_image` with the requested parameters.
Filters keep what they derive (packed pyramids, spectra, GPU uploads) in
:meth:`Texture.derived`, keyed by what selects it (a dtype, a
:class:`~fourtex.core.params.PreprocessParams`, an options object); assigning new
``pixels`` or a new ``bundle`` drops it all.
"""

from __future__ import annotations

from collections.abc import Callable, Hashable
from dataclasses import dataclass, field
from typing import Any, TypeVar

import numpy as np

from fourtex.core.params import PreprocessParams
from fourtex.core.validate import texture_array
from fourtex.preprocess.boxpyramid import box_pyramid
from fourtex.preprocess.pipeline import preprocess_image

__all__ = ["Texture"]

T = TypeVar("T")


@dataclass
class Texture:
    """Level-0 texels and a cache of derived data.

    Attributes
    ----------
    pixels : ndarray, shape (H, W, C), float64
        Linear-light texels, colour premultiplied by alpha.
    name : str
        Where the texture came from (a path or a label), for messages.
    bundle : object, optional
        A loaded bundle (:class:`fourtex.formats.bundle.Bundle`) or in-memory
        :class:`fourtex.preprocess.pipeline.PreprocessResult` with the harsh pyramid and sets.
    alpha_channel : int, optional
        Index of alpha, which is the last channel, or -1 for none (docs/formats.md,
        "Channel layouts": a ``U, V`` or ``R, G, B, Z`` texture has none). Default: the
        convention of arrays without a recorded alpha, the last of 2 or 4 channels.
    """

    pixels: np.ndarray
    name: str = "<array>"
    bundle: Any = None
    alpha_channel: int | None = None
    _derived: dict = field(default_factory=dict, repr=False, compare=False)

    def __post_init__(self) -> None:
        self.pixels = texture_array(self.pixels, name="texture", finite=False)
        nch = self.pixels.shape[2]
        if self.alpha_channel is None:
            self.alpha_channel = nch - 1 if nch in (2, 4) else -1
        elif self.alpha_channel not in (-1, nch - 1):
            raise ValueError(f"alpha_channel must be -1 or the last of {nch} channels, got {self.alpha_channel}")

    def __setattr__(self, name: str, value) -> None:
        super().__setattr__(name, value)
        if name in ("pixels", "bundle") and "_derived" in self.__dict__:
            self._derived.clear()  # everything cached was derived from the old texels or bundle

    @property
    def height(self) -> int:
        return self.pixels.shape[0]

    @property
    def width(self) -> int:
        return self.pixels.shape[1]

    @property
    def channels(self) -> int:
        return self.pixels.shape[2]

    def derived(self, key: Hashable, build: Callable[[], T], *, stale: Callable[[T], bool] | None = None) -> T:
        """The value cached under ``key``, built by ``build()`` on first use.

        Parameters
        ----------
        key : hashable
            A tuple starting with a kind (``("packed-box", "<f8", 4)``), then what
            selects the value: dtypes, parameter or options objects.
        build : callable
            Makes the value.
        stale : callable, optional
            ``stale(value) -> bool``: rebuild a cached value it rejects (a GPU upload
            made on another context).
        """
        hit = self._derived.get(key, _MISSING)
        if hit is _MISSING or (stale is not None and stale(hit)):
            hit = build()
            self._derived[key] = hit
        return hit

    def forget(self, kind: str | None = None) -> None:
        """Drop the cached values of one kind (the first element of their key), or all of them."""
        if kind is None:
            self._derived.clear()
            return
        for key in [k for k in self._derived if isinstance(k, tuple) and k and k[0] == kind]:
            del self._derived[key]

    @property
    def colour_channels(self) -> int:
        """Channels that are not alpha."""
        return self.channels - (self.alpha_channel >= 0)

    def box_levels(self) -> list[np.ndarray]:
        """The conventional box-filtered MIP pyramid, level 0 first (cached)."""
        return self.derived(("box",), lambda: box_pyramid(self.pixels))

    def fourier(self, **params):
        """Harsh pyramid and frequency sets for these pre-processing parameters.

        ``params`` are :class:`~fourtex.core.params.PreprocessParams` fields; the rest
        take their defaults. With no parameters and a bundle attached, the bundle is
        returned; a bundle is also used when every given parameter matches it.
        Otherwise the texture is pre-processed in memory, cached per parameter set.
        """
        if not params and self.bundle is not None:
            return self.bundle
        key = PreprocessParams.from_dict(params)

        def build():
            if self.bundle is not None and _bundle_matches(self.bundle, key, params):
                return self.bundle
            return preprocess_image(self.pixels, params=key)

        return self.derived(("fourier", key), build)


_MISSING = object()


def _bundle_matches(bundle, wanted: PreprocessParams, given: dict) -> bool:
    """Whether the bundle was made with every parameter the caller gave explicitly."""
    return all(getattr(bundle.params, k) == getattr(wanted, k) for k in given)
