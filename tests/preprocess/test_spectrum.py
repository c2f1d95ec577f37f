import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fourtex.preprocess.spectrum import dft2, dft_matrix, full_spectrum, idft2, parseval_energy, signed_freq

SHAPES = [(1, 1, 1), (1, 7, 1), (7, 1, 3), (8, 8, 1), (61, 127, 3), (32, 17, 4), (13, 10, 2)]


@pytest.mark.parametrize("shape", SHAPES)
def test_fft_equals_direct_dft(shape, rng):
    t = rng.random(shape)
    a = dft2(t, method="fft")
    b = dft2(t, method="direct")
    assert a.shape == (shape[0], shape[1] // 2 + 1, shape[2])
    assert np.max(np.abs(a - b)) <= 1e-12 * max(1.0, np.max(np.abs(a)))


@pytest.mark.parametrize("shape", SHAPES)
def test_matches_numpy_full_fft(shape, rng):
    t = rng.random(shape)
    full = full_spectrum(dft2(t), shape[1])
    np.testing.assert_allclose(full, np.fft.fft2(t, axes=(0, 1)), atol=1e-11)


@pytest.mark.parametrize("shape", SHAPES)
@pytest.mark.parametrize("dtype", [np.float32, np.float64, np.uint8])
def test_parseval(shape, dtype, rng):
    t = (rng.random(shape) * 200).astype(dtype)
    e_space, e_freq = parseval_energy(t, dft2(t))
    assert e_space == pytest.approx(e_freq, rel=1e-12)


@pytest.mark.parametrize("shape", SHAPES)
def test_round_trip(shape, rng):
    t = rng.standard_normal(shape) * 1e3
    np.testing.assert_allclose(idft2(dft2(t), shape[1]), t, atol=1e-9)


def test_dft_matrix_phase_reduced_in_integers():
    # A prime size well above float exactness of k*m/n products still gives an exactly unitary matrix.
    e = dft_matrix(251)
    np.testing.assert_allclose(e @ e.conj().T, 251 * np.eye(251), atol=1e-9)
    assert e[250, 250] == pytest.approx(np.exp(-2j * np.pi * ((250 * 250) % 251) / 251))


def test_signed_freq_range():
    assert list(signed_freq(4)) == [0, 1, -2, -1]
    assert list(signed_freq(5)) == [0, 1, 2, -2, -1]
    assert list(signed_freq(1)) == [0]


def test_bad_arguments():
    with pytest.raises(ValueError, match="method"):
        dft2(np.zeros((2, 2)), method="fast")
    with pytest.raises(ValueError, match="shape"):
        dft2(np.zeros((2, 2, 2, 2)))


# The two FFT paths (numpy.fft in the calling thread, scipy.fft on threads for large textures) give
# the same bits, so which one runs never changes a bundle (issue 21). Sizes: powers of two, smooth
# composites, primes (pocketfft's Bluestein plans), 1 and 2 wide, odd and even widths.
FFT_SIDES = [1, 2, 3, 5, 7, 8, 12, 17, 31, 64, 97, 100, 127, 191, 256, 383, 1000, 1021]


@settings(max_examples=60, deadline=None)
@given(st.sampled_from(FFT_SIDES), st.sampled_from(FFT_SIDES), st.integers(1, 4), st.integers(0, 2**32 - 1),
       st.sampled_from([1, 2]))
def test_numpy_fft_path_is_scipy_fft_bit_for_bit(h, w, c, seed, shrink):
    import scipy.fft

    from fourtex.preprocess.spectrum import irfft2, rfft2

    rng = np.random.default_rng(seed)
    t = rng.standard_normal((h, w, c)) * 10 ** rng.uniform(-3, 3)
    f = rfft2(t, workers=1)
    assert f.dtype == np.complex128
    assert np.array_equal(f, scipy.fft.rfft2(t, axes=(0, 1), workers=2))
    back = irfft2(f, (h, w), workers=1)
    assert np.array_equal(back, scipy.fft.irfft2(f, s=(h, w), axes=(0, 1), workers=2))
    # a level's inverse from a cut spectrum (pyramid.harsh_level): another scale 1 / (H_L W_L)
    hl, wl = max(1, h // shrink), max(1, w // shrink)
    g = np.ascontiguousarray(f[:hl, : wl // 2 + 1])
    assert np.array_equal(irfft2(g, (hl, wl), workers=1), scipy.fft.irfft2(g, s=(hl, wl), axes=(0, 1)))


def test_threaded_fft_only_for_large_textures_on_several_workers(monkeypatch):
    import scipy.fft

    from fourtex.preprocess import spectrum

    monkeypatch.setattr(spectrum, "_SCIPY_FFT", {"module": None})  # as in a run that did not preload it
    assert spectrum._scipy_fft((2048, 2048, 3), 2) is scipy.fft
    monkeypatch.setattr(spectrum, "_SCIPY_FFT", {"module": None})
    assert spectrum._scipy_fft((2048, 2048, 3), 1) is None
    assert spectrum._scipy_fft((2047, 2048, 3), 8) is None
    # and the threaded path gives the numpy path's bits (a smaller threshold to keep the test quick)
    monkeypatch.setattr(spectrum, "THREADED_FFT_TEXELS", 64 * 64)
    monkeypatch.setattr(spectrum, "_SCIPY_FFT", {"module": None})
    t = np.random.default_rng(5).random((96, 67, 3))
    assert spectrum._scipy_fft(t.shape, 2) is scipy.fft
    f = spectrum.rfft2(t, workers=2)
    assert np.array_equal(f, spectrum.rfft2(t, workers=1))
    assert np.array_equal(spectrum.irfft2(f, (96, 67), workers=2), spectrum.irfft2(f, (96, 67), workers=1))


def test_preloaded_scipy_fft_serves_every_size_and_loads_once(monkeypatch):
    import scipy.fft

    from fourtex.preprocess import spectrum

    monkeypatch.setattr(spectrum, "_SCIPY_FFT", {"module": None})
    assert spectrum._scipy_fft((8, 8, 1), 1) is None
    thread = spectrum.preload_scipy_fft()
    assert thread is not None and thread.daemon
    thread.join(60)
    assert spectrum.preload_scipy_fft() is None  # loaded: not again
    assert spectrum._scipy_fft((8, 8, 1), 1) is scipy.fft


@pytest.mark.parametrize(("count", "preloads"), [(15, False), (16, True)])
def test_preprocess_preloads_scipy_fft_for_many_textures(monkeypatch, count, preloads):
    from fourtex.preprocess import spectrum

    calls = []
    monkeypatch.setattr(spectrum, "preload_scipy_fft", lambda: calls.append(1))
    from fourtex.cli.preprocess import _preload_fft

    assert spectrum.FFT_PRELOAD_TEXTURES == 16
    _preload_fft(count)
    assert bool(calls) is preloads
