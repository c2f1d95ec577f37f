"""GPU side of the bundle: GLSL shaders, a headless OpenGL context, bundle upload and the GL filters (docs/gpu.md).

``fourtex.gpu.source`` (the shader files) needs nothing beyond the standard library;
``context``, ``upload`` and ``filters`` need the optional extra ``fourtex[gpu]``
(moderngl), imported only when a context is made. The filters ``gl-fourier``,
``gl-trilinear`` and ``gl-aniso`` are registered lazily by
:mod:`fourtex.sampling.filters`.
"""
