"""Export trials to the dataset HDF5: ik.h5 + rig + videos + sync -> samples.

Each trial is exported to a shard of its own (dataset.shards: its videos decoded once,
forward; boxes from the projected keypoints of the nearest mocap sample; samples written in
batches), then the shards are merged into the file in session order.

Atomicity: a new file is written to a temporary sibling and renamed on success. An append
copies the existing file to a temporary sibling (a byte copy, no re-encoding), extends the
copy in place (resizable datasets, mode "a") and renames it over the original on success:
whatever fails — an error, a kill, a full disk — the original file is untouched. The price
is one sequential copy of the file per append.
"""

from __future__ import annotations

import json
import shutil
import tempfile
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import h5py

from roofing_pipeline.atomic import atomic_path
from roofing_pipeline.config.export import ExportSettings
from roofing_pipeline.config.session import SessionConfig
from roofing_pipeline.dataset.h5_writer import DatasetWriter
from roofing_pipeline.dataset.inputs import IK_H5, read_ik_h5
from roofing_pipeline.dataset.layout import validate_h5
from roofing_pipeline.dataset.shards import DatasetCommon, ShardJob, export_shard, merge_shard
from roofing_pipeline.dataset.summary import ExportSummary
from roofing_pipeline.dataset.trial_export import TrialJob
from roofing_pipeline.errors import ConfigError, InputFileError
from roofing_pipeline.names import inside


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


@dataclass(frozen=True)
class ExportPlan:
    """An export before any frame is decoded: the shards to write and merge (session order),
    the trials an append leaves as they are, and what every recording shares."""

    jobs: tuple[ShardJob, ...]
    present: tuple[tuple[str, str], ...]
    append: bool
    common: DatasetCommon
    settings: ExportSettings


def _check_existing(out_path: Path) -> None:
    if not out_path.is_file():
        raise InputFileError(out_path, "append needs an existing dataset file")
    problems = validate_h5(out_path)
    if problems:
        raise InputFileError(out_path, f"does not follow the dataset layout ({problems[0]})")


def _existing(out_path: Path, jobs, settings: ExportSettings):
    """(common, keys already present) of the file an append extends; ConfigError on settings."""
    _check_existing(out_path)
    with h5py.File(out_path, "r") as h5:
        if jobs:
            ik = read_ik_h5(jobs[0].ik_h5)
            writer = DatasetWriter.open(h5, settings=settings, flag_bits=ik.flag_bits)
        else:
            writer = DatasetWriter(h5)
        flag_bits = json.loads(h5.attrs["flag_bits"])
        present = tuple(
            (j.subject, j.trial.name) for j in jobs if writer.has_recording(j.subject, j.trial.name)
        )
        common = DatasetCommon(
            writer.camera_names,
            tuple(writer.hinge.tolist()),
            flag_bits,
            tuple(writer.keypoints_present.tolist()),
        )
    return common, present


def plan_export(
    session: SessionConfig,
    trial_dirs: Mapping[tuple[str, str], Path],
    out_path: Path,
    *,
    append: bool,
    shard_path: Callable[[tuple[str, str]], Path],
) -> ExportPlan:
    """Check the settings and trials of an export and name each new trial's shard file.

    shard_path: (subject, trial) -> where that trial's shard is (to be) written.
    """
    settings = session.settings.export  # checked by its own rules when it was made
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
        common, present = _existing(out_path, jobs, settings)
    else:
        ik = read_ik_h5(jobs[0].ik_h5)
        common = DatasetCommon(
            tuple(jobs[0].trial.videos),
            tuple(ik.hinge.tolist()),
            ik.flag_bits,
            tuple(ik.keypoints_present.tolist()),
        )
        present = ()
    todo = [j for j in jobs if (j.subject, j.trial.name) not in present]
    path = session.path
    shards = tuple(
        ShardJob(
            j.subject,
            j.trial,
            j.ik_h5,
            shard_path((j.subject, j.trial.name)),
            settings,
            common,
            path,
        )
        for j in todo
    )
    return ExportPlan(shards, present, append, common, settings)


def merge_export(
    plan: ExportPlan,
    out_path: Path,
    *,
    split: Mapping[str, Sequence[str]],
    attrs: Mapping[str, str] | None = None,
) -> None:
    """Write the dataset file from the plan's shards (a new file, or the existing one extended:
    see the module docstring for atomicity). attrs: extra root attributes."""
    with atomic_path(out_path) as tmp:
        if plan.append:
            shutil.copyfile(out_path, tmp)
        with h5py.File(tmp, "a" if plan.append else "w") as h5:
            if plan.append:
                writer = DatasetWriter.open(
                    h5, settings=plan.settings, flag_bits=plan.common.flag_bits
                )
            else:
                writer = plan.common.new_writer(h5, plan.settings)
            for job in plan.jobs:
                merge_shard(writer, job.path, session_path=job.session_path)
            writer.merge_split(split)
            for key, value in (attrs or {}).items():
                h5.attrs[key] = value
        problems = validate_h5(tmp)
        if problems:  # a bug of ours, never the user's: keep the previous file
            raise RuntimeError(f"{out_path}: the written file fails its layout: {problems[0]}")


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
    merged with the file's. Atomic either way (see the module docstring). The trials are
    exported in turn, each to a temporary shard beside out_path, then merged (the session
    runner writes the shards in its worker pool instead: session.export_step).
    attrs: extra root attributes (the session runner's step hash), written before the rename.
    """
    t0 = time.perf_counter()
    out_path = Path(out_path)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix=f".{out_path.stem}.shards.", dir=out_path.parent) as d:
        plan = plan_export(session, trial_dirs, out_path, append=append,
                           shard_path=lambda key: inside(d, f"{key[0]}__{key[1]}.h5"))  # fmt: skip
        trials = tuple(export_shard(job, progress=progress) for job in plan.jobs)
        merge_export(plan, out_path, split=session.split, attrs=attrs)
    return ExportSummary(
        path=out_path,
        appended=append,
        trials=trials,
        already_present=plan.present,
        seconds=time.perf_counter() - t0,
    )
