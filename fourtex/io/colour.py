"""sRGB transfer functions (IEC 61966-2-1), exact piecewise form, float64."""

import numpy as np

# The linear segment meets the power segment at 0.04045 (encoded) = 0.0031308 (linear).
_ENC_KNEE = 0.04045
_LIN_KNEE = 0.0031308


def srgb_to_linear(x: np.ndarray) -> np.ndarray:
    """Decode sRGB-encoded values in [0, 1] to linear light (any shape)."""
    x = np.asarray(x, dtype=np.float64)
    return np.where(x <= _ENC_KNEE, x / 12.92, ((x + 0.055) / 1.055) ** 2.4)


def linear_to_srgb(x: np.ndarray) -> np.ndarray:
    """Encode linear light to sRGB; negative values clamp to 0 (any shape)."""
    x = np.maximum(np.asarray(x, dtype=np.float64), 0.0)
    return np.where(x <= _LIN_KNEE, x * 12.92, 1.055 * x ** (1.0 / 2.4) - 0.055)
