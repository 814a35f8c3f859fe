"""The export step of a session run: one HDF5 from every trial, skipped when up to date."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from pathlib import Path

import h5py

from roofing_pipeline.atomic import remove_temporaries_of
from roofing_pipeline.config.session import SessionConfig
from roofing_pipeline.session.steps import StepResult, content_hash

STEP_ATTR = "step_hash"


def export_hash(session: SessionConfig, solved: Sequence[StepResult]) -> str:
    """Hash of the export's inputs: trial IK hashes, videos, calibrations, split, settings."""
    files = []
    for sub in session.subjects:
        for trial in sub.trials:
            files += [trial.calibration] if trial.calibration else []
            files += [trial.videos[c] for c in sorted(trial.videos)]
            files.append((trial.sync_offset_s, trial.rate_ratio))
    return content_hash(
        "export",
        sorted(r.hash for r in solved),
        dataclasses.asdict(session.settings.export),
        {k: list(v) for k, v in session.split.items()},
        *files,
    )


def _stored_hash(path: Path) -> str | None:
    try:
        with h5py.File(path, "r") as h5:
            return str(h5.attrs.get(STEP_ATTR, ""))
    except (OSError, FileNotFoundError):
        return None


def run_export_step(
    session: SessionConfig,
    solved: Sequence[StepResult],
    dataset: Path,
    *,
    progress: bool,
    append: bool = False,
):
    """Export unless `dataset` was written from exactly these inputs; returns the summary
    (None when the file was up to date). append: add trials to an existing dataset."""
    from roofing_pipeline.dataset.export import export_session_dataset

    remove_temporaries_of(dataset)  # a killed export's, beside the dataset
    expected = export_hash(session, solved)
    if dataset.is_file() and _stored_hash(dataset) == expected:
        return None
    trial_dirs = {r.key: r.folder for r in solved}
    return export_session_dataset(
        session,
        trial_dirs,
        dataset,
        progress=progress,
        append=append and dataset.is_file(),
        attrs={STEP_ATTR: expected},
    )
