"""Shared test helpers: deterministic textures, image files and scene text. Tests import them from here (never
from conftest)."""

import atexit
import hashlib
import json
import os
import shutil
import signal
import struct
import subprocess
import sys
import tempfile
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import OpenImageIO as oiio
import pytest
from hypothesis import HealthCheck, seed, settings
from scipy.ndimage import map_coordinates

from fourtex.formats.integrity import INTEGRITY_KEY, record_files, seal_manifest
from fourtex.formats.sbmfile import ARRAY_NAMES, header_digest
from fourtex.gpu.context import probe
from fourtex.io.images import write_image
from fourtex.preprocess.pipeline import preprocess_image
from fourtex.preview.pipeline import trace_scene
from fourtex.preview.scene import load_scene
from fourtex.sampling.texture import Texture

#: The repository root and its bundled samples (textures, normals, scenes, environment).
ROOT = Path(__file__).resolve().parents[1]
SAMPLES = ROOT / "samples"


def cosine_texture(h, w, kx, ky, amp=0.3, phase=0.4, dc=0.5, channels=1):
    """``dc + amp cos(2 pi (kx u / W + ky v / H) + phase)`` at texel centres u = x, v = y."""
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    t = dc + amp * np.cos(2 * np.pi * (kx * u / w + ky * v / h) + phase)
    return np.repeat(t[:, :, None], channels, axis=2)


def write_raw(path, arr, dtype, alpha=False, unassociated=True):
    h, w, c = arr.shape
    spec = oiio.ImageSpec(w, h, c, dtype)
    if alpha:
        spec.alpha_channel = c - 1
        if unassociated:
            spec.attribute("oiio:UnassociatedAlpha", 1)
    out = oiio.ImageOutput.create(str(path))
    assert out.open(str(path), spec), out.geterror()
    assert out.write_image(arr)
    out.close()


def bad_files(tmp_path):
    """Image files that must each fail to read: name -> path (one is missing)."""
    good = tmp_path / "good.png"
    write_image(good, np.full((64, 64, 3), 0.5) + np.random.default_rng(1).random((64, 64, 3)) * 0.1)
    data = good.read_bytes()
    files = {}
    files["truncated"] = tmp_path / "truncated.png"
    files["truncated"].write_bytes(data[: len(data) // 2])
    files["not an image"] = tmp_path / "text.png"
    files["not an image"].write_text("this is not a PNG\n")
    files["empty"] = tmp_path / "empty.tif"
    files["empty"].write_bytes(b"")
    five = tmp_path / "five.exr"
    write_raw(five, np.zeros((2, 2, 5), np.float32), "float")
    files["5 channels"] = five
    nan = tmp_path / "nan.exr"
    a = np.zeros((3, 3, 3), np.float32)
    a[1, 1, 1] = np.nan
    write_raw(nan, a, "float")
    files["nan"] = nan
    inf = tmp_path / "inf.exr"
    a = np.zeros((3, 3, 1), np.float32)
    a[0, 2, 0] = np.inf
    write_raw(inf, a, "float")
    files["inf"] = inf
    files["missing"] = tmp_path / "missing.png"
    return files


def toml_value(value) -> str:
    """``value`` as TOML text: a str or path quoted, a bool ``true``/``false``, a sequence (or array) an
    array, a number by ``repr`` of the Python int or float (numpy scalars included)."""
    if isinstance(value, (bool, np.bool_)):
        return "true" if value else "false"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        return repr(float(value))
    if isinstance(value, (str, os.PathLike)):
        return json.dumps(os.fspath(value))  # a JSON string is a TOML basic string
    return "[" + ", ".join(toml_value(v) for v in value) + "]"


def toml_table(header: str, keys: dict) -> str:
    """``header`` (``[camera]``, ``[[object]]``) and a ``key = value`` line per entry; a None value is left out."""
    return "".join(f"{line}\n" for line in [header] + [f"{k} = {toml_value(v)}" for k, v in keys.items()
                                                      if v is not None])


#: plane_scene's camera: 1 above the origin looking down the -z axis at the plane, 8x8 pixels.
CAMERA = {"position": (0.0, 1.0, 0.0), "look_at": (0.0, 0.0, -2.0), "size": (8, 8)}
#: plane_object's corners: a 2x2 square in y = 0 from (-1, 0, -3), s along +x and t along +z.
PLANE = {"origin": (-1.0, 0.0, -3.0), "edge_u": (2.0, 0.0, 0.0), "edge_v": (0.0, 0.0, 2.0)}
#: An infinite ground plane y = 0 (s along +x, t along +z): corners for plane_object.
GROUND_PLANE = {"origin": (0.0, 0.0, 0.0), "edge_u": (1.0, 0.0, 0.0), "edge_v": (0.0, 0.0, 1.0), "infinite": True}


def plane_object(*, more: str = "", **keys) -> str:
    """TOML text of one ``[[object]]`` plane: `PLANE` updated by ``keys`` (texture, normal_map, filter...),
    then the raw TOML ``more`` (further keys, the plane's sub-tables, further objects)."""
    return toml_table("[[object]]", {"type": "plane", **PLANE, **keys}) + more


def plane_scene(*, top: str = "", camera: dict | None = None, more: str = "", **plane) -> str:
    """TOML text of a scene with one plane: the raw TOML ``top`` (scene keys, ``[light]``), the
    ``[camera]`` (`CAMERA` updated by ``camera``), then ``plane_object(more=more, **plane)``.
    A None value leaves a default key out."""
    return f"{top}\n" + toml_table("[camera]", {**CAMERA, **(camera or {})}) + plane_object(more=more, **plane)


def memory_tmpdir(fallback):
    """A fresh folder in /dev/shm (tmpfs: fsync costs nothing), removed at exit; ``fallback`` elsewhere."""
    if not Path("/dev/shm").is_dir():
        return Path(fallback)
    d = Path(tempfile.mkdtemp(prefix="fourtex-test-", dir="/dev/shm"))
    atexit.register(shutil.rmtree, str(d), True)
    return d


#: The browser the report-page tests drive: Debian's ``chromium`` package (no download at run time).
CHROMIUM = "/usr/bin/chromium"
#: Headless, sandbox-free (root in CI containers), and no background traffic of its own.
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run"]


def chromium_or_skip():
    """``(sync_playwright, chromium path)`` for driving the browser, or skip the test saying what is missing.

    With ``FOURTEX_REQUIRE_BROWSER=1`` (set in CI, which installs Debian's chromium) a
    missing browser or Playwright package fails the test instead.
    """
    reason = None
    try:
        from playwright.sync_api import sync_playwright
    except ImportError as e:
        sync_playwright = None
        reason = f"the browser tests need the playwright package ({e}): pip install playwright"
    path = CHROMIUM if Path(CHROMIUM).exists() else shutil.which("chromium")
    if reason is None and path is None:
        reason = f"the browser tests need Chromium at {CHROMIUM} (apt-get install -y chromium)"
    if reason is not None:
        if os.environ.get("FOURTEX_REQUIRE_BROWSER") == "1":
            pytest.fail(f"FOURTEX_REQUIRE_BROWSER=1 but {reason}")
        pytest.skip(reason)
    return sync_playwright, path


def glslang_or_skip() -> str:
    """The path of ``glslangValidator``, or skip the test saying how to install it.

    With ``FOURTEX_REQUIRE_GLSLANG=1`` (set in CI, which installs Debian's glslang-tools)
    a missing validator fails the test instead.
    """
    path = shutil.which("glslangValidator")
    if path is None:
        reason = "the shader validation tests need glslangValidator (apt-get install -y glslang-tools)"
        if os.environ.get("FOURTEX_REQUIRE_GLSLANG") == "1":
            pytest.fail(f"FOURTEX_REQUIRE_GLSLANG=1 but {reason}")
        pytest.skip(reason)
    return path


def browser_or_skip():
    """Yield a headless Chromium (Playwright ``Browser``) for a fixture, closed after; skips as chromium_or_skip."""
    sync_playwright, path = chromium_or_skip()
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=path, args=CHROMIUM_ARGS)
        yield b
        b.close()


class BrowserPage:
    """A page opened in a fresh browser context, with its console errors and every request it made."""

    def __init__(self, browser, path):
        self.context = browser.new_context(viewport={"width": 1280, "height": 900})
        self.page = self.context.new_page()
        self.errors, self.requests, self.blocked = [], [], []
        self.page.on("console", lambda m: self.errors.append(m.text) if m.type == "error" else None)
        self.page.on("pageerror", lambda e: self.errors.append(str(e)))
        self.page.on("request", lambda r: self.requests.append(r.url))
        self.page.route("**/*", self._route)
        self.page.goto(path.as_uri(), wait_until="load")

    def _route(self, route):
        url = route.request.url
        if url.startswith(("file:", "data:")):
            route.continue_()
        else:  # anything else would be the network
            self.blocked.append(url)
            route.abort()

    def images(self):
        """``[(id or alt, naturalWidth)]`` of every image, once each has decoded (or failed to)."""
        return self.page.evaluate("""async () => {
            const imgs = Array.from(document.images);
            await Promise.all(imgs.map(i => i.decode().catch(() => null)));
            return imgs.map(i => [i.id || i.alt, i.naturalWidth]);
        }""")

    def column(self, index):
        return self.page.eval_on_selector_all(
            "#rows tbody tr",
            f"rows => rows.map(r => r.cells[{index}].getAttribute('data-v') ?? r.cells[{index}].textContent)")

    def close(self):
        self.context.close()


def screenshot_is_varied(page) -> bool:
    """Whether a screenshot of the Playwright ``page`` is neither blank nor uniform (spread and > 200 colours)."""
    import io

    from PIL import Image

    shot = np.asarray(Image.open(io.BytesIO(page.screenshot())).convert("RGB")).astype(np.int64)
    colours = np.unique((shot[..., 0] << 16) | (shot[..., 1] << 8) | shot[..., 2])
    return bool(shot.std() > 20 and len(colours) > 200)


def gl_or_skip():
    """The GL context's info, or skip the test with the reason none can be made.

    With ``FOURTEX_REQUIRE_GL=1`` (set in CI, where llvmpipe is installed) a missing
    context fails the test instead.
    """
    info, reason = probe()
    if info is None:
        if os.environ.get("FOURTEX_REQUIRE_GL") == "1":
            pytest.fail(f"FOURTEX_REQUIRE_GL=1 but {reason}")
        pytest.skip(reason)
    return info
def pool_job(item, threads):
    """A job for executor tests, run in worker processes (importable there: tests/ is on sys.path).

    ``item`` is a dict: ``value`` (returned as ``{"status": "ok", "value": v, "pid": ...}``),
    ``die`` (``"once"``: SIGKILL its own worker the first time, marked by the file ``marker``;
    ``"always"``), ``raise`` (raise RuntimeError) and ``hold`` (wait until that file exists).
    """
    if item.get("hold"):
        end = time.monotonic() + 120
        while not os.path.exists(item["hold"]) and time.monotonic() < end:
            time.sleep(0.01)
    if item.get("die") == "always" or (item.get("die") == "once" and not os.path.exists(item["marker"])):
        if item.get("marker"):
            open(item["marker"], "w").close()
        os.kill(os.getpid(), signal.SIGKILL)
    if item.get("raise"):
        raise RuntimeError("a bug in the job")
    return {"status": "ok", "value": item["value"], "pid": os.getpid(), "threads": threads}


def bandlimited_sum(texture, s, t, J, sigma=0.5):
    """The band-limited truth by brute force, from numpy's FFT alone (docs/design.md §1, §2).

    ``sum_k w_k F_k / (W H) S_k(J) exp(i omega_k . (u, v))`` over every frequency of the
    extended grid ``kx in [-floor(W/2), floor(W/2)]`` (likewise ky), with ``w = 1/2`` at
    each end of an even axis (the symmetric Nyquist split; the corner gets 1/4), so it
    depends on nothing in fourtex. ``texture`` (H, W, C); returns (N, C).
    """
    t3 = np.asarray(texture, dtype=np.float64)
    h, w, nch = t3.shape
    F = np.fft.fft2(t3, axes=(0, 1)) / (w * h)

    def axis(n):
        k = np.arange(-(n // 2), n // 2 + 1)
        wt = np.ones(k.size)
        if n % 2 == 0:
            wt[0] = wt[-1] = 0.5
        return k, wt

    kx, wx = axis(w)
    ky, wy = axis(h)
    KY, KX = np.meshgrid(ky, kx, indexing="ij")
    coef = F[KY % h, KX % w, :] * (wy[:, None] * wx[None, :])[:, :, None]
    ox, oy = (2 * np.pi * KX / w).ravel(), (2 * np.pi * KY / h).ravel()
    coef = coef.reshape(-1, nch)
    s, t = np.asarray(s, np.float64), np.asarray(t, np.float64)
    J = np.asarray(J, np.float64)
    u = np.mod(s * w - 0.5, w)
    v = np.mod(t * h - 0.5, h)
    out = np.zeros((s.size, nch))
    for a in range(0, s.size, 256):
        b = slice(a, a + 256)
        p = J[b, 0, 0, None] * ox + J[b, 1, 0, None] * oy
        q = J[b, 0, 1, None] * ox + J[b, 1, 1, None] * oy
        S = np.exp(-0.5 * sigma * sigma * (p * p + q * q))
        e = S * np.exp(1j * (u[b, None] * ox + v[b, None] * oy))
        out[b] = (e @ coef).real
    return out


def huge_column_case(column):
    """A 16² one-channel texture with every frequency, 4 random (s, t), and ``J(big)``: a
    footprint whose first column is ``big * column`` (second column (0.6, 0)).

    Returns ``(texels, texture, s, t, J)``; the huge-column tests of the CPU and GL
    Fourier filters share it.
    """
    rng = np.random.default_rng(3)
    t = rng.random((16, 16, 1))
    tex = Texture(t, bundle=preprocess_image(t, frequencies="all", fourier_from_level=0))
    s, tt = rng.random(4), rng.random(4)

    def J(big):
        return np.array([[[big * column[0], 0.6], [big * column[1], 0.0]]]).repeat(4, 0)

    return t, tex, s, tt, J


def ewa_regression_cases():
    """Inputs on which the EWA filter's output is pinned (tests/sampling/data/ewa_previous.npz).

    Returns ``{name: (texture, s, t, J, options)}``: the slope scene's lookups at 128x128
    (every 4th), random footprints (every angle, 1e-3..1e4 texels, anisotropy up to
    1000) on 1-4 channel and odd-sized textures, the hard cases (coordinates of 2^63 and
    1e300, Jacobians at the float32 limit and beyond, rank-1, zero, NaN and inf) and
    non-default options. Deterministic; the .npz was written from these inputs by the
    kernel before issue 12's optimisations (main at 29a9e48).
    """
    lk = trace_scene(load_scene(SAMPLES / "scenes" / "slope.toml", size=(128, 128))).lookups[0]
    cases = {"slope": (lk.texture, lk.s[::4], lk.t[::4], lk.J[::4], {})}
    rng = np.random.default_rng(5)
    n = 600
    th, ph = rng.uniform(0, 2 * np.pi, n), rng.uniform(0, 2 * np.pi, n)
    l1 = 10 ** rng.uniform(-3, 4, n)
    l2 = l1 / 10 ** rng.uniform(0, 3, n)

    def rot(a):
        return np.stack([np.stack([np.cos(a), -np.sin(a)], -1), np.stack([np.sin(a), np.cos(a)], -1)], -2)

    J = rot(th) @ (np.eye(2) * np.stack([l1, l2], -1)[:, None, :]) @ rot(ph)
    s, t = rng.uniform(-3, 3, n), rng.uniform(-3, 3, n)
    textures = {"brick": lk.texture, "odd3": Texture(np.random.default_rng(11).random((12, 10, 3))),
                "c1": Texture(np.random.default_rng(12).random((64, 48, 1))),
                "c2": Texture(np.random.default_rng(13).random((32, 32, 2))),
                "c4": Texture(np.random.default_rng(14).random((40, 64, 4))),
                "thin": Texture(np.random.default_rng(15).random((4, 64, 3)))}
    for name, tex in textures.items():
        cases[f"random-{name}"] = (tex, s, t, J, {})
    cases["random-noclamp"] = (lk.texture, s[:200], t[:200], J[:200] / 100, {"max_anisotropy": None})
    cases["random-options"] = (lk.texture, s[:200], t[:200], J[:200], {"radius": 5.0, "level_texels": 1.5,
                                                                        "sigma": 1.3, "max_anisotropy": 4.0})
    big = [2.0 ** 63, -(2.0 ** 63), 2.0 ** 64 + 2.0 ** 12, 1e300, -1e300, 12345.678, -0.0, 0.999999999999]
    Jh = [[[0.7, 0.2], [-0.1, 0.9]], [[3.0, 0.0], [0.0, 0.5]], [[0.0, 0.0], [0.0, 0.0]], [[30.0, 29.9], [0.0, 0.01]]]
    hs, ht, hJ = [], [], []
    for b in big:
        for j in Jh:
            for a, c in ((b, 0.3), (0.3, b), (b, b)):
                hs.append(a)
                ht.append(c)
                hJ.append(j)
    for scale in (3.4e38, float(np.finfo(np.float32).max), 1e39, 1e300, 1e-300, 5e-324):
        for j in ([[1.0, 0.5], [-0.25, 1.0]], [[0.0, 1.0], [1.0, 0.0]], [[1.0, 1.0], [1.0, 1.0]],
                  [[1.0, 0.0], [0.0, 0.0]]):
            hs.append(0.37)
            ht.append(0.61)
            hJ.append((scale * np.array(j)).tolist())
    for bad in (np.nan, np.inf, -np.inf):
        hs += [bad, 0.2, 0.2]
        ht += [0.2, bad, 0.2]
        hJ += [Jh[0], Jh[0], (np.array(Jh[0]) * bad).tolist()]
    hs, ht, hJ = np.array(hs), np.array(ht), np.array(hJ)
    for name in ("brick", "odd3", "c4", "thin"):
        cases[f"hard-{name}"] = (textures[name], hs, ht, hJ, {})
    cases["hard-noclamp"] = (lk.texture, hs, ht, hJ, {"max_anisotropy": None})
    return cases


def spline_filter_reference(data, s, t, J, sigma=0.5, frequencies=None):
    """The spline scheme's filter re-derived from docs/spline.md with numpy and scipy only.

    Independent of fourtex's kernels: B-spline coefficients by ``scipy.ndimage.spline_filter``
    (periodic), the base by ``scipy.ndimage.map_coordinates`` on them, footprints by
    ``numpy.linalg.svd``, probe weights, responses and terms from their formulas.
    ``data`` is a spline bundle or in-memory result. Returns (N, C).
    """
    import scipy.ndimage as ndi

    lv0 = data.levels[0]
    h, w, nch = lv0.shape
    sp = data.spline
    n_levels = len(data.levels)
    A = data.params.angles
    coefs = [np.stack([ndi.spline_filter(lv[:, :, c], order=3, mode="grid-wrap") for c in range(nch)], -1)
             for lv in data.levels]

    def resp(L, kx, ky):
        wl, hl = data.levels[L].shape[1], data.levels[L].shape[0]
        out = np.ones(np.shape(kx))
        for k, n, nl in ((kx, w, wl), (ky, h, hl)):
            lim = int(np.ceil(nl / 2 - 1e-9)) - 1
            xi = 2 * np.pi * k / nl
            b = np.sinc(xi / (2 * np.pi)) ** 4
            a = (2416 + 2382 * np.cos(xi) + 240 * np.cos(2 * xi) + 2 * np.cos(3 * xi)) / 5040
            g = np.exp(-0.5 * (sp.gammas[L] * (n / nl) / 2) ** 2 * (2 * np.pi * k / n) ** 2)
            out = out * np.where(np.abs(k) <= lim, g * b * b / a, 0.0)
        return out

    def lod_map(x):
        lg = np.log2(x)
        lod = lg / 2 if lg < 2 * sp.lod_shift else lg - sp.lod_shift
        return min(max(lod, 0.0), n_levels - 1.0)

    offsets = np.concatenate([[0], np.cumsum(data.sets.count)])
    row = {b: r for r, b in enumerate(data.sets.bins)}
    out = np.zeros((len(s), nch))
    for n in range(len(s)):
        Jn = np.asarray(J[n], np.float64)
        if not (np.all(np.isfinite(Jn)) and np.isfinite(s[n]) and np.isfinite(t[n])):
            continue
        U, sv, _ = np.linalg.svd(2 * sigma * Jn)
        l1, l2 = max(sv[0], 1e-6), max(sv[1], 1e-6)
        e1 = U[:, 0]
        theta = np.degrees(np.arctan2(e1[1], e1[0])) % 180.0
        sector = int(np.floor((theta + 90.0 / A) / (180.0 / A))) % A
        E = int(min(max(np.floor(np.log2(l1 / l2)), 0), sp.elongations - 1))
        lod = lod_map(max(l2, l1 / sp.anisotropy))
        L0 = min(int(np.floor(lod)), n_levels - 1)
        L1 = min(L0 + 1, n_levels - 1)
        f = lod - L0 if L1 != L0 else 0.0
        var = [((sp.gammas[L] * w / data.levels[L].shape[1]) / 2) ** 2 * e1[0] ** 2
               + ((sp.gammas[L] * h / data.levels[L].shape[0]) / 2) ** 2 * e1[1] ** 2 for L in (L0, L1)]
        vb = (1 - f) * var[0] + f * var[1]
        extra = (l1 / 2) ** 2 - vb
        count, spacing = 1, 0.0
        if extra > 0 and sp.probes > 1 and vb > 0 and L0 < n_levels - 1 and np.isfinite(extra):
            half = 1.5 * np.sqrt(extra)
            count = min(sp.probes, int(np.ceil(2 * half / (2 * np.sqrt(vb)))) + 1)
            spacing = 2 * half / (count - 1) if count > 1 else 0.0
        offs = (np.arange(count) - (count - 1) / 2) * spacing
        wts = np.exp(-offs ** 2 / (2 * extra)) if count > 1 else np.ones(1)
        wts /= wts.sum()
        u = np.mod(s[n] * w - 0.5, w)
        v = np.mod(t[n] * h - 0.5, h)
        for L, wl_ in ((L0, 1 - f), (L1, f)):
            if wl_ == 0:
                continue
            hl, wl = data.levels[L].shape[:2]
            pu, pv = u + offs * e1[0], v + offs * e1[1]
            x = (pu + 0.5) * wl / w - 0.5
            y = (pv + 0.5) * hl / h - 0.5
            for c in range(nch):
                vals = ndi.map_coordinates(coefs[L][:, :, c], [y, x], order=3, mode="grid-wrap", prefilter=False)
                out[n, c] += wl_ * np.dot(wts, vals)
        r = row.get((sector, L0, E))
        if r is None:
            continue
        a, b = offsets[r], offsets[r + 1]
        if frequencies is not None:
            b = min(b, a + frequencies)
        kx, ky, cf = data.sets.kx[a:b], data.sets.ky[a:b], data.sets.coef[a:b]
        ox, oy = 2 * np.pi * kx / w, 2 * np.pi * ky / h
        jt = Jn.T @ np.stack([ox, oy])
        S = np.exp(-0.5 * sigma * sigma * (jt ** 2).sum(0))
        Q = (wts[:, None] * np.cos(offs[:, None] * (e1[0] * ox + e1[1] * oy)[None, :])).sum(0)
        fac = S - ((1 - f) * resp(L0, kx, ky) + f * resp(L1, kx, ky)) * Q
        phi = u * ox + v * oy
        out[n] += (fac * np.cos(phi)) @ cf.real - (fac * np.sin(phi)) @ cf.imag
    return out


def rotations(a):
    """(N, 2, 2) rotation matrices by the angles ``a`` (radians)."""
    c, s = np.cos(a), np.sin(a)
    return np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)


def random_footprints(rng, n, lmin=0.1, lmax=40.0, amax=8.0, coord=1e3):
    """Random (s, t, J): major axis log-uniform in [lmin, lmax] texels, anisotropy <= amax, any angles."""
    s = rng.uniform(-coord, coord, n)
    t = rng.uniform(-coord, coord, n)
    l1 = np.exp(rng.uniform(np.log(lmin), np.log(lmax), n))
    an = np.exp(rng.uniform(0, np.log(amax), n))
    D = np.zeros((n, 2, 2))
    D[:, 0, 0] = l1
    D[:, 1, 1] = l1 / an
    return s, t, rotations(rng.uniform(0, np.pi, n)) @ D @ rotations(rng.uniform(0, np.pi, n))


def grid_bilinear(img, s, t):
    """Independent periodic bilinear lookups: scipy ``map_coordinates(order=1, mode='grid-wrap')``."""
    H, W, C = img.shape
    x = s * W - 0.5
    y = t * H - 0.5
    return np.stack([map_coordinates(img[:, :, c], [y, x], order=1, mode="grid-wrap") for c in range(C)], axis=1)


def reseal_bundle(bundle):
    """Record a bundle's files and manifest again (integrity records and ``manifest_sha256``), after a test
    replaced or edited them: a manifest that agrees with damaged content, as a buggy writer would leave it.
    The loader's deeper checks (EXR headers, values) are then what must refuse it."""
    path = Path(bundle) / "manifest.json"
    m = json.loads(path.read_text())
    if isinstance(m, dict) and isinstance(m.get("files"), dict) and INTEGRITY_KEY in m:
        names = [v for v in m["files"].values() if isinstance(v, str) and (Path(bundle) / v).is_file()]
        m[INTEGRITY_KEY] = record_files(bundle, sorted(names))
    path.write_text(json.dumps(seal_manifest(m), indent=1))


def reseal_sbm(path):
    """Record an SBM file's arrays and header digests again after a test edited it (see `reseal_bundle`).

    The digests are replaced in place (64 hex digits each, so the header keeps its
    length); a file whose header no longer parses, or has no digests, is left as it is.
    """
    path = Path(path)
    raw = path.read_bytes()
    try:
        (n,) = struct.unpack("<I", raw[8:12])
        text = raw[12:12 + n].decode("utf-8")
        header = json.loads(text)
        records = header["integrity"]
        old_a, old_h = records["arrays_sha256"], records["header_sha256"]
        h = hashlib.sha256()
        for entry in header["levels"]:
            for name in ARRAY_NAMES:
                a = entry["arrays"][name]
                h.update(raw[a["offset"]:a["offset"] + a["nbytes"]])
        records["arrays_sha256"] = h.hexdigest()
        records["header_sha256"] = header_digest(header)
    except (ValueError, KeyError, TypeError, IndexError, struct.error, RecursionError):
        return
    text = text.replace(old_a, records["arrays_sha256"]).replace(old_h, records["header_sha256"])
    path.write_bytes(raw[:12] + text.encode("utf-8") + raw[12 + n:])


#: Environment variables of the issue-23 fuzzers (docs/robustness.md, "Fuzzing on demand"):
#: ``FOURTEX_FUZZ_SEED`` unset or ``fixed`` -- hypothesis' derandomized examples (CI); an
#: integer -- that seed; ``random`` -- a fresh random seed each run (hypothesis prints it with
#: any failure). ``FOURTEX_FUZZ_EXAMPLES`` -- examples per fuzzer (default: each fuzzer's own).
FUZZ_SEED_ENV = "FOURTEX_FUZZ_SEED"
FUZZ_EXAMPLES_ENV = "FOURTEX_FUZZ_EXAMPLES"


def fuzz(examples: int):
    """Decorator: hypothesis settings of a fuzzer, seeded as ``$FOURTEX_FUZZ_SEED`` says (see above)."""
    mode = os.environ.get(FUZZ_SEED_ENV, "fixed").strip().lower() or "fixed"
    n = int(os.environ.get(FUZZ_EXAMPLES_ENV) or examples)
    base = settings(max_examples=n, deadline=None, database=None, derandomize=mode == "fixed",
                    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow,
                                           HealthCheck.data_too_large])

    def apply(fn):
        fn = base(fn)
        if mode not in ("fixed", "random"):
            fn = seed(int(mode))(fn)
        return fn

    return apply


#: The installed command, for tests that need a process of their own (hangs, signals, rlimits).
FOURTEX = str(Path(sys.executable).with_name("fourtex"))


def run_fourtex(args, *, timeout=120, preexec_fn=None, cwd=None, env=None):
    """Run ``fourtex args`` in a subprocess; the result has ``.seconds`` (wall time) besides subprocess's fields."""
    t0 = time.monotonic()
    r = subprocess.run([FOURTEX, *[a if isinstance(a, bytes) else str(a) for a in args]], capture_output=True,
                       text=True, timeout=timeout, preexec_fn=preexec_fn, cwd=cwd, stdin=subprocess.DEVNULL,
                       env=env, errors="backslashreplace")
    r.seconds = time.monotonic() - t0
    return r


@contextmanager
def tmpfs(path, size, *, readonly=False):
    """A small tmpfs at ``path`` (skips the test, with the reason, where mounting is not permitted)."""
    path.mkdir(parents=True, exist_ok=True)
    opts = f"size={size}" + (",ro" if readonly else "")
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", opts, "tmpfs", str(path)], capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here ({r.stderr.strip() or 'mount failed'})")
    try:
        yield path
    finally:
        subprocess.run(["umount", "-l", str(path)], capture_output=True)


def hold_job(task, threads):
    """A job for executor tests that take Tasks (Dask): waits until the file ``task.source`` exists
    (120 s at most), then returns ``{"status": "ok", "value": task.output}``."""
    end = time.monotonic() + 120
    while not os.path.exists(task.source) and time.monotonic() < end:
        time.sleep(0.01)
    return {"status": "ok", "value": task.output}
