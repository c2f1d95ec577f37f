"""Incremental runs: whether an existing output is up to date, or why it must be (re)built.

An output is *up to date* when it records the same source SHA-256, the same identity --
the parameters (the frozen dataclasses' ``to_dict``), the options that change its
bytes, the format version and the fourtex version -- and passes the check the loaders
run (:func:`fourtex.formats.integrity.check_bundle`, :func:`fourtex.formats.sbmfile.check_sbm`:
schema, consistency, digests, sizes, hashes), so a skipped output always loads. The
cheap tests come first: an output that is missing or stale is never hashed. A damaged
output (a file missing, truncated or overwritten, a manifest the loader refuses) is
rebuilt with the status ``rebuilt`` and the reason; a stale one gets ``ok`` and the
reason (``source changed``, ``parameters changed: harshness``).

This runs in the batch's parent process, before any worker starts: it reads JSON and
hashes bytes, and imports nothing of the pre-processing stack, so a rerun over an
up-to-date library starts no worker at all.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

from fourtex import __version__
from fourtex.batch.discover import Task
from fourtex.core.constants import BUNDLE_FORMAT_VERSION, DEFAULT_BUNDLE_STORAGE, PLAIN_BUNDLE_FORMAT_VERSION
from fourtex.core.errors import FourtexError
from fourtex.core.params import PreprocessParams, SBMJobParams
from fourtex.formats.integrity import check_bundle, check_bundle_files
from fourtex.formats.sbmfile import VERSION as SBM_VERSION
from fourtex.formats.sbmfile import check_sbm
from fourtex.io.files import open_regular
from fourtex.io.hashing import sha256_file


@dataclass(frozen=True)
class Plan:
    """What a batch does with one task.

    Attributes
    ----------
    todo : bool
        Whether the output is (re)built.
    status : str
        ``"skipped"`` (up to date); otherwise the status a successful build reports:
        ``"ok"`` (new, stale or forced) or ``"rebuilt"`` (the old output was damaged).
    reason : str
        Why, in words: ``"new"``, ``"forced"``, ``"up to date"``, ``"source changed"``,
        ``"parameters changed: harshness"``, ``"damaged: mip.exr: missing"``.
    info : dict
        Row fields of a skipped output, read from its manifest or header.
    """

    todo: bool
    status: str
    reason: str
    info: dict = field(default_factory=dict)


def sbm_job_params(params: dict | None = None) -> dict:
    """Every option of an SBM job as a plain dict: :class:`SBMJobParams` (its defaults) updated by ``params``.

    Raises ValueError for unknown keys and values out of bounds.
    """
    return SBMJobParams.from_dict(params).to_dict()


def sbm_header_params(params: dict, kind: str) -> dict:
    """The ``params`` an SBM file records for job options ``params`` and input ``kind``.

    `SBMParams.to_dict` of the learning options, plus ``input``, plus ``height_scale``
    for height maps (normal maps do not use it, so changing it leaves them up to date).
    """
    p = SBMJobParams.from_dict(params)
    out = p.learning().to_dict()
    out["input"] = p.input
    if kind == "height":
        out["height_scale"] = float(p.height_scale)
    return out


def bundle_identity(params: PreprocessParams, *, colorspace: str, normal_map: bool, sbm: dict | None,
                    compression: str, storage: str = DEFAULT_BUNDLE_STORAGE) -> dict:
    """What an existing bundle must record (``identity``) to be reused, besides the source hash.

    ``storage`` appears only when it is not ``float``, ``compression`` ``auto`` with
    ``float`` storage is ``zip:1`` (what it writes), and ``format_version`` is 2 for
    ``float`` and 3 otherwise (the format of the split pyramid, which ``auto`` writes for
    8-bit sRGB sources; ``auto`` and ``half`` bundles from before it are rebuilt): so a
    bundle written with ``--storage float`` records exactly what bundles before issue 21
    recorded, and those stay up to date for it.
    """
    sbm_id = None
    if normal_map:
        p = sbm_job_params({k: v for k, v in (sbm or {}).items() if k != "text"})
        sbm_id = {**sbm_header_params(p, "height"), "format_version": SBM_VERSION}
    if storage == "float" and compression == "auto":
        compression = "zip:1"
    out = {"params": params.to_dict(), "colorspace": colorspace, "normal_map": normal_map,
           "sbm": sbm_id, "compression": compression,
           "format_version": PLAIN_BUNDLE_FORMAT_VERSION if storage == "float" else BUNDLE_FORMAT_VERSION,
           "tool": __version__}
    if storage != "float":
        out["storage"] = storage
    return out


def _changed(old, new) -> list[str]:
    """Names of the entries of two identity dicts that differ (nested with dots)."""
    if not isinstance(old, dict) or not isinstance(new, dict):
        return [] if old == new else ["identity"]
    out = []
    for k in sorted(set(old) | set(new), key=str):
        a, b = old.get(k), new.get(k)
        if isinstance(a, dict) and isinstance(b, dict):
            out.extend(f"{k}.{sub}" if sub != "identity" else k for sub in _changed(a, b))
        elif a != b:
            out.append(str(k))
    return out


def _stale(names: list[str]) -> str:
    for key, words in (("tool", "written by another fourtex version"),
                       ("format_version", "written in another format version")):
        if names == [key]:
            return words
    short = [n.removeprefix("params.") for n in names]
    return "parameters changed: " + ", ".join(short[:6]) + (", ..." if len(short) > 6 else "")


def _source_digest(task: Task) -> str | None:
    try:
        return sha256_file(task.source)
    except (OSError, FourtexError):
        return None  # the job reports the unreadable (or not regular) source


def _first_tests(task: Task, force: bool, check) -> tuple[Plan | None, object]:
    """The cheap first tests of an output: ``(plan, check)``, ``plan`` None if they pass.

    ``plan`` is ``new`` (no output), ``forced``, ``damaged: <problem>`` (``check(output)``,
    the first half of the loader's own check, found one) or ``source changed`` (the
    recorded source SHA-256 is not the source's).
    """
    out = Path(task.output)
    if not out.exists():
        return Plan(True, "ok", "new"), None
    if force:
        return Plan(True, "ok", "forced"), None
    result = check(out)
    if result.errors:
        return Plan(True, "rebuilt", "damaged: " + result.describe()), result
    source = result.header.get("source") if isinstance(result.header.get("source"), dict) else {}
    digest = _source_digest(task)
    if digest is None or source.get("sha256") != digest:
        return Plan(True, "ok", "source changed"), result
    return None, result


def _integrity_plan(check) -> Plan | None:
    """``damaged`` for a check with problems, ``ok`` with the reason for an unverified output, else None."""
    if check.errors:
        return Plan(True, "rebuilt", "damaged: " + check.describe())
    if not check.verified:
        return Plan(True, "ok", check.unverified)
    return None


def plan_bundle(task: Task, identity: dict, *, force: bool = False) -> Plan:
    """Whether ``task``'s bundle is up to date with ``identity`` (see the module docstring)."""
    plan, check = _first_tests(task, force, lambda out: check_bundle(out, files=False))
    if plan is not None:
        return plan
    manifest = check.header
    changed = _changed(manifest.get("identity"), identity)
    if changed:
        return Plan(True, "ok", _stale(changed))
    plan = _integrity_plan(check_bundle_files(check))
    if plan is not None:
        return plan
    info = {"width": manifest["width"], "height": manifest["height"], "channels": manifest["channels"],
            "memory_multiple": manifest["memory"]["total_multiple"], "normal_map": task.normal_map}
    return Plan(False, "skipped", "up to date", info)


#: Most bytes of a text export's comment lines read to compare them (its parameters line is short).
_TEXT_HEAD_BYTES = 1 << 16


def _text_export_matches(path: Path, header: dict) -> bool:
    """Whether an SBM text export was written from the SBM file with this header (its comment lines).

    Read through the regular-file opener, at most 64 KiB: a FIFO or a device at
    ``<stem>.sbm.txt`` is simply not a matching export (issue 23).
    """
    try:
        with open_regular(path) as f:
            head = f.read(_TEXT_HEAD_BYTES).split(b"\n")[:3]
    except (OSError, FourtexError):
        return False
    if len(head) < 3:
        return False
    src = header.get("source") or {}
    params = json.dumps(header.get("params", {}), sort_keys=True, separators=(",", ":"))
    want = [f"# source: {src.get('name', '?')} sha256 {src.get('sha256', '?')}", f"# params: {params}"]
    return [line.strip() for line in head[1:3]] == [w.encode("utf-8", "surrogateescape") for w in want]


def plan_sbm(task: Task, params: dict, *, force: bool = False) -> Plan:
    """Whether ``task``'s SBM file is up to date with the job options ``params``."""
    plan, check = _first_tests(task, force, lambda out: check_sbm(out, hashes=False))
    if plan is not None:
        return plan
    header = check.header
    source = header.get("source") if isinstance(header.get("source"), dict) else {}
    if header.get("version") != SBM_VERSION:
        return Plan(True, "ok", "written in another format version")
    if header.get("fourtex_version") != __version__:
        return Plan(True, "ok", "written by another fourtex version")
    changed = _changed(header.get("params"), sbm_header_params(params, source.get("kind")))
    if changed:
        return Plan(True, "ok", _stale(changed))
    out = Path(task.output)
    plan = _integrity_plan(check_sbm(out))
    if plan is not None:
        return plan
    text = Path(str(out) + ".txt")
    if sbm_job_params(params)["text"] and not _text_export_matches(text, header):
        return Plan(True, "ok", "text export missing or stale")
    levels = header.get("levels") or []
    info = {"kind": source.get("kind"), "width": header.get("width"), "height": header.get("height"),
            "levels": len(levels), "k": [lv.get("k") for lv in levels],
            "replaced_normals": source.get("replaced_normals"), "sha256": source.get("sha256")}
    return Plan(False, "skipped", "up to date", info)
