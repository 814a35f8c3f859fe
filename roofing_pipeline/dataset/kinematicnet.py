"""Convert a dataset HDF5 into what the KinematicNet training repository loads, unedited.

OUT_DIR/annotations.npy (kinematicnet_annotations: the dict its dataset class reads, mm and
degrees), OUT_DIR/uncertainty.npy (the table's error bars, row for row, which the reader does
not read: kinematicnet_uncertainty), OUT_DIR/subject_map.json (the names written:
kinematicnet_subjects) and
OUT_DIR/images/<subject>/<action>/<camera>/<frame_idx>.jpg, one per visible view
(kinematicnet_images):
- frames="full": the full video frames (read again from the videos named in the file's
  provenance, checked by sha256). This is what the reader's default (crop: true) expects:
  it crops with bbox_by_camera_tlbr and updates the full-frame K itself. By default the
  frames are undistorted (kinematicnet_views: K kept, dist written as zeros, boxes of the
  pinhole projection), as the reader projects with a pinhole model.
- frames="crops": the stored P x P crops, without decoding any video. The reader must then
  run with crop: false, and its projection matrices use the full-frame K of `cameras` (one
  set per subject, it cannot hold per-sample crop K): wrong for the crops, which also keep
  the lens distortion (dist is written). A warning says so.
Subjects are named so that the repository's own lists train on split `train` and keep the
others out of training; the seven names it looks up are all written.
"""

from __future__ import annotations

import json
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from roofing_pipeline.atomic import atomic_dir
from roofing_pipeline.dataset.h5_writer import keypoints_present
from roofing_pipeline.dataset.kinematicnet_annotations import (
    annotations,
    pinhole_dataset_views,
    stored_views,
)
from roofing_pipeline.dataset.kinematicnet_images import names_of, write_crops, write_full
from roofing_pipeline.dataset.kinematicnet_subjects import SubjectPlan, plan_subjects
from roofing_pipeline.dataset.kinematicnet_uncertainty import FILE as UNCERTAINTY_FILE
from roofing_pipeline.dataset.kinematicnet_uncertainty import uncertainty_table
from roofing_pipeline.dataset.kinematicnet_views import (
    image_distortion_px,
    max_distortion_coefficient,
    recording_cameras,
)
from roofing_pipeline.dataset.layout import validate_h5
from roofing_pipeline.errors import ConfigError, InputFileError

FRAME_MODES = ("full", "crops")
SUBJECT_MAP_FILE = "subject_map.json"
_OUTPUTS = {"annotations.npy", "images", SUBJECT_MAP_FILE, UNCERTAINTY_FILE}


@dataclass(frozen=True)
class KinematicNetSummary:
    """What a conversion wrote.

    undistorted: frames written undistorted (dist zeros); views_dropped: visible views of
    the dataset left out because their keypoints leave the undistorted image;
    samples_dropped: samples left out because none of their views is left.
    subjects: the names written; origin_lab_mm: the written frame's origin in the lab (mm).
    """

    out_dir: Path
    frames: str
    n_samples: int
    n_images: int
    seconds: float
    subjects: SubjectPlan
    origin_lab_mm: tuple[float, float, float] = (0.0, 0.0, 0.0)
    undistorted: bool = False
    rotations: str = "seed"
    views_dropped: int = 0
    samples_dropped: int = 0


def _check_every_keypoint(dataset_path: Path) -> None:
    """InputFileError naming the keypoints the dataset's model lacks: the reader's table,
    loss and cuboid take all 14 in every sample."""
    with h5py.File(dataset_path, "r") as h5:
        names = names_of(h5, "keypoint_names")
        missing = [n for n, ok in zip(names, keypoints_present(h5), strict=True) if not ok]
    if missing:
        raise InputFileError(
            dataset_path,
            f"KinematicNet needs all 14 keypoints; the dataset's model lacks {len(missing)}: "
            f"{', '.join(missing)} (keypoints_present)",
        )


def _check_out_dir(out_dir: Path) -> None:
    if out_dir.exists() and not out_dir.is_dir():
        raise InputFileError(out_dir, "exists and is not a folder")
    if out_dir.is_dir() and not {p.name for p in out_dir.iterdir()} <= _OUTPUTS:
        raise InputFileError(out_dir, "holds other files than a conversion's; choose another")


def _warn_distorted(h5: h5py.File) -> None:
    """The --no-undistort warning, naming how much distortion the frames keep."""
    rigs = [recording_cameras(h5, r) for r in range(h5["recordings/subject_idx"].shape[0])]
    shift = max(image_distortion_px(c.K_px, c.distortion, c.image_size_px) for g in rigs for c in g)
    coefficient = max(max_distortion_coefficient(g) for g in rigs)
    warnings.warn(
        f"frames keep their lens distortion (largest coefficient {coefficient:.3g}, up to "
        f"{shift:.1f} px at the image edge) while KinematicNet projects with K, R, t only: "
        "its projections and triangulations will be off; convert with --undistort",
        stacklevel=3,
    )


def _plan(h5: h5py.File, subject_map: dict[str, str] | None) -> SubjectPlan:
    """The written names: the dataset's split honoured, `subject_map` entries first."""
    split = {part: list(ds.asstr()[()]) for part, ds in h5["split"].items()}
    return plan_subjects(names_of(h5, "subject_names"), split, subject_map, where=h5.filename)


def _subject_map_json(plan: SubjectPlan, labels: dict) -> str:
    """subject_map.json: the names chosen, the repository's lists, the origin moved."""
    return json.dumps(
        {
            **plan.as_json(),
            "origin_lab_mm": [float(v) for v in labels["conversion"]["origin_lab_mm"]],
            "note": "dataset names -> names written; placeholders have NaN cameras and no "
            "samples; positions are lab - origin_lab_mm (mm, lab axes)",
        },
        indent=2,
    )


def to_kinematicnet(
    dataset_path: str | Path,
    out_dir: str | Path,
    *,
    frames: str = "full",
    undistort: bool = True,
    rotations: str = "seed",
    subject_map: dict[str, str] | None = None,
    origin: str = "centre",
    progress: bool = True,
) -> KinematicNetSummary:
    """Write annotations.npy, subject_map.json and images/ for KinematicNet into out_dir
    (replaced atomically).

    frames: "full" (video frames, for the reader's default crop: true) or "crops" (the stored
    crops; needs crop: false and gives it full-frame K, see the module docstring).
    undistort: full frames undistorted for the reader's pinhole model (ignored for crops).
    rotations: "seed" (ankles and wrists identity, as the original data) or "full".
    subject_map: {dataset name: name to write}, e.g. {"S1": "S04"}, applied before the
        names chosen for the others; refused if it does not honour the dataset's split.
    origin: "centre" (positions from the centre of the samples' extent) or "lab".
    """
    t0 = time.perf_counter()
    dataset_path, out_dir = Path(dataset_path), Path(out_dir)
    if frames not in FRAME_MODES:
        raise ConfigError(f"frames must be one of {FRAME_MODES}, got {frames!r}")
    problems = validate_h5(dataset_path)
    if problems:
        raise InputFileError(dataset_path, f"does not follow the dataset layout ({problems[0]})")
    _check_every_keypoint(dataset_path)
    _check_out_dir(out_dir)
    undistort = undistort and frames == "full"
    with h5py.File(dataset_path, "r") as h5:
        if frames == "crops" and h5.attrs["crops"] == "none":
            raise InputFileError(dataset_path, "holds no crops (exported with crops = false)")
        plan = _plan(h5, subject_map)
        if frames == "crops":
            warnings.warn(
                "images are the stored crops: run KinematicNet with crop: false; its cameras "
                "keep full-frame K, so projections do not match the crops (which keep the "
                "lens distortion)",
                stacklevel=2,
            )
        elif not undistort:
            _warn_distorted(h5)
        views = pinhole_dataset_views(h5) if undistort else stored_views(h5)
        labels = annotations(
            h5, plan, undistorted=undistort, rotations=rotations, origin=origin, views=views
        )
        with atomic_dir(out_dir) as tmp:
            np.save(tmp / "annotations.npy", np.array(labels, dtype=object), allow_pickle=True)
            (tmp / SUBJECT_MAP_FILE).write_text(_subject_map_json(plan, labels) + "\n")
            # the table's rows, for a loss that weighs by them
            bars = uncertainty_table(h5, views.visible.any(axis=1), rotations=rotations)
            np.save(tmp / UNCERTAINTY_FILE, bars)
            subjects = labels["subject_names"]
            if frames == "full":
                n_images = write_full(
                    h5, tmp / "images", subjects, views.visible, undistort=undistort,
                    progress=progress,
                )  # fmt: skip
            else:
                n_images = write_crops(h5, tmp / "images", subjects, progress=progress)
        dropped = int(h5["samples/visible"][()].sum() - views.visible.sum())
    return KinematicNetSummary(
        out_dir, frames, len(labels["table"]), n_images, time.perf_counter() - t0, plan,
        origin_lab_mm=tuple(float(v) for v in labels["conversion"]["origin_lab_mm"]),
        undistorted=undistort, rotations=rotations, views_dropped=dropped,
        samples_dropped=labels["conversion"]["samples_without_view"],
    )  # fmt: skip
