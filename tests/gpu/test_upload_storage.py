"""The GPU upload of half-float and float32 bundles (issue 21): every texel on the GPU is the texel the bundle
stores (a split pyramid's: the float32 sum of its two files, what the CPU filters read)."""

import numpy as np
import pytest

from fourtex import load_bundle
from fourtex.formats.bundle import write_bundle
from fourtex.formats.gpu_layout import to_gpu_image
from fourtex.formats.storage import choose_storage
from fourtex.gpu.context import gl_context
from fourtex.gpu.upload import upload_bundle
from fourtex.preprocess.pipeline import preprocess_image
from helpers import gl_or_skip


@pytest.mark.parametrize("storage,space", [("half", "srgb"), ("auto", "linear"), ("auto", "srgb"), ("float", "srgb")])
def test_uploaded_textures_hold_the_stored_values(storage, space, tmp_path, rng):
    gl_or_skip()
    res = preprocess_image(rng.random((24, 40, 3)), frequencies=6)
    store = choose_storage(storage, source_format="uint8", colorspace=space, width=40, height=24, level0_is_source=True)
    write_bundle(res, tmp_path / "b.ftex", source={"path": "x"}, storage=store)
    bundle = load_bundle(tmp_path / "b.ftex")
    glb = upload_bundle(gl_context(), bundle)
    try:
        mip_type = np.float16 if store.mip.pixel_type == "half" and not store.mip.split else np.float32
        assert store.mip.split == ((storage, space) == ("auto", "srgb"))
        assert glb.harsh.dtype == ("f2" if mip_type is np.float16 else "f4")
        for level, want in enumerate(bundle.levels):
            got = np.frombuffer(glb.harsh.read(level=level), mip_type).reshape(want.shape)
            assert np.array_equal(got.astype(np.float64), want), level
        sets_type = np.float16 if store.freqsets.pixel_type == "half" else np.float32
        want = to_gpu_image(bundle.sets, sets_type)
        assert np.array_equal(np.frombuffer(glb.sets.read(), sets_type).reshape(want.shape), want)
    finally:
        glb.release()
