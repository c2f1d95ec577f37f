"""What verify calls valid loads, and what loads is intact (issue 23 #1, #3).

The fuzzers edit a real bundle's manifest.json (one-bit flips, key renames, value
changes) and a real SBM file's header, and assert the two properties of the issue:

- ``verify`` says valid exactly when the loader loads: valid implies that
  ``load_bundle(b)`` returns, and what loads is valid -- or *unverified*, the state of
  an output without records (an older file; or one whose ``integrity`` key an edit
  renamed, which then reads exactly as such a file): verify exits 1 for it and
  incremental runs rebuild it, so it is never "valid" nor "skipped" (likewise
  ``verify_sbm`` / ``load_sbm``);
- an incremental run that skips an output ("up to date") only skips one that loads.

They run hypothesis' derandomized examples in CI; ``FOURTEX_FUZZ_SEED=random`` (or an
integer) and ``FOURTEX_FUZZ_EXAMPLES=N`` run others on demand (tests/helpers.py,
docs/robustness.md). Before issue 23, 106 of 300 one-bit flips of a manifest gave
"valid" and "skipped" while load_bundle refused the bundle.
"""

import json
import shutil
import struct
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from hypothesis import given
from hypothesis import strategies as st

from fourtex.batch.discover import Task
from fourtex.batch.incremental import bundle_identity, plan_bundle, plan_sbm, sbm_job_params
from fourtex.batch.jobs import preprocess_job, sbm_job
from fourtex.bump.normals import encode_normals
from fourtex.cli.main import main
from fourtex.core.constants import DEFAULT_BUNDLE_COMPRESSION, DEFAULT_BUNDLE_STORAGE
from fourtex.core.errors import FourtexError
from fourtex.core.params import PreprocessParams
from fourtex.formats.bundle import load_bundle
from fourtex.formats.integrity import verify_bundle, verify_sbm
from fourtex.formats.sbmfile import load_sbm
from fourtex.formats.validate import FormatError
from fourtex.io.images import write_image
from helpers import fuzz, plane_scene

P = PreprocessParams(angles=2, frequencies=12, scheme="thesis")
#: The spline scheme's bundle (issue 20): its manifest's ``spline`` section and packed ``freqsets`` fuzzed alike.
P_SPLINE = PreprocessParams(angles=2, scheme="spline", gamma0="auto")
SBM = {"vectors": "auto"}


def _identity(normal_map, params=P):
    # What preprocess_job records with its defaults (compression and storage "auto").
    return bundle_identity(params, colorspace="auto", normal_map=normal_map, sbm=SBM,
                           compression=DEFAULT_BUNDLE_COMPRESSION, storage=DEFAULT_BUNDLE_STORAGE)


def _params(task):
    return P_SPLINE if Path(task.output).name == "c_spline.ftex" else P


@pytest.fixture(scope="module")
def library(tmp_path_factory):
    """A colour texture's bundle, a normal map's bundle (with normals.sbm) and an SBM file, all as a batch
    writes them (identity, integrity records, digests)."""
    d = tmp_path_factory.mktemp("lib")
    rng = np.random.default_rng(23)
    write_image(d / "c.png", rng.random((12, 16, 3)))
    n = rng.normal(0, 0.3, (8, 8, 3))
    n[:, :, 2] = 1
    write_image(d / "w_n.png", encode_normals(n / np.linalg.norm(n, axis=2, keepdims=True)), encoding="linear")
    tasks = {"colour": Task(str(d / "c.png"), str(d / "out" / "c.ftex")),
             "normal": Task(str(d / "w_n.png"), str(d / "out" / "w_n.ftex"), normal_map=True),
             "spline": Task(str(d / "c.png"), str(d / "out" / "c_spline.ftex"))}
    for t in tasks.values():
        row = preprocess_job(t, _params(t), sbm_params=SBM)
        assert row["status"] == "ok", row["error"]
        assert plan_bundle(t, _identity(t.normal_map, _params(t))).status == "skipped"
    assert "spline" in json.loads((Path(tasks["spline"].output) / "manifest.json").read_text())
    sbm_task = Task(str(d / "w_n.png"), str(d / "out" / "w_n.sbm"))
    assert sbm_job(sbm_task.source, sbm_task.output, sbm_job_params())["status"] == "ok"
    assert plan_sbm(sbm_task, sbm_job_params()).status == "skipped"
    return tasks, sbm_task


def _key_paths(doc, prefix=()):
    """Every key path of a JSON document (lists: their first and last 3 entries)."""
    out = []
    if isinstance(doc, dict):
        for k, v in doc.items():
            out.append(prefix + (k,))
            out += _key_paths(v, prefix + (k,))
    elif isinstance(doc, list):
        idx = sorted(set(list(range(min(3, len(doc)))) + list(range(max(0, len(doc) - 3), len(doc)))))
        for i in idx:
            out.append(prefix + (i,))
            out += _key_paths(doc[i], prefix + (i,))
    return out


def _nudge(v, data):
    """A value near ``v`` of the same kind (the edits a hand or a bad tool makes), or a foreign one."""
    if isinstance(v, bool):
        return not v
    if isinstance(v, int):
        return v + data.draw(st.sampled_from([-1, 1, 2, -v, 1 << 20]))
    if isinstance(v, float):
        return data.draw(st.sampled_from([v * 2, v / 2, v + 1e-9, -v, 0.0]))
    if isinstance(v, str):
        return data.draw(st.sampled_from([v + "x", v.upper(), "", v[:-1]]))
    return data.draw(st.sampled_from([None, 0, "x", [], {}]))


def _edit_json(doc, data):
    """One edit of a JSON document: rename a key, change a value, or delete a key or entry."""
    doc = json.loads(json.dumps(doc))
    path = data.draw(st.sampled_from(_key_paths(doc)))
    parent = doc
    for k in path[:-1]:
        parent = parent[k]
    k = path[-1]
    action = data.draw(st.sampled_from(["rename", "value", "value", "delete"]))
    if action == "rename" and isinstance(parent, dict):
        parent[data.draw(st.sampled_from([k + "_", k.upper(), k[:-1] or "x", "_" + k]))] = parent.pop(k)
    elif action == "delete":
        del parent[k]
    else:
        parent[k] = _nudge(parent[k], data)
    return doc


def _flip(raw: bytes, data, lo=0, hi=None) -> bytes:
    """``raw`` with one bit flipped at a drawn position in ``[lo, hi)``."""
    b = bytearray(raw)
    i = data.draw(st.integers(lo, (len(b) if hi is None else hi) - 1))
    b[i] ^= 1 << data.draw(st.integers(0, 7))
    return bytes(b)


def _loads(load, path) -> bool:
    """Whether the loader loads ``path``; any failure other than FormatError fails the test."""
    try:
        load(path)
    except FormatError as e:
        assert e.path is not None and str(path) in e.path, e
        return False
    return True


def _agree(check, loads: bool) -> None:
    """verify valid => loads; loads => valid or unverified (never damaged); damaged => refused."""
    status = check.status
    assert status in ("valid", "damaged", "unverified")
    if status == "valid":
        assert loads, check.describe()
    if loads:
        assert status != "damaged", check.describe()
    else:
        assert status != "valid", check.describe()


@fuzz(examples=150)
@given(data=st.data())
def test_fuzz_manifest_edits_verify_valid_iff_loads_and_skipped_only_if_loads(library, tmp_path_factory, data):
    tasks, _ = library
    kind = data.draw(st.sampled_from(sorted(tasks)))
    task = tasks[kind]
    folder = tmp_path_factory.mktemp("m")
    b = Path(shutil.copytree(task.output, folder / "out" / Path(task.output).name))
    manifest = b / "manifest.json"
    raw = manifest.read_bytes()
    if data.draw(st.booleans()):
        manifest.write_bytes(_flip(raw, data))
    else:
        manifest.write_text(json.dumps(_edit_json(json.loads(raw), data), indent=1))
    loads = _loads(load_bundle, b)
    check = verify_bundle(b)
    _agree(check, loads)
    plan = plan_bundle(Task(task.source, str(b), task.normal_map), _identity(task.normal_map, _params(task)))
    assert plan.status != "skipped" or (loads and check.status == "valid"), plan
    if not loads:  # what is not valid is rebuilt with the reason (or rebuilt as stale)
        assert plan.todo and plan.reason, plan


def _header_span(raw: bytes) -> tuple[int, int]:
    (n,) = struct.unpack("<I", raw[8:12])
    return 12, 12 + n


def _with_header(raw: bytes, header: dict) -> bytes:
    """``raw`` with its JSON header replaced, padded to the old length when it fits (else longer)."""
    lo, hi = _header_span(raw)
    text = json.dumps(header, separators=(",", ":")).encode()
    n = max(hi - lo, -(-(12 + len(text)) // 64) * 64 - 12)
    return raw[:8] + struct.pack("<I", n) + text + b" " * (n - len(text)) + raw[hi:]


@fuzz(examples=100)
@given(data=st.data())
def test_fuzz_sbm_edits_verify_valid_iff_loads_and_skipped_only_if_loads(library, tmp_path_factory, data):
    _, task = library
    folder = tmp_path_factory.mktemp("s")
    p = folder / "w_n.sbm"
    raw = Path(task.output).read_bytes()
    lo, hi = _header_span(raw)
    how = data.draw(st.sampled_from(["flip header", "flip header", "edit header", "flip anywhere"]))
    if how == "flip header":
        out = _flip(raw, data, lo, hi)
    elif how == "edit header":
        out = _with_header(raw, _edit_json(json.loads(raw[lo:hi]), data))
    else:
        out = _flip(raw, data)
    p.write_bytes(out)
    loads = _loads(load_sbm, p)
    check = verify_sbm(p)
    _agree(check, loads)
    plan = plan_sbm(Task(task.source, str(p)), sbm_job_params())
    assert plan.status != "skipped" or (loads and check.status == "valid"), plan


# --------------------------------------------------------------------------- named cases


def _damage(b: Path, how: str, other: Path):
    if how == "copied-in mip.exr":  # another bundle's, a different size and content
        shutil.copy(other / "mip.exr", b / "mip.exr")
    elif how == "truncated normals.sbm":
        p = b / "normals.sbm"
        p.write_bytes(p.read_bytes()[:-100])
    elif how == "appended bytes":
        with open(b / "freqsets.exr", "ab") as f:
            f.write(b"\0" * 16)
    elif how == "same-size junk":
        p = b / "mip.exr"
        raw = bytearray(p.read_bytes())
        raw[len(raw) // 2] ^= 0x10
        p.write_bytes(bytes(raw))


@pytest.mark.parametrize("how, part, words", [
    ("copied-in mip.exr", "mip.exr", "bytes, the manifest records"),
    ("truncated normals.sbm", "normals.sbm", "bytes, the manifest records"),
    ("appended bytes", "freqsets.exr", "bytes, the manifest records"),
    ("same-size junk", "mip.exr", "content differs from its recorded SHA-256"),
])
def test_loaders_refuse_what_verify_calls_damaged_naming_the_part(library, tmp_path, how, part, words):
    tasks, _ = library
    b = Path(shutil.copytree(tasks["normal"].output, tmp_path / "w_n.ftex"))
    _damage(b, how, Path(tasks["colour"].output))
    check = verify_bundle(b)
    assert check.status == "damaged" and check.problems[0].startswith(f"{part}: "), check.problems
    with pytest.raises(FormatError, match=words) as e:
        load_bundle(b)
    assert e.value.path == str(b / part)
    assert plan_bundle(Task(tasks["normal"].source, str(b), True), _identity(True)).status == "rebuilt"


def test_an_sbm_file_with_bytes_appended_or_cut_is_refused(library, tmp_path):
    _, task = library
    raw = Path(task.output).read_bytes()
    p = tmp_path / "x.sbm"
    for body, words in ((raw + b"\0" * 64, "the header's arrays end at byte"),
                        (raw[:-4], "past the end"),
                        (raw[:-4] + b"\x01\x02\x03\x04", "arrays differ from their recorded SHA-256")):
        p.write_bytes(body)
        with pytest.raises(FormatError, match=words):
            load_sbm(p)
        assert verify_sbm(p).status == "damaged"


def test_an_edited_manifest_is_damage_even_when_it_follows_the_schema(library, tmp_path):
    # A bin's count one lower passes every schema check; before issue 23 verify called it valid,
    # the incremental run skipped it, and load_bundle refused it ('non-zero padding').
    tasks, _ = library
    b = Path(shutil.copytree(tasks["colour"].output, tmp_path / "c.ftex"))
    m = json.loads((b / "manifest.json").read_text())
    row = next(r for r in m["freqsets"]["bins"] if r["count"] > 0)
    row["count"] -= 1
    (b / "manifest.json").write_text(json.dumps(m, indent=1))
    assert verify_bundle(b).problems == ["manifest.json: manifest_sha256: content differs from its recorded "
                                         "SHA-256 (edited or damaged)"]
    with pytest.raises(FormatError, match="manifest_sha256"):
        load_bundle(b)
    plan = plan_bundle(Task(tasks["colour"].source, str(b)), _identity(False))
    assert plan.status == "rebuilt" and "manifest_sha256" in plan.reason


def test_whitespace_of_a_manifest_is_not_its_meaning(library, tmp_path):
    tasks, _ = library
    b = Path(shutil.copytree(tasks["colour"].output, tmp_path / "c.ftex"))
    m = json.loads((b / "manifest.json").read_text())
    (b / "manifest.json").write_text(json.dumps(m, indent=4, sort_keys=True))
    assert verify_bundle(b).status == "valid"
    load_bundle(b)


def test_reconstruct_and_render_refuse_a_damaged_bundle(library, tmp_path):
    tasks, _ = library
    b = Path(shutil.copytree(tasks["colour"].output, tmp_path / "c.ftex"))
    shutil.copy(Path(tasks["normal"].output) / "mip.exr", b / "mip.exr")
    r = CliRunner().invoke(main, ["reconstruct", str(b), "-l", "1", "-o", str(tmp_path / "r.exr")])
    assert r.exit_code == 1 and f"error: {b / 'mip.exr'}: " in r.output, r.output  # was exit 0, RMSE 0.41
    assert not (tmp_path / "r.exr").exists()
    scene = tmp_path / "s.toml"
    scene.write_text(plane_scene(camera={"size": (4, 4)}, texture=b, filter="fourier"))
    r = CliRunner().invoke(main, ["render-preview", str(scene), "-o", str(tmp_path / "x.png")])
    assert r.exit_code == 2 and f"object[0].texture: cannot read texture {b}: " in r.output, r.output
    assert "bytes, the manifest records" in r.output, r.output
    assert not (tmp_path / "x.png").exists()


def test_loading_never_raises_anything_but_format_error_for_a_missing_bundle(tmp_path):
    with pytest.raises(FormatError, match="not a fourtex bundle"):
        load_bundle(tmp_path)
    assert isinstance(FormatError("x", "y"), FourtexError)
