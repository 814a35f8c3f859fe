"""The `ik` step: read and clean a trial, solve it chunk by chunk, stream every output."""

from __future__ import annotations

import dataclasses
import json
import time
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np
from tqdm import tqdm

from roofing_pipeline.atomic import atomic_dir
from roofing_pipeline.ik import io as ik_io
from roofing_pipeline.ik.flags import FrameFlag
from roofing_pipeline.ik.pose import (
    coordinate_names,
    coordinate_rotational,
    model_markers_lab_m,
    pose_outputs,
    root_angle_columns,
    unwrap_columns,
)
from roofing_pipeline.ik.problem import build_ik_problem, undetermined_coordinates
from roofing_pipeline.ik.settings import IKSettings
from roofing_pipeline.ik.trial import solve_chunks
from roofing_pipeline.markers.cleaning import (
    CleanSettings,
    clean_markers,
    report_dict,
    write_report,
)
from roofing_pipeline.markers.io import read_markers
from roofing_pipeline.provenance import sha256_file, versions
from roofing_pipeline.subject.folder import SubjectFolder, load_subject
from roofing_pipeline.trial.stats import ErrorStats

IK_H5, MOT, STO, REPORT, CLEAN_REPORT = (
    "ik.h5",
    "ik.mot",
    "marker_errors.sto",
    "ik_report.json",
    "markers.clean.json",
)


ROOT_CONVENTIONS = {
    "lab_zxy": "pelvis_tx/ty/tz: root position in the lab (m); pelvis_rz/rx/ry: intrinsic ZXY "
    "angles of the root in the model world (rad)",
    "osim": "the OpenSim root joint's coordinates: translations (m) in its parent frame in "
    "ground (the model world), rotations (rad) body-fixed about its axes, as OpenSim defines them",
}


@dataclass(frozen=True)
class IKOptions:
    """Settings of the `ik` step: marker cleaning, the IK engine, and the subject to use."""

    clean: CleanSettings = dataclasses.field(default_factory=CleanSettings)
    ik: IKSettings = dataclasses.field(default_factory=IKSettings)


def _h5_writer(h5, subject: SubjectFolder, problem, attrs: dict) -> ik_io.IKH5Writer:
    kps = subject.human.definition.keypoints
    return ik_io.IKH5Writer(
        h5,
        coordinate_names=coordinate_names(subject.human),
        coordinate_rotational=coordinate_rotational(subject.human),
        marker_names=problem.marker_names,
        keypoint_names=tuple(k.name for k in kps),
        hinge=np.array([k.hinge for k in kps]),
        nq=subject.human.model.nq,
        attrs=attrs,
    )


def run_ik(
    trial_path: str | Path,
    subject_dir: str | Path,
    out_dir: str | Path,
    options: IKOptions | None = None,
    *,
    progress: bool = True,
    cache_dir: Path | None = None,
) -> dict:
    """Solve a trial and write ik.h5, ik.mot, marker_errors.sto and ik_report.json to out_dir.

    Returns the report (also written as ik_report.json). The folder appears only when all
    outputs are complete.
    """
    options = options or IKOptions()
    trial_path, out_dir = Path(trial_path), Path(out_dir)
    subject = load_subject(subject_dir)
    raw = read_markers(trial_path)
    ms = subject.markerset
    cleaned = clean_markers(
        raw, settings=options.clean, clusters=ms.clusters, clusters_source=f"marker set {ms.name}"
    )
    markers = cleaned.markers
    problem = build_ik_problem(subject.human, ms, options.ik, cache_dir=cache_dir)
    masks = _masks(problem.marker_names, raw, markers)
    subject_name, input_sha256 = raw.metadata.subject, sha256_file(trial_path)
    del raw  # long trials: keep one copy of the positions, the cleaned one
    names = coordinate_names(subject.human)
    rotational = coordinate_rotational(subject.human)
    free_names = tuple(c.name for c in subject.human.free_coordinates)
    undetermined = undetermined_coordinates(problem, free_names)
    attrs = {
        "units": "SI: metres, radians, seconds (rotations/zxy_deg in degrees)",
        "lab_frame": "lab frame of the C3D (Z up for VICON); model world = R_model_lab @ lab",
        "R_model_lab": subject.human.definition.R_model_lab.tolist(),
        "model": subject.human.definition.name,
        "model_kind": subject.human.definition.kind,
        "root_coordinates": ROOT_CONVENTIONS[subject.human.root.kind],
        "rate_hz": markers.rate_hz,
        "first_frame": markers.first_frame,
        "input_file": str(trial_path),
        "input_sha256": input_sha256,
        "subject_dir": str(subject_dir),
        "subject_name": subject_name,
        "settings": dataclasses.asdict(options),
        "versions": versions(),
        "flag_bits": {f.name: int(f) for f in FrameFlag if f},
        # Moved by no weighted marker: held at their default by the regularisation.
        "undetermined_coordinates": list(undetermined),
    }
    stats = ErrorStats(problem.marker_names)
    time_s = markers.time_s
    t0 = time.perf_counter()
    with atomic_dir(out_dir) as tmp:
        with (
            h5py.File(tmp / IK_H5, "w") as h5,
            (tmp / MOT).open("w") as mot,
            (tmp / STO).open("w") as sto,
            tqdm(
                total=markers.n_frames, unit="frame", desc=trial_path.name, disable=not progress
            ) as bar,
        ):
            writer = _h5_writer(h5, subject, problem, attrs)
            mot.write(ik_io.mot_header(trial_path.stem, markers.n_frames, names))
            sto.write(ik_io.marker_errors_header(trial_path.stem, markers.n_frames))
            angles, last = root_angle_columns(subject.human), None
            for start, chunk in solve_chunks(problem, markers, on_frames=bar.update):
                t = time_s[start : start + len(chunk.flags)]
                pose = pose_outputs(subject.human, chunk)
                coordinates, last = unwrap_columns(pose.coordinates, angles, last)
                pose = dataclasses.replace(pose, coordinates=coordinates)
                model_markers = model_markers_lab_m(
                    subject.human, pose.q, joint_ids=problem.marker_joint_ids,
                    offsets_in_joint_m=problem.offsets_in_joint_m,
                )  # fmt: skip
                writer.append(t, pose, chunk, model_markers_lab_m=model_markers)
                ik_io.append_rows(mot, ik_io.mot_rows(t, rotational, pose.coordinates))
                ik_io.append_rows(sto, ik_io.marker_error_rows(t, chunk.marker_errors_m))
                solved = np.isfinite(pose.q[:, 0])
                stats.add(chunk.marker_errors_m, chunk.flags, solved, chunk.restarts)
            seconds = time.perf_counter() - t0
            for key, values in masks.items():
                ds = h5.create_dataset(key, data=values, **ik_io.COMPRESSION)
                ds.attrs["marker_order"] = "marker_names"
            h5["markers/measured_lab_m"].attrs["units"] = "m"
            h5["markers/measured_lab_m"].attrs["convention"] = (
                "the IK targets: cleaned markers in the lab frame, gap-filled samples included "
                "(see markers/filled), NaN where missing"
            )
        report = _report(stats, seconds, trial_path, attrs)
        (tmp / REPORT).write_text(json.dumps(report, indent=2) + "\n")
        clean = report_dict(cleaned.report, markers, source=str(trial_path))
        write_report(clean, tmp / CLEAN_REPORT)
    return report


def _masks(names: tuple[str, ...], raw, cleaned) -> dict[str, np.ndarray]:
    """In marker-set order: (F, M) present in the file and filled by cleaning, and the
    cleaned positions (F, M, 3) (lab, m; NaN where missing)."""
    F, valid = raw.n_frames, raw.valid  # `valid` is derived: compute it once
    present, filled = np.zeros((F, len(names)), bool), np.zeros((F, len(names)), bool)
    measured = np.full((F, len(names), 3), np.nan, np.float32)
    for k, name in enumerate(names):
        if name in raw.labels:
            present[:, k] = valid[:, raw.index(name)]
            filled[:, k] = cleaned.filled[:, cleaned.index(name)]
        if name in cleaned.labels:
            measured[:, k] = cleaned.positions_m[:, cleaned.index(name)]
    return {"markers/present": present, "markers/filled": filled,
            "markers/measured_lab_m": measured}  # fmt: skip


def _report(stats: ErrorStats, seconds: float, trial_path: Path, attrs: dict) -> dict:
    summary = stats.summary()
    summary["frames_per_second"] = stats.frames / seconds if seconds > 0 else None
    summary["solve_seconds"] = seconds
    summary["flag_counts"] = {FrameFlag(k).name: v for k, v in sorted(stats.flag_counts.items())}
    summary["undetermined_coordinates"] = attrs["undetermined_coordinates"]
    summary["input_file"] = str(trial_path)
    summary["input_sha256"] = attrs["input_sha256"]
    summary["versions"] = attrs["versions"]
    return summary
