"""Hand-transmitted vibration metrics: ISO 5349-1 weighting, band values, exposure.

Pure numpy/scipy (no Hydra, pandas or I/O). See :mod:`.weighting` (W_h, a_hw),
:mod:`.signal` (r.m.s., peaks, one-third-octave bands) and :mod:`.exposure`
(A(8), EU action/limit values, ISO 5349-1 Annex C).
"""

from hammerstudy.metrics.exposure import (
    EU_ACTION_VALUE_M_S2,
    EU_LIMIT_VALUE_M_S2,
    REFERENCE_DURATION_H,
    daily_exposure_a8,
    time_to_action_value_h,
    time_to_limit_value_h,
    time_to_reach_a8,
    vector_sum,
    years_to_10pct_blanching,
)
from hammerstudy.metrics.signal import (
    peak_down,
    peak_up,
    rms,
    third_octave_band_numbers,
    third_octave_band_rms,
)
from hammerstudy.metrics.weighting import (
    ISO5349_TABLE_A2,
    apply_wh_fft,
    apply_wh_filter,
    weighted_rms,
    weighted_rms_third_octave,
    wh_filter_sos,
    wh_weighting,
    wh_weighting_complex,
)

__all__ = [
    "EU_ACTION_VALUE_M_S2",
    "EU_LIMIT_VALUE_M_S2",
    "ISO5349_TABLE_A2",
    "REFERENCE_DURATION_H",
    "apply_wh_fft",
    "apply_wh_filter",
    "daily_exposure_a8",
    "peak_down",
    "peak_up",
    "rms",
    "third_octave_band_numbers",
    "third_octave_band_rms",
    "time_to_action_value_h",
    "time_to_limit_value_h",
    "time_to_reach_a8",
    "vector_sum",
    "weighted_rms",
    "weighted_rms_third_octave",
    "wh_filter_sos",
    "wh_weighting",
    "wh_weighting_complex",
    "years_to_10pct_blanching",
]
