import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fourtex.analysis.reconstruct import reconstruct
from fourtex.core.levels import level_sizes
from fourtex.formats.gpu_layout import from_gpu_image, texels_per_frequency, to_gpu_image
from fourtex.preprocess.freqsets import amplitude_weights, bin_footprint, bin_list, candidates
from fourtex.preprocess.pipeline import preprocess_image
from fourtex.preprocess.pyramid import band_limit
from fourtex.preprocess.spectrum import dft2, signed_freq
from helpers import cosine_texture


def brute_force_sets(t, n, *, rank="footprint", harshness=0.8, K=1, angles=4, sigma=0.5):
    """Independent ranking: score every candidate of every bin with numpy and sort."""
    h, w, nch = t.shape
    full = np.fft.fft2(t, axes=(0, 1))
    ky_all, kx_all = np.meshgrid(np.fft.fftfreq(h, 1 / h).astype(int), np.fft.fftfreq(w, 1 / w).astype(int),
                                 indexing="ij")
    # docs/design.md §1 range [-floor(N/2), ceil(N/2)-1]; fftfreq gives -N/2 for even N already.
    pairs = {}
    for y in range(h):
        for x in range(w):
            k = (int(kx_all[y, x]), int(ky_all[y, x]))
            m = ((-k[0]) % w, (-k[1]) % h)
            key = min((x, y), m, key=lambda p: (p[0], p[1]))
            pairs.setdefault(key, []).append((y, x, k))
    kx, ky, amp = [], [], []
    weights = {1: [1.0], 3: [0.2126, 0.7152, 0.0722]}[nch]
    for members in pairs.values():
        # the canonical member is the one the rfft half keeps: smallest column index
        def canonical(m, w=w, h=h):
            return m[1] if m[1] <= w // 2 else w, m[0] if m[1] in (0, w // 2) and m[0] <= h // 2 else h
        y, x, k = min(members, key=canonical)
        selfc = len(members) == 1 and ((-k[0]) % w, (-k[1]) % h) == (x, y)
        c = full[y, x] * (1.0 if selfc else 2.0) / (w * h)
        a = float(np.dot(weights, np.abs(c)))
        # Symmetric Nyquist convention: an even-size Nyquist frequency that is not purely
        # axial is two terms, the Nyquist coordinate mirrored, each with half the amplitude.
        if w % 2 == 0 and k[0] == -(w // 2) and k[1] != 0:
            kx += [k[0], -k[0]]
            ky += [k[1], k[1]]
            amp += [a / 2, a / 2]
        elif h % 2 == 0 and k[1] == -(h // 2) and k[0] != 0:
            kx += [k[0], k[0]]
            ky += [k[1], -k[1]]
            amp += [a / 2, a / 2]
        else:
            kx.append(k[0])
            ky.append(k[1])
            amp.append(a)
    kx, ky, amp = np.array(kx), np.array(ky), np.array(amp)
    sizes = [(hl, wl) for wl, hl in level_sizes(w, h)]
    out = {}
    for (a, L, S) in bin_list(len(sizes), angles=angles, fourier_from_level=K):
        c = 1.0 if L < K else harshness
        mx, my = band_limit(sizes[L][1], c), band_limit(sizes[L][0], c)
        cand = ~((np.abs(kx) <= mx) & (np.abs(ky) <= my))
        theta, l1, l2 = bin_footprint(a, L, S, angles)
        wx, wy = 2 * np.pi * kx / w, 2 * np.pi * ky / h
        p = math.cos(theta) * wx + math.sin(theta) * wy
        q = -math.sin(theta) * wx + math.cos(theta) * wy
        with np.errstate(divide="ignore"):
            s = np.log(amp)
        if rank == "footprint":
            s = s - (0.5 * sigma * sigma * l1 * l1 * p * p + 0.5 * sigma * sigma * l2 * l2 * q * q)
        idx = np.flatnonzero(cand)
        order = idx[np.lexsort((ky[idx], kx[idx], kx[idx] ** 2 + ky[idx] ** 2, -s[idx]))][:n]
        out[(a, L, S)] = list(zip(kx[order], ky[order], strict=True))
    return out


@pytest.mark.parametrize("shape", [(16, 16, 1), (13, 22, 3), (1, 9, 1), (31, 8, 3)])
@pytest.mark.parametrize("rank", ["footprint", "magnitude"])
@pytest.mark.parametrize("K", [0, 1])
def test_selection_equals_brute_force_ranking(shape, rank, K, rng):
    t = rng.random(shape)
    # A 1/f-like spectrum, so the ranking is not dominated by ties.
    t = np.cumsum(np.cumsum(t - 0.5, axis=0), axis=1)
    n = 12
    sets = preprocess_image(t, frequencies=n, rank=rank, fourier_from_level=K).sets
    expect = brute_force_sets(t, n, rank=rank, K=K)
    assert [tuple(b) for b in sets.bins] == list(expect)
    for r, b in enumerate(sets.bins):
        got = list(zip(sets.kx[r, : sets.count[r]], sets.ky[r, : sets.count[r]], strict=True))
        assert got == expect[b], b


def test_candidate_count_and_self_conjugates():
    for h, w in [(1, 1), (4, 4), (5, 7), (6, 9), (61, 127)]:
        t = np.random.default_rng(0).random((h, w, 1))
        spec = dft2(t)
        n_self = (1 + (h % 2 == 0)) * (1 + (w % 2 == 0))
        pairs = (h * w + n_self) // 2
        assert candidates(spec, w, split_nyquist=False).size == pairs
        c = candidates(spec, w)
        # Split twins: column -W/2 with ky != 0 (H // 2 of them), row -H/2 with kx
        # neither 0 nor -W/2 ((W - 1) // 2 of them).
        twins = (w % 2 == 0 and w > 1) * (h // 2) + (h % 2 == 0 and h > 1) * ((w - 1) // 2)
        assert c.size == pairs + twins
        assert len(set(zip(c.kx, c.ky, strict=True))) == c.size
        assert c.kx.max(initial=0) <= w // 2 and c.ky.max(initial=0) <= h // 2
        # The two halves of a split frequency carry the same coefficient, half the old one.
        coef = c.coef(np.arange(c.size))
        for i in np.flatnonzero(np.abs(c.kx) * 2 == w)[:5]:
            j = np.flatnonzero((c.kx == -c.kx[i]) & (c.ky == c.ky[i]))
            if c.ky[i] != 0:
                assert j.size == 1 and coef[j[0], 0] == coef[i, 0]


@pytest.mark.parametrize("rank", ["magnitude", "footprint"])
@pytest.mark.parametrize("kx,ky", [(20, 0), (0, -14), (9, 9), (-13, 5)])
def test_single_cosine_lands_in_expected_bins_with_amplitude_and_phase(rank, kx, ky):
    h = w = 64
    amp, phase = 0.3, 0.4
    t = cosine_texture(h, w, kx, ky, amp=amp, phase=phase)
    sets = preprocess_image(t, frequencies=4, rank=rank).sets
    # The canonical member of the pair {k, -k} is the one with kx > 0 (or kx == 0, ky >= 0).
    sign = 1 if (kx > 0 or (kx == 0 and ky > 0)) else -1
    k, ph = (sign * kx, sign * ky), sign * phase
    omega = 2 * np.pi * np.array(k) / 64
    checked = 0
    for r, (a, L, S) in enumerate(sets.bins):
        theta, l1, l2 = bin_footprint(a, L, S, 4)
        e1 = np.array([math.cos(theta), math.sin(theta)])
        e2 = np.array([-e1[1], e1[0]])
        atten = math.exp(-0.125 * ((l1 * e1 @ omega) ** 2 + (l2 * e2 @ omega) ** 2))
        m = band_limit(64 >> L, 0.8)
        if abs(k[0]) <= m and abs(k[1]) <= m:
            assert not np.any((sets.kx[r] == k[0]) & (sets.ky[r] == k[1]))  # the MIP level has it
            continue
        if rank == "footprint" and atten < 1e-6:
            continue  # such a pixel cannot see it: FFT round-off outranks it there
        checked += 1
        assert (int(sets.kx[r, 0]), int(sets.ky[r, 0])) == k, (a, L, S)
        c = sets.coef[r, 0, 0]
        assert abs(c) == pytest.approx(amp, rel=1e-12)
        assert np.angle(c) == pytest.approx(ph, abs=1e-12)
        # the rest of the row is round-off only
        assert np.all(np.abs(sets.coef[r, 1:]) < 1e-14)
    assert checked >= 8


def test_stripes_with_ties_are_deterministic_bytes():
    t = np.zeros((32, 32, 3))
    t[:, ::4] = 1.0
    t[::4, :] += 0.5  # equal-magnitude families in x and y
    a = to_gpu_image(preprocess_image(t, frequencies=16).sets)
    b = to_gpu_image(preprocess_image(t.copy(), frequencies=16).sets)
    assert a.tobytes() == b.tobytes()


@pytest.mark.parametrize("channels", [1, 2, 3, 4])
def test_gpu_layout_round_trip(channels, rng):
    t = rng.random((20, 24, channels))
    sets = preprocess_image(t, frequencies=8, alpha_channel=channels - 1 if channels in (2, 4) else -1).sets
    img = to_gpu_image(sets)
    tpf = texels_per_frequency(channels)
    assert tpf == {1: 1, 2: 2, 3: 2, 4: 3}[channels]
    assert img.dtype == np.float32 and img.shape == (len(sets.bins), 8 * tpf, 4)
    back = from_gpu_image(img, sets.bins, sets.count, channels, 24, 20)
    assert np.array_equal(back.kx, sets.kx) and np.array_equal(back.ky, sets.ky)
    np.testing.assert_allclose(back.coef, sets.coef, atol=1e-7)
    if channels == 3:  # (kx, ky, Re_R, Im_R), (Re_G, Im_G, Re_B, Im_B)
        c = sets.coef[0, 0]
        np.testing.assert_allclose(img[0, 0], np.float32([sets.kx[0, 0], sets.ky[0, 0], c[0].real, c[0].imag]))
        np.testing.assert_allclose(img[0, 1], np.float32([c[1].real, c[1].imag, c[2].real, c[2].imag]))


@pytest.mark.parametrize("shape", [(1, 1, 1), (1, 7, 1), (61, 127, 3), (12, 10, 4)])
@pytest.mark.parametrize("K", [0, 1])
def test_all_frequencies_reconstruct_every_level(shape, K, rng):
    t = rng.random(shape)
    res = preprocess_image(t, frequencies="all", fourier_from_level=K)
    for L in range(K, len(res.levels)):
        np.testing.assert_allclose(reconstruct(res, L), t, atol=1e-12)


def test_constant_texture_sets_carry_nothing():
    res = preprocess_image(np.full((16, 8, 3), 0.25), frequencies=8)
    assert np.all(np.abs(res.sets.coef) < 1e-15)


def test_white_noise_and_huge_range_are_finite(rng):
    t = rng.random((32, 32, 1)) * 10.0 ** rng.uniform(-6, 6, (32, 32, 1))
    res = preprocess_image(t, frequencies="all")
    assert all(np.all(np.isfinite(lv)) for lv in res.levels)
    np.testing.assert_allclose(reconstruct(res, 3), t, rtol=0, atol=1e-9 * t.max())


def test_bad_parameters():
    t = np.zeros((4, 4))
    for kw in [dict(harshness=0), dict(harshness=1.5), dict(angles=0), dict(frequencies=0),
               dict(rank="best"), dict(fourier_from_level=-1), dict(sigma=0), dict(dft="slow"), dict(bogus=1)]:
        with pytest.raises(ValueError):
            preprocess_image(t, **kw)
    with pytest.raises(ValueError, match="non-finite"):
        preprocess_image(np.array([[np.nan]]))


def test_all_on_a_large_texture_is_refused_clearly():
    with pytest.raises(ValueError, match="exceeds"):
        preprocess_image(np.zeros((1024, 1024)), frequencies="all")



@settings(max_examples=40, deadline=None)
@given(h=st.integers(1, 23), w=st.integers(1, 23), c=st.integers(1, 4), K=st.integers(0, 2),
       harsh=st.sampled_from([0.5, 0.65, 0.8, 1.0]), scale=st.sampled_from([1e-6, 1.0, 1e6]),
       kind=st.sampled_from(["noise", "constant", "checker", "stripes"]), seed=st.integers(0, 2**16))
def test_property_decomposition_is_exact_for_hard_textures(h, w, c, K, harsh, scale, kind, seed):
    rng = np.random.default_rng(seed)
    if kind == "noise":
        t = rng.random((h, w, c))
    elif kind == "constant":
        t = np.full((h, w, c), 0.7)
    elif kind == "checker":
        t = np.repeat((np.indices((h, w)).sum(0) % 2)[:, :, None], c, 2).astype(float)
    else:
        t = np.repeat((np.arange(w) % 3 == 0)[None, :, None], h, 0).repeat(c, 2).astype(float)
    t = t * scale
    res = preprocess_image(t, frequencies="all", fourier_from_level=K, harshness=harsh)
    assert all(np.all(np.isfinite(lv)) for lv in res.levels)
    for L in range(K, len(res.levels)):
        np.testing.assert_allclose(reconstruct(res, L), t, rtol=0, atol=1e-10 * max(scale, 1e-300) + 1e-300)
    # the same bytes again (deterministic ties)
    again = preprocess_image(t.copy(), frequencies="all", fourier_from_level=K, harshness=harsh)
    assert to_gpu_image(again.sets).tobytes() == to_gpu_image(res.sets).tobytes()


def _candidates_by_scan(spectrum, w, alpha_channel):
    """The candidates as first written (issue 21 indexes the self-conjugate and Nyquist cells
    directly): masks over all M candidates. The oracle of the test below."""
    h, nh, nch = spectrum.shape
    keep = np.ones((h, nh), dtype=bool)
    edge_cols = [0] + ([w // 2] if w % 2 == 0 and w // 2 > 0 else [])
    for j in edge_cols:
        keep[h // 2 + 1:, j] = False
    rows, cols = (a.astype(np.int32) for a in np.nonzero(keep))
    kx = np.where(cols <= (w + 1) // 2 - 1, cols, cols - w).astype(np.int64)
    ky = signed_freq(h)[rows]
    on_edge = np.isin(cols, edge_cols)
    factor = np.where(on_edge & ((rows == 0) | (2 * rows == h)), 1.0, 2.0) / (w * h)
    weights = amplitude_weights(nch, alpha_channel)
    grid = np.zeros((h, nh))
    for c in np.flatnonzero(weights):
        grid += weights[c] * np.abs(spectrum[:, :, c])
    amp = grid[keep] * factor
    sx = (w % 2 == 0) & (kx == -(w // 2)) & (ky != 0) if w > 1 else np.zeros(kx.shape, bool)
    sy = ((h % 2 == 0) & (ky == -(h // 2)) & (kx != 0) & ~sx) if h > 1 else np.zeros(kx.shape, bool)
    split = sx | sy
    factor = np.where(split, 0.5 * factor, factor)
    amp = np.where(split, 0.5 * amp, amp)
    idx = np.flatnonzero(split)
    tx = np.where(sx[idx], -kx[idx], kx[idx])
    ty = np.where(sy[idx], -ky[idx], ky[idx])
    return {"kx": np.concatenate([kx, tx]), "ky": np.concatenate([ky, ty]), "amp": np.concatenate([amp, amp[idx]]),
            "rows": np.concatenate([rows, rows[idx]]), "cols": np.concatenate([cols, cols[idx]]),
            "factor": np.concatenate([factor, factor[idx]])}


@settings(max_examples=80, deadline=None)
@given(st.integers(1, 40), st.integers(1, 40), st.integers(1, 4), st.integers(0, 2**32 - 1))
def test_candidates_are_the_full_scan_bit_for_bit(h, w, nch, seed):
    rng = np.random.default_rng(seed)
    spectrum = dft2(rng.random((h, w, nch)))
    alpha = nch - 1 if nch in (2, 4) else -1
    got = candidates(spectrum, w, alpha_channel=alpha)
    for name, want in _candidates_by_scan(spectrum, w, alpha).items():
        have = getattr(got, name)
        assert have.dtype == want.dtype and have.tobytes() == want.tobytes(), name
