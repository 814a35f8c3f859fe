"""The printed summary of a plan: one row per trial, then one line per note, by kind."""

from __future__ import annotations

from collections.abc import Sequence

from roofing_pipeline.session.capture.files import relative
from roofing_pipeline.session.capture.records import NOTE_KINDS, CapturePlan, Note

_COLUMNS = ("subject", "trial", "c3d", "calibration", "videos", "sync offset/ratio")


def _rows(plan: CapturePlan) -> list[tuple[str, ...]]:
    rows = []
    for s in plan.subjects:
        static = relative(s.static, plan.folder) if s.static else "(none: no static)"
        rows.append((s.name, "(static)", static, "", "", ""))
        for t in s.trials:
            calibration = relative(t.calibration, plan.folder) if t.calibration else "-"
            videos = f"{len(t.videos)}/{len(t.cameras)}" if t.cameras else "-"
            sync = t.sync_source if t.videos else "-"
            rows.append((s.name, t.name, relative(t.c3d, plan.folder), calibration, videos, sync))
    return rows


def _count(n: int, noun: str) -> str:
    return f"{n} {noun}" if n == 1 else f"{n} {noun}s"


def summary_lines(plan: CapturePlan, extra: Sequence[Note] = ()) -> list[str]:
    """The table of the plan's trials and its notes (and `extra`: a re-run's), as lines."""
    n_trials = sum(len(s.trials) for s in plan.subjects)
    lines = [
        f"{plan.layout} in {plan.folder}: {_count(len(plan.subjects), 'subject')}, "
        f"{_count(n_trials, 'task trial')}"
    ]
    rows = [_COLUMNS, *_rows(plan)]
    widths = [max(len(r[i]) for r in rows) for i in range(len(_COLUMNS))]
    for k, row in enumerate(rows):
        lines.append("  ".join(v.ljust(w) for v, w in zip(row, widths, strict=True)).rstrip())
        if k == 0:
            lines.append("-" * len(lines[-1]))
    if plan.notes:
        where = "those of added tables are comments in them" if extra else "each is a comment"
        lines.append(f"notes ({where} in the session file):")
        for kind in NOTE_KINDS:
            lines += [f"  {n.line()}" for n in plan.notes if n.kind == kind]
    if extra:
        lines.append("the session file there already:")
        lines += [f"  {n.line()}" for n in extra]
    return lines
