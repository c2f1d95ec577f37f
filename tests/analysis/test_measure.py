"""The shared compare engine (fourtex.analysis.measure.measure_rows) on synthetic rows with known frames."""

import math

import numpy as np
import pytest

from fourtex.analysis.measure import RowRun, measure_rows
from fourtex.analysis.rows import RowSpec
from fourtex.core.errors import FourtexError

H, W, FRAMES = 5, 4, 3
RNG = np.random.default_rng(7)
TRUTH_A = RowSpec("truth a", "reference")
TRUTH_B = RowSpec("truth b", "reference", {"reconstruction": "bandlimited"})
ROW = RowSpec("row", "ewa")
FRAMES_OF = {spec.label: RNG.random((FRAMES, H, W, 3)) for spec in (TRUTH_A, TRUTH_B, ROW)}


def _runner(masks=None, calls=None):
    def run_row(spec, runs, bar):
        if calls is not None:
            calls.append((spec.label, runs))
        extra = {"truth": {"truth a": "a", "truth b": "b"}[spec.label]} if spec.label.startswith("truth") else {}
        return RowRun([0.3, 0.1, 0.2][:runs], FRAMES_OF[spec.label], masks, extra)

    return run_row


def _rms(x, m):
    return math.sqrt(float(np.mean(x[m] ** 2)))


def test_every_row_against_every_truth_exactly():
    mask = np.ones((H, W), bool)
    mask[0, :] = False
    calls = []
    rows = measure_rows([TRUTH_A, TRUTH_B, ROW], _runner(calls=calls), runs=3, frames=FRAMES,
                        truths={"a": TRUTH_A, "b": TRUTH_B}, mask=mask)
    assert calls == [("truth a", 1), ("truth b", 1), ("row", 3)]  # truths timed reference_runs times
    a, b, r = rows
    fa, fb, fr = FRAMES_OF["truth a"], FRAMES_OF["truth b"], FRAMES_OF["row"]
    assert r.seconds == 0.2 and r.run_seconds == [0.3, 0.1, 0.2] and r.pixels == int(mask.sum())
    assert r.rmse == pytest.approx(_rms(fr[0] - fa[0], mask), rel=1e-12)
    assert r.truths["b"].rmse == pytest.approx(_rms(fr[0] - fb[0], mask), rel=1e-12)
    sd = np.std(fr - fb, axis=0)
    assert r.truths["b"].flicker == pytest.approx(_rms(sd, mask), rel=1e-12)
    np.testing.assert_array_equal(r.errors["b"], np.max(np.abs(fr[0] - fb[0]), axis=-1) * mask)
    # Each truth against itself is exact, and the earlier truth is measured against the later one too.
    assert a.truths["a"].rmse == 0.0 and b.truths["b"].rmse == 0.0
    assert list(a.truths) == list(b.truths) == list(r.truths) == ["a", "b"]
    assert a.truths["b"].rmse > 0 and a.truths["b"].rmse == pytest.approx(b.truths["a"].rmse, rel=1e-12)


def test_masks_from_the_first_row_and_the_pan_fallback():
    m0 = np.zeros((H, W), bool)
    m0[:2] = True
    m1 = np.zeros((H, W), bool)
    m1[3:] = True  # no pixel in both frames: flicker over the pixels ever measured
    rows = measure_rows([TRUTH_A, ROW], _runner(masks=[m0, m1, m1]), runs=1, frames=FRAMES, truths={"a": TRUTH_A})
    r = rows[1]
    np.testing.assert_array_equal(r.mask, m0)
    either = m0 | m1
    sd = np.std(FRAMES_OF["row"] - FRAMES_OF["truth a"], axis=0)
    assert r.flicker == pytest.approx(_rms(sd, either), rel=1e-12)


def test_the_first_row_must_be_the_primary_truth():
    with pytest.raises(ValueError, match="first row must be the primary truth 'a', got 'row'"):
        measure_rows([ROW, TRUTH_A], _runner(), runs=1, frames=FRAMES, truths={"a": TRUTH_A},
                     mask=np.ones((H, W), bool))
    with pytest.raises(FourtexError, match="no pixels measured"):
        measure_rows([TRUTH_A, ROW], _runner(), runs=1, frames=FRAMES, truths={"a": TRUTH_A},
                     mask=np.zeros((H, W), bool))
