"""Subject figures from scale_report.json: scale factor per segment, static-pose marker errors."""

from __future__ import annotations

import numpy as np

from roofing_pipeline.report.fig_markers import marker_bar_figure
from roofing_pipeline.report.figures import FigureImage, new_figure, render

# OpenSim's scaling guidance for the static pose: RMS under 1 cm, largest error under 2 cm.
STATIC_GUIDES = ((0.01, "1 cm static RMS guideline"), (0.02, "2 cm static max guideline"))
_SOURCE_COLOURS = {"measured": "tab:blue", "manual": "tab:green"}


def _per_axis(report: dict) -> tuple[dict, dict]:
    """OpenSim models' factors are (sx, sy, sz) per body: one bar per body and axis, for the
    bodies a measurement or a manual scale touched."""
    factors, sources = {}, {}
    for body, values in (report.get("scale_factors") or {}).items():
        kinds = (report.get("factor_sources") or {}).get(body, ("measured",) * 3)
        if all(str(k) == "unscaled" for k in kinds):
            continue
        for axis, value, kind in zip("XYZ", values, kinds, strict=True):
            factors[f"{body} {axis}"], sources[f"{body} {axis}"] = value, kind
    return factors, sources


def scale_factor_figure(report: dict) -> FigureImage | None:
    """Bars of the scale factor of each segment (dimensionless; OpenSim models: of each body
    along each axis), coloured by their source."""
    factors: dict = report.get("scale_factors") or {}
    if not factors:
        return None
    sources: dict = report.get("factor_sources") or {}
    if any(isinstance(v, list | tuple) for v in factors.values()):
        factors, sources = _per_axis(report)
    names = list(factors)
    fig = new_figure(width_in=7, height_in=1.2 + 0.22 * len(names))
    ax = fig.subplots()
    y = np.arange(len(names))
    kinds = [str(sources.get(n, "measured")).split(":")[0] for n in names]
    for kind in dict.fromkeys(kinds):
        sel = [k for k, s in enumerate(kinds) if s == kind]
        ax.barh(y[sel], [factors[names[k]] for k in sel], label=kind,
                color=_SOURCE_COLOURS.get(kind, "tab:gray"))  # fmt: skip
    ax.axvline(1.0, color="black", lw=0.8, label="generic model (1)")
    ax.set_yticks(y, names, fontsize=8)
    ax.invert_yaxis()
    values = np.array(list(factors.values()), dtype=float)
    ax.set_xlim(min(0.8, values.min() - 0.02), max(1.2, values.max() + 0.02))
    ax.set_xlabel("scale factor (1 = generic model)")
    ax.set_title("scale factors per segment")
    ax.grid(axis="x", alpha=0.3)
    ax.legend(loc="lower right", fontsize=8)
    return render(fig, alt="scale factors per segment")


def static_error_figure(report: dict) -> FigureImage | None:
    """Bars of the static-pose marker errors before placement (mm), worst first: the
    generic markers against the static, where a bad static or a misplaced marker shows."""
    fit = report.get("static_fit_before_placement") or {}
    errors = {
        name: float(v) for name, v in (fit.get("marker_errors_m") or {}).items() if v is not None
    }
    if not errors:
        return None
    return marker_bar_figure(
        errors,
        STATIC_GUIDES,
        title="static pose: marker error before placement",
        xlabel="marker error (mm)",
    )
