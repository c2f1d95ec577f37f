import numba
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fourtex._kernels.frames import frame
from fourtex.bump.continuous import bilinear_field
from fourtex.bump.normals import decode_normals, encode_normals, height_to_normals
from fourtex.bump.sbm import learn_block, sbm_level, sbm_pyramid, toksvig_exponent, toksvig_factor, vmf_kappa
from fourtex.core.levels import block_bounds, level_sizes
from fourtex.core.params import MAX_VECTORS, SBMParams


def unit(v):
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def random_unit(rng, shape):
    return unit(rng.normal(size=shape + (3,)))


def block_mean(normals, level, sizes):
    """Mean level-0 normal of every level-L block, by an independent loop over texels."""
    h, w = normals.shape[:2]
    wl, hl = sizes[level]
    out = np.zeros((hl, wl, 3))
    count = np.zeros((hl, wl))
    for y in range(h):
        by = ((y + 1) * hl - 1) // h  # the i with floor(i H / H_L) <= y < floor((i + 1) H / H_L)
        for x in range(w):
            bx = ((x + 1) * wl - 1) // w
            out[by, bx] += normals[y, x]
            count[by, bx] += 1
    return out / count[..., None], count


def check_level_invariants(lv, normals, sizes, k_requested):
    """Exact properties every SBM level must have (float32 storage tolerances)."""
    d, wgt, q = lv.direction.astype(np.float64), lv.weight.astype(np.float64), lv.spread.astype(np.float64)
    assert np.all(np.isfinite(d)) and np.all(np.isfinite(wgt)) and np.all(np.isfinite(q))
    np.testing.assert_allclose(np.linalg.norm(d, axis=-1), 1.0, atol=1e-6)
    np.testing.assert_allclose(wgt.sum(axis=-1), 1.0, atol=1e-6)
    assert np.all(wgt >= 0) and np.all(q >= 0) and np.all(q <= 1)
    assert lv.k <= max(1, k_requested)
    # Live slots first, by non-increasing weight; unused slots are (0, 0, 1), weight 0, Q 0.
    assert np.all(np.diff(wgt, axis=-1) <= 1e-7)
    dead = wgt == 0
    np.testing.assert_array_equal(d[dead], np.tile([0, 0, 1.0], (int(dead.sum()), 1)))
    assert np.all(q[dead] == 0)
    # Covariances: finite, positive semi-definite, zero for one-direction and unused slots.
    c = lv.covariance.astype(np.float64)
    assert np.all(np.isfinite(c)) and np.all(c[..., 0] >= 0) and np.all(c[..., 2] >= 0)
    assert np.all(c[..., 0] * c[..., 2] - c[..., 1] ** 2 >= -1e-6)
    assert np.all(c[dead] == 0) and np.all(c[q == 0] == 0)
    # Trace = E[|n - (n.d) d|^2] <= 1, and (to first order) 2 Q for tight groups.
    tr = c[..., 0] + c[..., 2]
    assert np.all(tr <= 1 + 1e-6)
    tight = (q > 0) & (q < 1e-3)
    np.testing.assert_allclose(tr[tight], 2 * q[tight], rtol=0.01, atol=1e-6)
    mean, count = block_mean(normals, lv.level, sizes)
    # Weights are member counts over the block size.
    m = wgt * count[..., None]
    np.testing.assert_allclose(m, np.rint(m), atol=2e-3)
    # sum_g w_g |mean_g| dir_g is the block mean, whatever the grouping.
    recon = np.sum(wgt[..., None] * (1 - q)[..., None] * d, axis=2)
    np.testing.assert_allclose(recon, mean, atol=2e-6)
    # At most as many live groups as the block has distinct vectors.
    live = lv.live
    for (y, x) in [(0, 0), (lv.height - 1, lv.width - 1), (lv.height // 2, lv.width // 2)]:
        r0, r1 = block_bounds(normals.shape[0], lv.height)[y:y + 2]
        c0, c1 = block_bounds(normals.shape[1], lv.width)[x:x + 2]
        distinct = len(np.unique(normals[r0:r1, c0:c1].reshape(-1, 3), axis=0))
        assert 1 <= live[y, x] <= min(distinct, lv.k)


# ----------------------------------------------------------------- sizes and blocks


def test_vectors_for_level_is_table_29():
    assert [SBMParams(vectors="auto").k_for_level(L) for L in range(9)] == [1, 2, 3, 4, 5, 6, 7, 8, 9]
    assert [SBMParams(vectors=4).k_for_level(L) for L in range(3)] == [1, 4, 4]


# ----------------------------------------------------------------- single blocks

@pytest.mark.parametrize("angle", [1.0, 10.0, 45.0, 80.0])
@pytest.mark.parametrize("per_side", [1, 2, 8, 50])
def test_v_groove_gives_two_equal_groups(angle, per_side):
    t = np.radians(angle)
    a, b = [np.sin(t), 0, np.cos(t)], [-np.sin(t), 0, np.cos(t)]
    block = np.array([a] * per_side + [b] * per_side)
    d, w, q, cycles = learn_block(block, 2, seed=3)
    assert cycles > 0  # converged
    np.testing.assert_array_equal(w, [0.5, 0.5])
    got = sorted(map(tuple, d), key=lambda v: v[0])
    np.testing.assert_allclose(got, [b, a], atol=1e-3)
    np.testing.assert_allclose(got, [b, a], atol=1e-7)  # in fact exact to float32
    np.testing.assert_array_equal(q, [0, 0])


def test_v_groove_texels_in_a_map():
    # Columns alternate between the two faces of a groove: every 2x2 block holds both.
    t = np.radians(30)
    a, b = np.array([np.sin(t), 0, np.cos(t)]), np.array([-np.sin(t), 0, np.cos(t)])
    n = np.where((np.arange(16) % 2 == 0)[None, :, None], a, b) * np.ones((12, 16, 1))
    # Texel-centre learning: the blocks hold exactly the two faces (the continuous field
    # also holds the blends between them; tests/bump/test_continuous.py).
    res = sbm_pyramid(n, vectors=2, learn_from="texels")
    for lv in res.levels[1:]:
        np.testing.assert_array_equal(lv.weight, 0.5)
        d = lv.direction
        lo = np.where(d[..., 0:1, 0] < 0, d[..., 0, :], d[..., 1, :])
        hi = np.where(d[..., 0:1, 0] < 0, d[..., 1, :], d[..., 0, :])
        np.testing.assert_allclose(lo, np.broadcast_to(b, lo.shape), atol=1e-7)
        np.testing.assert_allclose(hi, np.broadcast_to(a, hi.shape), atol=1e-7)


@pytest.mark.parametrize("k", [1, 2, 5, 32])
@pytest.mark.parametrize("v", [[0, 0, 1.0], [0.3, -0.4, 0.866], [0, 0, -1.0]])
def test_identical_normals_one_group_zero_spread(k, v):
    block = np.tile(unit(v), (37, 1))
    d, w, q, _ = learn_block(block, k)
    assert d.shape == (min(k, 37), 3)
    assert w[0] == 1 and np.all(w[1:] == 0)
    assert q[0] == 0 and np.all(q == 0)
    np.testing.assert_array_equal(d[0], unit(v).astype(np.float32))
    assert np.all(np.isfinite(d))


def test_identical_normals_pyramid():
    n = np.tile(unit([0.2, 0.1, 0.9]), (20, 12, 1))
    for lv in sbm_pyramid(n).levels:
        assert np.all(lv.live == 1) and np.all(lv.spread == 0) and np.all(lv.weight[..., 0] == 1)
        assert np.all(np.isfinite(lv.direction))


def test_antipodal_normals_stay_finite():
    v = unit([0.3, 0.5, 0.8])
    block = np.array([v, -v] * 5)
    d, w, q, _ = learn_block(block, 1)
    assert np.all(np.isfinite(d)) and np.isfinite(q[0])
    assert abs(np.linalg.norm(d[0]) - 1) < 1e-6
    assert w[0] == 1 and q[0] == pytest.approx(1.0, abs=1e-12)  # the mean vanishes
    d, w, q, cycles = learn_block(block, 2)
    np.testing.assert_array_equal(w, [0.5, 0.5])
    np.testing.assert_array_equal(q, [0, 0])
    np.testing.assert_allclose(sorted(map(tuple, d)), sorted([tuple(v), tuple(-v)]), atol=1e-7)


def test_antipodal_map_levels_finite():
    v = unit([0.0, 0.6, 0.8])
    n = np.where(((np.arange(8)[:, None] + np.arange(8)[None, :]) % 2 == 0)[..., None], v, -v)
    res = sbm_pyramid(n, vectors=1)
    for lv in res.levels:
        assert np.all(np.isfinite(lv.direction)) and np.all(np.isfinite(lv.spread))
    for lv in res.levels[1:]:
        np.testing.assert_allclose(lv.spread, 1.0, atol=1e-6)


def test_zero_and_nan_normals_are_replaced_and_reported(rng):
    n = random_unit(rng, (8, 8))
    n[1, 2] = 0.0
    n[3, 3] = [np.nan, 0, 1]
    n[7, 0] = [0, np.inf, 0]
    res = sbm_pyramid(n)
    assert res.n_replaced == 3
    lv0 = res.levels[0]
    for y, x in [(1, 2), (3, 3), (7, 0)]:
        np.testing.assert_array_equal(lv0.direction[y, x, 0], [0, 0, 1])
    for lv in res.levels:
        assert np.all(np.isfinite(lv.direction)) and np.all(np.isfinite(lv.weight))
        assert np.all(np.isfinite(lv.spread))


def test_dead_exemplar_is_replaced():
    # The X exemplar is dragged off X by the neighbourhood pull (the thesis's 0.1; the
    # default is 0 since issue 24) of 2000 visits to A and B and then wins nothing;
    # replacement by the worst-matched vector (X) must revive it.
    a, b = unit([1, 0, 1.0]), unit([-1, 0, 1.0])
    x = unit([np.sin(np.radians(40)), 0, np.cos(np.radians(40))])
    block = np.array([a] * 1000 + [b] * 1000 + [x] * 3)
    for seed in range(4):
        d, w, q, cycles = learn_block(block, 3, seed=seed, neighbourhood=0.1)
        assert cycles > 0
        np.testing.assert_allclose(w, np.array([1000, 1000, 3]) / 2003, atol=1e-7)
        np.testing.assert_array_equal(q, 0)
        np.testing.assert_allclose(d[2], x, atol=1e-7)


def _flat_and_ramp():
    """A flat region's normal 60 times and a ramp of 20 distinct normals tilting away from
    it (5 to 30 degrees): the block at a bevel's edge (docs/choices.md "Issue 24")."""
    flat = unit([0.0, 0.0, 1.0])
    ang = np.radians(np.linspace(5.0, 30.0, 20))
    ramp = np.stack([np.sin(ang), np.zeros(20), np.cos(ang)], axis=1)
    return flat, ramp, np.concatenate([np.tile(flat, (60, 1)), ramp])


@pytest.mark.parametrize("seed", range(4))
def test_point_mass_keeps_a_flat_majority_sharp(seed):
    # With point masses (continuous learning's default) the flat group is exactly the 60
    # flat normals (Q = 0, weight 60/80) and every ramp normal is in the other group, whose
    # direction, weight and spread are those of the ramp alone (independent numpy check).
    flat, ramp, block = _flat_and_ramp()
    d, w, q, _ = learn_block(block, 2, seed=seed, point_masses=True)
    np.testing.assert_array_equal(w, np.array([60, 20], np.float32) / np.float32(80))
    np.testing.assert_array_equal(d[0], flat.astype(np.float32))
    assert q[0] == 0
    mean = ramp.mean(axis=0)
    np.testing.assert_allclose(d[1], mean / np.linalg.norm(mean), atol=1e-6)
    assert q[1] == pytest.approx(1.0 - np.linalg.norm(mean), abs=1e-6)


def test_without_point_masses_the_flat_group_takes_ramp_normals():
    # What point masses change: plain grouping puts the ramp's near-flat normals into the
    # flat group, whose lobe then spreads (the grid regression of issue 24).
    _flat, _ramp, block = _flat_and_ramp()
    d, w, q, _ = learn_block(block, 2, seed=0, point_masses=False)
    assert w[0] > 60 / 80 and q[0] > 0


def test_point_masses_change_nothing_when_every_group_is_one():
    # Two point masses (60 and 30 identical normals) and 2 stray normals: every group is a
    # point mass, so grouping is plain: the strays stay in their closest group.
    a, b = unit([0.0, 0.0, 1.0]), unit([0.5, 0.0, 0.866])
    block = np.concatenate([np.tile(a, (60, 1)), np.tile(b, (30, 1)), unit([[0.05, 0, 1.0], [0.45, 0, 0.9]])])
    with_pm = learn_block(block, 2, seed=1, point_masses=True)
    without = learn_block(block, 2, seed=1, point_masses=False)
    for x, y in zip(with_pm, without, strict=True):
        np.testing.assert_array_equal(x, y)


def test_bitwise_distinct_but_numerically_equal_normals():
    # Distinct bits, identical dot products: the extra exemplar is retired, not looped on.
    block = np.array([[0.0, 0.0, 1.0], [0.0, 2.2e-31, 1.0]] * 3)
    d, w, q, cycles = learn_block(block, 2)
    assert cycles >= 0 and np.count_nonzero(w) == 1 and w[0] == 1
    assert q[0] == pytest.approx(0, abs=1e-15) and np.all(np.isfinite(d))


def test_k_larger_than_block():
    block = unit([[1, 0, 1], [1, 0, 1], [0, 1, 1]])
    d, w, q, _ = learn_block(block, 10)
    assert d.shape == (3, 3)  # slots capped at the block size
    assert np.count_nonzero(w) == 2  # and live groups at the distinct vectors
    np.testing.assert_allclose(w, [2 / 3, 1 / 3, 0], atol=1e-7)
    np.testing.assert_array_equal(q, 0)
    lv, _ = sbm_level(np.tile(unit([0, 0, 1.0]), (8, 8, 1)), 1, 32)
    assert lv.k == 4  # 2x2 blocks at level 1
    lv, _ = sbm_level(random_unit(np.random.default_rng(0), (7, 5)), 1, 32)
    assert lv.k == 9  # 7x5 -> 2x3 texels; row bounds 0,2,4,7 and column bounds 0,2,5: at most 3x3
    assert lv.live.max() <= 9 and lv.live.min() >= 1


def test_1x1_map():
    n = unit([[[0.1, 0.2, 0.9]]])
    res = sbm_pyramid(n)
    assert len(res.levels) == 1
    lv = res.levels[0]
    assert lv.direction.shape == (1, 1, 1, 3) and lv.weight[0, 0, 0] == 1 and lv.spread[0, 0, 0] == 0
    np.testing.assert_array_equal(lv.direction[0, 0, 0], n[0, 0].astype(np.float32))
    lv, _ = sbm_level(n, 1, 4, size=(1, 1))
    assert lv.k == 1 and lv.weight[0, 0, 0] == 1


def _three_clusters(rng, sizes):
    """Three well-separated clusters of unit normals of ``sizes`` each: the clusters and their shuffled union."""
    centres = unit([[1, 0, 0.3], [0, 1, 0.3], [-1, -1, 0.5]])
    parts = [unit(c + 0.05 * rng.normal(size=(m, 3))) for c, m in zip(centres, sizes, strict=True)]
    return parts, np.concatenate(parts)[rng.permutation(sum(sizes))]


def test_well_separated_clusters_are_recovered_exactly(rng):
    sizes = [30, 20, 14]
    parts, block = _three_clusters(rng, sizes)
    d, w, q, cycles = learn_block(block, 3, seed=11)
    assert cycles > 0
    np.testing.assert_allclose(w, np.array(sizes) / sum(sizes), atol=1e-7)
    for j, p in enumerate(parts):
        mean = p.mean(axis=0)
        np.testing.assert_allclose(d[j], unit(mean), atol=1e-6)
        assert q[j] == pytest.approx(1 - np.linalg.norm(mean), abs=1e-6)


def test_large_block_learns_on_a_sample_but_groups_everything(rng):
    sizes = [3000, 2000, 1000]
    parts, block = _three_clusters(rng, sizes)
    d, w, q, _ = learn_block(block, 3, max_samples=256)
    np.testing.assert_allclose(w, np.array(sizes) / sum(sizes), atol=1e-7)
    for j, p in enumerate(parts):
        np.testing.assert_allclose(d[j], unit(p.mean(axis=0)), atol=1e-6)


def test_top_level_of_a_million_vectors(rng):
    n = random_unit(rng, (1024, 1024))
    lv, cycles = sbm_level(n, 10, 11)
    assert lv.direction.shape == (1, 1, 11, 3)
    assert cycles[0, 0] != 0 and abs(cycles[0, 0]) <= 100
    np.testing.assert_allclose(lv.weight.sum(), 1.0, atol=1e-6)
    recon = np.sum(lv.weight[0, 0, :, None] * (1 - lv.spread[0, 0, :, None]) * lv.direction[0, 0], axis=0)
    np.testing.assert_allclose(recon, n.reshape(-1, 3).mean(axis=0), atol=1e-6)
    assert np.all(lv.weight > 0)


# ----------------------------------------------------------------- whole pyramids

def sample_maps():
    rng = np.random.default_rng(5)
    u = np.arange(64) + 0.5
    reeds = np.radians(50) * ((u % 16) - 8) / 8
    reeded = np.stack([np.sin(reeds), 0 * reeds, np.cos(reeds)], -1)[None].repeat(48, 0)
    hgt = np.sin(2 * np.pi * u / 64)[None, :] * np.cos(2 * np.pi * np.arange(37) / 37)[:, None]
    q8 = decode_normals(np.rint(encode_normals(random_unit(rng, (23, 37))) * 255) / 255).normals
    return {"reeded_48x64": reeded, "height_37x64": height_to_normals(hgt, 8.0),
            "random8bit_23x37": q8, "row_1x50": random_unit(rng, (1, 50)), "col_31x1": random_unit(rng, (31, 1))}


@pytest.mark.parametrize("learn_from", ["continuous", "texels"])
@pytest.mark.parametrize("name", list(sample_maps()))
@pytest.mark.parametrize("vectors", ["auto", 3])
def test_invariants_every_texel_every_level(name, vectors, learn_from):
    n = sample_maps()[name]
    res = sbm_pyramid(n, vectors=vectors, seed=1, learn_from=learn_from)
    # The vectors the levels >= 1 summarise: the texels, or the bilinear field's sub-cells.
    learnt = n if learn_from == "texels" else bilinear_field(n, 4)
    sizes = level_sizes(n.shape[1], n.shape[0])
    assert [(lv.width, lv.height) for lv in res.levels] == sizes
    np.testing.assert_array_equal(res.levels[0].direction[:, :, 0], n.astype(np.float32))
    assert res.levels[0].k == 1 and np.all(res.levels[0].weight == 1) and np.all(res.levels[0].spread == 0)
    for lv in res.levels[1:]:
        check_level_invariants(lv, learnt, sizes, SBMParams(vectors=vectors).k_for_level(lv.level))
        if vectors == "auto":
            assert lv.k == lv.level + 1


def test_deterministic_and_thread_count_independent():
    n = sample_maps()["random8bit_23x37"]
    big = np.tile(n, (3, 2, 1))
    old = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        one = sbm_pyramid(big, seed=9)
        numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
        many = sbm_pyramid(big, seed=9)
        again = sbm_pyramid(big, seed=9)
    finally:
        numba.set_num_threads(old)
    for a, b, c in zip(one.levels, many.levels, again.levels, strict=True):
        for name in ("direction", "weight", "spread"):
            assert getattr(a, name).tobytes() == getattr(b, name).tobytes() == getattr(c, name).tobytes()


def test_seed_changes_the_learning_but_not_the_invariants():
    n = sample_maps()["random8bit_23x37"]
    a, b = sbm_pyramid(n, seed=0), sbm_pyramid(n, seed=1)
    assert any(x.direction.tobytes() != y.direction.tobytes()
               for x, y in zip(a.levels[2:], b.levels[2:], strict=True))


def test_bad_arguments():
    n = np.tile(unit([0, 0, 1.0]), (4, 4, 1))
    for kw in [{"vectors": 0}, {"vectors": MAX_VECTORS + 1}, {"vectors": "many"}, {"vectors": 2.5},
               {"seed": -1}, {"max_cycles": 0}, {"max_samples": 10}, {"alpha": 0.0}, {"alpha": 1.0},
               {"alpha_decay": 1.0}, {"neighbourhood": -0.1}]:
        with pytest.raises(ValueError):
            sbm_pyramid(n, **kw)
    with pytest.raises(ValueError):
        sbm_pyramid(np.zeros((4, 4, 2)))
    with pytest.raises(ValueError):
        sbm_level(n, 0, 2)
    with pytest.raises(ValueError):
        sbm_level(n, 1, "auto")


# ----------------------------------------------------------------- property tests

# Palette entries are free vectors, or the antipode / a near twin (1e-9 off) of entry 0:
# the docs/design.md §12 hard cases (identical, antipodal, zero via length < 0.05 -> (0, 0, 1)).
entries = st.tuples(st.sampled_from(["free", "free", "antipode", "twin"]),
                    st.tuples(*[st.floats(-1, 1, allow_nan=False)] * 3))
palettes = st.integers(1, 6).flatmap(
    lambda m: st.tuples(st.lists(entries, min_size=m, max_size=m),
                        st.lists(st.integers(0, m - 1), min_size=1, max_size=60)))


def build_palette(spec):
    out = []
    for kind, v in spec:
        v = np.array(v, dtype=np.float64)
        ln = np.linalg.norm(v)
        v = v / ln if ln > 0.05 else np.array([0, 0, 1.0])
        if out and kind == "antipode":
            v = -out[0]
        elif out and kind == "twin":
            v = unit(out[0] + 1e-9 * v)
        out.append(v)
    return np.array(out)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(palettes, st.integers(1, 8), st.integers(0, 2**32))
def test_random_blocks(palette_picks, k, seed):
    palette, picks = palette_picks
    block = build_palette(palette)[picks]
    nvec = len(picks)
    d, w, q, cycles = learn_block(block, k, seed=seed)
    distinct, counts = np.unique(block, axis=0, return_counts=True)
    assert d.shape == (min(k, nvec), 3)
    assert np.all(np.isfinite(d)) and np.all(np.isfinite(w)) and np.all(np.isfinite(q))
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1, atol=1e-6)
    np.testing.assert_allclose(w.sum(), 1, atol=1e-6)
    assert np.all((q >= 0) & (q <= 1))
    live = np.count_nonzero(w)
    assert 1 <= live <= min(k, len(distinct))
    m = w * nvec
    np.testing.assert_allclose(m, np.rint(m), atol=1e-4)
    recon = np.sum(w[:, None] * (1 - q)[:, None] * d, axis=0)
    np.testing.assert_allclose(recon, block.mean(axis=0), atol=2e-6)
    assert cycles >= 0  # small blocks converge (membership stable, no dead or empty group)
    gram = distinct @ distinct.T
    separable = np.all(1 - gram[~np.eye(len(distinct), dtype=bool)] > 1e-9)
    if len(distinct) <= k and separable:
        # Converged with as many exemplars as distinct vectors: one group per vector.
        assert live == len(distinct)
        np.testing.assert_array_equal(q[:live], 0)
        np.testing.assert_allclose(np.sort(w[:live]), np.sort(counts / nvec), atol=1e-7)
    if len(distinct) == 1:
        assert live == 1 and q[0] == 0


# ----------------------------------------------------------------- Toksvig and vMF

def test_toksvig_factor_and_exponent():
    s = np.array([0.0, 1.0, 16.0, 1e6])
    np.testing.assert_array_equal(toksvig_factor(1.0, s), 1.0)
    np.testing.assert_array_equal(toksvig_factor(0.0, s[1:]), 0.0)
    np.testing.assert_array_equal(toksvig_exponent(0.0, 0.0), 0.0)
    r = np.linspace(0.01, 0.99, 50)
    np.testing.assert_allclose(toksvig_factor(r, 32.0), r / (r + 32.0 * (1 - r)), rtol=1e-15)
    e = toksvig_exponent(r, 32.0)
    assert np.all(np.diff(e) > 0) and np.all(e <= 32.0) and np.all(e <= r / (1 - r) + 1e-12)
    near = toksvig_exponent(1 - 1e-15, 100.0)
    assert 99.9 < near <= 100.0
    assert toksvig_exponent(1e-300, 100.0) == pytest.approx(1e-300, rel=1e-10)
    with pytest.raises(ValueError):
        toksvig_exponent(1.5, 10.0)
    with pytest.raises(ValueError):
        toksvig_exponent(0.5, -1.0)


def test_vmf_kappa_stable_at_both_ends():
    assert vmf_kappa(0.0) == 0.0
    assert vmf_kappa(1e-200) == pytest.approx(3e-200, rel=1e-12)
    r = np.array([0.1, 0.5, 0.9, 0.999, 1 - 1e-9])
    ld = r.astype(np.longdouble)
    ref = (3 * ld - ld ** 3) / ((1 - ld) * (1 + ld))
    np.testing.assert_allclose(vmf_kappa(r), ref.astype(np.float64), rtol=1e-12)
    k1 = vmf_kappa(1.0)
    assert np.isfinite(k1) and k1 > 1e11
    grid = np.linspace(0, 1, 1001)
    kk = vmf_kappa(grid)
    assert np.all(np.isfinite(kk)) and np.all(np.diff(kk) > 0)
    with pytest.raises(ValueError):
        vmf_kappa(np.nan)
    with pytest.raises(ValueError):
        vmf_kappa(-0.5)


def test_spread_feeds_toksvig_and_vmf():
    # A group of two normals 2*theta apart has |mean| = cos(theta): Q = 1 - cos(theta).
    t = np.radians(20)
    block = np.array([[np.sin(t), 0, np.cos(t)], [-np.sin(t), 0, np.cos(t)]])
    _, _, q, _ = learn_block(block, 1)
    assert q[0] == pytest.approx(1 - np.cos(t), rel=1e-6)
    r = 1 - q[0]
    assert toksvig_exponent(r, 64.0) == pytest.approx(64 * r / (r + 64 * (1 - r)), rel=1e-6)
    assert vmf_kappa(r) == pytest.approx((3 * r - r ** 3) / (1 - r ** 2), rel=1e-5)


# ----------------------------------------------------------------- group covariance


def basis(d):
    tx, ty, tz, bx, by, bz = frame(*map(float, d))
    return np.array([tx, ty, tz]), np.array([bx, by, bz])


@settings(max_examples=300, deadline=None)
@given(st.floats(-1, 1), st.floats(-np.pi, np.pi))
def test_frame_is_orthonormal_and_right_handed(z, phi):
    r = np.sqrt(max(0.0, 1 - z * z))
    d = np.array([r * np.cos(phi), r * np.sin(phi), z])
    d /= np.linalg.norm(d)
    t, b = basis(d)
    M = np.stack([t, b, d])
    np.testing.assert_allclose(M @ M.T, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(np.cross(t, b), d, atol=1e-12)


def test_frame_of_z_is_the_tangent_axes():
    t, b = basis([0.0, 0.0, 1.0])
    np.testing.assert_array_equal(t, [1, 0, 0])
    np.testing.assert_array_equal(b, [0, 1, 0])


def _one_group(vectors, k=1):
    lv, _ = sbm_level(np.asarray(vectors, np.float64)[None], 1, k, size=(1, 1))
    return lv


@pytest.mark.parametrize("angle", [0.5, 10.0, 45.0, 80.0])
def test_v_groove_covariance_lies_across_the_groove(angle):
    """Normals +-a about z in the x-z plane, one group: direction z, covariance sin^2(a)
    along t = x and nothing along the groove (b = y)."""
    a = np.radians(angle)
    v = [[np.sin(a), 0, np.cos(a)], [-np.sin(a), 0, np.cos(a)]] * 5
    lv = _one_group(v)
    np.testing.assert_allclose(lv.direction[0, 0, 0], [0, 0, 1], atol=1e-6)
    np.testing.assert_allclose(lv.covariance[0, 0, 0], [np.sin(a) ** 2, 0, 0], atol=1e-7, rtol=1e-6)
    # With k = 2 each side is its own single-direction group: no covariance.
    lv2 = _one_group(v, k=2)
    assert np.all(lv2.covariance == 0) and np.all(lv2.spread == 0)


def test_covariance_of_a_tilted_arc_follows_the_arc(rng):
    """An arc of normals through a tilted direction: one eigenvalue, along the arc's tangent."""
    d0 = unit([0.3, -0.2, 0.9])
    axis = unit(np.cross(d0, [0.0, 1.0, 0.0]))       # rotate about it: arc tangent = axis x d0
    ang = np.linspace(-0.4, 0.4, 41)
    tan = np.cross(axis, d0)
    v = np.cos(ang)[:, None] * d0 + np.sin(ang)[:, None] * tan
    lv = _one_group(v)
    d = lv.direction[0, 0, 0].astype(np.float64)
    np.testing.assert_allclose(d, d0, atol=1e-6)
    t, b = basis(d)
    c = lv.covariance[0, 0, 0].astype(np.float64)
    C = np.array([[c[0], c[1]], [c[1], c[2]]])
    w, e = np.linalg.eigh(C)
    assert w[0] < 1e-6 * w[1]
    np.testing.assert_allclose(w[1], np.mean(np.sin(ang) ** 2), rtol=1e-5)
    major = e[0, 1] * t + e[1, 1] * b
    assert abs(abs(major @ tan) - 1) < 1e-6


def test_covariance_trace_is_the_block_spread(rng):
    """k = 1: the single group is the block; its covariance trace is 1 - mean((n.d)^2) exactly."""
    n = random_unit(rng, (16, 16))
    n[..., 2] = np.abs(n[..., 2]) + 0.3
    n = unit(n)
    lv, _ = sbm_level(n, 2, 1)
    d = lv.direction[:, :, 0].astype(np.float64)
    blocks = n.reshape(4, 4, 4, 4, 3).transpose(0, 2, 1, 3, 4).reshape(4, 4, 16, 3)
    expect = 1 - np.mean(np.einsum("yxnc,yxc->yxn", blocks, d) ** 2, axis=2)
    c = lv.covariance[:, :, 0].astype(np.float64)
    np.testing.assert_allclose(c[..., 0] + c[..., 2], expect, rtol=1e-5, atol=1e-7)
