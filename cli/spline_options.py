"""The spline scheme's ``fourtex preprocess`` options (docs/spline.md §5), as one decorator.

``@spline_options`` adds ``--scheme`` and the spline fields and hands the command one
keyword, ``spline``: a dict of :class:`fourtex.core.params.PreprocessParams` fields to pass
on. Defaults, bounds and choices come from the parameter dataclass.
"""

from __future__ import annotations

import functools

import click

from fourtex.core.params import DEFAULTS, PreprocessParams


class _FieldOrWord(click.ParamType):
    """A value of one ``PreprocessParams`` field, given as a number or one of ``words`` ("auto", "all")."""

    def __init__(self, field: str, kind, words: tuple):
        self.field, self.kind, self.words = field, kind, words
        self.name = "|".join(("integer" if kind is int else "number",) + words)

    def convert(self, value, param, ctx):
        if isinstance(value, str) and value.strip().lower() in self.words:
            return value.strip().lower()
        try:
            v = self.kind(value.strip()) if isinstance(value, str) else value
        except ValueError:
            self.fail(f"{value!r} is not {' or '.join(('a number',) + tuple(repr(w) for w in self.words))}",
                      param, ctx)
        try:
            return PreprocessParams.check(self.field, v)
        except ValueError as e:
            self.fail(str(e), param, ctx)


def _show(v):
    return "all" if v is None else v


_OPTIONS = (
    click.option("--scheme", type=click.Choice(PreprocessParams.CHOICES["scheme"]), default=DEFAULTS.scheme,
                 show_default=True, help="Fourier scheme: the thesis's harsh pyramid and fixed sets, or the "
                                         "B-spline base with residual-ranked sets (docs/spline.md)."),
    click.option("--gamma0", type=_FieldOrWord("gamma0", float, ("auto",)), default=DEFAULTS.gamma0,
                 show_default=True, help="spline: level 0's prefilter (standard deviation gamma0/2 texels), or auto."),
    click.option("--gamma", type=_FieldOrWord("gamma", float, ("auto",)), default=DEFAULTS.gamma,
                 show_default=True, help="spline: the other levels' prefilter (gamma h/2 level-0 texels), or auto."),
    click.option("--lod-shift", "lod_shift", type=_FieldOrWord("lod_shift", float, ("auto",)),
                 default=DEFAULTS.lod_shift, show_default=True, help="spline: shift of the LOD map, or auto."),
    click.option("--budget", type=_FieldOrWord("budget", float, ("auto", "all")), default=_show(DEFAULTS.budget),
                 show_default=True, help="spline: memory multiple of base plus sets over the texture, auto, or all."),
    click.option("--terms", type=_FieldOrWord("terms", int, ("all",)), default=_show(DEFAULTS.terms),
                 show_default=True, help="spline: most entries a bin keeps, or all."),
    click.option("--probes", type=_FieldOrWord("probes", int, ()), default=DEFAULTS.probes, show_default=True,
                 help="spline: most probes along a footprint's major axis (1: isotropic base)."),
    click.option("--anisotropy", type=_FieldOrWord("anisotropy", float, ()), default=DEFAULTS.anisotropy,
                 show_default=True, help="spline: elongation the probes take on before the minor axis widens."),
)
_NAMES = ("scheme", "gamma0", "gamma", "lod_shift", "budget", "terms", "probes", "anisotropy")


def spline_options(fn):
    """Add the options to a click command; it receives them as ``spline={field: value}``."""
    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        kwargs["spline"] = {k: kwargs.pop(k) for k in _NAMES}
        return fn(*args, **kwargs)

    for opt in reversed(_OPTIONS):
        wrapper = opt(wrapper)
    return wrapper
