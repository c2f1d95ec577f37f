import numpy as np
import pytest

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
