"""Stage parameters: one frozen, hashable dataclass per stage that validates, keys caches and feeds the CLI.

:class:`PreprocessParams` (``fourtex preprocess``) and :class:`SBMParams` (Super Bump
Mapping learning). Files record them (bundle manifests, SBM headers), so they live
at the bottom of the package; no heavy imports, so the CLI builds its options cheaply.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace
from typing import ClassVar

METHODS = ("fft", "direct")
RANKS = ("footprint", "magnitude")

#: Largest fixed number of SBM exemplars per texel (the thesis's hardware went to 32;
#: learning cost grows with k^2 per visit because of the neighbourhood update).
MAX_VECTORS = 256
#: Default SBM learning-cycle cap per texel and learning-set cap per block.
DEFAULT_MAX_CYCLES = 100
DEFAULT_MAX_SAMPLES = 1024


def _int(value, name: str, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or int(value) != value or value < low:
        raise ValueError(f"{name} must be an integer >= {low}, got {value!r}")
    return int(value)


@dataclass(frozen=True)
class PreprocessParams:
    """Every parameter of ``fourtex preprocess`` (docs/design.md §3-§5).

    Attributes
    ----------
    dft : {"fft", "direct"}
        Spectrum method: scipy FFT, or the exact matrix DFT (for verification).
    harshness : float in (0, 1]
        ``c``: level L keeps ``|k| < c * size_L / 2``.
    fourier_from_level : int >= 0
        Hybrid level K: levels below keep their full band and get no frequency sets.
    angles : int >= 1
        Footprint angle sectors over [0, 180) degrees.
    frequencies : int >= 1 or None
        Frequencies kept per bin; None keeps every candidate ("all").
    rank : {"footprint", "magnitude"}
        Candidate ranking: amplitude times footprint attenuation, or amplitude.
    sigma : float > 0
        Gaussian pixel filter in pixels (for the footprint ranking).

    Raises
    ------
    ValueError
        On construction, for any value out of range (the message names it).
    """

    dft: str = "fft"
    harshness: float = 0.8
    fourier_from_level: int = 1
    angles: int = 4
    frequencies: int | None = 64
    rank: str = "footprint"
    sigma: float = 0.5

    #: Allowed values of the string parameters (the CLI's choices).
    CHOICES: ClassVar[dict] = {"dft": METHODS, "rank": RANKS}

    def __post_init__(self):
        def put(name, value):
            object.__setattr__(self, name, value)

        if self.dft not in METHODS:
            raise ValueError(f"dft must be one of {METHODS}, got {self.dft!r}")
        if self.rank not in RANKS:
            raise ValueError(f"rank must be 'footprint' or 'magnitude', got {self.rank!r}")
        h = self.harshness
        if isinstance(h, bool) or not isinstance(h, (int, float)) or not 0.0 < float(h) <= 1.0:
            raise ValueError(f"harshness must be in (0, 1], got {h}")
        put("harshness", float(h))
        put("fourier_from_level", _int(self.fourier_from_level, "fourier_from_level", 0))
        put("angles", _int(self.angles, "angles", 1))
        f = self.frequencies
        if f in ("all", None):
            put("frequencies", None)
        else:
            if isinstance(f, bool) or not isinstance(f, (int, float)) or int(f) != f or f < 1:
                raise ValueError(f"frequencies must be an integer >= 1 or 'all', got {f!r}")
            put("frequencies", int(f))
        s = self.sigma
        if isinstance(s, bool) or not isinstance(s, (int, float)) or not (math.isfinite(s) and s > 0):
            raise ValueError(f"sigma must be > 0, got {s}")
        put("sigma", float(s))

    @classmethod
    def from_dict(cls, params: dict | None = None, **overrides) -> "PreprocessParams":
        """From a mapping (a manifest's ``params``, a CLI's options) plus keyword overrides.

        Raises ValueError naming unknown keys.
        """
        merged = {**(params or {}), **overrides}
        unknown = set(merged) - {f.name for f in fields(cls)}
        if unknown:
            raise ValueError(f"unknown pre-processing parameter(s): {', '.join(sorted(unknown))}")
        return cls(**merged)

    def replace(self, **changes) -> "PreprocessParams":
        """A copy with some parameters changed (validated)."""
        return replace(self, **changes)

    def to_dict(self) -> dict:
        """JSON form, as manifests store it (``frequencies`` None is written ``"all"``)."""
        d = asdict(self)
        d["frequencies"] = "all" if d["frequencies"] is None else d["frequencies"]
        return d


#: The defaults, as the CLI shows them.
DEFAULTS = PreprocessParams()


@dataclass(frozen=True)
class SBMParams:
    """Parameters of Super Bump Mapping learning (docs/design.md §10).

    Attributes
    ----------
    vectors : "auto" or int in 1..MAX_VECTORS
        Exemplars per texel: ``auto`` = level + 1 (thesis table 29), or a fixed k.
    seed : int in [0, 2^64)
        Seeds every texel's generator together with its level and index.
    max_cycles : int >= 1
        Learning-cycle cap per texel.
    max_samples : int >= MAX_VECTORS
        Learning-set cap per block; larger blocks learn on a seeded sample.
    alpha, alpha_decay : float in (0, 1)
        Initial learning rate and its factor when the quantisation error stalls.
    neighbourhood : float in [0, 1)
        Strength of the neighbourhood update (0 disables it).
    """

    vectors: str | int = "auto"
    seed: int = 0
    max_cycles: int = DEFAULT_MAX_CYCLES
    max_samples: int = DEFAULT_MAX_SAMPLES
    alpha: float = 0.25
    alpha_decay: float = 0.5
    neighbourhood: float = 0.1

    def __post_init__(self):
        def put(name, value):
            object.__setattr__(self, name, value)

        v = self.vectors
        if isinstance(v, str) and v.strip().lower() == "auto":
            put("vectors", "auto")
        elif not _is_integer(v):
            raise ValueError(f"vectors must be 'auto' or an integer, got {v!r}")
        elif not 1 <= int(v) <= MAX_VECTORS:
            raise ValueError(f"vectors must be in 1..{MAX_VECTORS}, got {v}")
        else:
            put("vectors", int(v))
        if not _is_integer(self.seed) or not 0 <= int(self.seed) < 2**64:
            raise ValueError(f"seed must be an integer in [0, 2^64), got {self.seed!r}")
        put("seed", int(self.seed))
        if not _is_integer(self.max_cycles) or self.max_cycles < 1:
            raise ValueError(f"max_cycles must be an integer >= 1, got {self.max_cycles!r}")
        put("max_cycles", int(self.max_cycles))
        if not _is_integer(self.max_samples) or self.max_samples < MAX_VECTORS:
            raise ValueError(f"max_samples must be an integer >= {MAX_VECTORS}, got {self.max_samples!r}")
        put("max_samples", int(self.max_samples))
        for name, lo, lo_open in (("alpha", 0.0, True), ("alpha_decay", 0.0, True), ("neighbourhood", 0.0, False)):
            x = getattr(self, name)
            if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
                raise ValueError(f"{name} must be a finite number, got {x!r}")
            if not ((x > lo) if lo_open else (x >= lo)) or not x < 1.0:
                raise ValueError(f"{name} must be in {'(' if lo_open else '['}0, 1), got {x}")
            put(name, float(x))

    @classmethod
    def from_dict(cls, params: dict | None = None, **overrides) -> "SBMParams":
        """From a mapping plus keyword overrides; ValueError naming unknown keys."""
        merged = {**(params or {}), **overrides}
        unknown = set(merged) - {f.name for f in fields(cls)}
        if unknown:
            raise ValueError(f"unknown SBM parameter(s): {', '.join(sorted(unknown))}")
        return cls(**merged)

    def replace(self, **changes) -> "SBMParams":
        """A copy with some parameters changed (validated)."""
        return replace(self, **changes)

    def to_dict(self) -> dict:
        """JSON form, as SBM headers store it."""
        return asdict(self)

    def k_for_level(self, level: int) -> int:
        """Requested exemplars at ``level``: 1 at level 0, ``L + 1`` for ``auto``, else ``vectors``."""
        if level == 0:
            return 1
        return level + 1 if self.vectors == "auto" else int(self.vectors)


def _is_integer(x) -> bool:
    return not isinstance(x, bool) and (isinstance(x, int) or (hasattr(x, "dtype") and x.dtype.kind in "iu"))
