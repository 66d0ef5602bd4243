"""The flight path's dynamic fits (``telemetry_tools.explain._fit``): a missing mode fitted
to the residual spectra, on a flight of the independent generator (testgen.aeroelastic)
whose extra mode's frequency is known."""

from __future__ import annotations

import numpy as np
import pytest

from telemetry_tools.explain import explain, load_model
from telemetry_tools.explain._fit import _resonance
from telemetry_tools.sources import RecordingSource


def test_a_mode_narrower_than_a_bin_is_seen_by_the_bins_about_it_symmetrically():
    f = np.arange(5.0, 60.0, 1.0)
    at_bin = _resonance(f, 17.0, 1e-3)
    i = int(np.flatnonzero(f == 17.0)[0])
    assert np.argmax(at_bin) == i
    # (to the resonance's own slight asymmetry; a sixteenth of a bin off would be 25 %)
    assert at_bin[i - 1] == pytest.approx(at_bin[i + 1], rel=1e-2)
    mid = _resonance(f, 17.5, 1e-3)
    assert mid[i] == pytest.approx(mid[i + 1], rel=1e-2)
    # a broad mode is its own shape
    x = f / 17.0
    broad = _resonance(f, 17.0, 0.3)
    assert np.allclose(broad, 1 / ((1 - x * x) ** 2 + (0.6 * x) ** 2), rtol=0.02)


def test_a_missing_mode_is_fitted_held_out_with_an_interval_about_the_truth(tmp_path):
    from testgen.aeroelastic import write_case

    rec, mod, _, truth = write_case("missing_mode", 0.6, 130044, tmp_path)
    src = RecordingSource(rec)
    r = explain(load_model(mod), src, src.registry)
    assert r.naming.top == "missing_mode", r.summary()
    (fit,) = r.fits
    lo, hi = fit.intervals["frequency_hz"]
    assert lo < truth["frequency_hz"] < hi and hi - lo < 0.1 * truth["frequency_hz"]
    assert fit.parameters["frequency_hz"] == pytest.approx(truth["frequency_hz"], rel=0.02)
    assert 0 < fit.parameters["damping_ratio"] < 0.3
    assert fit.improvement > 0.2 and fit.delta_aic > 10
