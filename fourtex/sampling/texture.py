"""A texture as the samplers see it: level-0 texels plus lazily built pyramids.

Every filter takes a :class:`Texture`. The conventional (box) pyramid is built on
first use by :func:`fourtex.preprocess.boxpyramid.box_pyramid`; the Fourier data (harsh
pyramid and frequency sets) comes from a bundle on disk or is pre-processed in
memory by :func:`fourtex.preprocess.pipeline.preprocess_image` with the requested parameters.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from fourtex.core.params import PreprocessParams
from fourtex.core.validate import texture_array
from fourtex.preprocess.boxpyramid import box_pyramid
from fourtex.preprocess.pipeline import preprocess_image


@dataclass
class Texture:
    """Level-0 texels and caches of derived data.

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
    _box: list | None = field(default=None, repr=False)
    _fourier_cache: dict = field(default_factory=dict, repr=False)

    def __post_init__(self):

        self.pixels = texture_array(self.pixels, name="texture", finite=False)
        nch = self.pixels.shape[2]
        if self.alpha_channel is None:
            self.alpha_channel = nch - 1 if nch in (2, 4) else -1
        elif self.alpha_channel not in (-1, nch - 1):
            raise ValueError(f"alpha_channel must be -1 or the last of {nch} channels, got {self.alpha_channel}")

    @property
    def height(self) -> int:
        return self.pixels.shape[0]

    @property
    def width(self) -> int:
        return self.pixels.shape[1]

    @property
    def channels(self) -> int:
        return self.pixels.shape[2]

    @property
    def colour_channels(self) -> int:
        """Channels that are not alpha."""
        return self.channels - (self.alpha_channel >= 0)

    def box_levels(self) -> list[np.ndarray]:
        """The conventional box-filtered MIP pyramid, level 0 first (cached)."""
        if self._box is None:

            self._box = box_pyramid(self.pixels)
        return self._box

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
        if key not in self._fourier_cache:
            if self.bundle is not None and _bundle_matches(self.bundle, key, params):
                self._fourier_cache[key] = self.bundle
            else:
                self._fourier_cache[key] = preprocess_image(self.pixels, params=key)
        return self._fourier_cache[key]


def _bundle_matches(bundle, wanted: PreprocessParams, given: dict) -> bool:
    """Whether the bundle was made with every parameter the caller gave explicitly."""
    return all(getattr(bundle.params, k) == getattr(wanted, k) for k in given)
