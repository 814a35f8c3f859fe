"""Interactive figures (zoom, pan, hover values): plotly.js figure specs drawn in the page.

A spec is the JSON plotly.js reads ({"data": traces, "layout": ...}); the page inlines
plotly.js once (plotly_js.py) and each figure's spec beside a <div>. Long series are
subsampled to at most MAX_POINTS points per line (every n-th sample; the caption says so).
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from roofing_pipeline.report.html import esc

MAX_POINTS = 600  # a panel is a few hundred pixels wide
# The compared series, as the static figures had them (matplotlib's tab10 colours).
COLOURS = {"IK": "#1f77b4", "truth": "#ff7f0e", "reference": "#2ca02c"}
DASH = {"IK": "solid", "truth": "dash", "reference": "dot"}
MIN_SPAN = {"angle (deg)": 2.0, "position (m)": 0.02}  # y range shown at least (display units)
DIGITS = {"angle (deg)": 2, "position (m)": 4}  # decimals sent: 0.01 deg, 0.1 mm


@dataclass(frozen=True)
class InteractiveFigure:
    """A plotly.js spec, alt text, and per axes title the labels of its lines; step: every
    step-th sample drawn."""

    spec: Mapping
    alt: str
    series: Mapping[str, tuple[str, ...]]
    step: int = 1


def subsample_step(n_samples: int, *, max_points: int = MAX_POINTS) -> int:
    return max(1, -(-n_samples // max_points))


def _values(values: np.ndarray, step: int, digits: int) -> list:
    v = np.round(np.asarray(values, float)[::step], digits)
    return [None if x != x else float(x) for x in v.tolist()]


def line(
    label: str, time_s, values, *, step: int, digits: int = 2, axes: str = "", legend: bool = True
) -> dict:
    """A scatter line of a compared series (label "IK", "truth", "reference" or any).

    time_s: s (sent to the ms); values in display units, sent with `digits` decimals.
    """
    trace = {
        "type": "scatter", "mode": "lines", "name": label, "legendgroup": label,
        "showlegend": legend, "x": _values(time_s, step, 3), "y": _values(values, step, digits),
        "line": {"width": 1.5, "color": COLOURS.get(label), "dash": DASH.get(label, "solid")},
        "hovertemplate": f"{esc(label)}: %{{y:.3g}} at %{{x:.2f}} s<extra></extra>",
    }  # fmt: skip
    if axes:
        trace["xaxis"], trace["yaxis"] = f"x{axes}", f"y{axes}"
    return trace


# Error bands: +- 2 sd, where about 95 % of the truth falls (calibrated: README).
BAND_SD = 2.0
BAND_COLOUR = "rgba(31, 119, 180, 0.2)"  # the IK line's colour, faint


def band(label: str, time_s, values, sd, *, step: int, digits: int, axes: str,
         legend: bool) -> list[dict]:  # fmt: skip
    """Two traces drawing values +- BAND_SD sd as a filled band under a series' line: the
    lower edge, then the upper one filled down to it (no hover: the line has the values)."""
    lower, upper = (np.asarray(values) + k * BAND_SD * np.asarray(sd) for k in (-1, 1))
    name = f"{label} \u00b1 {BAND_SD:g} sd"
    traces = []
    for edge, fill in ((lower, "none"), (upper, "tonexty")):
        trace = {
            "type": "scatter", "mode": "lines", "name": name, "legendgroup": name,
            "showlegend": legend and fill != "none", "x": _values(time_s, step, 3),
            "y": _values(edge, step, digits), "line": {"width": 0}, "fill": fill,
            "fillcolor": BAND_COLOUR, "hoverinfo": "skip",
        }  # fmt: skip
        if axes:
            trace["xaxis"], trace["yaxis"] = f"x{axes}", f"y{axes}"
        traces.append(trace)
    return traces


def _y_range(panel, ylabel: str) -> list[float] | None:
    """Keep a constant (or numerically zero) series from filling the axes with noise."""
    values = np.concatenate([s.values[np.isfinite(s.values)] for s in panel.series])
    span = MIN_SPAN.get(ylabel, 0.0)
    if len(values) and values.max() - values.min() < span:
        mid = 0.5 * (values.max() + values.min())
        return [float(mid - span / 2), float(mid + span / 2)]
    return None


def _axis_layout(k: int, row: int, col: int, nrows: int, ncols: int, panel) -> dict:
    gap_x, gap_y = 0.06, 0.35 / nrows
    width, height = (1 - gap_x * (ncols - 1)) / ncols, (1 - gap_y * (nrows - 1)) / nrows
    x0, y1 = col * (width + gap_x), 1 - row * (height + gap_y)
    suffix = "" if k == 1 else str(k)
    yaxis = {
        "domain": [max(y1 - height, 0), y1],
        "anchor": f"x{suffix}",
        "title": {"text": panel.ylabel, "font": {"size": 10}},
        "tickfont": {"size": 9},
    }
    span = _y_range(panel, panel.ylabel)
    if span is not None:
        yaxis["range"] = span
    xaxis = {"domain": [x0, x0 + width], "anchor": f"y{suffix}", "tickfont": {"size": 9},
             "title": {"text": "time (s)", "font": {"size": 9}}}  # fmt: skip
    title = {
        "text": esc(panel.title),
        "x": x0 + width / 2,
        "y": y1,
        "xref": "paper",
        "yref": "paper",
        "showarrow": False,
        "yanchor": "bottom",
        "font": {"size": 11},
    }
    return {f"xaxis{suffix}": xaxis, f"yaxis{suffix}": yaxis, "annotation": title}


def trajectory_plot(rows: Sequence[Sequence], *, alt: str) -> InteractiveFigure:
    """A grid of small axes (one row per sequence of fig_trajectories.Panel), zoom and hover
    in each; one legend for the figure."""
    ncols, nrows = max((len(r) for r in rows), default=1), max(1, len(rows))
    n = max((len(s.time_s) for r in rows for p in r for s in p.series), default=1)
    step = subsample_step(n)
    traces, layout, annotations, seen = [], {}, [], set()
    series: dict[str, tuple[str, ...]] = {}
    k = 0
    for i, panel_row in enumerate(rows):
        for j, panel in enumerate(panel_row):
            k += 1
            axes = _axis_layout(k, i, j, nrows, ncols, panel)
            annotations.append(axes.pop("annotation"))
            layout.update(axes)
            for s in panel.series:
                if s.sd is not None:  # the band first, under its line
                    traces += band(s.label, s.time_s, s.values, s.sd, step=step,
                                   digits=DIGITS.get(panel.ylabel, 2),
                                   axes="" if k == 1 else str(k), legend=k == 1)  # fmt: skip
                traces.append(
                    line(
                        s.label,
                        s.time_s,
                        s.values,
                        step=step,
                        axes="" if k == 1 else str(k),
                        legend=s.label not in seen,
                    )
                )
                seen.add(s.label)  # fmt: skip
            series[panel.title] = tuple(dict.fromkeys(s.label for s in panel.series))
    height = 80 + 190 * nrows
    layout.update({
        "height": height, "margin": {"l": 55, "r": 10, "t": 40, "b": 40},
        "annotations": annotations, "hovermode": "closest",
        # above the first row's titles: 22 px over the plotting area (paper units)
        "legend": {"orientation": "h", "x": 0.5, "xanchor": "center",
                   "y": 1 + 22 / (height - 80), "yanchor": "bottom"},
    })  # fmt: skip
    return InteractiveFigure({"data": traces, "layout": layout}, alt, series, step)


def shared_x(spec: Mapping) -> dict:
    """The spec with each distinct x array once, in "xs", and each trace's "x" its index
    there: the lines of a figure share a time axis, drawn again for each (about half the
    bytes of a trajectory figure); the page's script puts the arrays back."""
    xs: list[list] = []
    where: dict[tuple, int] = {}
    traces = []
    for trace in spec["data"]:
        x = trace.get("x")
        if x is None:
            traces.append(trace)
            continue
        k = where.setdefault(tuple(x), len(xs))
        if k == len(xs):
            xs.append(x)
        traces.append({**trace, "x": k})
    return {**spec, "data": traces, "xs": xs}


def figure_html(fig: InteractiveFigure, key: str, *, caption: str = "") -> str:
    """A <figure> holding the plot's <div>, its spec (JSON, x arrays shared: shared_x) and
    the call that draws it (plots.js, which the page's head carries: plotly_js.plotly_head)."""
    ident = f"plot-{key}"
    packed = shared_x(fig.spec)
    spec = json.dumps(packed, separators=(",", ":"), allow_nan=False).replace("</", "<\\/")
    note = f" (one sample in {fig.step} drawn)" if fig.step > 1 else ""
    cap = f"<figcaption>{esc(caption + note)}</figcaption>" if caption or note else ""
    return (
        f'<figure id="fig-{esc(key)}"><div id="{ident}" class="plot" role="img" '
        f'aria-label="{esc(fig.alt)}"></div>'
        f'<script type="application/json" id="{ident}-spec">{spec}</script>'
        f'<script>rpDrawPlot("{ident}");</script>{cap}</figure>'
    )
