"""Shared numba primitives the kernels inline: bilinear taps, 2x2 SVD and eigen, tangent frames, a counter-based
RNG and row-parallel calls."""
