"""What the verdict needs to know of each tracked marker, recorded in ik_report.json.

Per marker of the IK: its class (landmark, technical, unfollowed; model.markerset.marker_kinds),
its IK weight, whether marker placement kept it fixed, its note, and its error in the subject's
static fit after placement (what the model reached on the static, m; None when the subject
folder has no scale report, as an imported already-scaled model).
"""

from __future__ import annotations

from roofing_pipeline.model.markerset import marker_kinds
from roofing_pipeline.subject.folder import SubjectFolder


def marker_record(subject: SubjectFolder, names: tuple[str, ...]) -> dict[str, dict]:
    """name -> {kind, weight, fixed, static_error_m, note} for the IK's markers `names`."""
    kinds = marker_kinds(subject.markerset)
    fit = subject.report.get("static_fit_after_placement") or {}
    static = fit.get("marker_errors_m") or {}
    out = {}
    for name in names:
        marker = subject.markerset.marker(name)
        out[name] = {
            "kind": kinds.get(name, "landmark"),
            "weight": marker.weight,
            "fixed": marker.anatomical,
            "static_error_m": static.get(name),
            "note": marker.note,
        }
    return out
