"""The subject folder: the scaled model (model.urdf or model.osim) and its definition
(model.toml), the placed marker set (markerset.toml) and scale_report.json."""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from roofing_pipeline.atomic import atomic_dir
from roofing_pipeline.errors import InputFileError
from roofing_pipeline.markers.lab_frame import LAB_UP_AXES
from roofing_pipeline.markers.up_axis import PriorUp
from roofing_pipeline.model.build import build_human_model
from roofing_pipeline.model.definition import (
    DEFINITION_FILE,
    ModelDefinition,
    load_model_definition,
)
from roofing_pipeline.model.human import HumanModel
from roofing_pipeline.model.markerset import MarkerSet
from roofing_pipeline.model.markerset_io import load_markerset, write_markerset
from roofing_pipeline.provenance import versions
from roofing_pipeline.subject.placement import StaticFit
from roofing_pipeline.subject.records import MODEL_FILES, ScaledSubject

MARKERSET_FILE = "markerset.toml"
REPORT_FILE = "scale_report.json"
STATIC_POSE_FILE = "static_pose.mot"


@dataclass(frozen=True)
class SubjectFolder:
    """A scaled subject read back from its folder."""

    path: Path
    human: HumanModel
    markerset: MarkerSet
    report: dict

    def static_up(self) -> PriorUp | None:
        """The up axis of the static the subject was scaled from (scale_report.json
        `lab_up`), None for folders without one (imported models, older folders)."""
        record = self.report.get("lab_up") or {}
        if record.get("axis") not in LAB_UP_AXES:
            return None
        where = f"the subject's static ({record.get('source')}; {self.path / REPORT_FILE})"
        return PriorUp(record["axis"], where)


def _nan_to_none(value):
    return None if isinstance(value, float) and not np.isfinite(value) else value


def subject_definition_text(definition: ModelDefinition) -> str:
    """The definition, as the subject folder keeps it: its model file is the scaled one."""
    text = definition.source.read_text(encoding="utf-8")
    if definition.kind == "urdf":
        line = f'urdf = "{MODEL_FILES["urdf"]}"  # this subject\'s scaled URDF'
        text = re.sub(r"^urdf\s*=.*$", line, text, count=1, flags=re.MULTILINE)
    return f"# Copied from {definition.source} by roofing-pipeline scale.\n{text}"


def static_fit_dict(fit: StaticFit) -> dict:
    """A static fit's figures: marker RMS and max (m), the worst marker, every marker's error
    (m; None for markers absent from the static)."""
    return {
        "rms_m": fit.rms_m,
        "max_m": fit.max_m,
        "worst_marker": fit.worst_marker,
        "marker_errors_m": {
            n: _nan_to_none(float(e)) for n, e in zip(fit.marker_names, fit.errors_m, strict=True)
        },
    }


def _window_dict(window) -> dict:
    """A static window: its frames [start, stop), times (s, the trial's clock), motion, and
    where it came from."""
    return {
        "start_frame": window.start,
        "stop_frame": window.stop,
        "start_time_s": window.start_time_s,
        "end_time_s": window.end_time_s,
        "mean_speed_m_s": window.mean_speed_m_s,
        "max_std_m": window.max_std_m,
        "source": window.source,
    }


def scale_report(subject: ScaledSubject, *, static_file: str, static_sha256: str) -> dict:
    """The JSON-ready scale report (distances in metres, factors dimensionless).

    The static fit is given before marker placement (the model's generic markers against the
    static: what OpenSim's ScaleTool reports, the figure a static is judged by) and after it
    (the placed markers, near 0 for the markers placement moved)."""
    return {
        "scale_factors": subject.factors.factors,
        "factor_sources": subject.factors.sources,
        "static_fit_before_placement": static_fit_dict(subject.fit_before),
        "static_fit_after_placement": static_fit_dict(subject.fit_after),
        "pairs": [
            {
                "measurement": p.measurement,
                "segment": p.segment,
                "markers": [p.marker_a, p.marker_b],
                "experimental_m": p.experimental_m,
                "virtual_m": p.virtual_m,
                "ratio": p.ratio,
                "frames": p.frames_used,
            }
            for p in subject.factors.pairs
        ],
        "missing_pairs": [list(p) for p in subject.factors.missing_pairs],
        "static_window": _window_dict(subject.window),
        "placement_window": _window_dict(subject.placement_frames),
        "standing_height_m": subject.standing_height_m,
        "mass_kg": subject.options.mass_kg,
        "pooled_left_right": subject.options.pooled,
        "manual_factors": subject.options.manual_factors,
        "markerset": subject.markerset.name,
        "model": subject.human.definition.name,
        "model_kind": subject.human.definition.kind,
        "factor_convention": (
            "per body: [sx, sy, sz] along its axes (OpenSim ScaleTool)"
            if subject.human.definition.kind == "osim"
            else "per segment, uniform"
        ),
        "static_file": static_file,
        "static_sha256": static_sha256,
        # the static file's up axis: what `ik` expects of a trial that declares none
        "lab_up": subject.lab_up,
        "versions": versions(),
    }


def static_pose_mot(subject: ScaledSubject) -> str:
    """The static pose after marker placement as a one-row OpenSim .mot (degrees, metres), at
    the time of the static window's first frame (the trial's clock; OpenSim's MarkerPlacer
    writes its pose at the start of its time range)."""
    from roofing_pipeline.ik import text as ik_text
    from roofing_pipeline.ik.pose import coordinate_names, coordinate_rotational

    human, pose = subject.human, subject.fit_after.pose
    R_model_lab = human.definition.R_model_lab
    root = human.root.coordinates(pose.p_lab_root_m, pose.R_lab_root, R_model_lab)
    values = np.concatenate([root, human.coordinate_map.full(pose.coordinates)])[None]
    names = coordinate_names(human)
    time_s = np.array([subject.placement_frames.start_time_s])
    rows = ik_text.mot_rows(time_s, coordinate_rotational(human), values)
    body = "\n".join("\t".join(f"{v:.10g}" for v in row) for row in rows)
    return ik_text.mot_header("static pose", 1, names) + body + "\n"


def write_subject(subject: ScaledSubject, out_dir: str | Path, report: dict) -> Path:
    """Write the subject folder atomically (a failed write leaves no partial folder)."""
    out_dir = Path(out_dir)
    definition = subject.human.definition
    with atomic_dir(out_dir) as tmp:
        (tmp / MODEL_FILES[definition.kind]).write_text(subject.model_text, encoding="utf-8")
        (tmp / DEFINITION_FILE).write_text(subject_definition_text(definition), encoding="utf-8")
        write_markerset(
            subject.markerset,
            tmp / MARKERSET_FILE,
            header=f"Placed on {out_dir.name} by roofing-pipeline scale (body-frame offsets, m)",
        )
        (tmp / REPORT_FILE).write_text(json.dumps(report, indent=2) + "\n")
        (tmp / STATIC_POSE_FILE).write_text(static_pose_mot(subject), encoding="utf-8")
    return out_dir


def load_subject(path: str | Path) -> SubjectFolder:
    """Read a subject folder written by `roofing-pipeline scale` (or an import-osim folder).

    Its model.toml names the model; folders without one are human36 folders."""
    path = Path(path)
    has_definition = (path / DEFINITION_FILE).is_file()
    definition = load_model_definition(path) if has_definition else load_model_definition()
    model_file = MODEL_FILES[definition.kind]
    # A model folder from import-osim is a subject as it is: an already scaled OpenSim model.
    imported = definition.kind == "osim" and not (path / REPORT_FILE).is_file()
    required = (
        (model_file, MARKERSET_FILE) if imported else (model_file, MARKERSET_FILE, REPORT_FILE)
    )
    for name in required:
        if not (path / name).is_file():
            raise InputFileError(
                path / name, "missing: not a subject folder (run roofing-pipeline scale)"
            )
    if definition.kind == "osim":
        human = build_human_model(definition)
    else:
        human = build_human_model(definition, urdf_path=path / model_file)
    markerset = load_markerset(path / MARKERSET_FILE, model=human)
    if imported:
        return SubjectFolder(path, human, markerset, {"imported": True})
    try:
        report = json.loads((path / REPORT_FILE).read_text())
    except json.JSONDecodeError as exc:
        raise InputFileError(path / REPORT_FILE, f"invalid JSON ({exc})") from None
    return SubjectFolder(path, human, markerset, report)
