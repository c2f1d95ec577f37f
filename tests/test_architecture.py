"""The shape of the codebase (docs/architecture.md): layers, one-way dependencies, no cycles, no hidden imports."""

import ast

import pytest

from helpers import ROOT

PACKAGE = ROOT / "fourtex"
CLI = ROOT / "cli"

#: Layer of each subpackage: a module may import its own subpackage and lower layers only.
LAYERS = {
    "core": 0, "_kernels": 0,
    "io": 1,
    "formats": 2,
    "preprocess": 3,
    "sampling": 4,
    "bump": 5,
    "batch": 6,
    "preview": 7,
    "analysis": 8,
    "gpu": 8,
    "cli": 9,
}

#: Modules a function may import at call time: optional or heavy dependencies only.
DEFERRED_OK = ("matplotlib", "moderngl", "dask", "distributed", "importlib")


def _modules():
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(ROOT).with_suffix("")
        name = ".".join(rel.parts).removesuffix(".__init__")
        yield name, path
    for path in sorted(CLI.rglob("*.py")):
        rel = path.relative_to(CLI).with_suffix("")
        name = ".".join(("fourtex", "cli") + rel.parts).removesuffix(".__init__")
        yield name, path


def _imports(path):
    """(module imported, line, first line of the enclosing function or 0) for every import statement."""
    tree = ast.parse(path.read_text())
    out = []

    def visit(node, fn_line):
        for ch in ast.iter_child_nodes(node):
            if isinstance(ch, ast.Import):
                out.extend((a.name, ch.lineno, fn_line) for a in ch.names)
            elif isinstance(ch, ast.ImportFrom) and ch.module and not ch.level:
                out.append((ch.module, ch.lineno, fn_line))
            inner = fn_line or (ch.lineno if isinstance(ch, (ast.FunctionDef, ast.AsyncFunctionDef)) else 0)
            visit(ch, inner)

    visit(tree, 0)
    return out


def _layer(module: str):
    parts = module.split(".")
    if parts[0] != "fourtex" or len(parts) < 2:
        return None
    return LAYERS.get(parts[1])


MODULES = dict(_modules())


def test_every_subpackage_is_in_a_layer_and_says_what_it_owns():
    subs = sorted(p.name for p in PACKAGE.iterdir() if p.is_dir() and (p / "__init__.py").exists())
    assert set(subs) <= set(LAYERS), f"add {set(subs) - set(LAYERS)} to LAYERS and docs/architecture.md"
    for name in subs + ["cli"]:
        init = (CLI if name == "cli" else PACKAGE / name) / "__init__.py"
        doc = ast.get_docstring(ast.parse(init.read_text())) if init.exists() else None
        if name == "cli":
            continue  # the click commands: cli/main.py documents the group
        assert doc and doc.splitlines()[0].strip(), f"fourtex/{name}/__init__.py needs a one-line docstring"


@pytest.mark.parametrize("module", sorted(MODULES))
def test_dependencies_run_one_way(module):
    own = _layer(module)
    if own is None:
        return  # fourtex/__init__.py: the public API, resolved lazily
    for target, line, _ in _imports(MODULES[module]):
        theirs = _layer(target)
        if theirs is None:
            continue
        same_pkg = target.split(".")[1] == module.split(".")[1]
        assert same_pkg or theirs < own, (f"{module}:{line} imports {target}: layer {theirs} is not below "
                                         f"layer {own} (docs/architecture.md)")


def test_no_import_cycles():
    graph = {m: set() for m in MODULES}
    for m, path in MODULES.items():
        for target, _, _ in _imports(path):
            for cand in (target, target.rsplit(".", 1)[0]):
                if cand in MODULES and cand != m:
                    graph[m].add(cand)
                    break
    # A package's __init__ importing its own submodules (a registration list) is not a cycle.
    for m in graph:
        graph[m] = {t for t in graph[m] if not t.startswith(m + ".")}
    state, stack = {}, []

    def dfs(u):
        state[u] = 1
        stack.append(u)
        for v in graph[u]:
            if state.get(v) == 1:
                cycle = stack[stack.index(v):] + [v]
                pytest.fail("import cycle: " + " -> ".join(cycle))
            if v not in state:
                dfs(v)
        stack.pop()
        state[u] = 2

    for m in sorted(graph):
        if m not in state:
            dfs(m)


@pytest.mark.parametrize("module", sorted(MODULES))
def test_function_level_imports_only_for_optional_heavy_dependencies(module):
    path = MODULES[module]
    lines = path.read_text().splitlines()
    for target, line, fn_line in _imports(path):
        if not fn_line:
            continue
        assert target.split(".")[0] in DEFERRED_OK, f"{module}:{line}: import {target} inside a function"
        context = "\n".join(lines[fn_line - 1:line])
        assert "# deferred" in context, f"{module}:{line}: say why {target} is imported late ('# deferred: ...')"


def test_code_cites_the_repository_not_an_outside_spec():
    for path in MODULES.values():
        for i, text in enumerate(path.read_text().splitlines(), 1):
            assert "SPEC" not in text, f"{path.relative_to(ROOT)}:{i} cites SPEC; cite docs/ instead"


def test_tests_import_helpers_not_other_tests():
    for path in sorted((ROOT / "tests").rglob("*.py")):
        for target, line, _ in _imports(path):
            top = target.split(".")[0]
            assert top != "conftest" and not top.startswith("test_"), (
                f"{path.relative_to(ROOT)}:{line} imports {target}; shared code goes in tests/helpers.py")


#: Most parameters and body lines a function may have without a written reason (docs/architecture.md
#: "Conventions"): a ``# long: why`` comment right above its decorators or ``def``.
MAX_PARAMETERS, MAX_BODY_LINES = 10, 80


def _oversized(path):
    import ast

    src = path.read_text()
    lines = src.splitlines()
    for node in ast.walk(ast.parse(src)):
        if not isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            continue
        a = node.args
        n = len(a.posonlyargs) + len(a.args) + len(a.kwonlyargs) + (a.vararg is not None) + (a.kwarg is not None)
        n -= bool(a.args) and a.args[0].arg in ("self", "cls")
        body = node.body
        doc = isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant) \
            and isinstance(body[0].value.value, str)
        length = node.end_lineno - (body[0].end_lineno if doc else node.lineno)
        if n > MAX_PARAMETERS or length > MAX_BODY_LINES:
            top = min([d.lineno for d in node.decorator_list] + [node.lineno]) - 1
            above = []
            k = top - 1
            while k >= 0 and lines[k].lstrip().startswith("#"):
                above.append(lines[k])
                k -= 1
            if not any("# long:" in c for c in above):
                yield f"{node.name} ({n} parameters, {length} lines)", node.lineno


@pytest.mark.parametrize("module", sorted(MODULES))
def test_long_functions_say_why(module):
    bad = [f"{MODULES[module].relative_to(ROOT)}:{line}: {what}" for what, line in _oversized(MODULES[module])]
    assert not bad, ("over the size rule without a '# long: why' comment above the def (or split it): "
                     + "; ".join(bad))
