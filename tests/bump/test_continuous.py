"""SBM learning from the continuous (bilinear) normal field (fourtex.bump.continuous, SBMParams.learn_from)."""

import numpy as np
import pytest

from fourtex.batch.discover import Task
from fourtex.batch.incremental import plan_sbm
from fourtex.batch.jobs import sbm_job
from fourtex.bump.continuous import bilinear_field, field_subsamples
from fourtex.bump.normals import encode_normals
from fourtex.bump.sbm import sbm_pyramid
from fourtex.core.params import SBMParams
from fourtex.formats.sbmfile import read_sbm_header
from fourtex.io.images import write_image


def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _random_map(h, w, seed=0):
    return _unit(np.random.default_rng(seed).normal(size=(h, w, 3)) + [0, 0, 2.0])


def _field_at(normals, u, v):
    """Independent numpy: the renormalised bilinear normal at texel coordinates (u, v), wrapping."""
    H, W = normals.shape[:2]
    x0, y0 = np.floor(u).astype(int), np.floor(v).astype(int)
    fx, fy = (u - x0)[..., None], (v - y0)[..., None]
    x1, y1 = (x0 + 1) % W, (y0 + 1) % H
    x0, y0 = x0 % W, y0 % H
    n = ((1 - fx) * (1 - fy) * normals[y0, x0] + fx * (1 - fy) * normals[y0, x1]
         + (1 - fx) * fy * normals[y1, x0] + fx * fy * normals[y1, x1])
    return _unit(n)


@pytest.mark.parametrize("P", [1, 2, 3, 4])
@pytest.mark.parametrize("shape", [(4, 4), (3, 5), (1, 6)])
def test_bilinear_field_is_the_bilinear_reconstruction(P, shape):
    n = _random_map(*shape, seed=P)
    f = bilinear_field(n, P)
    H, W = shape
    assert f.shape == (P * H, P * W, 3)
    off = (np.arange(P) + 0.5) / P - 0.5
    u = (np.arange(W)[:, None] + off).ravel()
    v = (np.arange(H)[:, None] + off).ravel()
    np.testing.assert_allclose(f, _field_at(n, u[None, :], v[:, None]), atol=1e-14)
    if P % 2 == 1:   # the middle sub-cell sits on the texel centre (renormalised: to rounding)
        np.testing.assert_allclose(f[P // 2::P, P // 2::P], n, rtol=0, atol=1e-15)


def test_field_subsamples_bounds_the_memory():
    assert field_subsamples(256, 256, 4) == 4
    assert field_subsamples(1024, 1024, 4) == 2
    assert field_subsamples(4096, 4096, 4) == 1
    assert field_subsamples(8, 8, 1) == 1


def _ramp(W=16, H=4, step=0.15):
    """Normals tilting about y by a linear angle per column (rows alike)."""
    th = step * (np.arange(W) - (W - 1) / 2)
    n = np.stack([np.sin(th), np.zeros(W), np.cos(th)], axis=1)
    return np.repeat(n[None], H, axis=0)


def test_continuous_groups_match_the_field_of_a_ramp():
    """One group (k = 1) per level-2 texel of a ramp: its spread Q and covariance match
    the exact distribution of the bilinear field over the block's area (a 256-point
    quadrature of it) far better when learnt from the field than from texel centres."""
    n = _ramp()
    exact_q, exact_c = [], []
    for i in range(4):     # level 2: 4 x 1 texels, block i covers u in [4i - 0.5, 4i + 3.5)
        u = 4 * i - 0.5 + (np.arange(1024) + 0.5) / 256
        f = _field_at(n, u, np.zeros_like(u))
        m = f.mean(axis=0)
        exact_q.append(1 - np.linalg.norm(m))
        d = m / np.linalg.norm(m)
        t = _unit(np.cross([0.0, 1.0, 0.0], d))  # the tilt direction, across d
        exact_c.append(np.mean((f @ t) ** 2))
    exact_q, exact_c = np.array(exact_q), np.array(exact_c)
    res = {}
    for lf in ("continuous", "texels"):
        lv = sbm_pyramid(n, vectors=1, learn_from=lf).levels[2]
        q = lv.spread[0, :, 0].astype(float)
        c = lv.covariance[0, :, 0, :].astype(float)
        mid = slice(1, 3)   # interior blocks: the ramp's wrap seam lies in blocks 0 and 3
        res[lf] = (np.abs(q - exact_q)[mid].max(), np.abs(c[:, 0] + c[:, 2] - exact_c)[mid].max())
    cq, cc = res["continuous"]
    tq, tc = res["texels"]
    assert cq < 0.2 * tq and cc < 0.2 * tc, res
    assert cq < 0.05 * exact_q.min(), (res, exact_q)


def test_continuous_learning_is_deterministic_and_fills_more_slots_than_the_block():
    n = _random_map(8, 8, seed=4)
    a = sbm_pyramid(n, vectors=16)
    b = sbm_pyramid(n, vectors=16)
    t = sbm_pyramid(n, vectors=16, learn_from="texels")
    for la, lb in zip(a.levels, b.levels, strict=True):
        np.testing.assert_array_equal(la.direction, lb.direction)
        np.testing.assert_array_equal(la.weight, lb.weight)
        np.testing.assert_array_equal(la.spread, lb.spread)
    # Level 1: 2x2 texels per block, so texel-centre learning has 4 slots; the field of
    # the block (4 x 4 sub-cells per texel) has 64 distinct vectors for all 16.
    assert t.levels[1].k == 4 and a.levels[1].k == 16
    for lv in a.levels[1:]:
        np.testing.assert_allclose(lv.weight.sum(axis=-1), 1.0, rtol=1e-5)
        live = lv.weight > 0
        np.testing.assert_allclose(np.linalg.norm(lv.direction[live], axis=-1), 1.0, rtol=1e-5)
    # learn_subsamples = 1 is texel-centre learning, bit for bit.
    one = sbm_pyramid(n, vectors=16, learn_subsamples=1)
    for lo, lt in zip(one.levels, t.levels, strict=True):
        np.testing.assert_array_equal(lo.direction, lt.direction)


@pytest.mark.parametrize("kw, msg", [({"learn_from": "edges"}, "learn_from"),
                                     ({"learn_subsamples": 0}, "learn_subsamples"),
                                     ({"learn_subsamples": 17}, "learn_subsamples"),
                                     ({"learn_subsamples": 2.5}, "learn_subsamples")])
def test_bad_learn_params(kw, msg):
    with pytest.raises(ValueError, match=msg):
        SBMParams(**kw)


def test_sbm_header_records_learn_from_and_batches_see_it(tmp_path):
    src = tmp_path / "ramp_normal.png"
    write_image(src, encode_normals(_random_map(8, 8, seed=1)).astype(np.float32))
    out = tmp_path / "ramp.sbm"
    assert sbm_job(src, out, {"learn_from": "texels"})["status"] == "ok"
    hdr = read_sbm_header(out)["params"]
    assert hdr["learn_from"] == "texels" and hdr["learn_subsamples"] == 4
    p = SBMParams.from_dict({k: v for k, v in hdr.items() if k in SBMParams().to_dict()})
    assert p == SBMParams(learn_from="texels")
    task = Task(str(src), str(out), True, "ramp.sbm")
    assert not plan_sbm(task, {"learn_from": "texels"}).todo
    plan = plan_sbm(task, {})   # the default learns from the continuous field: stale
    assert plan.todo and "learn_from" in plan.reason
    # A file written before learn_from existed (no such key) is stale too.
    assert "learn_from" in SBMParams().to_dict()
