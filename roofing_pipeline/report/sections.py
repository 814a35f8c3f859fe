"""HTML sections of a trial page: summary, verdict, gaps, subject, reprojection."""

from __future__ import annotations

from pathlib import Path

from roofing_pipeline.report import interactive
from roofing_pipeline.report.figures import FigureImage
from roofing_pipeline.report.html import (
    Markup,
    badge,
    esc,
    image,
    mm,
    paragraph,
    section,
    table,
)
from roofing_pipeline.report.reprojection import Reprojection
from roofing_pipeline.report.trial_data import TrialData
from roofing_pipeline.report.verdict import Check, Verdict

MAX_ROWS = 60  # table rows shown on a page; the JSON files hold them all


Figure = FigureImage | interactive.InteractiveFigure


def figure_html(fig: Figure | None, key: str, *, caption: str = "", missing: str) -> str:
    """The figure (a static image or an interactive plot), or a note saying why there is none."""
    if fig is None:
        return paragraph(missing, css="note")
    if isinstance(fig, interactive.InteractiveFigure):
        return interactive.figure_html(fig, key, caption=caption)
    return image(fig.png, alt=fig.alt, caption=caption, element_id=f"fig-{key}")


def _more(n_rows: int, where: str) -> str:
    extra = n_rows - MAX_ROWS
    return paragraph(f"... {extra} more rows in {where}", css="note") if extra > 0 else ""


def summary_section(trial: TrialData, compared: dict[str, Path | None]) -> str:
    rep = trial.report
    flags = ", ".join(f"{k}: {v}" for k, v in (rep.get("flag_counts") or {}).items()) or "none"
    fps = rep.get("frames_per_second")
    duration = trial.n_frames / trial.rate_hz
    sha = str(trial.attrs.get("input_sha256", ""))[:12]
    rows = [
        ("frames", f"{trial.n_frames} at {trial.rate_hz:g} Hz ({duration:.2f} s)"),
        ("frames solved", f"{int(trial.solved.sum())} of {trial.n_frames}"),
        ("marker RMS, mean over frames (mm)", mm(rep.get("marker_rms_mean_m"))),
        ("largest marker error (mm)", f"{mm(rep.get('marker_max_m'))} ({rep.get('worst_marker')})"),
        ("frame flags", flags),
        ("solve speed", "n/a" if fps is None else f"{fps:.0f} frames/s"),
        ("input", f"{trial.attrs.get('input_file', '')} (sha256 {sha}...)"),
        ("trial folder", str(trial.folder)),
    ]
    rows += [(what, str(path) if path else "none") for what, path in compared.items()]
    return section("Summary", table(("item", "value"), rows), element_id="summary")


def _value(check: Check) -> str:
    if check.value is None:
        return "n/a"
    if check.unit == "m":
        return f"{check.value * 1000:.1f} mm"
    if check.unit == "fraction":
        return f"{check.value:.1%}"
    return f"{check.value:g}"


def _limit(check: Check) -> str:
    if check.unit == "m":
        return f"{check.limit * 1000:.0f} mm"
    if check.unit == "fraction":
        return f"{check.limit:.1%}"
    return f"{check.limit:g}"


def _frames(verdict: Verdict, start: int, stop: int) -> str:
    first = verdict.first_frame
    return f"{first + start}-{first + stop - 1}"


def _seconds(verdict: Verdict, start: int, stop: int) -> str:
    first_s, rate = verdict.start_time_s, verdict.rate_hz  # the trial's clock
    return f"{first_s + start / rate:.2f}-{first_s + (stop - 1) / rate:.2f}"


def verdict_section(verdict: Verdict, verdict_file: str) -> str:
    checks = table(
        ("check", "result", "value", "limit", "summary"),
        [(c.name, Markup(badge(c.passed)), _value(c), _limit(c), c.summary)
         for c in verdict.checks],
    )  # fmt: skip
    parts = [f"<p>Verdict: {badge(verdict.passed)}</p>", checks]
    rows = [
        (c.name, r.marker or "(frame)", _frames(verdict, r.start, r.stop),
         _seconds(verdict, r.start, r.stop), r.frames, mm(r.peak_m), r.note)
        for c in verdict.failed
        for r in c.ranges
    ]  # fmt: skip
    if rows:
        parts.append("<h3>Responsible markers and frames</h3>")
        if verdict.markers:
            parts.append(f"<p>Markers: <b>{esc(', '.join(verdict.markers))}</b></p>")
        headers = ("check", "marker", "frames", "time (s)", "count", "peak (mm)", "note")
        parts += [table(headers, rows[:MAX_ROWS]), _more(len(rows), verdict_file)]
    for c in verdict.failed:
        if c.also:
            text = f"{c.name}: also above the limit, pulled along by the fit: {', '.join(c.also)}"
            parts.append(paragraph(text, css="note"))
    note = f"Frame numbers as stored in the marker file; all ranges in {verdict_file}."
    parts += [paragraph(note, css="note"), _judged_table(verdict)]
    return section("Verdict", "".join(parts), element_id="verdict")


def _judged_table(verdict: Verdict) -> str:
    """Every marker by class: its RMS, what the model reached on the static, the limit, and
    why a marker is not judged (the model cannot follow it)."""
    if not verdict.judged:
        return ""
    rows = [
        (j.name, j.kind, mm(j.rms_m), mm(j.static_m), mm(j.beyond_static_m),
         "not judged" if j.limit_m is None else mm(j.limit_m),
         Markup(badge(j.passed)) if j.passed is not None else "-", j.note)
        for j in verdict.judged
    ]  # fmt: skip
    headers = ("marker", "class", "RMS (mm)", "static fit after placement (mm)",
               "RMS beyond the static (mm)", "limit (mm)", "result", "note")  # fmt: skip
    text = (
        "Markers by class, as OpenSim's best practice judges them: bony landmarks and technical "
        "markers (clusters, wands, soft tissue, head band) by their RMS beyond what the model "
        "reached on the static; markers the model cannot follow are shown, not judged."
    )
    return "<h3>Markers by class</h3>" + paragraph(text, css="note") + table(headers, rows)


def gaps_section(trial: TrialData, gap_map: FigureImage | None) -> str:
    parts = [figure_html(gap_map, "gap_map", missing="No marker of the set had missing samples.")]
    gaps = trial.clean.get("gaps", [])
    rows = [
        (g["marker"], f"{g['start_frame']}-{g['start_frame'] + g['length_frames'] - 1}",
         g["length_frames"], g["method"], "yes" if g["filled"] else "no", g.get("detail", ""))
        for g in gaps
    ]  # fmt: skip
    if rows:
        headers = ("marker", "frames", "length", "method", "filled", "detail")
        parts += [table(headers, rows[:MAX_ROWS]), _more(len(rows), "markers.clean.json")]
    summary = trial.clean.get("gap_summary")
    if summary:
        parts.append(paragraph(", ".join(f"{k}: {v}" for k, v in summary.items()), css="note"))
    for w in trial.clean.get("warnings", [])[:MAX_ROWS]:
        parts.append(paragraph(f"data check ({w.get('kind')}): {w.get('message')}", css="note"))
    return section("Gaps and filling", "".join(parts), element_id="gaps")


def subject_section(report: dict | None, where: Path | None, figures: dict) -> str:
    if report is None:
        text = "Subject folder not found; pass --subject." if where is None else f"{where}"
        return section("Subject scaling", paragraph(text, css="note"), element_id="subject")
    before = report.get("static_fit_before_placement") or {}
    after = report.get("static_fit_after_placement") or {}
    height = report.get("standing_height_m")
    rows = [
        ("subject folder", str(where)),
        ("static marker RMS before placement (mm)", mm(before.get("rms_m"))),
        (
            "static largest error before placement (mm)",
            f"{mm(before.get('max_m'))} ({before.get('worst_marker')})",
        ),
        ("static marker RMS after placement (mm)", mm(after.get("rms_m"))),
        ("model", f"{report.get('model', '')} ({report.get('model_kind', 'urdf')})"),
        ("standing height (m)", "n/a (no meshes)" if height is None else f"{height:.3f}"),
        ("mass (kg)", report.get("mass_kg") or "generic"),
        ("static file", report.get("static_file", "")),
    ]
    parts = [table(("item", "value"), rows)]
    parts.append(figure_html(figures.get("scale_factors"), "scale_factors", missing="No factors."))
    parts.append(figure_html(figures.get("static_errors"), "static_errors", missing="No errors."))
    return section("Subject scaling", "".join(parts), element_id="subject")


def reprojection_section(result: Reprojection | None) -> str:
    if result is None:
        text = "No calibration and videos for this trial (--session, or --calibration and --video)."
        return section("Reprojection check", paragraph(text, css="note"), element_id="reprojection")
    figures = [
        image(v.jpeg, alt=f"{v.camera} frame {v.video_frame}",
              caption=f"{v.camera}: video frame {v.video_frame}, mocap sample {v.mocap_sample} "
                      f"({v.time_s:.2f} s), {v.keypoints_drawn} keypoints")
        for v in result.views
    ]  # fmt: skip
    parts = [
        paragraph(
            "Solved keypoints and bones (right yellow, left cyan, trunk magenta) projected "
            "with the calibration at the nearest mocap sample; white crosses: true keypoints.",
            css="note",
        ),
        f'<div class="views">{"".join(figures)}</div>',
    ]
    parts += [paragraph(n, css="note") for n in result.notes]
    return section("Reprojection check", "".join(parts), element_id="reprojection")
