"""Export trials to the dataset HDF5: ik.h5 + rig + videos + sync -> samples.

Each trial's videos are decoded once, forward, in parallel threads; boxes come from the
projected keypoints of the nearest mocap sample; samples are written in batches.

Atomicity: a new file is written to a temporary sibling and renamed on success. An append
copies the existing file to a temporary sibling (a byte copy, no re-encoding), extends the
copy in place (resizable datasets, mode "a") and renames it over the original on success:
whatever fails — an error, a kill, a full disk — the original file is untouched. The price
is one sequential copy of the file per append.
"""

from __future__ import annotations

import shutil
import time
from collections.abc import Mapping
from pathlib import Path

import h5py

from roofing_pipeline.atomic import atomic_path
from roofing_pipeline.config.export import ExportSettings
from roofing_pipeline.config.session import SessionConfig
from roofing_pipeline.dataset.h5_writer import DatasetWriter
from roofing_pipeline.dataset.inputs import IK_H5, read_ik_h5
from roofing_pipeline.dataset.layout import validate_h5
from roofing_pipeline.dataset.summary import ExportSummary
from roofing_pipeline.dataset.trial_export import TrialJob, export_trial
from roofing_pipeline.errors import ConfigError, InputFileError
from roofing_pipeline.model.definition import KEYPOINT_ORDER
from roofing_pipeline.provenance import versions


def check_settings(settings: ExportSettings, *, where: str) -> None:
    """ConfigError naming the first export setting out of range."""
    checks = (
        ("bbox_margin_px", settings.bbox_margin_px >= 0, ">= 0"),
        ("crop_size_px", settings.crop_size_px >= 8, ">= 8"),
        ("jpeg_quality", 0 <= settings.jpeg_quality <= 100, "in [0, 100]"),
        ("black_threshold", 0 <= settings.black_threshold <= 255, "in [0, 255]"),
        ("frame_step", settings.frame_step >= 1, ">= 1"),
        ("min_keypoints_in_image", 1 <= settings.min_keypoints_in_image <= 14, "in [1, 14]"),
    )
    for name, ok, expected in checks:
        if not ok:
            value = getattr(settings, name)
            raise ConfigError(f"{where}: settings.export.{name} must be {expected}, got {value}")


def trial_jobs(
    session: SessionConfig, trial_dirs: Mapping[tuple[str, str], Path]
) -> tuple[TrialJob, ...]:
    """The trials of `trial_dirs` in session order; ConfigError for a pair not in the session."""
    known = {(s.name, t.name): (s, t) for s in session.subjects for t in s.trials}
    unknown = sorted(set(trial_dirs) - set(known))
    if unknown:
        subject, trial = unknown[0]
        raise ConfigError(f"{session.path}: no trial {trial!r} of subject {subject!r}")
    jobs = []
    for key, (subject, trial) in known.items():
        if key in trial_dirs:
            path = Path(trial_dirs[key]) / IK_H5
            if not path.is_file():
                raise InputFileError(path, f"no ik.h5 for subject {key[0]} trial {key[1]}")
            jobs.append(TrialJob(subject.name, trial, path))
    return tuple(jobs)


def _open_writer(h5: h5py.File, job: TrialJob, settings: ExportSettings, append: bool):
    """The writer of the file: opened (append) or created from the first trial's inputs."""
    ik = read_ik_h5(job.ik_h5)
    if append:
        return DatasetWriter.open(h5, settings=settings, flag_bits=ik.flag_bits)
    return DatasetWriter.create(
        h5,
        camera_names=tuple(job.trial.videos),
        keypoint_names=KEYPOINT_ORDER,
        hinge=ik.hinge,
        settings=settings,
        flag_bits=ik.flag_bits,
        versions=versions(),
    )


def _check_existing(out_path: Path) -> None:
    if not out_path.is_file():
        raise InputFileError(out_path, "append needs an existing dataset file")
    problems = validate_h5(out_path)
    if problems:
        raise InputFileError(out_path, f"does not follow the dataset layout ({problems[0]})")


def export_session_dataset(
    session: SessionConfig,
    trial_dirs: Mapping[tuple[str, str], Path],
    out_path: Path,
    *,
    append: bool = False,
    progress: bool = True,
    attrs: Mapping[str, str] | None = None,
) -> ExportSummary:
    """Export the trials of `trial_dirs` ((subject, trial) -> folder of its ik.h5) to out_path.

    append=False writes a new file (replacing any file there); append=True adds the trials not
    already in the file and leaves those that are. Settings: session.settings.export (an
    append must use the settings the file was written with). The split is the session's,
    merged with the file's. Atomic either way (see the module docstring).
    attrs: extra root attributes (the session runner's step hash), written before the rename.
    """
    t0 = time.perf_counter()
    out_path = Path(out_path)
    settings = session.settings.export
    check_settings(settings, where=str(session.path))
    jobs = trial_jobs(session, trial_dirs)
    if not jobs and not append:
        raise ConfigError(f"{session.path}: no trial to export")
    for job in jobs:
        if not job.trial.videos:
            raise ConfigError(
                f"{session.path}: subject {job.subject} trial {job.trial.name} has no videos: "
                "a training set pairs the IK with video frames"
            )
    if append:
        _check_existing(out_path)
    trials, present = [], []
    with atomic_path(out_path) as tmp:
        if append:
            shutil.copyfile(out_path, tmp)
        with h5py.File(tmp, "a" if append else "w") as h5:
            writer = _open_writer(h5, jobs[0], settings, append) if jobs else DatasetWriter(h5)
            for job in jobs:
                if writer.has_recording(job.subject, job.trial.name):
                    present.append((job.subject, job.trial.name))
                    continue
                trials.append(
                    export_trial(
                        writer, job, settings=settings, session_path=session.path, progress=progress
                    )
                )
            writer.merge_split(session.split)
            for key, value in (attrs or {}).items():
                h5.attrs[key] = value
        problems = validate_h5(tmp)
        if problems:  # a bug of ours, never the user's: keep the previous file
            raise RuntimeError(f"{out_path}: the written file fails its layout: {problems[0]}")
    return ExportSummary(
        path=out_path,
        appended=append,
        trials=tuple(trials),
        already_present=tuple(present),
        seconds=time.perf_counter() - t0,
    )
