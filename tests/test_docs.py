"""The documentation holds together: links resolve, code citations name real sections, the README stays a front door."""

import re

import pytest

from helpers import ROOT

DOCS = ROOT / "docs"
PAGES = [ROOT / "README.md", *sorted(DOCS.glob("*.md"))]
#: Most bytes the README may have (docs/architecture.md: the README is a front door).
README_MAX_BYTES = 10 * 1024

_FENCE = re.compile(r"^(```|~~~).*?^\1", re.S | re.M)
_LINK = re.compile(r"(?<!!)\[[^\]]*\]\(([^)\s]+)\)")


def _prose(text: str) -> str:
    """Markdown without its fenced code blocks (their brackets are code, not links)."""
    return _FENCE.sub("", text)


def _headings(path) -> list[str]:
    return [m.group(1).strip() for m in re.finditer(r"^#{1,6}\s+(.+?)\s*#*\s*$", _prose(path.read_text()), re.M)]


def slug(heading: str) -> str:
    """GitHub's anchor for a heading: lower case, punctuation dropped, spaces to hyphens."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def _anchors(path) -> set[str]:
    seen: dict[str, int] = {}
    out = set()
    for h in _headings(path):
        s = slug(h)
        n = seen.get(s, 0)
        out.add(s if n == 0 else f"{s}-{n}")
        seen[s] = n + 1
    return out


def test_slug_follows_github():
    assert slug("§1 Conventions") == "1-conventions"
    assert slug("`freqsets.exr` and the GPU layout") == "freqsetsexr-and-the-gpu-layout"
    assert slug("Harshness c = 0.8 and hybrid level K = 1") == "harshness-c--08-and-hybrid-level-k--1"


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_relative_links_point_to_existing_files_and_headings(page):
    links = _LINK.findall(_prose(page.read_text()))
    for target in links:
        if re.match(r"[a-z][a-z0-9+.-]*:", target):
            continue  # http:, https:, mailto: -- not checked offline
        path, _, anchor = target.partition("#")
        dest = (page.parent / path).resolve() if path else page
        assert dest.exists(), f"{page.name}: link to missing file {target}"
        if anchor:
            assert dest.suffix == ".md", f"{page.name}: anchor into a non-Markdown file {target}"
            assert anchor in _anchors(dest), f"{page.name}: no heading #{anchor} in {dest.name}"


def test_design_has_sections_1_to_12_in_order():
    numbers = [int(m.group(1)) for h in _headings(DOCS / "design.md") if (m := re.match(r"§(\d+) ", h))]
    assert numbers == list(range(1, 13))


def _code_text():
    for path in sorted(p for d in ("fourtex", "cli", "tests", "samples", "tools", "benchmarks")
                       for p in (ROOT / d).rglob("*.py")):
        # Join wrapped lines (docstrings and '#' comments) so a citation may span lines.
        yield path, re.sub(r"[ \t]*\n[ \t]*(#[ \t]*)?", " ", path.read_text())


def test_code_citations_name_existing_sections():
    sections = {p.name: {h for h in _headings(p)} for p in DOCS.glob("*.md")}
    numbered = {name: {m.group(1) for h in hs if (m := re.match(r"§(\d+) ", h))} for name, hs in sections.items()}
    found = 0
    for path, text in _code_text():
        where = path.relative_to(ROOT)
        for m in re.finditer(r"docs/([\w-]+\.md)", text):
            name = m.group(1)
            assert name in sections, f"{where} cites docs/{name}, which does not exist"
            rest = text[m.end():m.end() + 200]
            cited = re.match(r"\s*((?:§\d+(?:\s*(?:-|,|and)\s*)?)+)", rest)
            if cited:
                for n in re.findall(r"§(\d+)", cited.group(1)):
                    assert n in numbered[name], f"{where} cites docs/{name} §{n}, which has no such section"
                    found += 1
            quoted = re.match(r',\s*"([^"]+)"', rest)
            if quoted:
                plain = {h.replace("`", "") for h in sections[name]}
                assert quoted.group(1) in plain, f"{where} cites docs/{name}, \"{quoted.group(1)}\": no such heading"
                found += 1
    assert found > 20  # the code does cite the design document


def test_readme_is_a_front_door():
    size = len((ROOT / "README.md").read_bytes())
    assert size <= README_MAX_BYTES, f"README.md is {size} bytes; move details into docs/"


@pytest.mark.parametrize("kind", ["normal", "height"])
def test_formats_documents_every_sbm_header_param(kind):
    """Every key of an SBM file's ``params`` (what sbm_header_params records) is named in formats.md's row."""
    from fourtex.batch.incremental import sbm_header_params

    text = (DOCS / "formats.md").read_text()
    row = re.search(r"^\| `params` \| `vectors`.*$", text, re.M)
    assert row, "formats.md has no SBM params row"
    documented = set(re.findall(r"`(\w+)`", row.group(0)))
    missing = set(sbm_header_params({}, kind)) - documented
    assert not missing, f"docs/formats.md's SBM params row omits {sorted(missing)}"


def _architecture_sections():
    """docs/architecture.md "Modules": subpackage -> the text of its entry."""
    arch = (ROOT / "docs" / "architecture.md").read_text(encoding="utf-8")
    body = arch[arch.index("### Modules"):arch.index("**Outside the package.**")]
    parts = re.split(r"\n\*\*`(\w+)`\*\*", body)
    return {parts[i]: parts[i + 1] for i in range(1, len(parts), 2)}


def _named(text, inner):
    """``inner`` (``filters/ewa.py``) named in ``text``: as a path, or by its file name in a list."""
    name = inner.rsplit("/", 1)[-1]
    return f"`{inner}`" in text or re.search(r"[`/ ,(]" + re.escape(name) + "`", text) is not None


def test_architecture_names_every_module():
    # A newcomer finds every module where its subpackage is described; a new module is named there.
    sections = _architecture_sections()
    missing = []
    for root, fixed in (("fourtex", None), ("cli", "cli")):
        for path in sorted((ROOT / root).rglob("*.py")):
            rel = path.relative_to(ROOT / root)
            if path.name == "__init__.py" or (fixed is None and len(rel.parts) == 1):
                continue
            sub = fixed or rel.parts[0]
            inner = rel.as_posix() if fixed else "/".join(rel.parts[1:])
            if not _named(sections.get(sub, ""), inner):
                missing.append(f"{root}/{rel.as_posix()}")
    assert not missing, f"docs/architecture.md 'Modules' does not name: {missing}"
    assert set(sections) >= {"core", "_kernels", "io", "formats", "preprocess", "sampling", "bump", "batch",
                             "preview", "analysis", "gpu", "cli"}


def test_readme_lists_every_registered_filter():
    # README's filter list is read by users choosing --filter: it names exactly the registry's.
    from fourtex.sampling.filters import FILTERS, filter_names

    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    listed = set()
    for group in re.findall(r"[\w-]+(?:\|[\w-]+)+", readme):
        listed |= set(group.split("|"))
    assert set(filter_names()) <= listed, f"README.md does not list {set(filter_names()) - listed}"
    assert {n for n in listed if n in FILTERS} == set(filter_names())
