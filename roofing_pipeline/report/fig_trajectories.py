"""Trajectory figures: keypoint ZXY angles and model coordinates, with truth or reference.

The IK result and whatever it is compared with (the synthetic truth, a reference .mot) are
drawn on the same axes, one axes per degree of freedom. Display units: degrees for angles,
metres for the pelvis translation.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from roofing_pipeline.report.figures import COLOURS, FigureImage, new_figure, render
from roofing_pipeline.report.references import MotData, TruthData
from roofing_pipeline.report.trial_data import TrialData

ZXY_AXES = ("Z", "X", "Y")  # order of rotations/zxy_deg
_STYLE = {"IK": "-", "truth": "--", "reference": ":"}
MIN_SPAN = {"angle (deg)": 2.0, "position (m)": 0.02}  # y range shown at least (display units)


@dataclass(frozen=True)
class Series:
    """One line: label ("IK", "truth", "reference"), time (s) and values (display units)."""

    label: str
    time_s: np.ndarray
    values: np.ndarray


@dataclass(frozen=True)
class Panel:
    """One axes: its title, y-axis label (with unit) and the series drawn on it."""

    title: str
    ylabel: str
    series: tuple[Series, ...]


def trajectory_grid(rows: Sequence[Sequence[Panel]], *, alt: str) -> FigureImage:
    """A grid of small axes, one row per sequence of panels; one legend for the figure."""
    ncols, nrows = max((len(r) for r in rows), default=1), max(1, len(rows))
    height = 0.8 + 1.9 * nrows
    fig = new_figure(width_in=3.4 * ncols, height_in=height, layout=None)
    fig.subplots_adjust(left=0.07, right=0.98, bottom=0.45 / height, top=1 - 0.6 / height,
                        wspace=0.3, hspace=0.75)  # fmt: skip
    grid = fig.add_gridspec(nrows, ncols)
    for i, panel_row in enumerate(rows):
        for j, panel in enumerate(panel_row):
            _draw_panel(fig.add_subplot(grid[i, j]), panel)
    handles = {}
    for ax in fig.axes:
        for line in ax.lines:
            handles.setdefault(line.get_label(), line)
    if handles:
        fig.legend(handles.values(), handles.keys(), loc="upper center", ncols=len(handles),
                   fontsize=9, bbox_to_anchor=(0.5, 1 - 0.05 / height))  # fmt: skip
    return render(fig, alt=alt)


def _draw_panel(ax, panel: Panel) -> None:
    for s in panel.series:
        ax.plot(s.time_s, s.values, _STYLE.get(s.label, "-"), lw=1.2,
                color=COLOURS.get(s.label), label=s.label)  # fmt: skip
    _min_span(ax, panel)
    ax.set_title(panel.title, fontsize=9)
    ax.set_ylabel(panel.ylabel, fontsize=8)
    ax.set_xlabel("time (s)", fontsize=8)
    ax.tick_params(labelsize=7)
    ax.locator_params(nbins=4)
    ax.grid(alpha=0.3)


def _min_span(ax, panel: Panel) -> None:
    """Keep a constant (or numerically zero) series from filling the axes with noise."""
    values = np.concatenate([s.values[np.isfinite(s.values)] for s in panel.series])
    span = MIN_SPAN.get(panel.ylabel, 0.0)
    if len(values) and values.max() - values.min() < span:
        mid = 0.5 * (values.max() + values.min())
        ax.set_ylim(mid - span / 2, mid + span / 2)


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
            series = [Series("IK", trial.time_s, trial.zxy_deg[:, k, a])]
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


def keypoint_angle_figure(trial: TrialData, truth: TruthData | None = None) -> FigureImage:
    """ZXY angles (deg) of the 14 keypoints against time, one keypoint per row."""
    alt = "keypoint joint angles (deg) vs time" + (", IK and truth" if truth else "")
    return trajectory_grid(keypoint_angle_panels(trial, truth), alt=alt)


def coordinate_figure(
    trial: TrialData, truth: TruthData | None = None, reference: MotData | None = None
) -> FigureImage | None:
    """Model coordinates against the truth or a reference (None with neither, or no shared name)."""
    if truth is None and reference is None:
        return None
    panels = coordinate_panels(trial, truth, reference)
    if not panels:
        return None
    rows = [panels[i : i + 4] for i in range(0, len(panels), 4)]
    return trajectory_grid(rows, alt="model coordinates vs time")
