"""``fourtex verify OUT``: check a whole output tree (bundles and SBM files) against their integrity records."""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import click

from fourtex.batch.cleanup import find_temporaries
from fourtex.cli.common import fail, handle_errors
from fourtex.core.errors import show_path
from fourtex.formats.integrity import verify_bundle, verify_sbm
from fourtex.io.files import walk


def _outputs(root: Path):
    """Bundles (``*.ftex`` folders with a manifest or none) and ``*.sbm`` files under ``root``, sorted."""
    if root.suffix.lower() == ".ftex" and root.is_dir():
        yield "bundle", root
        return
    if root.is_file():
        yield ("sbm" if root.suffix.lower() == ".sbm" else "other"), root
        return
    for here, dirs, files in walk(root):  # iterative: a tree of any depth (issue 23)
        bundles = sorted(d for d in dirs if d.lower().endswith(".ftex") and not d.startswith("."))
        dirs[:] = sorted(d for d in dirs if not d.startswith(".") and d not in bundles)
        items = [("bundle", here / d) for d in bundles]
        items += [("sbm", here / f) for f in files if f.lower().endswith(".sbm") and not f.startswith(".")]
        yield from sorted(items, key=lambda kv: str(kv[1]))


@click.command("verify")
@click.argument("out", type=click.Path(exists=True, path_type=Path))
@click.option("--json", "as_json", is_flag=True, help="Print one JSON document (every output and its problems).")
@click.option("-q", "--quiet", is_flag=True, help="Print only problems (no summary line).")
@handle_errors
def verify(out, as_json, quiet):
    """Verify every bundle and SBM file under OUT (for CI).

    Each bundle's files are checked against the sizes and SHA-256 its manifest records;
    each SBM file against its header (size, arrays' SHA-256). Temporaries left by killed
    runs are listed as warnings. Outputs written before integrity records existed are
    reported as unverified.

    Exit status: 0 every output valid, 1 some output damaged or unverified, 2 OUT holds
    no fourtex output, 130 interrupted (SIGINT, SIGTERM).

    \b
    Example:
      fourtex verify out
    """
    t0 = time.perf_counter()
    checks = []
    for kind, path in _outputs(out):
        if kind == "other":
            fail(f"{show_path(path)}: not a bundle or SBM file", 2)
        checks.append(verify_bundle(path) if kind == "bundle" else verify_sbm(path))
    if not checks:
        fail(f"{show_path(out)}: no bundles or SBM files found", 2)
    leftovers = [str(p) for p in find_temporaries(out)] if out.is_dir() else []
    counts = {s: sum(c.status == s for c in checks) for s in ("valid", "damaged", "unverified")}
    if as_json:
        doc = {"output": str(out), "summary": counts, "temporaries": leftovers,
               "outputs": [{"path": c.path, "kind": c.kind, "status": c.status, "problems": c.problems}
                           for c in checks]}
        click.echo(json.dumps(doc, indent=1))
    else:
        for c in checks:
            if c.status != "valid":
                click.echo(f"{c.status}: {show_path(c.path)}: {c.describe()}", err=True)
        for p in leftovers:
            click.echo(f"warning: {show_path(p)}: temporary left by an interrupted run (the next run into this folder "
                       f"removes it)", err=True)
        if not quiet:
            n_b = sum(c.kind == "bundle" for c in checks)
            click.echo(f"verify: {counts['valid']} valid, {counts['damaged']} damaged, {counts['unverified']} "
                       f"unverified ({n_b} bundles, {len(checks) - n_b} SBM files) in "
                       f"{time.perf_counter() - t0:.2f} s -> {show_path(out)}", err=True)
    sys.exit(0 if counts["valid"] == len(checks) else 1)
