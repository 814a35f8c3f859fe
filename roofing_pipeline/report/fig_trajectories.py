"""Trajectory figures: keypoint ZXY angles and model coordinates, with truth or reference.

The IK result and whatever it is compared with (the synthetic truth, a reference .mot) are
drawn on the same axes, one axes per degree of freedom, as interactive plots (interactive.py).
Display units: degrees for angles, metres for the pelvis translation.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from roofing_pipeline.report.interactive import InteractiveFigure, trajectory_plot
from roofing_pipeline.report.references import MotData, TruthData
from roofing_pipeline.report.trial_data import TrialData

ZXY_AXES = ("Z", "X", "Y")  # order of rotations/zxy_deg


@dataclass(frozen=True)
class Series:
    """One line: label ("IK", "truth", "reference"), time (s) and values (display units);
    sd: its standard deviation per sample (display units; None: no error bars), drawn as a
    band of +- BAND_SD sd (interactive.band)."""

    label: str
    time_s: np.ndarray
    values: np.ndarray
    sd: np.ndarray | None = None


@dataclass(frozen=True)
class Panel:
    """One axes: its title, y-axis label (with unit) and the series drawn on it."""

    title: str
    ylabel: str
    series: tuple[Series, ...]


def _by_name(names: Sequence[str], values: np.ndarray) -> dict[str, np.ndarray]:
    return {n: values[:, k] for k, n in enumerate(names)}


def keypoint_angle_panels(trial: TrialData, truth: TruthData | None = None) -> list[list[Panel]]:
    """One row per keypoint, one panel per degree of freedom (hinges: flexion only)."""
    truth_zxy = _by_name(truth.keypoint_names, truth.zxy_deg) if truth else {}
    rows = []
    for k, name in enumerate(trial.keypoint_names):
        row = []
        for a in (0,) if trial.hinge[k] else (0, 1, 2):
            dof = "flexion (Z)" if trial.hinge[k] else ZXY_AXES[a]
            sd = None if trial.zxy_sd_deg is None else trial.zxy_sd_deg[:, k, a]
            series = [Series("IK", trial.time_s, trial.zxy_deg[:, k, a], sd)]
            if name in truth_zxy:
                series.append(Series("truth", truth.time_s, truth_zxy[name][:, a]))
            row.append(Panel(f"{name} {dof}", "angle (deg)", tuple(series)))
        rows.append(row)
    return rows


def _display(unit: str, values: np.ndarray) -> tuple[np.ndarray, str]:
    if unit == "m":
        return values, "position (m)"
    return np.rad2deg(values), "angle (deg)"


def coordinate_panels(
    trial: TrialData, truth: TruthData | None = None, reference: MotData | None = None
) -> list[Panel]:
    """Panels of the model coordinates; truth and reference columns of the same name overlaid.

    With a reference, only the coordinates it shares with ours are drawn.
    """
    truth_cols = _by_name(truth.coordinate_names, truth.coordinates) if truth else {}
    names = [n for n in trial.coordinate_names if reference is None or n in reference.columns]
    panels = []
    for name in names:
        k = trial.coordinate_names.index(name)
        unit = trial.coordinate_units[k]
        values, ylabel = _display(unit, trial.coordinates[:, k])
        series = [Series("IK", trial.time_s, values)]
        if name in truth_cols:
            series.append(Series("truth", truth.time_s, _display(unit, truth_cols[name])[0]))
        if reference is not None:
            ref = _display(unit, reference.columns[name])[0]
            series.append(Series("reference", reference.time_s, ref))
        panels.append(Panel(name, ylabel, tuple(series)))
    return panels


def keypoint_angle_figure(trial: TrialData, truth: TruthData | None = None) -> InteractiveFigure:
    """ZXY angles (deg) of the 14 keypoints against time, one keypoint per row."""
    alt = "keypoint joint angles (deg) vs time" + (", IK and truth" if truth else "")
    return trajectory_plot(keypoint_angle_panels(trial, truth), alt=alt)


def coordinate_figure(
    trial: TrialData, truth: TruthData | None = None, reference: MotData | None = None
) -> InteractiveFigure | None:
    """Model coordinates against the truth or a reference (None with neither, or no shared name)."""
    if truth is None and reference is None:
        return None
    panels = coordinate_panels(trial, truth, reference)
    if not panels:
        return None
    rows = [panels[i : i + 4] for i in range(0, len(panels), 4)]
    return trajectory_plot(rows, alt="model coordinates vs time")
