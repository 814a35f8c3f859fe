"""Per-trial shards: one trial exported to a file of its own, then merged into the dataset.

A shard is a dataset file of the documented layout holding one recording (validate_h5 accepts
it). Shards are independent of each other: they can be written in parallel processes or on
other machines, and the merge (DatasetWriter.copy_recording, in session order) gives the
same file whatever wrote them. The merge copies the stored values; it never decodes or
encodes an image.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np

from roofing_pipeline.atomic import atomic_path
from roofing_pipeline.config.export import ExportSettings
from roofing_pipeline.config.session import TrialConfig
from roofing_pipeline.dataset.h5_writer import DatasetWriter
from roofing_pipeline.dataset.summary import TrialExport
from roofing_pipeline.dataset.trial_export import TrialJob, export_trial
from roofing_pipeline.model.definition import KEYPOINT_ORDER
from roofing_pipeline.provenance import versions


@dataclass(frozen=True)
class DatasetCommon:
    """What every recording of one dataset shares: camera order, hinge flags, flag bits, the
    keypoints the model has (keypoints_present, in KEYPOINT_ORDER)."""

    camera_names: tuple[str, ...]
    hinge: tuple[bool, ...]
    flag_bits: Mapping[str, int] = field(hash=False)
    keypoints_present: tuple[bool, ...] = (True,) * len(KEYPOINT_ORDER)

    def new_writer(self, h5: h5py.File, settings: ExportSettings) -> DatasetWriter:
        """A DatasetWriter over a new, empty file of this dataset (a shard or the merge)."""
        return DatasetWriter.create(
            h5,
            camera_names=self.camera_names,
            keypoint_names=KEYPOINT_ORDER,
            hinge=np.asarray(self.hinge, bool),
            settings=settings,
            flag_bits=self.flag_bits,
            versions=versions(),
            present=np.asarray(self.keypoints_present, bool),
        )


@dataclass(frozen=True)
class ShardJob:
    """One trial to export into the shard file `path` (picklable: runs in a worker)."""

    subject: str
    trial: TrialConfig
    ik_h5: Path
    path: Path
    settings: ExportSettings
    common: DatasetCommon
    session_path: Path


def export_shard(
    job: ShardJob, *, progress: bool = False, attrs: Mapping[str, str] | None = None
) -> TrialExport:
    """Write the shard of one trial (atomically); returns its accounting.

    attrs: extra root attributes (the session runner's shard hash), written last.
    """
    with atomic_path(job.path) as tmp, h5py.File(tmp, "w") as h5:
        writer = job.common.new_writer(h5, job.settings)
        result = export_trial(
            writer,
            TrialJob(job.subject, job.trial, job.ik_h5),
            settings=job.settings,
            session_path=job.session_path,
            progress=progress,
        )
        h5.attrs.update(dict(attrs or {}))
    return result


def merge_shard(writer: DatasetWriter, path: Path, *, session_path: Path) -> int:
    """Append the recording of the shard at `path` to the writer's file; returns its samples.

    The provenance's session_file becomes `session_path`, the session the dataset is
    exported for, also when the shard was written for another session file with the same
    inputs (the shard's hash covers contents, not paths).
    """
    with h5py.File(path, "r") as src:
        rec, n = writer.copy_recording(src)
        provenance = json.loads(src["recordings/provenance_json"][0])
    provenance["session_file"] = str(session_path)
    writer.h5["recordings/provenance_json"][rec] = json.dumps(provenance)
    return n
