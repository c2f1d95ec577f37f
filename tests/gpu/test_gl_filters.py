"""gl-fourier, gl-trilinear and gl-aniso through a headless OpenGL context, checked against the CPU filters."""

import functools
import warnings

import numpy as np
import pytest

import fourtex.gpu.filters as glf
from fourtex.analysis.compare import RowSpec, compare_scene
from fourtex.gpu.context import gl_info as _gl_info
from fourtex.preprocess.pipeline import preprocess_image
from fourtex.preview.pipeline import render, trace_scene
from fourtex.preview.scene import load_scene
from fourtex.sampling.filters import FILTERS, SampleCapWarning, sample
from fourtex.sampling.filters.common import packed_levels
from fourtex.sampling.filters.trilinear import trilinear_kernel
from fourtex.sampling.footprint import footprint, wrap_unit
from fourtex.sampling.texture import Texture
from helpers import SAMPLES, gl_or_skip, huge_column_case, rotations

SIZE = (40, 40)
SCENES = ("slope", "tiled", "cube")
#: Lookups scaled by 1/16 (uv_scale / 16): a magnified view where pixels read level 0,
#: so K = 0 and K = 1 differ.
ZOOMS = (1.0, 1.0 / 16)


@pytest.fixture(autouse=True)
def _gl():
    return gl_or_skip()


@functools.cache
def _lookup(name):
    """(texture, s, t, J) of the scene's first textured object; one Texture per file, so pre-processing is shared."""
    lk = trace_scene(load_scene(SAMPLES / "scenes" / f"{name}.toml", size=SIZE)).lookups[0]
    return _TEXTURES.setdefault(lk.texture.name, lk.texture), lk.s, lk.t, lk.J


_TEXTURES = {}


def _zoomed(name, zoom):
    tex, s, t, J = _lookup(name)
    return tex, s * zoom, t * zoom, J * zoom


@pytest.mark.parametrize("n", [0, 8, 64])
@pytest.mark.parametrize("K", [0, 1])
@pytest.mark.parametrize("zoom", ZOOMS)
@pytest.mark.parametrize("scene", SCENES)
def test_gl_fourier_matches_cpu_fourier_float32(scene, zoom, K, n):
    tex, s, t, J = _zoomed(scene, zoom)
    opts = {"frequencies": n, "fourier_from_level": K}
    gl = sample("gl-fourier", tex, s, t, J, precision="float32", **opts)
    cpu = sample("fourier", tex, s, t, J, precision="float32", **opts)
    span = np.ptp(tex.pixels)
    d = gl - cpu
    assert np.sqrt(np.mean(d ** 2)) <= 1e-4 * span
    assert np.abs(d).max() <= 2e-3 * span


#: Issue 9's reproduction (tests/sampling/test_fourier_filter.py has the CPU side): a cosine at
#: (kx, ky) = (-32, 5) on 64x64, read between texel centres (u = 3.5) with a footprint thin
#: along u. Split into (-32, 5) and (+32, 5) the interpolant there is 0.5; one representative
#: (the old convention, or a shader that wraps kx into [-W/2, W/2)) gives 0.996.
NYQ_X = np.arange(64.0)
NYQ_T = (np.cos(np.pi * NYQ_X[None, :] + 2 * np.pi * 5 * NYQ_X[:, None] / 64 + 0.3) + 0.5)[:, :, None]
NYQ_ARGS = (np.array([4 / 64]), np.array([7.5 / 64]), np.diag([0.01, 2.0])[None])


@pytest.mark.parametrize("K", [0, 1])
def test_gl_fourier_nyquist_reproduction_gives_half(K):
    tex = Texture(NYQ_T, bundle=preprocess_image(NYQ_T, frequencies="all", fourier_from_level=K))
    gl = sample("gl-fourier", tex, *NYQ_ARGS)
    cpu = sample("fourier", tex, *NYQ_ARGS, precision="float32")
    assert abs(gl[0, 0] - 0.5) <= 1e-5
    assert abs(gl[0, 0] - cpu[0, 0]) <= 1e-5


def test_gl_fourier_split_nyquist_terms_match_cpu(rng):
    # Both sizes even (every Nyquist case, the corner included), every frequency stored, K = 0:
    # small sheared footprints between texel centres, where the +N/2 and -N/2 halves differ
    # in phase and in S_k.
    t = rng.random((24, 40, 3))
    tex = Texture(t, bundle=preprocess_image(t, frequencies="all", fourier_from_level=0))
    n = 300
    s, tt = rng.uniform(-2, 2, n), rng.uniform(-2, 2, n)
    J = rng.normal(0, 0.3, (n, 2, 2))
    gl = sample("gl-fourier", tex, s, tt, J)
    cpu = sample("fourier", tex, s, tt, J, precision="float32")
    exact = sample("fourier", tex, s, tt, J)
    assert np.abs(gl - cpu).max() <= 1e-4
    assert np.abs(gl - exact).max() <= 1e-4


@pytest.mark.parametrize("scene", SCENES)
def test_zoomed_lookups_read_level_0_so_K_matters(scene):
    tex, s, t, J = _zoomed(scene, ZOOMS[1])
    assert (footprint(J, n_levels=9).lod < 1).any()
    a = sample("gl-fourier", tex, s, t, J, frequencies=8, fourier_from_level=0)
    b = sample("gl-fourier", tex, s, t, J, frequencies=8, fourier_from_level=1)
    assert np.abs(a - b).max() > 1e-3


@pytest.mark.parametrize("scene", SCENES)
def test_gl_fourier_large_coordinates_sample_as_near_the_origin(scene):
    tex, s, t, J = _lookup(scene)
    s0, t0 = wrap_unit(s), wrap_unit(t)  # tiled's own coordinates are already ~1e6
    near = sample("gl-fourier", tex, s0, t0, J, frequencies=64)
    far = sample("gl-fourier", tex, s0 + 1e6, t0 + 1e6, J, frequencies=64)
    assert np.abs(far - near).max() <= 1e-4
    # The float-st entry point cannot: s = 1e6 in float32 is known to 1/16 (the test discriminates).
    st_far = sample("gl-fourier", tex, s0 + 1e6, t0 + 1e6, J, frequencies=64, coordinates="st")
    assert np.abs(st_far - near).max() > 1e-2


def test_es300_shaders_give_the_same_result():
    tex, s, t, J = _lookup("cube")
    a = sample("gl-fourier", tex, s, t, J, frequencies=64)
    b = sample("gl-fourier", tex, s, t, J, frequencies=64, glsl="es300")
    assert np.abs(a - b).max() <= 1e-6
    a = sample("gl-trilinear", tex, s, t, J)
    b = sample("gl-trilinear", tex, s, t, J, glsl="es300")
    assert np.abs(a - b).max() <= 1e-6


def _cpu_trilinear_at(tex, s, t, lod):
    p = packed_levels(tex)
    fs = np.zeros((len(p.widths), 4))
    fs[:, 0], fs[:, 1], fs[:, 2], fs[:, 3] = p.widths, p.heights, 0.5, 1.0
    out = np.zeros((s.shape[0], p.data.shape[1]))
    lod = np.clip(lod, 0, len(p.widths) - 1)
    trilinear_kernel(p.data, p.offsets, p.widths, p.heights, fs, wrap_unit(s), wrap_unit(t), lod,
                     np.ones(s.shape[0], bool), out)
    return out


def _fast_log2(x):
    m, e = np.frexp(x)  # x = m 2^e, m in [0.5, 1): exact at powers of two, linear between
    return (e - 1) + (2 * m - 1)


@pytest.mark.parametrize("scene", SCENES)
def test_gl_trilinear_is_cpu_trilinear_with_gl_level_rule(scene, _gl):
    """The only difference is the LOD: GL takes the longer derivative vector, not the major axis.

    GL's rho is the longer column of 2 sigma J, so l1 / sqrt(2) <= rho <= l1: its LOD is
    0 to 0.5 below the CPU's. llvmpipe evaluates log2(rho) as 0.5 fast_log2(rho^2)
    (piecewise linear, up to 0.086 low); with that rule the CPU kernel reproduces it.
    """
    tex, s, t, J = _lookup(scene)
    gl = sample("gl-trilinear", tex, s, t, J)
    lod_cpu = footprint(J, n_levels=len(tex.box_levels())).lod
    rho2 = np.max(np.sum(J ** 2, axis=1), axis=1)
    if _gl.renderer.startswith("llvmpipe"):
        emu = _cpu_trilinear_at(tex, s, t, 0.5 * _fast_log2(rho2))
        assert np.abs(gl - emu).max() <= 1e-5
    # Any renderer: within the values CPU trilinear takes for LOD in [lod - 0.6, lod] (trilinear is
    # piecewise linear in the LOD, so the extremes are at the ends or at whole levels).
    lo, hi = lod_cpu - 0.6, lod_cpu
    cands = [_cpu_trilinear_at(tex, s, t, lo), _cpu_trilinear_at(tex, s, t, hi)]
    for L in range(int(np.floor(lo.min())), int(np.ceil(hi.max())) + 1):
        inside = (L > lo) & (L < hi)
        cands.append(np.where(inside[:, None], _cpu_trilinear_at(tex, s, t, np.full_like(lo, L)), cands[0]))
    env = np.stack(cands)
    assert np.all(gl >= env.min(axis=0) - 1e-5) and np.all(gl <= env.max(axis=0) + 1e-5)
    cpu = sample("trilinear", tex, s, t, J)
    assert np.sqrt(np.mean((gl - cpu) ** 2)) <= 5e-3  # measured 1.6e-3 .. 2.8e-3 at 40x40 (docs/gpu.md)


def test_gl_aniso_does_not_depend_on_lookup_order():
    """llvmpipe takes the anisotropic footprint from neighbouring fragments: each lookup has its own block."""
    tex, s, t, J = _lookup("slope")
    a = sample("gl-aniso", tex, s, t, J)
    perm = np.random.default_rng(3).permutation(s.shape[0])
    b = np.empty_like(a)
    b[perm] = sample("gl-aniso", tex, s[perm], t[perm], J[perm])
    assert np.abs(a - b).max() <= 1e-6


def test_gl_aniso_rows_are_finite_and_measured_like_every_row():
    """A compare row against the reference, and the same lookups against the exact-ray reference."""
    sc = load_scene(SAMPLES / "scenes" / "slope.toml", size=(24, 24))
    rows = [RowSpec("gl-aniso", "gl-aniso", precision="float32"), RowSpec("trilinear", "trilinear")]
    _, _, aniso, tri = compare_scene(sc, rows=rows, runs=1, frames=2)  # the two truths first
    assert aniso.label == "gl-aniso"
    for v in (aniso.rmse, aniso.max_error, aniso.flicker, aniso.seconds):
        assert np.isfinite(v)
    assert np.isfinite(aniso.image).all()
    assert 0 < aniso.rmse < 1.5 * tri.rmse  # hardware-style anisotropic: not perfect, not much worse
    lk = trace_scene(sc).lookups[0]
    exact = sample("reference", lk.texture, lk.s, lk.t, lk.J, exact=True, ray_uv=lk.ray_uv(0))
    got = sample("gl-aniso", lk.texture, lk.s, lk.t, lk.J)
    cpu = sample("trilinear", lk.texture, lk.s, lk.t, lk.J)
    e_aniso = np.sqrt(np.mean((got - exact) ** 2))
    assert np.isfinite(e_aniso) and 0 < e_aniso < 1.5 * np.sqrt(np.mean((cpu - exact) ** 2))


def test_gl_filters_are_registered_records_sharing_their_counterparts_options():
    for name, cpu in (("gl-fourier", "fourier"), ("gl-trilinear", "trilinear"), ("gl-aniso", "ewa")):
        rec = FILTERS.get(name)
        assert rec is glf.GL_FILTERS[name] and rec.backend == "gl" and rec.shares == cpu and callable(rec)
        assert rec.device().startswith(_gl_info().renderer.split()[0])


def test_more_lookups_than_one_grid_run_as_several_passes(monkeypatch):
    tex, s, t, J = _lookup("cube")
    one = {f: sample(f, tex, s, t, J, frequencies=8) if f == "gl-fourier" else sample(f, tex, s, t, J)
           for f in ("gl-fourier", "gl-trilinear", "gl-aniso")}
    monkeypatch.setattr(glf, "GRID_WIDTH", 32)
    monkeypatch.setattr(glf, "GRID_ROWS", 8)  # 256 lookups a pass (16 for 4x4 blocks)
    for f, want in one.items():
        got = sample(f, tex, s, t, J, frequencies=8) if f == "gl-fourier" else sample(f, tex, s, t, J)
        assert np.array_equal(got, want), f


#: The generic extremes (huge coordinates, Jacobians past the float32 limit) of every filter, GL
#: ones included, are generated from the registry in tests/sampling/test_contract.py.
EXT_TEX = Texture(np.random.default_rng(11).random((12, 10, 3)))


@pytest.mark.parametrize("scale", [3.4e38, np.finfo(np.float32).max, 1e39, 1e300])
def test_gl_trilinear_at_the_float32_limit_reads_the_cpus_top_level(scale):
    # llvmpipe read level 0 for |J| >= 2^64 before the columns were bounded; now the 1x1
    # level, as the CPU filter.
    J = scale * np.array([[[1.0, 0.5], [-0.25, 1.0]], [[1.0, 0.0], [0.0, 1.0]], [[0.0, 1.0], [1.0, 0.0]],
                          [[1.0, 0.5], [0.25, 1.0]]])
    s, t = np.array([0.1, 0.4, 0.6, 0.9]), np.array([0.2, 0.5, 0.3, 0.7])
    got = sample("gl-trilinear", EXT_TEX, s, t, J)
    np.testing.assert_allclose(got, sample("trilinear", EXT_TEX, s, t, J, precision="float32"), rtol=0, atol=1e-5)
    aniso = sample("gl-aniso", EXT_TEX, s, t, J)
    np.testing.assert_allclose(aniso, got, rtol=0, atol=1e-5)  # both at the top level


# --- gl-aniso and sigma (issue 23 item 17) --------------------------------------------------

def test_gl_aniso_depends_on_sigma_only_through_2_sigma_J(rng):
    # Its 4x4 fragment blocks stepped by J, not 2 sigma J, so llvmpipe's footprint ignored
    # sigma: footprints with equal 2 sigma J and different sigma differed by up to 0.44.
    tex = Texture(rng.random((64, 64, 3)))
    n = 300
    s, t = rng.uniform(-3, 3, n), rng.uniform(-3, 3, n)
    J = rotations(rng.uniform(0, np.pi, n)) @ np.diag([8.0, 1.0]) @ rotations(rng.uniform(0, np.pi, n))
    base = sample("gl-aniso", tex, s, t, J)
    for sigma in (0.25, 1.0, 2.0):
        np.testing.assert_allclose(sample("gl-aniso", tex, s, t, J * (0.5 / sigma), sigma=sigma), base,
                                   rtol=0, atol=1e-6)
    # ... and sigma matters: a wider pixel filter is a blurrier lookup.
    assert np.abs(sample("gl-aniso", tex, s, t, J, sigma=2.0) - base).max() > 0.05


@pytest.mark.parametrize("scene", ["slope", "tiled"])
def test_gl_aniso_beats_gl_trilinear_against_the_reference(scene):
    # With the blocks one footprint apart the GPU's anisotropic filter sees the real
    # footprint: RMS against the bilinear reference at 40x40 fell from 0.85-0.87 of
    # gl-trilinear's to 0.18-0.33 (docs/gpu.md).
    tex, s, t, J = _lookup(scene)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SampleCapWarning)
        ref = sample("reference", tex, s, t, J)
    aniso = np.sqrt(np.mean((sample("gl-aniso", tex, s, t, J) - ref) ** 2))
    tri = np.sqrt(np.mean((sample("gl-trilinear", tex, s, t, J) - ref) ** 2))
    assert aniso < 0.6 * tri


def test_gl_aniso_magnified_lookups_are_gls_magnification_filter(rng):
    # GL magnifies a lookup whose longer derivative of 2 sigma J is at most a texel, and reads
    # the magnification filter: bilinear. llvmpipe's elliptical filter ran there too, 0.1-0.14
    # from the bilinear value at J = 0.
    tex = Texture(rng.random((16, 24, 3)))
    n = 200
    s, t = rng.uniform(-3, 3, n), rng.uniform(-3, 3, n)
    J = rotations(rng.uniform(0, np.pi, n)) @ np.diag([0.9, 0.2])  # longer derivative 0.9 texel
    np.testing.assert_allclose(sample("gl-aniso", tex, s, t, J), sample("gl-trilinear", tex, s, t, J),
                               rtol=0, atol=1e-6)


@pytest.mark.parametrize("column", [(1.0, 2.0), (1.0, 1.0), (1.0, 0.5)])
def test_gl_fourier_huge_column_keeps_its_direction(column):
    # Frequencies orthogonal to a 1e39-texel column still pass (see the CPU test in
    # tests/sampling/test_extremes.py): the GL value at 1e39 is the one at 1e12 (both past
    # every level and every other S_k), which differs between directions.
    t, tex, s, tt, J = huge_column_case(column)

    got = sample("gl-fourier", tex, s, tt, J(1e39))
    np.testing.assert_allclose(got, sample("gl-fourier", tex, s, tt, J(1e12)), rtol=0, atol=1e-5)
    np.testing.assert_allclose(got, sample("fourier", tex, s, tt, J(1e39)), rtol=0, atol=1e-5)
    assert np.abs(got - t.mean()).max() > 1e-2  # the orthogonal terms matter


def test_gl_fourier_renders_with_the_scenes_fourier_options():
    # slope.toml has [object.options.fourier] frequencies = 64: gl-fourier shares fourier's
    # options, so --filter gl-fourier renders the same terms as --filter fourier. (It used
    # to read only [object.options.gl-fourier] and took every stored frequency: 3.3e-3 RMS
    # from fourier at 96x96, 5e-8 with --frequencies 64.)
    sc = load_scene(SAMPLES / "scenes" / "slope.toml", size=(48, 48))
    assert sc.objects[0].options["fourier"] == {"frequencies": 64}
    cpu = render(sc, filter="fourier", progress=False).image
    gl = render(sc, filter="gl-fourier", progress=False).image
    explicit = render(sc, filter="gl-fourier", options={"gl-fourier": {"frequencies": 64}}, progress=False).image
    assert np.array_equal(gl, explicit)
    assert np.sqrt(np.mean((gl - cpu) ** 2)) <= 1e-6
    every = render(sc, filter="gl-fourier", options={"gl-fourier": {"frequencies": None}}, progress=False).image
    assert np.sqrt(np.mean((every - cpu) ** 2)) > 1e-4  # the shared option matters here
