"""Tests of hammerstudy.metrics: ISO 5349-1 W_h, weighted r.m.s., exposure measures.

Reference values: ISO 5349-1:2001 Table A.2 (band factors) and Annex C (dose–response),
Directive 2002/44/EC (action 2.5 m/s², limit 5 m/s²), closed forms for sines.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.signal

from hammerstudy.metrics import (
    EU_ACTION_VALUE_M_S2,
    EU_LIMIT_VALUE_M_S2,
    ISO5349_TABLE_A2,
    apply_wh_fft,
    apply_wh_filter,
    daily_exposure_a8,
    peak_down,
    peak_up,
    rms,
    third_octave_band_rms,
    time_to_action_value_h,
    time_to_limit_value_h,
    time_to_reach_a8,
    vector_sum,
    weighted_rms,
    weighted_rms_third_octave,
    wh_filter_sos,
    wh_weighting,
    wh_weighting_complex,
    years_to_10pct_blanching,
)

BAND_NUMBERS = np.arange(8, 32)  # 6.3 … 1250 Hz
EXACT_CENTRES_HZ = 10.0 ** (BAND_NUMBERS / 10.0)
BLOW_FREQUENCY_HZ = 30.5  # Wang (2014) §4.2, 1830 bpm


def _half_unit_in_last_digit(printed: float) -> float:
    """Half a unit in the last of the three significant digits ISO prints."""
    return 0.5 * 10.0 ** (math.floor(math.log10(printed)) - 2)


def _whole_period_sine(frequency_hz: float, fs_hz: float, rms_m_s2: float = 1.0):
    """Sine over ~4 s holding (to within one sample) a whole number of periods."""
    periods = max(1, round(4.0 * frequency_hz))
    n = round(periods * fs_hz / frequency_hz)
    time_s = np.arange(n) / fs_hz
    return rms_m_s2 * math.sqrt(2.0) * np.sin(2.0 * np.pi * frequency_hz * time_s + 0.3)


def _hammer_like_signal(fs_hz: float, duration_s: float = 4.0) -> np.ndarray:
    """Periodic train of blows at 30.5 Hz (4 s = 122 blows), each a 0.3 ms Gaussian
    pulse plus decaying 400 Hz and 90 Hz ringing, periodic over the record."""
    time_s = np.arange(round(duration_s * fs_hz)) / fs_hz
    signal = np.zeros_like(time_s)
    for blow in range(round(duration_s * BLOW_FREQUENCY_HZ)):
        delay = (time_s - blow / BLOW_FREQUENCY_HZ) % duration_s
        centred = np.where(delay > duration_s / 2, delay - duration_s, delay)
        signal += 20.0 * np.exp(-0.5 * (centred / 3e-4) ** 2)
        signal += np.exp(-delay / 2e-3) * np.sin(2 * np.pi * 400.0 * delay)
        signal += 0.5 * np.exp(-delay / 8e-3) * np.sin(2 * np.pi * 90.0 * delay)
    return signal - signal.mean()


# ----------------------------------------------------------------------- W_h itself
def test_wh_at_exact_band_centres_matches_table_a2_to_its_rounding():
    """ISO 5349-1 Table A.2; tolerance: half a unit in the last printed digit."""
    nominal = np.array([row[0] for row in ISO5349_TABLE_A2])
    printed = np.array([row[1] for row in ISO5349_TABLE_A2])
    assert np.allclose(nominal, EXACT_CENTRES_HZ, rtol=0.03)  # nominal ↔ exact pairing
    ours = wh_weighting(EXACT_CENTRES_HZ)
    for centre, value, table in zip(EXACT_CENTRES_HZ, ours, printed, strict=True):
        assert abs(value - table) <= _half_unit_in_last_digit(table), (centre, value, table)


def test_table_a2_lists_the_preferred_third_octave_centres():
    """The nominal band centres of ISO 5349-1 Table A.2: the ISO 266 preferred numbers
    of 10^(n/10) Hz, n = 8 ... 31."""
    nominal = [f for f, _ in ISO5349_TABLE_A2]
    assert nominal == [6.3, 8.0, 10.0, 12.5, 16.0, 20.0, 25.0, 31.5, 40.0, 50.0, 63.0, 80.0,
                       100.0, 125.0, 160.0, 200.0, 250.0, 315.0, 400.0, 500.0, 630.0, 800.0,
                       1000.0, 1250.0]
    np.testing.assert_allclose(nominal, EXACT_CENTRES_HZ, rtol=0.03)


@pytest.mark.parametrize("f_hz", [1.0, 6.3, 100.0 / (2.0 * math.pi), 80.0, 1250.0])
def test_complex_wh_is_the_table_a1_transfer_function(f_hz):
    """W_h(j 2 pi f) from ISO 5349-1 Table A.1 written out here: magnitude and phase."""
    s = 2j * math.pi * f_hz
    w1, w2 = 2 * math.pi * 10**0.8, 2 * math.pi * 10**3.1
    w3 = w4 = 100.0
    q1 = q2 = 1 / math.sqrt(2)
    high = 1 / (1 + w1 / (q1 * s) + (w1 / s) ** 2)
    low = 1 / (1 + s / (q2 * w2) + (s / w2) ** 2)
    step = (1 + s / w3) / (1 + s / (0.64 * w4) + (s / w4) ** 2)
    assert complex(wh_weighting_complex(f_hz)) == pytest.approx(high * low * step, rel=1e-12)


def test_wh_peak_value_and_frequency():
    """The ISO 5349-1 Annex A formula peaks at ≈ 0.964 near 11.4 Hz (tolerance 0.0005, 0.1 Hz)."""
    frequencies = np.linspace(5.0, 30.0, 250_001)
    magnitude = wh_weighting(frequencies)
    peak = int(np.argmax(magnitude))
    assert magnitude[peak] == pytest.approx(0.964, abs=5e-4)
    assert frequencies[peak] == pytest.approx(11.4, abs=0.1)


def test_wh_complex_limits_and_symmetry():
    assert wh_weighting_complex(0.0) == 0
    assert wh_weighting_complex(-80.0) == pytest.approx(np.conj(wh_weighting_complex(80.0)))
    assert wh_weighting(1e6) < 1e-9
    assert isinstance(wh_weighting(10.0), float)


@pytest.mark.parametrize("fs_hz, tolerance", [(5_000.0, 5e-3), (10_000.0, 2e-4), (20_000.0, 2e-5)])
def test_digital_filter_magnitude_matches_analog_at_band_centres(fs_hz, tolerance):
    """Magnitude-matched SOS vs exact |W_h| at 6.3–1250 Hz; relative tolerance given."""
    _, response = scipy.signal.sosfreqz(wh_filter_sos(fs_hz), worN=EXACT_CENTRES_HZ, fs=fs_hz)
    assert np.max(np.abs(np.abs(response) / wh_weighting(EXACT_CENTRES_HZ) - 1)) < tolerance


def test_plain_bilinear_would_fail_where_ours_passes():
    """The bilinear transform without prewarping is ~10 % off at 1250 Hz sampled at 10 kHz."""
    w1, w2, w4 = (2 * np.pi * f for f in (10**0.8, 10**3.1, 100 / (2 * np.pi)))
    analog_num = np.polymul(np.polymul([1, 0, 0], [w2**2]), [w4, w4**2])
    analog_den = np.polymul(
        np.polymul([1, w1 * math.sqrt(2), w1**2], [1, w2 * math.sqrt(2), w2**2]),
        [1, w4 / 0.64, w4**2],
    )
    b, a = scipy.signal.bilinear(analog_num, analog_den, fs=10_000.0)
    _, plain = scipy.signal.freqz(b, a, worN=[1258.925], fs=10_000.0)
    _, ours = scipy.signal.sosfreqz(wh_filter_sos(10_000.0), worN=[1258.925], fs=10_000.0)
    exact = wh_weighting(1258.925)
    assert abs(abs(plain[0]) / exact - 1) > 0.05
    assert abs(abs(ours[0]) / exact - 1) < 1e-3


# ----------------------------------------------------------------------- a_hw of sines
@pytest.mark.parametrize(
    "method, fs_hz",
    [("fft", 20_000.0), ("filter", 20_000.0), ("fft", 10_000.0), ("filter", 10_000.0)],
)
def test_unit_sine_at_every_band_centre_gives_wh(method, fs_hz):
    """1 m/s² r.m.s. sine at each exact centre → a_hw = |W_h(f)|; tolerance 1 %."""
    for frequency in EXACT_CENTRES_HZ:
        signal = _whole_period_sine(frequency, fs_hz)
        expected = wh_weighting(frequency)
        assert weighted_rms(signal, fs_hz, method=method) == pytest.approx(expected, rel=0.01)


def test_third_octave_method_on_unit_sines_gives_band_factor():
    """Eq. 1.1 on a 1 m/s² sine at a band centre gives that band's factor (1 %)."""
    fs_hz = 20_000.0
    for frequency in EXACT_CENTRES_HZ[::3]:
        signal = _whole_period_sine(frequency, fs_hz)
        assert weighted_rms_third_octave(signal, fs_hz) == pytest.approx(
            wh_weighting(frequency), rel=0.01
        )


def test_third_octave_band_rms_of_a_sine_lands_in_its_band():
    fs_hz = 20_000.0
    signal = _whole_period_sine(100.0, fs_hz, rms_m_s2=2.0)
    centres, band_rms = third_octave_band_rms(signal, fs_hz)
    assert np.allclose(centres, EXACT_CENTRES_HZ, rtol=1e-12)
    index = int(np.argmin(np.abs(centres - 100.0)))
    assert band_rms[index] == pytest.approx(2.0, rel=1e-3)
    assert np.sqrt(np.sum(np.delete(band_rms, index) ** 2)) < 0.01


# ----------------------------------------------------------------------- broadband
def test_methods_agree_on_seeded_white_noise():
    """8 s white noise at 20 kHz (seed 12345): fft vs filter 0.1 %, Eq. 1.1 2 %."""
    fs_hz = 20_000.0
    noise = np.random.default_rng(12345).standard_normal(8 * 20_000)
    by_fft = weighted_rms(noise, fs_hz, method="fft")
    assert weighted_rms(noise, fs_hz, method="filter") == pytest.approx(by_fft, rel=1e-3)
    # Eq. 1.1 leaves out the weighted power below 5.6 Hz: about 1 % lower here
    assert weighted_rms_third_octave(noise, fs_hz) == pytest.approx(by_fft, rel=0.02)


def test_methods_agree_on_hammer_like_impulse_train():
    """Blows at 30.5 Hz sampled at 20 kHz, 4 s: fft vs filter 0.1 %, Eq. 1.1 5 %.

    Eq. 1.1 comes out ~4 % low: the blow harmonics n·30.5 Hz fall 3–9 % below the
    centres of their bands (30.5/31.6, 61/63.1, 91.5/100, …) where W_h ∝ 1/f exceeds
    the band factor. That is a property of band factors on a line spectrum.
    """
    fs_hz = 20_000.0
    signal = _hammer_like_signal(fs_hz)
    by_fft = weighted_rms(signal, fs_hz, method="fft")
    assert weighted_rms(signal, fs_hz, method="filter") == pytest.approx(by_fft, rel=1e-3)
    by_bands = weighted_rms_third_octave(signal, fs_hz)
    assert by_bands == pytest.approx(by_fft, rel=0.05)
    assert by_bands < by_fft


def test_methods_agree_on_multitone_at_band_centres():
    """Three tones at exact centres (closed form sqrt(Σ (W a)²)): all methods 1 %."""
    fs_hz = 20_000.0
    duration_s = 10.0
    time_s = np.arange(round(duration_s * fs_hz)) / fs_hz
    tones = [(10**1.5, 3.0), (10**2.1, 1.0), (10**2.7, 0.5)]  # (Hz, r.m.s. m/s²)
    signal = sum(a * math.sqrt(2) * np.sin(2 * np.pi * f * time_s) for f, a in tones)
    expected = math.sqrt(sum((wh_weighting(f) * a) ** 2 for f, a in tones))
    assert weighted_rms(signal, fs_hz, method="fft") == pytest.approx(expected, rel=0.01)
    assert weighted_rms(signal, fs_hz, method="filter") == pytest.approx(expected, rel=0.01)
    assert weighted_rms_third_octave(signal, fs_hz) == pytest.approx(expected, rel=0.01)


def test_time_histories_of_fft_and_filter_paths_have_equal_rms():
    fs_hz = 20_000.0
    signal = _hammer_like_signal(fs_hz, duration_s=2.0)
    by_fft = apply_wh_fft(signal, fs_hz)
    by_filter = apply_wh_filter(signal, fs_hz, periodic=True)
    assert by_fft.shape == by_filter.shape == signal.shape
    assert rms(by_filter) == pytest.approx(rms(by_fft), rel=1e-3)
    assert rms(by_fft) == pytest.approx(weighted_rms(signal, fs_hz), rel=1e-9)


# ----------------------------------------------------------------------- statistics
def test_rms_and_peaks():
    values = np.array([1.0, -3.0, 2.0, 0.0])
    assert rms(values) == pytest.approx(math.sqrt(14.0 / 4.0), rel=1e-15)
    assert peak_down(values) == 2.0
    assert peak_up(values) == 3.0
    assert peak_up([1.0, 2.0]) == 0.0
    assert peak_down([-1.0, -2.0]) == 0.0


# ----------------------------------------------------------------------- exposure
def test_daily_exposure_closed_form():
    """A(8) = a_hv sqrt(T/8): 7.33 m/s² for 2 h → 3.665 m/s² (exact)."""
    assert daily_exposure_a8(7.33, 2.0) == pytest.approx(3.665, rel=1e-12)
    assert daily_exposure_a8(5.0, 8.0) == pytest.approx(5.0, rel=1e-15)
    assert np.allclose(daily_exposure_a8(4.0, np.array([0.5, 2.0])), [1.0, 2.0])
    # a number for numbers (a run's metric), an array for arrays
    assert type(daily_exposure_a8(5.0, 8.0)) is float
    assert type(time_to_action_value_h(10.0)) is float
    assert type(years_to_10pct_blanching(7.0)) is float
    assert daily_exposure_a8(np.array([4.0, 5.0]), 2.0).shape == (2,)


def test_times_to_action_and_limit_values():
    """T = 8 h (A/a_hv)²; at a_hv = 10 m/s²: 0.5 h to 2.5 m/s², 2 h to 5 m/s² (exact)."""
    assert EU_ACTION_VALUE_M_S2 == 2.5 and EU_LIMIT_VALUE_M_S2 == 5.0
    assert time_to_action_value_h(10.0) == pytest.approx(0.5, rel=1e-15)
    assert time_to_limit_value_h(10.0) == pytest.approx(2.0, rel=1e-15)
    hours = time_to_reach_a8(7.33, 3.0)
    assert daily_exposure_a8(7.33, hours) == pytest.approx(3.0, rel=1e-12)


def test_years_to_blanching_iso_annex_c():
    """ISO 5349-1 Annex C: A(8) = 7 m/s² → about 4 years (tolerance 10 %)."""
    assert years_to_10pct_blanching(7.0) == pytest.approx(4.0, rel=0.10)
    assert years_to_10pct_blanching(1.0) == pytest.approx(31.8, rel=1e-15)


@pytest.mark.parametrize(("a_hw", "hours", "expected"), [
    # A(8) = a_hw sqrt(T / 8 h); T to a value A = 8 h (A / a_hw)^2, by hand
    (1.0, 4.0, "A(8) at 4 h, axis factor 1.0: 0.71 m/s² — below the EU action value; "
               "action value reached after more than 24 h"),         # T = 50 h
    (2.5, 8.0, "A(8) at 8 h, axis factor 1.0: 2.50 m/s² — below the EU action value; "
               "action value reached after 8.0 h"),                  # at the value: not above
    (5.0, 4.0, "A(8) at 4 h, axis factor 1.0: 3.54 m/s² — above the EU action value, below "
               "the limit value; action value reached after 2.0 h, limit after 8.0 h"),
    (5.0, 8.0, "A(8) at 8 h, axis factor 1.0: 5.00 m/s² — above the EU action value, below "
               "the limit value; action value reached after 2.0 h, limit after 8.0 h"),
    (6.0, 4.0, "A(8) at 4 h, axis factor 1.0: 4.24 m/s² — above the EU action value, below "
               "the limit value; action value reached after 1.4 h, limit after 5.6 h"),  # 1.39 h
    (20.0, 4.0, "A(8) at 4 h, axis factor 1.0: 14.14 m/s² — above the EU limit value; limit "
                "reached after 30 min"),                             # T = 0.5 h
    (40.0, 1.0, "A(8) at 1 h, axis factor 1.0: 14.14 m/s² — above the EU limit value; limit "
                "reached after 8 min"),                              # T = 0.125 h = 7.5 min
    (0.0, 4.0, "A(8) at 4 h, axis factor 1.0: 0.00 m/s² — below the EU action value; "
               "action value reached after never"),
])
def test_exposure_verdict_by_hand(a_hw, hours, expected):
    """The one-line verdict of a run: its region (above the limit value, above the action
    value, below it; a value reached exactly is not above it) and the times, in hours or
    minutes, that follow from ISO 5349-1 Eq. (2) worked out by hand."""
    from hammerstudy.metrics.exposure import ExposureSettings, exposure_metrics
    from hammerstudy.report.exposure import verdict_text

    metrics = exposure_metrics(a_hw, ExposureSettings(daily_hours=hours, axis_factor=1.0))
    assert verdict_text(metrics["a8_m_s2"], metrics["time_to_action_value_h"],
                        metrics["time_to_limit_value_h"], hours, 1.0) == expected


def test_third_octave_sampling_too_slow_for_the_top_band_names_it():
    """The 1250 Hz band (exact centre 1258.93 Hz) ends at 10^3.15 = 1412.54 Hz: a rate
    of 2500 Hz cannot resolve it, and the message says which band and what rate."""
    with pytest.raises(ValueError, match=r"^fs_hz = 2500\.0 is out of range: must be > "
                                         r"2825\.08 Hz, twice the upper edge of the "
                                         r"1258\.93 Hz band$"):
        third_octave_band_rms(np.ones(64), 2500.0)


def test_vector_sum():
    assert vector_sum(3.0, 4.0) == pytest.approx(5.0, rel=1e-15)
    assert vector_sum(7.33) == pytest.approx(7.33, rel=1e-15)


# ----------------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    "call, fragment",
    [
        (lambda: weighted_rms(np.ones(100), 0.0), "fs_hz"),
        (lambda: weighted_rms(np.ones(100), -5.0), "fs_hz"),
        (lambda: weighted_rms(np.array([]), 1000.0), "acc_m_s2 is empty"),
        (lambda: weighted_rms(np.array([1.0, np.nan]), 1000.0), "acc_m_s2"),
        (lambda: weighted_rms(np.ones(10), 1000.0, method="fir"), "method"),
        (lambda: weighted_rms(np.ones(10), 1000.0, method="filter"), "fs_hz"),
        (lambda: apply_wh_fft(np.ones(10), float("nan")), "fs_hz"),
        (lambda: third_octave_band_rms(np.ones(10), 2000.0), "fs_hz"),
        (lambda: third_octave_band_rms(np.ones(10), 20_000.0, 100.0, 50.0), "f_high_hz"),
        (lambda: wh_weighting(float("inf")), "f_hz"),
        (lambda: rms([]), "values is empty"),
        (lambda: daily_exposure_a8(5.0, -1.0), "exposure_time_h"),
        (lambda: daily_exposure_a8(-5.0, 1.0), "a_hv"),
        (lambda: daily_exposure_a8(5.0, float("nan")), "exposure_time_h"),
        (lambda: time_to_reach_a8(0.0, 2.5), "a_hv"),
        (lambda: time_to_reach_a8(5.0, -2.5), "a8_target"),
        (lambda: years_to_10pct_blanching(0.0), "a8"),
        (lambda: vector_sum(), "axes_m_s2"),
        (lambda: vector_sum(1.0, -1.0), "axes_m_s2[1]"),
    ],
)
def test_bad_input_names_the_parameter_and_range(call, fragment):
    with pytest.raises(ValueError, match="must") as error:
        call()
    assert fragment in str(error.value)


def test_out_of_range_message_states_the_range():
    with pytest.raises(ValueError, match=r"fs_hz = -5\.0 is out of range: must be .*> 0"):
        weighted_rms(np.ones(10), -5.0)
    with pytest.raises(ValueError, match=r"exposure_time_h = -1\.0 .*must be in \[0, 24\] h"):
        daily_exposure_a8(5.0, -1.0)


def test_exposure_of_an_unknown_a_hw_is_unknown():
    """NaN in, NaN out: not A(8) = 0 and "never", the verdict of a still tool (a
    surviving mutant of the mutation run showed the two were not told apart)."""
    import math

    from hammerstudy.metrics.exposure import EXPOSURE_METRICS, ExposureSettings, exposure_metrics

    unknown = exposure_metrics(math.nan, ExposureSettings(daily_hours=4.0, axis_factor=1.0))
    assert set(unknown) == set(EXPOSURE_METRICS)
    assert all(math.isnan(v) for v in unknown.values())
    still = exposure_metrics(0.0, ExposureSettings(daily_hours=4.0, axis_factor=1.0))
    assert still["a8_m_s2"] == 0.0 and still["time_to_limit_value_h"] == math.inf
