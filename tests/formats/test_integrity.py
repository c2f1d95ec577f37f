"""Integrity records of bundles and SBM files, and their verification."""

import hashlib
import json
import struct

import numpy as np
import pytest

from fourtex.batch.discover import Task
from fourtex.batch.jobs import preprocess_job, sbm_job
from fourtex.bump.normals import encode_normals
from fourtex.core.params import PreprocessParams
from fourtex.formats.integrity import (
    DIGEST_KEY,
    file_record,
    read_bundle_manifest,
    record_files,
    verify_bundle,
    verify_sbm,
)
from fourtex.formats.sbmfile import read_sbm_header
from fourtex.formats.validate import FormatError
from fourtex.io.images import write_image


@pytest.fixture
def bundle(tmp_path, rng):
    write_image(tmp_path / "t.png", rng.random((20, 24, 3)))
    row = preprocess_job(Task(str(tmp_path / "t.png"), str(tmp_path / "t.ftex")), PreprocessParams())
    assert row["status"] == "ok", row["error"]
    return tmp_path / "t.ftex"


@pytest.fixture
def sbm(tmp_path, rng):
    n = rng.normal(0, 0.3, (12, 10, 3))
    n[:, :, 2] = 1
    write_image(tmp_path / "w_n.png", encode_normals(n / np.linalg.norm(n, axis=2, keepdims=True)),
                encoding="linear")
    assert sbm_job(tmp_path / "w_n.png", tmp_path / "w.sbm")["status"] == "ok"
    return tmp_path / "w.sbm"


def test_manifest_records_every_file_independently_hashed(bundle):
    m = json.loads((bundle / "manifest.json").read_text())
    assert m["format_version"] == 3  # an sRGB source's split pyramid (docs/formats.md, "Storage precision")
    assert sorted(m["integrity"]) == sorted(m["files"].values()) == ["freqsets.exr", "mip.exr", "mip_residual.exr"]
    for name, rec in m["integrity"].items():
        data = (bundle / name).read_bytes()
        assert rec == {"size": len(data), "sha256": hashlib.sha256(data).hexdigest()}
    assert verify_bundle(bundle).status == "valid" and verify_bundle(bundle).problems == []


@pytest.mark.parametrize("damage, problem", [
    ("delete", "mip.exr: missing"),
    ("delete residual", "mip_residual.exr: missing"),
    ("flip residual", "mip_residual.exr: content differs from its recorded SHA-256"),
    ("truncate", "mip.exr: {n} bytes, the manifest records {size}"),
    ("junk", "freqsets.exr: content differs from its recorded SHA-256"),
    ("flip", "mip.exr: content differs from its recorded SHA-256"),
    ("manifest", "manifest.json: corrupt manifest (Expecting property name"),
])
def test_each_damage_is_named(bundle, damage, problem):
    size = (bundle / "mip.exr").stat().st_size
    if damage == "delete":
        (bundle / "mip.exr").unlink()
    elif damage == "truncate":
        (bundle / "mip.exr").write_bytes((bundle / "mip.exr").read_bytes()[:100])
    elif damage == "junk":
        p = bundle / "freqsets.exr"
        p.write_bytes(b"\0" * p.stat().st_size)
    elif damage == "delete residual":
        (bundle / "mip_residual.exr").unlink()
    elif damage.startswith("flip"):
        p = bundle / ("mip_residual.exr" if damage.endswith("residual") else "mip.exr")
        raw = bytearray(p.read_bytes())
        raw[len(raw) // 2] ^= 1
        p.write_bytes(bytes(raw))
    else:
        (bundle / "manifest.json").write_text("{ not json")
    check = verify_bundle(bundle)
    assert check.status == "damaged"
    assert check.problems[0].startswith(problem.format(n=100, size=size)), check.problems


@pytest.fixture
def float_bundle(tmp_path, rng):
    """A bundle of ``--storage float``: the files a format-1 writer wrote (no residual file)."""
    write_image(tmp_path / "f.png", rng.random((20, 24, 3)))
    row = preprocess_job(Task(str(tmp_path / "f.png"), str(tmp_path / "f.ftex")), PreprocessParams(),
                         storage="float")
    assert row["status"] == "ok", row["error"]
    return tmp_path / "f.ftex"


def test_a_version_1_bundle_is_unverified_not_damaged(float_bundle):
    bundle = float_bundle
    m = json.loads((bundle / "manifest.json").read_text())
    del m["integrity"], m[DIGEST_KEY]  # what a format-1 writer wrote: neither
    m["format_version"] = 1
    (bundle / "manifest.json").write_text(json.dumps(m))
    check = verify_bundle(bundle)
    assert check.status == "unverified" and check.problems == []
    (bundle / "mip.exr").unlink()
    assert verify_bundle(bundle).problems == ["mip.exr: missing"]


def test_records(tmp_path):
    (tmp_path / "a").write_bytes(b"abc")
    rec = record_files(tmp_path, ["a"])
    assert rec == {"a": file_record(tmp_path / "a")} and rec["a"] == {"size": 3,
                                                                     "sha256": hashlib.sha256(b"abc").hexdigest()}


@pytest.mark.parametrize("record, problem", [
    ({"size": "3"}, "manifest.json: integrity.mip.exr.size: expected an integer, got '3'"),
    ({"size": 3, "sha256": "XYZ"}, "manifest.json: integrity.mip.exr.sha256: expected 64 lowercase hex digits"),
    (None, "manifest.json: integrity: no record of 'mip.exr', which files lists"),
])
def test_malformed_records_are_named(bundle, record, problem):
    m = json.loads((bundle / "manifest.json").read_text())
    if record is None:
        del m["integrity"]["mip.exr"]
    else:
        m["integrity"]["mip.exr"] = record
    (bundle / "manifest.json").write_text(json.dumps(m))
    check = verify_bundle(bundle)
    assert check.status == "damaged" and check.problems[0].startswith(problem), check.problems


def test_newer_or_foreign_manifests_are_refused(bundle):
    m = json.loads((bundle / "manifest.json").read_text())
    for change, words in (({"format_version": 99}, "format_version: bundle format version 99 is newer"),
                          ({"format": "x"}, "not a fourtex bundle")):
        (bundle / "manifest.json").write_text(json.dumps({**m, **change}))
        with pytest.raises(FormatError, match=words):
            read_bundle_manifest(bundle)


def _arrays_bytes(path):
    """The SBM file's array bytes in header order, read with struct and json only."""
    raw = path.read_bytes()
    (n,) = struct.unpack("<I", raw[8:12])
    header = json.loads(raw[12:12 + n])
    out = b""
    for entry in header["levels"]:
        for name in ("direction", "weight", "spread", "covariance"):
            a = entry["arrays"][name]
            out += raw[a["offset"]:a["offset"] + a["nbytes"]]
    return header, out


def test_sbm_header_records_its_arrays_hash(sbm):
    header, arrays = _arrays_bytes(sbm)
    assert header["integrity"]["arrays_sha256"] == hashlib.sha256(arrays).hexdigest()
    assert sorted(header["integrity"]) == ["arrays_sha256", "header_sha256"]
    assert verify_sbm(sbm).status == "valid"


@pytest.mark.parametrize("damage", ["truncate", "flip", "append", "junk"])
def test_sbm_damage_is_found(sbm, damage):
    raw = bytearray(sbm.read_bytes())
    if damage == "truncate":
        raw = raw[:-8]
    elif damage == "flip":
        raw[-5] ^= 0x40  # inside the last array
    elif damage == "append":
        raw += b"\0" * 64
    else:
        raw = bytearray(b"\0" * len(raw))
    sbm.write_bytes(bytes(raw))
    check = verify_sbm(sbm)
    assert check.status == "damaged", check.problems


def test_sbm_without_record_is_unverified(sbm):
    raw = sbm.read_bytes()
    header = read_sbm_header(sbm)
    (n,) = struct.unpack("<I", raw[8:12])
    text = raw[12:12 + n].decode()
    records = json.dumps(header["integrity"], sort_keys=True, separators=(",", ":"))
    stripped = text.replace('"integrity":' + records + ",", "")
    sbm.write_bytes(raw[:12] + (stripped + " " * (n - len(stripped))).encode() + raw[12 + n:])
    assert "integrity" not in read_sbm_header(sbm)
    assert verify_sbm(sbm).status == "unverified"
