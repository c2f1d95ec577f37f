"""Stage parameters: one frozen, hashable dataclass per stage that validates, keys caches and feeds the CLI.

:class:`PreprocessParams` (``fourtex preprocess``) and :class:`SBMParams` (Super Bump
Mapping learning). Files record them (bundle manifests, SBM headers), so they live
at the bottom of the package; no heavy imports, so the CLI builds its options cheaply.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace
from typing import ClassVar

from fourtex.core.constants import SPLINE_ELONGATIONS
from fourtex.core.levels import level_sizes
from fourtex.core.limits import MAX_STORED_ENTRIES, PREPROCESS_BYTES_PER_PIXEL, available_memory

METHODS = ("fft", "direct")
RANKS = ("footprint", "magnitude")
#: Fourier schemes (docs/spline.md): the thesis's harsh pyramid with fixed-size sets, or the
#: B-spline base with residual-ranked sets sized to a memory budget.
SCHEMES = ("thesis", "spline")
#: Spline-scheme fields, with their bounds (docs/spline.md §5). "auto" picks a value per texture.
#: gamma: prefilter widths (standard deviations of gamma h / 2 texels; beyond 4 a level is
#: blurred past its own octave); lod_shift: 0 (the thesis's log2) to 2 octaves; budget:
#: memory multiple of base plus sets over the float32 texture (the base alone is 1.33x;
#: 16x is past any measured gain); probes along the major axis (1: isotropic base; each
#: costs 32 taps a lookup) and the elongation they take on.
SPLINE_FIELDS = ("gamma0", "gamma", "lod_shift", "budget", "terms", "probes", "anisotropy")
#: Fields only the thesis scheme reads (left out of a spline manifest).
THESIS_FIELDS = ("harshness", "fourier_from_level", "frequencies", "rank")
GAMMA_RANGE = (0.05, 4.0)
LOD_SHIFT_RANGE = (0.0, 2.0)
BUDGET_RANGE = (1.0, 16.0)
MAX_PROBES = 16
ANISOTROPY_RANGE = (1.0, 64.0)

# Bounds (docs/robustness.md): every value is checked against them when a parameter
# object is built, so the CLI refuses a bad option (exit 2) before any work.

#: Most footprint angle sectors: 64 sectors are 2.8 degrees wide, finer than the angle
#: of any footprint estimate; each sector adds a full set of bins (rows x frequencies),
#: and ranking cost grows with them (the issue's 10000 sectors took 75 s and 4.7 GB).
MAX_ANGLES = 64
#: Highest hybrid level K: a texture of MAX_SIDE = 2^20 texels a side has 21 levels.
MAX_FOURIER_FROM_LEVEL = 32
#: Gaussian pixel-filter sigma range, pixels: below 1/100 pixel the filter is a point
#: sample to float64 precision of the footprint scores; above 16 pixels it is no longer
#: a pixel filter (the footprint score of every candidate is below exp(-2 pi^2 16^2)).
SIGMA_RANGE = (0.01, 16.0)
#: Largest fixed number of SBM exemplars per texel (the thesis's hardware went to 32;
#: learning cost grows with k^2 per visit with a neighbourhood update).
MAX_VECTORS = 256
#: Default SBM learning-cycle cap per texel and learning-set cap per block. The set cap
#: was 1024 until issue 24: 256 changes the bump rows of both sample scenes' and a held-out
#: map's central 48² crops by less than their reference's noise floor (docs/choices.md,
#: "Issue 24") and makes learning blocks of 32 x 32 field samples and more 4x cheaper.
DEFAULT_MAX_CYCLES = 100
DEFAULT_MAX_SAMPLES = 256
#: Default strength of SBM's neighbourhood update: none (it was 0.1, the thesis's, until
#: issue 24: dragging the other exemplars toward each winner merged the grid's flat tiles
#: with its bevel ramps; without it, and with point masses, continuous learning beats
#: texel learning at k >= 8 on the grid and falls with k on the reeds; docs/choices.md,
#: "Issue 24").
DEFAULT_NEIGHBOURHOOD = 0.0
#: Highest SBM learning-cycle cap (learning converges in well under 100 cycles; each
#: cycle visits the whole learning set) and learning-set cap (2^24 normals per block).
MAX_CYCLES = 100_000
MAX_SAMPLES = 1 << 24
#: What SBM learns from (docs/bump-reference.md): the bilinear field on P x P sub-cells per
#: texel ("continuous", what the shade-averaging reference sees) or the texel centres.
LEARN_FROM = ("continuous", "texels")
#: Sub-cells per texel axis of the continuous field (measured: 4 vs 2 changes SBM's error by
#: < 1e-3 on the reeded frame; 1 is the texel centres), and the most allowed.
DEFAULT_LEARN_SUBSAMPLES = 4
MAX_LEARN_SUBSAMPLES = 16
#: Largest height-map scale (texels of displacement per unit height; SBM ``--height-scale``
#: and the scene's ``bump_scale``): beyond 1e6 every non-flat slope is vertical to float64
#: precision, and the squared slopes of a larger one can overflow.
MAX_HEIGHT_SCALE = 1e6
#: Radial bin width of ``fourtex spectrum``, cycles/texel: radial frequencies run to
#: sqrt(2)/2, so 1e-6 already gives 707,107 bins; above 1 there is one bin.
BIN_WIDTH_RANGE = (1e-6, 1.0)


def _int(value, name: str, low: int, high: int) -> int:
    if (isinstance(value, bool) or not isinstance(value, (int, float))
            or (isinstance(value, float) and (not math.isfinite(value) or int(value) != value))):
        raise ValueError(f"{name} must be an integer in {low}..{high}, got {_short(value)}")
    if not low <= value <= high:
        raise ValueError(f"{name} must be in {low}..{high}, got {_short(value)}")
    return int(value)


def _short(value) -> str:
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) > 10**30:
        return f"an integer of about {int(abs(value).bit_length() * 0.30103) + 1} digits"
    r = repr(value)
    return r if len(r) <= 40 else r[:37] + "..."


def _real(value, name: str, low: float, high: float, *, low_open: bool = False) -> float:
    """A finite real in ``[low, high]`` (``(low, high]`` with ``low_open``); ValueError naming it."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{name} must be a finite number, got {_short(value)}")
    try:
        value = float(value)
    except OverflowError:
        raise ValueError(f"{name} must be in [{low:g}, {high:g}], got {_short(value)}") from None
    if not math.isfinite(value):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    if not ((value > low) if low_open else (value >= low)) or not value <= high:
        raise ValueError(f"{name} must be in {'(' if low_open else '['}{low:g}, {high:g}], got {value!r}")
    return float(value)


def _real_or_auto(value, name: str, low: float, high: float):
    """``"auto"`` or a finite real in ``[low, high]``; ValueError naming it."""
    if isinstance(value, str):
        if value.strip().lower() == "auto":
            return "auto"
        raise ValueError(f"{name} must be 'auto' or a number in [{low:g}, {high:g}], got {_short(value)}")
    return _real(value, name, low, high)


def check_height_scale(value) -> float:
    """A height-map scale in [0, MAX_HEIGHT_SCALE]; ValueError otherwise."""
    return _real(value, "height_scale", 0.0, MAX_HEIGHT_SCALE)


def check_bin_width(value) -> float:
    """The radial bin width of ``fourtex spectrum`` within :data:`BIN_WIDTH_RANGE`; ValueError otherwise."""
    return _real(value, "bin_width", *BIN_WIDTH_RANGE)


class _Fields:
    """Validation of one field at a time (what the CLI's option types call)."""

    @classmethod
    def check(cls, name: str, value):
        """``value`` validated (and normalised) as field ``name``, the other fields at their defaults.

        Raises
        ------
        ValueError
            Naming the field, its bound and the value.
        """
        return getattr(cls(**{name: value}), name)


@dataclass(frozen=True)
class PreprocessParams(_Fields):
    """Every parameter of ``fourtex preprocess`` (docs/design.md §3-§5).

    Attributes
    ----------
    dft : {"fft", "direct"}
        Spectrum method: scipy FFT, or the exact matrix DFT (for verification).
    harshness : float in (0, 1]
        ``c``: level L keeps ``|k| < c * size_L / 2``.
    fourier_from_level : int in 0..MAX_FOURIER_FROM_LEVEL
        Hybrid level K: levels below keep their full band and get no frequency sets.
    angles : int in 1..MAX_ANGLES
        Footprint angle sectors over [0, 180) degrees.
    frequencies : int in 1..MAX_STORED_ENTRIES, or None
        Frequencies kept per bin; None keeps every candidate ("all").
    rank : {"footprint", "magnitude"}
        Candidate ranking: amplitude times footprint attenuation, or amplitude.
    sigma : float in SIGMA_RANGE
        Gaussian pixel filter in pixels (for the footprint ranking).
    scheme : {"thesis", "spline"}
        The Fourier scheme (docs/spline.md); the fields below apply to ``spline`` only
        and are left out of :meth:`to_dict` for ``thesis``.
    gamma0, gamma : float in GAMMA_RANGE, or "auto"
        Prefilter width of level 0 and of the other levels.
    lod_shift : float in LOD_SHIFT_RANGE, or "auto"
        Shift of the LOD map (1: level L serves footprints of 2^(L+1) texels).
    budget : float in BUDGET_RANGE, "auto", or None
        Memory multiple of base plus sets over the float32 texture; None ("all") keeps
        every entry that ``terms`` allows (verification on small textures).
    terms : int in 1..MAX_STORED_ENTRIES, or None
        Most entries a bin keeps (None: "all").
    probes : int in 1..MAX_PROBES
        Most probes along a footprint's major axis (1: an isotropic base).
    anisotropy : float in ANISOTROPY_RANGE
        Elongation the probes take on before the minor axis is widened.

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
    scheme: str = "thesis"
    gamma0: float | str = 0.95
    gamma: float | str = 1.4
    lod_shift: float | str = 0.5
    budget: float | str | None = "auto"
    terms: int | None = 128
    probes: int = 6
    anisotropy: float = 4.0

    #: Allowed values of the string parameters (the CLI's choices).
    CHOICES: ClassVar[dict] = {"dft": METHODS, "rank": RANKS, "scheme": SCHEMES}

    def __post_init__(self):
        def put(name, value):
            object.__setattr__(self, name, value)

        if self.dft not in METHODS:
            raise ValueError(f"dft must be one of {METHODS}, got {self.dft!r}")
        if self.rank not in RANKS:
            raise ValueError(f"rank must be 'footprint' or 'magnitude', got {self.rank!r}")
        put("harshness", _real(self.harshness, "harshness", 0.0, 1.0, low_open=True))
        put("fourier_from_level", _int(self.fourier_from_level, "fourier_from_level", 0, MAX_FOURIER_FROM_LEVEL))
        put("angles", _int(self.angles, "angles", 1, MAX_ANGLES))
        f = self.frequencies
        if f in ("all", None):
            put("frequencies", None)
        else:
            put("frequencies", _int(f, "frequencies", 1, MAX_STORED_ENTRIES))
        put("sigma", _real(self.sigma, "sigma", *SIGMA_RANGE))
        if self.scheme not in SCHEMES:
            raise ValueError(f"scheme must be one of {SCHEMES}, got {_short(self.scheme)}")
        for name, bounds in (("gamma0", GAMMA_RANGE), ("gamma", GAMMA_RANGE), ("lod_shift", LOD_SHIFT_RANGE)):
            put(name, _real_or_auto(getattr(self, name), name, *bounds))
        put("budget", None if self.budget in ("all", None) else _real_or_auto(self.budget, "budget", *BUDGET_RANGE))
        n = self.terms
        put("terms", None if n in ("all", None) else _int(n, "terms", 1, MAX_STORED_ENTRIES))
        put("probes", _int(self.probes, "probes", 1, MAX_PROBES))
        put("anisotropy", _real(self.anisotropy, "anisotropy", *ANISOTROPY_RANGE))

    @classmethod
    def from_dict(cls, params: dict | None = None, **overrides) -> PreprocessParams:
        """From a mapping (a manifest's ``params``, a CLI's options) plus keyword overrides.

        Raises ValueError naming unknown keys.
        """
        merged = {**(params or {}), **overrides}
        unknown = set(merged) - {f.name for f in fields(cls)}
        if unknown:
            raise ValueError(f"unknown pre-processing parameter(s): {', '.join(sorted(unknown))}")
        return cls(**merged)

    def replace(self, **changes) -> PreprocessParams:
        """A copy with some parameters changed (validated)."""
        return replace(self, **changes)

    @property
    def level0_is_source(self) -> bool:
        """Level 0 of the stored pyramid is the source itself: the thesis scheme with a hybrid level
        ``K >= 1`` (the spline scheme's level 0 is the source under its ``gamma0`` prefilter)."""
        return self.scheme == "thesis" and self.fourier_from_level >= 1

    def to_dict(self) -> dict:
        """JSON form, as manifests store it (``frequencies`` and ``terms`` None are written ``"all"``).

        Each scheme writes only the fields it reads: the thesis scheme leaves out
        ``scheme`` and the spline fields, so its manifests (and bundle identities) are
        what they were before the spline scheme existed.
        """
        d = asdict(self)
        d["frequencies"] = "all" if d["frequencies"] is None else d["frequencies"]
        d["terms"] = "all" if d["terms"] is None else d["terms"]
        d["budget"] = "all" if d["budget"] is None else d["budget"]
        for name in (("scheme",) + SPLINE_FIELDS if self.scheme == "thesis" else THESIS_FIELDS):
            del d[name]
        return d

    def estimate(self, width: int, height: int, channels: int) -> dict:
        """What pre-processing a ``width x height`` texture of ``channels`` costs, before doing it.

        Returns
        -------
        dict
            ``rows`` (bins), ``capacity`` (entries per bin, at most), ``entries``
            (rows x capacity; for the spline scheme also at most what its budget holds) and
            ``bytes``: the peak working set (texels, spectrum,
            pyramid: ``PREPROCESS_BYTES_PER_PIXEL`` per pixel) plus the sets (complex128
            coefficients and two int64 frequencies per entry and channel).
        """
        sizes = level_sizes(width, height)
        if self.scheme == "spline":  # bins (a, L, E) for every level; at most `terms` entries each
            rows = self.angles * len(sizes) * SPLINE_ELONGATIONS
        else:
            rows = self.angles * sum(level + 1 for level in range(self.fourier_from_level, len(sizes)))
        # One candidate per real cosine pair: the half spectrum less the mirrored halves of
        # its Hermitian columns (0, and W/2 for even W), as fourtex.preprocess.freqsets counts,
        # plus the second halves of the split Nyquist frequencies (docs/ground-truths.md):
        # column -W/2 with ky != 0, and row -H/2 with kx neither 0 nor -W/2.
        edge = 1 + (width % 2 == 0 and width > 1)
        candidates = height * (width // 2 + 1) - edge * (height - height // 2 - 1)
        candidates += (width % 2 == 0 and width > 1) * (height // 2)
        candidates += (height % 2 == 0 and height > 1) * ((width - 1) // 2)
        per_bin = self.terms if self.scheme == "spline" else self.frequencies
        capacity = candidates if per_bin is None else min(per_bin, candidates)
        entries = rows * capacity
        if self.scheme == "spline" and isinstance(self.budget, float):  # the budget bounds the sets' bytes
            tpf = -(-(2 + 2 * channels) // 4)
            entries = min(entries, int(self.budget * width * height * channels * 4 // (16 * tpf)))
        working = width * height * PREPROCESS_BYTES_PER_PIXEL
        return {"rows": rows, "capacity": capacity, "entries": entries,
                "bytes": working + entries * (16 * channels + 16)}

    def check_resources(self, width: int, height: int, channels: int) -> None:
        """Refuse (ValueError) a texture whose sets exceed MAX_STORED_ENTRIES or whose working set exceeds memory."""
        est = self.estimate(width, height, channels)
        if est["entries"] > MAX_STORED_ENTRIES:
            raise ValueError(f"storing {est['capacity']:,} frequencies in each of {est['rows']:,} bins of a "
                             f"{width}x{height} texture ({est['entries']:,} entries) exceeds {MAX_STORED_ENTRIES:,}; "
                             f"ask for fewer frequencies or angles ('all' is meant for verification on small "
                             f"textures)")
        budget = available_memory()  # under ulimit -v: what is left of it (issue 23)
        if est["bytes"] > budget:
            raise ValueError(f"pre-processing a {width}x{height} texture with these parameters needs about "
                             f"{est['bytes'] / 2**30:.1f} GiB, more than the {budget / 2**30:.1f} GiB available")


#: The defaults, as the CLI shows them.
DEFAULTS = PreprocessParams()


@dataclass(frozen=True)
class SBMParams(_Fields):
    """Parameters of Super Bump Mapping learning (docs/design.md §10).

    Attributes
    ----------
    vectors : "auto" or int in 1..MAX_VECTORS
        Exemplars per texel: ``auto`` = level + 1 (thesis table 29), or a fixed k.
    seed : int in [0, 2^64)
        Seeds every texel's generator together with its level and index.
    max_cycles : int in 1..MAX_CYCLES
        Learning-cycle cap per texel.
    max_samples : int in MAX_VECTORS..MAX_SAMPLES
        Learning-set cap per block; larger blocks learn on a seeded sample.
    alpha, alpha_decay : float in (0, 1)
        Initial learning rate and its factor when the quantisation error stalls.
    neighbourhood : float in [0, 1)
        Strength of the neighbourhood update (0 disables it).
    learn_from : {"continuous", "texels"}
        Learn each block from the renormalised bilinear field of its normals on
        ``learn_subsamples^2`` equal sub-cells per texel (what the shade-averaging
        reference sees; :mod:`fourtex.bump.continuous`), or from the texel-centre normals
        alone (the thesis; before issue 9).
    learn_subsamples : int in 1..MAX_LEARN_SUBSAMPLES
        Sub-cells per texel axis for ``continuous`` (fewer on maps too large for it).
    """

    vectors: str | int = "auto"
    seed: int = 0
    max_cycles: int = DEFAULT_MAX_CYCLES
    max_samples: int = DEFAULT_MAX_SAMPLES
    alpha: float = 0.25
    alpha_decay: float = 0.5
    neighbourhood: float = DEFAULT_NEIGHBOURHOOD
    learn_from: str = "continuous"
    learn_subsamples: int = DEFAULT_LEARN_SUBSAMPLES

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
        if not _is_integer(self.max_cycles) or not 1 <= self.max_cycles <= MAX_CYCLES:
            raise ValueError(f"max_cycles must be an integer in 1..{MAX_CYCLES}, got {self.max_cycles!r}")
        put("max_cycles", int(self.max_cycles))
        if not _is_integer(self.max_samples) or not MAX_VECTORS <= self.max_samples <= MAX_SAMPLES:
            raise ValueError(f"max_samples must be an integer in {MAX_VECTORS}..{MAX_SAMPLES}, "
                             f"got {self.max_samples!r}")
        put("max_samples", int(self.max_samples))
        for name, lo, lo_open in (("alpha", 0.0, True), ("alpha_decay", 0.0, True), ("neighbourhood", 0.0, False)):
            x = getattr(self, name)
            if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(float(x)):
                raise ValueError(f"{name} must be a finite number, got {_short(x)}")
            if not ((x > lo) if lo_open else (x >= lo)) or not x < 1.0:
                raise ValueError(f"{name} must be in {'(' if lo_open else '['}0, 1), got {x}")
            put(name, float(x))
        if self.learn_from not in LEARN_FROM:
            raise ValueError(f"learn_from must be one of {LEARN_FROM}, got {_short(self.learn_from)}")
        if not _is_integer(self.learn_subsamples) or not 1 <= self.learn_subsamples <= MAX_LEARN_SUBSAMPLES:
            raise ValueError(f"learn_subsamples must be an integer in 1..{MAX_LEARN_SUBSAMPLES}, "
                             f"got {self.learn_subsamples!r}")
        put("learn_subsamples", int(self.learn_subsamples))

    @property
    def subsamples(self) -> int:
        """Sub-cells per texel axis requested (1 for ``texels``)."""
        return self.learn_subsamples if self.learn_from == "continuous" else 1

    @classmethod
    def from_dict(cls, params: dict | None = None, **overrides) -> SBMParams:
        """From a mapping plus keyword overrides; ValueError naming unknown keys."""
        merged = {**(params or {}), **overrides}
        unknown = set(merged) - {f.name for f in fields(cls)}
        if unknown:
            raise ValueError(f"unknown SBM parameter(s): {', '.join(sorted(unknown))}")
        return cls(**merged)

    def replace(self, **changes) -> SBMParams:
        """A copy with some parameters changed (validated)."""
        return replace(self, **changes)

    @property
    def level0_is_source(self) -> bool:
        """Level 0 of the stored pyramid is the source itself: the thesis scheme with a hybrid level
        ``K >= 1`` (the spline scheme's level 0 is the source under its ``gamma0`` prefilter)."""
        return self.scheme == "thesis" and self.fourier_from_level >= 1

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


#: What an SBM job reads its input as: guessed from the file, a height map or a normal map.
SBM_INPUTS = ("auto", "height", "normal")
_SBM_DEFAULTS = SBMParams()


@dataclass(frozen=True)
class SBMJobParams(_Fields):
    """The options of one SBM job: ``fourtex sbm``'s, and the SBM file of a normal-map bundle.

    The learning options a job exposes (their defaults are :class:`SBMParams`'), plus what
    the job reads and writes. Jobs travel to workers as plain dicts (:meth:`to_dict`).

    Attributes
    ----------
    vectors, seed, max_cycles, max_samples, learn_from
        As :class:`SBMParams`.
    input : {"auto", "height", "normal"}
        How the input file is read (``auto``: guessed from the file).
    height_scale : float in [0, MAX_HEIGHT_SCALE]
        Texels of displacement per unit height (height maps only).
    text : bool
        Also write the text export ``<output>.txt``.
    """

    vectors: str | int = _SBM_DEFAULTS.vectors
    seed: int = _SBM_DEFAULTS.seed
    max_cycles: int = _SBM_DEFAULTS.max_cycles
    max_samples: int = _SBM_DEFAULTS.max_samples
    learn_from: str = _SBM_DEFAULTS.learn_from
    input: str = "auto"
    height_scale: float = 1.0
    text: bool = False

    def __post_init__(self):
        learning = self.learning()  # validates the learning options
        object.__setattr__(self, "vectors", learning.vectors)
        if self.input not in SBM_INPUTS:
            raise ValueError(f"input must be one of {SBM_INPUTS}, got {_short(self.input)}")
        object.__setattr__(self, "height_scale", check_height_scale(self.height_scale))
        if not isinstance(self.text, bool):
            raise ValueError(f"text must be true or false, got {_short(self.text)}")

    def learning(self) -> SBMParams:
        """The :class:`SBMParams` of these options (the rest at their defaults)."""
        return SBMParams(vectors=self.vectors, seed=self.seed, max_cycles=self.max_cycles,
                         max_samples=self.max_samples, learn_from=self.learn_from)

    @classmethod
    def from_dict(cls, params: dict | None = None, **overrides) -> SBMJobParams:
        """From a mapping plus keyword overrides; ValueError naming unknown keys."""
        merged = {**(params or {}), **overrides}
        unknown = set(merged) - {f.name for f in fields(cls)}
        if unknown:
            raise ValueError(f"unknown sbm_job parameters {sorted(unknown)}")
        return cls(**merged)

    def to_dict(self) -> dict:
        """Plain JSON values, one key per field."""
        return asdict(self)
