"""Pre-processing parameters: defaults and validation (no heavy imports, so the CLI starts fast)."""

from __future__ import annotations

METHODS = ("fft", "direct")
RANKS = ("footprint", "magnitude")

#: Defaults of every pre-processing parameter (the manifest records all of them).
DEFAULTS = {
    "dft": "fft",
    "harshness": 0.8,
    "fourier_from_level": 1,
    "angles": 4,
    "frequencies": 64,
    "rank": "footprint",
    "sigma": 0.5,
}


def normalise_params(**params) -> dict:
    """Fill defaults and validate pre-processing parameters (raises ValueError)."""
    unknown = set(params) - set(DEFAULTS)
    if unknown:
        raise ValueError(f"unknown pre-processing parameter(s): {', '.join(sorted(unknown))}")
    p = {**DEFAULTS, **params}
    if p["dft"] not in METHODS:
        raise ValueError(f"dft must be one of {METHODS}, got {p['dft']!r}")
    if not 0.0 < float(p["harshness"]) <= 1.0:
        raise ValueError(f"harshness must be in (0, 1], got {p['harshness']}")
    p["harshness"] = float(p["harshness"])
    if int(p["fourier_from_level"]) != p["fourier_from_level"] or p["fourier_from_level"] < 0:
        raise ValueError(f"fourier_from_level must be an integer >= 0, got {p['fourier_from_level']}")
    p["fourier_from_level"] = int(p["fourier_from_level"])
    if int(p["angles"]) != p["angles"] or p["angles"] < 1:
        raise ValueError(f"angles must be an integer >= 1, got {p['angles']}")
    p["angles"] = int(p["angles"])
    f = p["frequencies"]
    if f in ("all", None):
        p["frequencies"] = None
    elif isinstance(f, bool) or int(f) != f or f < 1:
        raise ValueError(f"frequencies must be an integer >= 1 or 'all', got {f!r}")
    else:
        p["frequencies"] = int(f)
    if float(p["sigma"]) <= 0:
        raise ValueError(f"sigma must be > 0, got {p['sigma']}")
    p["sigma"] = float(p["sigma"])
    if p["rank"] not in RANKS:
        raise ValueError(f"rank must be 'footprint' or 'magnitude', got {p['rank']!r}")
    return p
