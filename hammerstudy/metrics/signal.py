"""Signal statistics and one-third-octave band analysis for acceleration records.

Pure numpy; every record is a one-dimensional array of acceleration samples [m/s²]
taken at a constant sampling rate [Hz]. Displacements and accelerations are positive
**downward** (toward the workpiece), as everywhere in hammerstudy.

References
----------
ISO 5349-1:2001, *Mechanical vibration — Measurement and evaluation of human exposure
to hand-transmitted vibration — Part 1: General requirements*, Annex A.
IEC 61260-1:2014, *Octave-band and fractional-octave-band filters* (base-ten band
centres ``10^(n/10)`` Hz and band edges ``centre · 10^(±1/20)``).
"""

from __future__ import annotations

import math

import numpy as np
import scipy.fft

__all__ = [
    "rms",
    "peak_down",
    "peak_up",
    "third_octave_band_rms",
    "third_octave_band_numbers",
]


# --------------------------------------------------------------------------- validation
def _require_signal(values, name: str) -> np.ndarray:
    """Return ``values`` as a finite, non-empty 1-D float64 array or raise ValueError."""
    array = np.asarray(values, dtype=np.float64)
    if array.ndim != 1:
        raise ValueError(
            f"{name} has shape {array.shape}: must be a one-dimensional array of samples"
        )
    if array.size == 0:
        raise ValueError(f"{name} is empty: must contain at least one sample")
    if not np.isfinite(array).all():
        raise ValueError(f"{name} contains NaN or infinite values: every sample must be finite")
    return array


def _require_positive(value, name: str) -> float:
    """Return ``value`` as a float if it is finite and > 0, else raise ValueError."""
    number = float(value)
    if not (math.isfinite(number) and number > 0.0):
        raise ValueError(f"{name} = {value!r} is out of range: must be a finite number > 0")
    return number


def _require_non_negative(value, name: str) -> np.ndarray:
    """Return ``value`` as a float64 array if all entries are finite and >= 0."""
    array = np.asarray(value, dtype=np.float64)
    if not (np.isfinite(array).all() and (array >= 0.0).all()):
        raise ValueError(f"{name} = {value!r} is out of range: must be finite and >= 0")
    return array


def _require_positive_array(value, name: str) -> np.ndarray:
    """Return ``value`` as a float64 array if all entries are finite and > 0."""
    array = np.asarray(value, dtype=np.float64)
    if not (np.isfinite(array).all() and (array > 0.0).all()):
        raise ValueError(f"{name} = {value!r} is out of range: must be finite and > 0")
    return array


# --------------------------------------------------------------------------- statistics
def rms(values) -> float:
    """Root-mean-square value ``sqrt(mean(x²))`` of a record.

    Parameters
    ----------
    values : array_like
        Samples, e.g. acceleration [m/s²]; finite, at least one.

    Returns
    -------
    float
        r.m.s. value, in the unit of ``values``.
    """
    array = _require_signal(values, "values")
    # numpy's pairwise summation, not a BLAS dot: the result must not depend on the
    # number of BLAS threads of the process (studies compare runs across workers)
    return float(math.sqrt(np.mean(np.square(array))))


def peak_down(values) -> float:
    """Largest downward (positive) excursion of a record.

    hammerstudy takes downward (toward the workpiece) as positive, so this is the
    largest positive sample — the "peak down" of Wang (2014), Tables 4.3–4.4.
    Returns 0 when no sample is positive.

    Parameters
    ----------
    values : array_like
        Samples, e.g. acceleration [m/s²]; finite, at least one.

    Returns
    -------
    float
        ``max(0, max(x))``, in the unit of ``values``.
    """
    array = _require_signal(values, "values")
    return float(max(0.0, array.max()))


def peak_up(values) -> float:
    """Largest upward (negative) excursion of a record, returned as a positive number.

    The "peak up" of Wang (2014), Tables 4.3–4.4. Returns 0 when no sample is negative.

    Parameters
    ----------
    values : array_like
        Samples, e.g. acceleration [m/s²]; finite, at least one.

    Returns
    -------
    float
        ``max(0, -min(x))``, in the unit of ``values``.
    """
    array = _require_signal(values, "values")
    return float(max(0.0, -array.min()))


# --------------------------------------------------------------------------- 1/3 octaves
def third_octave_band_numbers(f_low_hz: float = 6.3, f_high_hz: float = 1250.0) -> np.ndarray:
    """Band numbers ``n`` (centre ``10^(n/10)`` Hz) from nominal band frequencies.

    Parameters
    ----------
    f_low_hz, f_high_hz : float
        Nominal (or exact) centre frequencies of the lowest and highest bands [Hz];
        ``0 < f_low_hz <= f_high_hz``. ISO 5349-1 uses 6.3 … 1250 Hz (n = 8 … 31).

    Returns
    -------
    numpy.ndarray of int
        Consecutive band numbers.
    """
    low = _require_positive(f_low_hz, "f_low_hz")
    high = _require_positive(f_high_hz, "f_high_hz")
    if high < low:
        raise ValueError(
            f"f_high_hz = {f_high_hz!r} is out of range: must be >= f_low_hz = {f_low_hz!r}"
        )
    return np.arange(round(10.0 * math.log10(low)), round(10.0 * math.log10(high)) + 1)


def third_octave_band_rms(
    acc_m_s2, fs_hz: float, f_low_hz: float = 6.3, f_high_hz: float = 1250.0
) -> tuple[np.ndarray, np.ndarray]:
    """One-third-octave band r.m.s. accelerations ``a_hi`` by FFT power summation.

    The record is taken as one period of a periodic signal (rectangular window). The
    power of each FFT bin (Parseval: ``|X_k|²/N²``, doubled for the bins mirrored in
    the negative frequencies) is summed over the bins whose frequency lies in
    ``[centre·10^(-1/20), centre·10^(1/20))`` — ideal base-ten one-third-octave
    bands (IEC 61260-1) with exact centres ``10^(n/10)`` Hz. These are the ``a_hi``
    of ISO 5349-1, Eq. (A.1) and Wang (2014), Eq. (1.1). The frequency resolution is
    ``fs_hz / N``; bands narrower than a bin at the low end hold at most one bin, so
    use records of at least ~2 s when the 6.3 Hz band matters.

    Parameters
    ----------
    acc_m_s2 : array_like
        Acceleration samples [m/s²], finite, at least one.
    fs_hz : float
        Sampling rate [Hz], > 0; the upper edge of the highest band must lie below
        the Nyquist frequency ``fs_hz / 2``.
    f_low_hz, f_high_hz : float
        Nominal centre frequencies of the lowest and highest bands [Hz].

    Returns
    -------
    centres_hz : numpy.ndarray
        Exact band centre frequencies ``10^(n/10)`` [Hz].
    band_rms_m_s2 : numpy.ndarray
        r.m.s. acceleration in each band [m/s²].
    """
    acc = _require_signal(acc_m_s2, "acc_m_s2")
    fs = _require_positive(fs_hz, "fs_hz")
    numbers = third_octave_band_numbers(f_low_hz, f_high_hz)
    centres = 10.0 ** (numbers / 10.0)
    edges = 10.0 ** ((numbers[0] - 0.5) / 10.0 + np.arange(numbers.size + 1) / 10.0)
    if edges[-1] >= fs / 2.0:
        raise ValueError(
            f"fs_hz = {fs_hz!r} is out of range: must be > {2.0 * edges[-1]:.6g} Hz, twice "
            f"the upper edge of the {centres[-1]:.6g} Hz band"
        )
    n = acc.size
    spectrum = scipy.fft.rfft(acc)
    power = (spectrum.real**2 + spectrum.imag**2) / float(n) ** 2
    if n % 2 == 0:
        power[1:-1] *= 2.0
    else:
        power[1:] *= 2.0
    # bin k sits at k·fs/N; bins k with lower <= f_k < upper form the band
    edge_bins = np.ceil(edges * n / fs - 1e-9).astype(np.int64)
    edge_bins = np.clip(edge_bins, 0, power.size)
    cumulative = np.concatenate(([0.0], np.cumsum(power)))
    band_power = cumulative[edge_bins[1:]] - cumulative[edge_bins[:-1]]
    return centres, np.sqrt(np.maximum(band_power, 0.0))
