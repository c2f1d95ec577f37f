"""Integrity records: the size and SHA-256 of what fourtex writes, and their verification.

A bundle's manifest (format version 2 on) lists one record per file beside it::

    "integrity": {"freqsets.exr": {"size": 52288, "sha256": "9f2c..."},
                  "mip.exr": {"size": 2301102, "sha256": "41aa..."}}

An SBM file cannot hold the hash of its own bytes, so its header records the SHA-256 of
its arrays instead (``integrity.arrays_sha256``: every array's bytes in header order --
level by level, ``direction``, ``weight``, ``spread``, ``covariance`` -- without the
padding), and its size must equal the end of its last array.

Verification does the cheap checks first (the file is there, its size) and hashes only
when they pass, so checking an up-to-date library reads each file once. Everything here
reads JSON and bytes only (no image library), so the batch parent, ``fourtex inspect``
and ``fourtex verify`` stay light.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fourtex.core.constants import BUNDLE_FORMAT, BUNDLE_FORMAT_VERSION
from fourtex.core.errors import FourtexError
from fourtex.formats.sbmfile import ARRAY_NAMES, read_sbm_header
from fourtex.io.hashing import sha256_file

#: Manifest (and SBM header) key of the records.
INTEGRITY_KEY = "integrity"
_CHUNK = 1 << 20


def file_record(path) -> dict:
    """``{"size": bytes, "sha256": hex}`` of one file."""
    return {"size": os.path.getsize(path), "sha256": sha256_file(path)}


def record_files(folder, names) -> dict:
    """Records of the files ``names`` inside ``folder``: name -> `file_record`."""
    folder = Path(folder)
    return {name: file_record(folder / name) for name in names}


def verify_records(folder, records: dict) -> list[str]:
    """Problems with the files of ``records`` inside ``folder`` (empty: all intact).

    Each problem names the file: ``"mip.exr: missing"``, ``"mip.exr: 100 bytes, the
    manifest records 2301102"`` or ``"freqsets.exr: content differs from its SHA-256"``.
    """
    folder = Path(folder)
    problems = []
    for name, rec in sorted(records.items()):
        path = folder / name
        if not isinstance(rec, dict) or not isinstance(rec.get("size"), int) or not isinstance(rec.get("sha256"), str):
            problems.append(f"{name}: malformed integrity record")
            continue
        try:
            size = path.stat().st_size if path.is_file() else None
        except OSError:
            size = None
        if size is None:
            problems.append(f"{name}: missing")
        elif size != rec["size"]:
            problems.append(f"{name}: {size} bytes, the manifest records {rec['size']}")
        else:
            try:
                digest = sha256_file(path)
            except OSError as e:
                problems.append(f"{name}: unreadable ({e.strerror or e})")
                continue
            except FourtexError as e:
                problems.append(f"{name}: unreadable ({e.reason})")
                continue
            if digest != rec["sha256"]:
                problems.append(f"{name}: content differs from its recorded SHA-256")
    return problems


@dataclass
class Check:
    """What verifying one output found.

    Attributes
    ----------
    path : str
    kind : {"bundle", "sbm"}
    problems : list of str
        Empty when the output is intact.
    verified : bool
        False when the output predates integrity records (nothing to compare against);
        it is then neither known good nor known damaged.
    header : dict or None
        The manifest or SBM header, when it could be read.
    """

    path: str
    kind: str
    problems: list = field(default_factory=list)
    verified: bool = True
    header: dict | None = None

    @property
    def ok(self) -> bool:
        return not self.problems

    @property
    def status(self) -> str:
        """``"valid"``, ``"damaged"`` or ``"unverified"`` (intact as far as can be told, but no records)."""
        if self.problems:
            return "damaged"
        return "valid" if self.verified else "unverified"

    def describe(self) -> str:
        """The problems on one line (``"mip.exr: missing; ..."``)."""
        if self.problems:
            return "; ".join(self.problems)
        return "intact" if self.verified else "no integrity records (written before bundle format 2)"


def read_manifest_json(bundle_dir) -> dict:
    """The manifest of a bundle folder as JSON (format name and version checked, nothing else).

    Raises
    ------
    FourtexError
        No manifest, unreadable JSON, not a fourtex bundle, or a newer format version.
    """
    path = Path(bundle_dir) / "manifest.json"
    try:
        manifest = json.loads(path.read_bytes())
    except FileNotFoundError:
        raise FourtexError("not a fourtex bundle (no manifest.json)", str(bundle_dir)) from None
    except (OSError, ValueError) as e:  # ValueError: bad JSON or bad UTF-8
        raise FourtexError(f"unreadable manifest ({e})", str(path)) from None
    if not isinstance(manifest, dict) or manifest.get("format") != BUNDLE_FORMAT:
        raise FourtexError("not a fourtex bundle manifest", str(path))
    version = manifest.get("format_version")
    if not isinstance(version, int) or version > BUNDLE_FORMAT_VERSION:
        raise FourtexError(f"bundle format version {version!r} is not one this fourtex reads "
                           f"(1..{BUNDLE_FORMAT_VERSION})", str(path))
    return manifest


def verify_bundle(bundle_dir) -> Check:
    """Verify a bundle folder against its manifest's integrity records.

    A missing or unreadable manifest is a problem; so is a file the manifest lists
    (``files``) without a record, a missing file, a wrong size or a wrong hash.
    """
    bundle_dir = Path(bundle_dir)
    check = Check(str(bundle_dir), "bundle")
    try:
        manifest = read_manifest_json(bundle_dir)
    except FourtexError as e:
        check.problems.append("manifest.json: " + e.reason)
        return check
    check.header = manifest
    records = manifest.get(INTEGRITY_KEY)
    listed = manifest.get("files")
    listed = sorted(v for v in listed.values() if isinstance(v, str)) if isinstance(listed, dict) else []
    if records is None:
        check.verified = False
        check.problems.extend(f"{name}: missing" for name in listed if not (bundle_dir / name).is_file())
        return check
    if not isinstance(records, dict):
        check.problems.append("manifest.json: malformed integrity records")
        return check
    check.problems.extend(f"{name}: listed in the manifest but has no integrity record"
                          for name in listed if name not in records)
    check.problems.extend(verify_records(bundle_dir, records))
    return check


def sbm_arrays_sha256(levels) -> str:
    """SHA-256 of the arrays of an SBM pyramid as `fourtex.formats.sbmfile.write_sbm` stores them.

    ``levels`` are `SBMLevel` objects, level 0 first; a missing covariance counts as the
    zeros the writer stores.
    """
    h = hashlib.sha256()
    for lv in levels:
        for name in ARRAY_NAMES:
            a = getattr(lv, name)
            if a is None:
                a = np.zeros(lv.direction.shape, "<f4")
            h.update(np.ascontiguousarray(a, dtype="<f4").data)
    return h.hexdigest()


def verify_sbm(path) -> Check:
    """Verify an SBM file: its header reads, its size matches the arrays, their hash matches."""
    path = Path(path)
    check = Check(str(path), "sbm")
    try:
        header = read_sbm_header(path)
    except FourtexError as e:
        check.problems.append(e.reason)
        return check
    check.header = header
    try:
        spans = [(int(a["offset"]), int(a["nbytes"]))
                 for entry in header["levels"] for name in ARRAY_NAMES
                 if name in entry["arrays"] for a in (entry["arrays"][name],)]
    except (KeyError, TypeError, ValueError):
        check.problems.append("corrupt SBM header (array entries)")
        return check
    end = max((o + n for o, n in spans), default=0)
    size = path.stat().st_size
    if size != end:
        check.problems.append(f"{size} bytes, the header's arrays end at byte {end}"
                              + (" (truncated)" if size < end else ""))
        return check
    want = (header.get(INTEGRITY_KEY) or {}).get("arrays_sha256") if isinstance(header.get(INTEGRITY_KEY),
                                                                             dict) else None
    if want is None:
        check.verified = False
        return check
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for offset, nbytes in spans:
            f.seek(offset)
            left = nbytes
            while left > 0:
                chunk = f.read(min(left, _CHUNK))
                if not chunk:
                    break
                h.update(chunk)
                left -= len(chunk)
    if h.hexdigest() != want:
        check.problems.append("arrays differ from their recorded SHA-256")
    return check
