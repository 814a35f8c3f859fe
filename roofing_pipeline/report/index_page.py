"""The index page of a run: every trial with its verdict and a link to its page."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from roofing_pipeline.report.html import Markup, badge, esc, mm, page, paragraph, section, table
from roofing_pipeline.report.verdict import Verdict


@dataclass(frozen=True)
class TrialRow:
    """One trial of the index: names, page link (relative to the index), worst marker, verdict."""

    subject: str
    trial: str
    href: str
    worst_marker: str
    verdict: Verdict


def _check(verdict: Verdict, name: str):
    return next(c for c in verdict.checks if c.name == name)


def _row(r: TrialRow) -> tuple:
    v = r.verdict
    link = Markup(f'<a href="{esc(r.href)}">{esc(r.trial)}</a>')
    failed = "; ".join(c.name for c in v.failed) or "-"
    flagged = _check(v, "flagged_frames").value or 0.0
    gross = _check(v, "gross_errors").value or 0.0
    return (
        r.subject, link, Markup(badge(v.passed)),
        mm(_check(v, "landmark_rms").value), mm(_check(v, "marker_rms").value), f"{gross:.1%}",
        r.worst_marker or "-", f"{flagged:.1%}",
        int(_check(v, "unfilled_gaps").value or 0), failed, ", ".join(v.markers) or "-",
    )  # fmt: skip


def index_html(run_dir: Path, rows: list[TrialRow], session) -> str:
    """The HTML of the run's index page; session: the SessionConfig used, or None."""
    passed = sum(r.verdict.passed for r in rows)
    headers = ("subject", "trial", "verdict", "landmark RMS (mm)", "worst marker RMS (mm)",
               "gross-error frames", "largest error at", "flagged frames", "unfilled gaps",
               "failed checks", "markers named")  # fmt: skip
    source = f"session file: {session.path}" if session is not None else "no session file found"
    body = (
        f"<h1>Run report: {esc(run_dir.resolve().name)}</h1>"
        + paragraph(f"{passed} of {len(rows)} trials pass. Run folder: {run_dir.resolve()}")
        + paragraph(source, css="note")
        + section("Trials", table(headers, [_row(r) for r in rows]), element_id="trials")
    )
    return page(f"{run_dir.resolve().name}: run report", body)
