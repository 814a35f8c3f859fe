"""Marker figures: error per frame (RMS, max) with guideline lines, per-marker RMS, gap map.

Errors are displayed in millimetres; thresholds come from verdict.Thresholds (metres).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from matplotlib.colors import BoundaryNorm, ListedColormap
from matplotlib.patches import Patch

from roofing_pipeline.report.figures import GUIDE_COLOURS, FigureImage, new_figure, render
from roofing_pipeline.report.interactive import InteractiveFigure, line, subsample_step
from roofing_pipeline.report.ranges import runs
from roofing_pipeline.report.trial_data import TrialData
from roofing_pipeline.report.verdict import Thresholds

MM = 1000.0
# Gap map categories: code -> (label, colour).
GAP_CLASSES = {
    0: ("recorded", "#e6e6e6"),
    1: ("missing, not filled", "tab:red"),
    2: ("filled: spline", "tab:blue"),
    3: ("filled: rigid body", "tab:orange"),
    4: ("filled: other", "tab:purple"),
    5: ("filled: model (solved pose)", "tab:green"),
}
_METHOD_CODE = {"spline": 2, "rigid_body": 3, "model": 5}
GUIDE_HEX = ("#ff7f0e", "#d62728")  # GUIDE_COLOURS (tab:orange, tab:red) for plotly.js


Guides = Sequence[tuple[float, str]]


def trial_guides(t: Thresholds) -> Guides:
    """The guideline lines of trial errors: (value in m, label): the verdict's landmark RMS
    limit and its gross-error line."""
    return (
        (t.landmark_rms_m, f"{t.landmark_rms_m * 100:g} cm landmark RMS limit"),
        (t.gross_error_m, f"{t.gross_error_m * 100:g} cm gross error"),
    )


def draw_guides(ax, guides: Guides, *, vertical: bool = False) -> None:
    """Dashed lines at each guide value (m, drawn in mm)."""
    for (value, label), colour in zip(guides, GUIDE_COLOURS, strict=False):
        draw = ax.axvline if vertical else ax.axhline
        draw(value * MM, color=colour, ls="--", lw=1, label=label)


def marker_error_figure(trial: TrialData, thresholds: Thresholds) -> InteractiveFigure:
    """Per-frame RMS and max marker error (mm) against time with the guidelines (dashed) and
    unsolved frames shaded; interactive (zoom, hover values)."""
    step = subsample_step(trial.n_frames)
    traces = [
        line("RMS over markers", trial.time_s, trial.frame_rms_m * MM, step=step, digits=2),
        line("max marker", trial.time_s, trial.frame_max_m * MM, step=step, digits=2),
    ]
    traces[1]["line"]["color"] = "#7f7f7f"
    shapes, labels = [], ["RMS over markers", "max marker"]
    for (value, label), colour in zip(trial_guides(thresholds), GUIDE_HEX, strict=False):
        shapes.append(
            {
                "type": "line",
                "xref": "paper",
                "x0": 0,
                "x1": 1,
                "y0": value * MM,
                "y1": value * MM,
                "line": {"dash": "dash", "width": 1, "color": colour},
            }
        )
        # a legend entry for the guideline: an invisible point of its colour
        traces.append({"type": "scatter", "mode": "lines", "name": label, "x": [None],
                       "y": [None], "line": {"dash": "dash", "color": colour}})  # fmt: skip
        labels.append(label)
    dt, t0 = 1.0 / trial.rate_hz, trial.start_time_s  # the trial's clock, as the lines
    for a, b in runs(~trial.solved):
        shapes.append({"type": "rect", "yref": "paper", "x0": t0 + a * dt - dt / 2,
                       "x1": t0 + (b - 1) * dt + dt / 2, "y0": 0, "y1": 1, "line": {"width": 0},
                       "fillcolor": "rgba(214,39,40,0.15)"})  # fmt: skip
    if (~trial.solved).any():
        labels.append("not solved")
    layout = {
        "height": 300, "margin": {"l": 55, "r": 10, "t": 35, "b": 40}, "shapes": shapes,
        "title": {"text": "marker error per frame", "font": {"size": 13}},
        "xaxis": {"title": {"text": "time (s)"}},
        "yaxis": {"title": {"text": "marker error (mm)"}, "rangemode": "tozero"},
        "hovermode": "x unified",
    }  # fmt: skip
    alt = "marker error per frame (mm): RMS and max, 2 and 4 cm guidelines"
    return InteractiveFigure({"data": traces, "layout": layout}, alt,
                             {"marker error per frame": tuple(labels)}, step)  # fmt: skip


def marker_bar_figure(
    values_m: Mapping[str, float], guides: Guides, *, title: str, xlabel: str
) -> FigureImage:
    """Horizontal bars of per-marker values (displayed in mm), worst first, with guidelines."""
    names = sorted(values_m, key=lambda n: values_m[n], reverse=True)
    fig = new_figure(width_in=7, height_in=1.2 + 0.16 * max(len(names), 1))
    ax = fig.subplots()
    y = np.arange(len(names))
    ax.barh(y, [values_m[n] * MM for n in names], color="tab:blue", label="_bars")
    ax.set_yticks(y, names, fontsize=7)
    ax.invert_yaxis()
    draw_guides(ax, guides, vertical=True)
    ax.set_title(title)
    ax.set_xlabel(xlabel)
    ax.grid(axis="x", alpha=0.3)
    ax.legend(loc="lower right", fontsize=8)
    return render(fig, alt=title)


def gap_codes(trial: TrialData) -> np.ndarray:
    """(F, M) GAP_CLASSES codes: recorded, missing, or filled by the method of its gap."""
    codes = np.where(trial.present, 0, np.where(trial.filled, 4, 1)).astype(np.int8)
    first = int(trial.clean.get("first_frame", trial.first_frame))
    column = {n: k for k, n in enumerate(trial.marker_names)}
    for gap in trial.clean.get("gaps", []):
        k = column.get(gap.get("marker"))
        code = _METHOD_CODE.get(gap.get("method"))
        if k is None or code is None:
            continue
        start = int(gap["start_frame"]) - first
        rows = slice(max(start, 0), max(start + int(gap["length_frames"]), 0))
        sel = codes[rows, k]
        codes[rows, k] = np.where(trial.filled[rows, k] & ~trial.present[rows, k], code, sel)
    return codes


def gap_map_figure(trial: TrialData) -> FigureImage | None:
    """Markers with any missing sample (rows) against time; None when nothing was missing."""
    codes = gap_codes(trial)
    rows = [k for k in range(codes.shape[1]) if (codes[:, k] != 0).any()]
    if not rows:
        return None
    names: Sequence[str] = [trial.marker_names[k] for k in rows]
    colours = ListedColormap([c for _, c in GAP_CLASSES.values()])
    norm = BoundaryNorm(np.arange(len(GAP_CLASSES) + 1) - 0.5, colours.N)
    fig = new_figure(width_in=11, height_in=1.6 + 0.2 * len(rows))
    ax = fig.subplots()
    dt, t0 = 1.0 / trial.rate_hz, trial.start_time_s
    extent = (t0 - dt / 2, t0 + (trial.n_frames - 0.5) * dt, len(rows) - 0.5, -0.5)
    ax.imshow(codes[:, rows].T, cmap=colours, norm=norm, aspect="auto", extent=extent,
              interpolation="nearest")  # fmt: skip
    ax.set_yticks(np.arange(len(rows)), names, fontsize=7)
    ax.set_xlabel("time (s)")
    ax.set_title(f"gap map: {len(rows)} of {codes.shape[1]} markers had missing samples")
    used = sorted(set(np.unique(codes[:, rows]).tolist()))
    handles = [Patch(color=GAP_CLASSES[c][1], label=GAP_CLASSES[c][0]) for c in used]
    fig.legend(handles=handles, loc="outside lower center", ncols=len(handles), fontsize=8)
    return render(fig, alt="gap map: missing, spline-filled and rigid-body-filled samples")
