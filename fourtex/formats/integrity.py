"""Integrity records and the one check of a bundle that verify, incremental runs, inspect and the loader share.

A bundle's manifest (format version 2 on) lists one record per file beside it::

    "integrity": {"freqsets.exr": {"size": 52288, "sha256": "9f2c..."},
                  "mip.exr": {"size": 2301102, "sha256": "41aa..."}}

and, since issue 23, ``"manifest_sha256"``: the SHA-256 of the manifest's own canonical
JSON without that key (:func:`fourtex.formats.validate.canonical_sha256`), so an edited
manifest -- a flipped bit in a level's ``height``, a bin's ``count``, a renamed key -- is
damage, not a different meaning. An SBM file cannot hold the hash of its own bytes
either; see :mod:`fourtex.formats.sbmfile` for its records.

:func:`check_bundle` is the whole check: the manifest read through the size-bounded
regular-file opener, its schema and consistency (:func:`fourtex.formats.validate.validate_manifest`,
the same as the loader's), its digest, its records, then each file's size and, when
asked, its hash. What it calls valid, :func:`fourtex.formats.bundle.load_bundle` loads;
what it calls damaged, the loader refuses with the same error. Cheap checks come first,
and hashing only when they pass, so checking an up-to-date library reads each file
once. Everything here reads JSON and bytes only (no image library), so the batch
parent, ``fourtex inspect`` and ``fourtex verify`` stay light.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

from fourtex.core.constants import BUNDLE_FORMAT, BUNDLE_FORMAT_VERSION
from fourtex.core.errors import FourtexError
from fourtex.formats.sbmfile import check_sbm, sbm_arrays_sha256
from fourtex.formats.validate import (
    MAX_JSON_BYTES,
    Check,
    FormatError,
    canonical_sha256,
    parse_json,
    validate_manifest,
    validate_records,
)
from fourtex.io.files import describe_mode, read_regular
from fourtex.io.hashing import sha256_file

__all__ = ["INTEGRITY_KEY", "DIGEST_KEY", "Check", "check_bundle", "check_bundle_files", "verify_bundle",
           "verify_sbm", "check_sbm", "read_bundle_manifest", "seal_manifest", "file_record", "record_files",
           "sbm_arrays_sha256"]

#: Manifest (and SBM header) key of the records.
INTEGRITY_KEY = "integrity"
#: Manifest key of the manifest's own digest.
DIGEST_KEY = "manifest_sha256"
#: Why a format-2 bundle without a digest is unverified.
NO_DIGEST = "no manifest digest (written before issue 23)"
NO_RECORDS = "no integrity records (written before bundle format 2)"


def file_record(path) -> dict:
    """``{"size": bytes, "sha256": hex}`` of one file."""
    return {"size": os.path.getsize(path), "sha256": sha256_file(path)}


def record_files(folder, names) -> dict:
    """Records of the files ``names`` inside ``folder``: name -> `file_record`."""
    folder = Path(folder)
    return {name: file_record(folder / name) for name in names}


def seal_manifest(manifest: dict) -> dict:
    """Add ``manifest_sha256`` (the digest of everything else) to a finished manifest; returns it."""
    manifest.pop(DIGEST_KEY, None)
    manifest[DIGEST_KEY] = canonical_sha256(manifest, drop=(DIGEST_KEY,))
    return manifest


def read_bundle_manifest(bundle_dir) -> tuple[dict, tuple]:
    """The manifest of a bundle folder, read and validated: ``(manifest, layout)``.

    ``layout`` is what :func:`fourtex.formats.validate.validate_manifest` returns
    (parameters, level sizes, bins, counts). The file is read through the regular-file
    opener with a size bound (a FIFO or ``/dev/zero`` at ``manifest.json`` fails at once).

    Raises
    ------
    FormatError
        Not a bundle, an unreadable or corrupt manifest, a newer format version, or a
        manifest that does not follow the schema; names the file and the key.
    """
    path = Path(bundle_dir) / "manifest.json"
    try:
        raw = read_regular(path, MAX_JSON_BYTES, "manifest")
    except FourtexError as e:
        if e.reason == "no such file":
            raise FormatError("not a fourtex bundle (no manifest.json)", str(bundle_dir)) from None
        raise FormatError(e.reason, str(path)) from None
    manifest = parse_json(raw, str(path), "manifest")
    if manifest.get("format") != BUNDLE_FORMAT:
        raise FormatError(f"not a fourtex bundle (format {manifest.get('format')!r})", str(path), "format")
    version = manifest.get("format_version")
    if isinstance(version, bool) or not isinstance(version, int) or version < 1:
        raise FormatError(f"expected an integer >= 1, got {version!r}", str(path), "format_version")
    if version > BUNDLE_FORMAT_VERSION:
        raise FormatError(f"bundle format version {version} is newer than this fourtex reads "
                          f"({BUNDLE_FORMAT_VERSION})", str(path), "format_version")
    return manifest, validate_manifest(manifest, str(path))


def check_bundle(bundle_dir, *, files: bool = True, hashes: bool = True) -> Check:
    """Check a bundle folder as far as it can be told without decoding its images.

    Parameters
    ----------
    bundle_dir : path
    files : bool
        Also check the files beside the manifest (else the manifest alone; continue
        with :func:`check_bundle_files`).
    hashes : bool
        Hash the files whose size is right (else sizes only).

    Returns
    -------
    Check
        ``header`` and ``layout`` are set when the manifest follows the schema.
    """
    bundle_dir = Path(bundle_dir)
    check = Check(bundle_dir, "bundle")
    path = bundle_dir / "manifest.json"
    try:
        manifest, layout = read_bundle_manifest(bundle_dir)
        records = validate_records(manifest, str(path))
    except FormatError as e:
        check.errors.append(e)
        return check
    check.header, check.layout = manifest, layout
    if DIGEST_KEY in manifest:
        if manifest[DIGEST_KEY] != canonical_sha256(manifest, drop=(DIGEST_KEY,)):
            check.fail("content differs from its recorded SHA-256 (edited or damaged)", path, DIGEST_KEY)
            return check
    elif records is not None:
        check.verified, check.unverified = False, NO_DIGEST
    if records is None:
        check.verified, check.unverified = False, NO_RECORDS
    check.records = records
    if files:
        check_bundle_files(check, hashes=hashes)
    return check


def check_bundle_files(check: Check, *, hashes: bool = True) -> Check:
    """The second half of :func:`check_bundle`: each listed file is there, a regular file, of its recorded size
    (and hash); without records (format 1) only that it is there."""
    if check.header is None:
        return check
    folder = Path(check.path)
    records = check.records
    names = sorted(check.header["files"].values())
    sized = []
    for name in names:
        path = folder / name
        try:
            st = os.stat(path)
        except FileNotFoundError:
            check.fail("missing", path)
            continue
        except OSError as e:
            check.fail(f"cannot read ({e.strerror or e})", path)
            continue
        if not stat.S_ISREG(st.st_mode):
            check.fail(f"not a regular file ({describe_mode(st.st_mode)})", path)
        elif records is not None and st.st_size != records[name]["size"]:
            check.fail(f"{st.st_size} bytes, the manifest records {records[name]['size']}", path)
        else:
            sized.append(name)
    if hashes and records is not None and not check.errors:
        for name in sized:
            try:
                digest = sha256_file(folder / name)
            except FourtexError as e:
                check.fail(e.reason, folder / name)
                continue
            if digest != records[name]["sha256"]:
                check.fail("content differs from its recorded SHA-256", folder / name)
    return check


def verify_bundle(bundle_dir) -> Check:
    """The full check of a bundle (:func:`check_bundle` with sizes and hashes): what ``fourtex verify`` runs."""
    return check_bundle(bundle_dir)


def verify_sbm(path) -> Check:
    """The full check of an SBM file (:func:`fourtex.formats.sbmfile.check_sbm`)."""
    return check_sbm(path)
