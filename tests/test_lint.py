"""Static checks the README's test line runs: ruff's rule set (pyproject [tool.ruff]) and mypy on the typed
public API (pyproject [tool.mypy]). Both tools are test extras, so CI always has them; without them
(a bare ``pip install .``) the checks skip."""

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _tool(module):
    pytest.importorskip(module)
    return [sys.executable, "-m", module]


def test_ruff_is_clean():
    # The configured rules (E, W, F, I, B, SIM, UP; the ignores say why) over every Python file.
    cmd = _tool("ruff")
    r = subprocess.run([*cmd, "check", "--no-cache", "--output-format", "concise", "."], cwd=ROOT,
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr


def test_ruff_rules_are_the_documented_ones():
    import tomllib

    lint = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["ruff"]["lint"]
    assert {"E", "W", "F", "I", "B", "SIM", "UP"} <= set(lint["select"])


#: The typed public API (docs/architecture.md "Public API"): module, function.
PUBLIC_API = [
    ("fourtex.preprocess.pipeline", "preprocess_image"),
    ("fourtex.formats.bundle", "load_bundle"),
    ("fourtex.formats.sbmfile", "load_sbm"),
    ("fourtex.sampling.filters.registry", "sample"),
    ("fourtex.preview.scene", "load_scene"),
    ("fourtex.preview.scene", "loads_scene"),
    ("fourtex.preview.pipeline", "render"),
    ("fourtex.analysis.measure", "compare_scene"),
]


def _entry(module, name):
    import importlib

    return getattr(importlib.import_module(module), name)


def test_the_typed_api_is_the_one_mypy_checks():
    import tomllib

    files = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["mypy"]["files"])
    assert {m.replace(".", "/") + ".py" for m, _ in PUBLIC_API} <= files
    assert (ROOT / "fourtex" / "py.typed").exists()


def test_mypy_is_clean():
    cmd = _tool("mypy")
    r = subprocess.run([*cmd, "--no-error-summary", "--cache-dir", str(ROOT / ".mypy_cache")], cwd=ROOT,
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr


@pytest.mark.parametrize(("module", "name"), PUBLIC_API)
def test_public_entry_points_are_fully_annotated(module, name):
    import inspect

    sig = inspect.signature(_entry(module, name))
    missing = [p.name for p in sig.parameters.values() if p.annotation is inspect.Parameter.empty]
    assert not missing, f"{module}.{name}: parameters without a type: {missing}"
    assert sig.return_annotation is not inspect.Signature.empty, f"{module}.{name}: no return type"


@pytest.mark.parametrize(("module", "name"), PUBLIC_API)
def test_public_entry_points_have_examples_that_run(module, name):
    import doctest

    fn = _entry(module, name)
    tests = doctest.DocTestFinder(recurse=False).find(fn, f"{module}.{name}", globs={})
    assert tests and tests[0].examples, f"{module}.{name}: the docstring has no Examples (numpy style, '>>>')"
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    for t in tests:
        runner.run(t)
    result = runner.summarize(verbose=False)
    assert result.failed == 0, f"{module}.{name}: {result.failed} of {result.attempted} examples failed"


def test_top_level_names_are_the_lazy_ones():
    import fourtex

    assert set(fourtex.__all__) == {"__version__", "FourtexError", *fourtex._LAZY}
    for name in fourtex._LAZY:
        assert callable(getattr(fourtex, name))
