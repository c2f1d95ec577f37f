"""Imports a command does not need are not paid (issue 21): checked in a fresh interpreter after the command ran."""

import json
import subprocess
import sys

import numpy as np
import pytest

from fourtex.io.images import write_image

#: Modules no pre-processing of colour textures, no ``--help`` and no ``verify`` loads.
HEAVY = ("numba", "matplotlib", "moderngl", "dask", "distributed", "llvmlite")

_RUN = """
import json, sys
from fourtex.cli.main import main
try:
    main(sys.argv[1:], prog_name="fourtex")
except SystemExit as e:
    code = e.code
print(json.dumps({"code": code, "modules": sorted(sys.modules)}))
"""


def loaded_by(*args) -> tuple[int, set]:
    """Exit status and ``sys.modules`` after ``fourtex ARGS`` in a fresh interpreter."""
    # -P: not the current folder first on sys.path. From a checkout with fourtex installed as a
    # wheel (CI's `pip install ".[test]"`), the source folder would shadow the installed package,
    # and fourtex.cli lives only in the installed one (its source is ./cli).
    r = subprocess.run([sys.executable, "-P", "-c", _RUN, *map(str, args)], capture_output=True, text=True,
                       timeout=300, check=False)
    assert r.stdout.strip(), r.stderr
    doc = json.loads(r.stdout.strip().splitlines()[-1])
    return doc["code"], {m.split(".")[0] for m in doc["modules"]}


def test_help_loads_no_command_and_no_numba():
    code, mods = loaded_by("--help")
    assert code == 0
    assert not mods & {*HEAVY, "scipy", "OpenImageIO", "numpy"}


@pytest.mark.parametrize("jobs", ["1", "2"])
def test_preprocess_of_colour_textures_loads_no_numba_plotting_gl_or_dask(tmp_path, jobs):
    for i in range(2):
        write_image(tmp_path / f"t{i}.png", np.random.default_rng(i).random((40, 56, 3)))
    out = tmp_path / "out"
    code, mods = loaded_by("preprocess", tmp_path / "t0.png", tmp_path / "t1.png", "-o", out, "-j", jobs, "-q")
    assert code == 0 and len(list(out.glob("*.ftex/manifest.json"))) == 2
    assert not mods & set(HEAVY), mods & set(HEAVY)
    # textures below THREADED_FFT_TEXELS transform on numpy.fft; piped, no progress bar
    assert not mods & {"scipy", "tqdm"}, mods & {"scipy", "tqdm"}
    code, mods = loaded_by("verify", out)
    assert code == 0
    assert not mods & {*HEAVY, "scipy"}


def test_the_help_lists_what_the_commands_say():
    # the summaries read from the sources are the ones click would print from the imported commands
    import click

    from fourtex.cli.main import COMMANDS, LazyGroup, main

    real = click.Group("fourtex", commands={n: LazyGroup.get_command(main, None, n) for n in COMMANDS})
    ctx = click.Context(real)
    want, got = click.HelpFormatter(), click.HelpFormatter()
    real.format_commands(ctx, want)
    main.format_commands(click.Context(main), got)
    assert got.getvalue() == want.getvalue() and "preprocess" in got.getvalue()
