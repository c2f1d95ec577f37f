"""Incremental plans: each reason an output is (re)built or skipped."""

import json
from pathlib import Path

import numpy as np
import pytest

from fourtex import __version__
from fourtex.batch.discover import Task
from fourtex.batch.incremental import Plan, bundle_identity, plan_bundle, plan_sbm, sbm_header_params, sbm_job_params
from fourtex.batch.jobs import preprocess_job, sbm_task
from fourtex.core.params import PreprocessParams
from fourtex.formats.sbmfile import read_sbm_header
from fourtex.io.images import write_image

P = PreprocessParams()


def identity(params=P, normal_map=False):
    return bundle_identity(params, colorspace="auto", normal_map=normal_map, sbm={"vectors": "auto"},
                           compression="auto")


@pytest.fixture
def built(tmp_path, rng):
    write_image(tmp_path / "t.png", rng.random((16, 16, 3)))
    task = Task(str(tmp_path / "t.png"), str(tmp_path / "out" / "t.ftex"))
    assert preprocess_job(task, P, sbm_params={"vectors": "auto"})["status"] == "ok"
    return task


def test_bundle_plans(tmp_path, built, rng):
    assert plan_bundle(Task(built.source, str(tmp_path / "none.ftex")), identity()) == Plan(True, "ok", "new")
    p = plan_bundle(built, identity())
    assert (p.todo, p.status, p.reason) == (False, "skipped", "up to date")
    m = json.loads((tmp_path / "out" / "t.ftex" / "manifest.json").read_text())
    assert p.info == {"width": 16, "height": 16, "channels": 3, "normal_map": False,
                      "memory_multiple": m["memory"]["total_multiple"]}
    assert plan_bundle(built, identity(), force=True) == Plan(True, "ok", "forced")
    assert plan_bundle(built, identity(P.replace(harshness=0.5, angles=3))).reason == \
        "parameters changed: angles, harshness"
    other_tool = {**identity(), "tool": "0.0.1"}
    assert plan_bundle(built, other_tool).reason == "written by another fourtex version"
    write_image(built.source, rng.random((16, 16, 3)))
    assert plan_bundle(built, identity()).reason == "source changed"


def test_damage_beats_skip_but_staleness_is_checked_first(built, rng):
    out = built.output
    (Path(out) / "freqsets.exr").write_bytes(b"junk")
    p = plan_bundle(built, identity())
    recorded = json.loads((Path(out) / "manifest.json").read_text())["integrity"]["freqsets.exr"]["size"]
    assert (p.status, p.reason) == ("rebuilt", f"damaged: freqsets.exr: 4 bytes, the manifest records {recorded}")
    # a stale bundle is rebuilt as stale (status ok) without hashing its files
    assert plan_bundle(built, identity(P.replace(sigma=1.0))).status == "ok"


def test_identity_is_the_dataclasses_to_dict_plus_versions():
    ident = identity(normal_map=True)
    # the newest format the storage can write: 3 (a split pyramid) for auto, 2 for float (issue 21)
    assert ident["params"] == P.to_dict() and ident["tool"] == __version__ and ident["format_version"] == 3
    floats = bundle_identity(P, colorspace="auto", normal_map=False, sbm=None, compression="auto", storage="float")
    assert floats["format_version"] == 2 and "storage" not in floats
    assert ident["sbm"]["vectors"] == "auto" and ident["sbm"]["format_version"] == 2
    assert identity()["sbm"] is None


def normal_png(path, rng):
    n = rng.normal(0, 0.3, (12, 12, 3))
    n[:, :, 2] = 1
    write_image(path, (n / np.linalg.norm(n, axis=2, keepdims=True) + 1) / 2, encoding="linear")
    return path


@pytest.mark.parametrize("kind", ["normal", "height"])
def test_sbm_plans_depend_on_the_parameters_the_input_uses(tmp_path, rng, kind):
    src = normal_png(tmp_path / "a.png", rng) if kind == "normal" else tmp_path / "a.png"
    if kind == "height":
        write_image(src, rng.random((12, 12, 1)), dtype="uint16")
    task = Task(str(src), str(tmp_path / "a.sbm"))
    params = sbm_job_params({"height_scale": 2.0})
    assert sbm_task(task, 1, params=params)["status"] == "ok"
    assert read_sbm_header(task.output)["params"] == sbm_header_params(params, kind)
    assert plan_sbm(task, params).status == "skipped"
    rescaled = plan_sbm(task, {**params, "height_scale": 3.0})
    # normal maps do not use the height scale: changing it leaves them up to date
    assert (rescaled.status, rescaled.reason) == (("skipped", "up to date") if kind == "normal"
                                                  else ("ok", "parameters changed: height_scale"))
    assert plan_sbm(task, {**params, "vectors": 2}).reason == "parameters changed: vectors"
    assert plan_sbm(task, {**params, "text": True}).reason == "text export missing or stale"


def test_sbm_text_export_follows_its_file(tmp_path, rng):
    task = Task(str(normal_png(tmp_path / "a.png", rng)), str(tmp_path / "a.sbm"))
    with_text = sbm_job_params({"text": True})
    assert sbm_task(task, 1, params=with_text)["status"] == "ok"
    assert plan_sbm(task, with_text).status == "skipped"
    assert sbm_task(task, 1, params=sbm_job_params({"vectors": 3}))["status"] == "ok"
    assert not (tmp_path / "a.sbm.txt").exists()  # it described the old file
