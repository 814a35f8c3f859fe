"""Zero-lag Butterworth low-pass filtering of marker trajectories, run by run.

filtfilt cannot cross missing samples, so each marker is filtered separately on every run of
consecutive present samples; runs too short for the filter's edge padding are left as they
are (counted by `short_runs`).
"""

from __future__ import annotations

import numpy as np

from roofing_pipeline.errors import MarkerError
from roofing_pipeline.markers.gaps import runs
from roofing_pipeline.markers.trajectories import MarkerTrajectories


def min_run_length(order: int) -> int:
    """Shortest run filtfilt accepts with its default padding: 3 * (order + 1) + 1 samples."""
    return 3 * (order + 1) + 1


def _coefficients(rate_hz: float, cutoff_hz: float, order: int) -> tuple[np.ndarray, np.ndarray]:
    nyquist = rate_hz / 2.0
    if not 0 < cutoff_hz < nyquist:
        raise MarkerError(
            f"low-pass cut-off {cutoff_hz} Hz must be between 0 and the Nyquist frequency "
            f"{nyquist:g} Hz of the {rate_hz:g} Hz trajectories"
        )
    if order < 1:
        raise ValueError(f"order must be positive, got {order}")
    from scipy.signal import butter  # scipy.signal takes 0.3 s to import: only when filtering

    b, a = butter(order, cutoff_hz / nyquist)
    return b, a


def lowpass(markers: MarkerTrajectories, *, cutoff_hz: float, order: int = 4) -> MarkerTrajectories:
    """Low-pass filter every marker with a zero-lag Butterworth (scipy filtfilt).

    cutoff_hz: cut-off in Hz, below rate_hz / 2: -3 dB for each pass, -6 dB for both.
    order: Butterworth design order (scipy butter); the forward-backward passes double it.
    Missing samples stay missing; the filled mask is kept.
    """
    from scipy.signal import filtfilt

    b, a = _coefficients(markers.rate_hz, cutoff_hz, order)
    shortest = min_run_length(order)
    positions = markers.positions_m.copy()
    valid = markers.valid
    for col in range(markers.n_markers):
        for start, stop in runs(valid[:, col]):
            if stop - start >= shortest:
                positions[start:stop, col] = filtfilt(b, a, positions[start:stop, col], axis=0)
    return markers.replace(positions_m=positions)


def short_runs(markers: MarkerTrajectories, *, order: int = 4) -> int:
    """Number of present-sample runs too short for `lowpass` (left unfiltered)."""
    shortest = min_run_length(order)
    valid = markers.valid
    return sum(
        stop - start < shortest
        for col in range(markers.n_markers)
        for start, stop in runs(valid[:, col])
    )
