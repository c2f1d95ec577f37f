"""Registries: precise errors, lazy entries for optional extras, decorator use."""

import pytest

from fourtex.core.registry import Registry


def test_register_get_names_and_errors():
    r = Registry("widget")
    assert r.register("b", 2) == 2
    r.register("a", 1)
    assert r.names() == ["a", "b"] and list(r) == ["a", "b"] and len(r) == 2 and "a" in r
    assert r.get("a") == 1
    with pytest.raises(ValueError, match="unknown widget 'c'; valid widgets: a, b"):
        r.get("c")
    with pytest.raises(ValueError, match="already registered"):
        r.register("a", 3)
    r.register("a", 3, replace=True)
    assert r.get("a") == 3
    with pytest.raises(ValueError, match="non-empty strings"):
        r.register("", 1)
    r.unregister("a")
    r.unregister("missing")  # no error
    assert r.names() == ["b"]


def test_decorator_form():
    r = Registry("thing")

    @r.register("f")
    def f():
        return 7

    assert r.get("f") is f and f() == 7


def test_lazy_entries_import_on_first_use_and_name_the_extra():
    r = Registry("executor")
    r.register_lazy("json-dumps", "json:dumps")
    assert not r.is_loaded("json-dumps") and r.loaded() == []
    import json

    assert r.get("json-dumps") is json.dumps and r.is_loaded("json-dumps")
    r.register_lazy("gone", "no_such_module_xyz:run", hint="pip install 'fourtex[dask]'")
    with pytest.raises(ValueError, match=r"executor 'gone' is unavailable: .*no_such_module_xyz.*fourtex\[dask\]"):
        r.get("gone")
    with pytest.raises(ValueError, match="module:attribute"):
        r.register_lazy("bad", "no-colon")
