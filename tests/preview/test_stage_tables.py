"""The stage-order tables in the docs are the registry's: one source (registered_stages()), every written copy
checked."""

import re

from fourtex.preview.pipeline import phase, registered_stages
from helpers import ROOT

DOCS = ROOT / "docs"


def _registry():
    return [(float(s.order), s.name, phase(s)) for s in registered_stages()]


def test_design_table_is_the_registry():
    text = (DOCS / "design.md").read_text()
    section = text[text.index("## §8 "):text.index("## §9 ")]
    rows = re.findall(r"^\| (\d+(?:\.\d+)?) \| `([\w-]+)` \| (\w+) \|", section, re.M)
    assert rows, "docs/design.md §8 has no stage table"
    assert [(float(o), n, p) for o, n, p in rows] == _registry()


def test_architecture_list_is_the_registry():
    text = (DOCS / "architecture.md").read_text()
    m = re.search(r"Render-stage orders \(.*?\):\s*(.*?)\.\s", text, re.S)
    assert m, "docs/architecture.md lost its 'Render-stage orders (...)' list"
    listed = re.findall(r"(\d+(?:\.\d+)?) ([\w-]+)", m.group(1))
    assert [(float(o), n) for o, n in listed] == [(o, n) for o, n, _ in _registry()]


def test_no_other_copy_of_the_table():
    # Two consecutive stages with their orders, in any layout (prose, table, docstring).
    pattern = re.compile(r"\b10\b\W{1,12}geometry\b.{0,400}?\b20\b\W{1,12}texture\b", re.S)
    checked = {DOCS / "design.md", DOCS / "architecture.md"}
    pages = [ROOT / "README.md", *DOCS.glob("*.md"), *(ROOT / "fourtex").rglob("*.py"), *(ROOT / "cli").rglob("*.py")]
    copies = [p.relative_to(ROOT) for p in pages if p not in checked and pattern.search(p.read_text())]
    assert copies == [], f"stage-order tables outside the checked pages: {copies} (point to registered_stages())"
    for p in checked:
        assert len(pattern.findall(p.read_text())) == 1, f"{p.name}: one table, checked above"
