"""`check-kinematicnet OUT_DIR`: would the KinematicNet repository, unedited, train right on it?

Read back from what was written (annotations.npy, images/). Errors are what makes training
fail or wrong, each named with its source in the repository (kinematicnet_repository):
its constructor raising (a name it looks up missing), a split it would not honour (a
held-out subject trained on, a train subject not trained on, a subject never loaded),
fewer samples than a batch, a sample without a view, images missing, keypoints not finite,
2D targets off the image content (keypoints outside their boxes, distortion beyond
max_distortion_px), a pelvis outside the cuboid of the configs checked. Warnings are what
only degrades it: another joint outside a cuboid, residual distortion below the error
limit, an empty split part. The verdict is OK only without either.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from roofing_pipeline.config.export import KinematicNetCheckSettings
from roofing_pipeline.dataset.kinematicnet_check_training import (
    cuboid_findings,
    keypoint_names,
    split_findings,
)
from roofing_pipeline.dataset.kinematicnet_check_views import judge_views, view_figures
from roofing_pipeline.errors import InputFileError


@dataclass(frozen=True)
class KinematicNetCheck:
    """What check_kinematicnet found; `lines` is the report, exit_code 2 on any error.

    inside_fraction: {(subject, camera): fraction of visible keypoints inside their box}.
    outside_cuboid_fraction: {root mode: fraction of samples with a joint outside its cuboid}.
    largest_offset_mm: {root mode: largest |coordinate| of a joint from the cuboid's centre}.
    distortion_px: {(subject, camera): largest shift the written dist makes at a keypoint}.
    split_samples: {part: number of samples of its subjects}.
    """

    lines: tuple[str, ...]
    errors: tuple[str, ...]
    warnings: tuple[str, ...]
    inside_fraction: dict = field(default_factory=dict)
    outside_cuboid_fraction: dict = field(default_factory=dict)
    largest_offset_mm: dict = field(default_factory=dict)
    distortion_px: dict = field(default_factory=dict)
    split_samples: dict = field(default_factory=dict)

    @property
    def exit_code(self) -> int:
        return 2 if self.errors else 0

    @property
    def text(self) -> str:
        tail = [f"error: {e}" for e in self.errors] + [f"warning: {w}" for w in self.warnings]
        verdict = (
            f"verdict: {len(self.errors)} error(s), {len(self.warnings)} warning(s)"
            if self.errors or self.warnings
            else "verdict: OK"
        )
        return "\n".join([*self.lines, *tail, verdict])


def load_annotations(out_dir: Path) -> dict:
    """annotations.npy of a conversion folder (InputFileError naming it if unreadable)."""
    path = out_dir / "annotations.npy"
    if not path.is_file():
        raise InputFileError(path, "not found (is this a to-kinematicnet folder?)")
    try:
        labels = np.load(path, allow_pickle=True).item()
    except (ValueError, OSError, AttributeError) as exc:
        raise InputFileError(path, f"is not an annotations dict ({exc})") from None
    missing = {"subject_names", "camera_names", "cameras", "table"} - set(labels)
    if missing:
        raise InputFileError(path, f"has no {sorted(missing)[0]!r}")
    return labels


def _missing_keypoints(labels: dict, errors) -> None:
    """An error naming the keypoints that are not finite in some sample (a model without
    them; to-kinematicnet refuses such a dataset, a table made otherwise may hold them)."""
    keypoints = labels["table"]["keypoints"]
    bad = ~np.isfinite(keypoints).all(axis=2)  # (N, K)
    if bad.any():
        names = [n for n, b in zip(keypoint_names(labels), bad.any(axis=0), strict=True) if b]
        errors.append(
            f"keypoints {', '.join(names)} are not finite in {int(bad.any(axis=1).sum())} of "
            f"{len(keypoints)} samples: the reader needs all {keypoints.shape[1]} in every one"
        )


def _split_lines(labels: dict, warnings) -> tuple[dict, list[str]]:
    """Samples per part of our split (annotations['split'], written names)."""
    subjects = list(labels["subject_names"])
    counts = np.bincount(labels["table"]["subject_idx"], minlength=len(subjects))
    split_samples, lines = {}, []
    for part, names in labels.get("split", {}).items():
        split_samples[part] = int(sum(counts[subjects.index(n)] for n in names if n in subjects))
        lines.append(f"split {part}: {split_samples[part]} samples ({', '.join(names) or '-'})")
        if not split_samples[part]:
            warnings.append(f"split {part} has no samples")
    return split_samples, lines


def _missing_images(out_dir: Path, labels: dict) -> int:
    """Images of the views the reader loads (a box of non-zero width) that are not there:
    its __getitem__ asserts each one exists (dataset/roofing.py:98-110)."""
    table = labels["table"]
    subjects, cameras = labels["subject_names"], labels["camera_names"]
    actions = labels.get("action_names", [])
    missing = 0
    for row in table:
        boxes = row["bbox_by_camera_tlbr"]
        for c in np.flatnonzero(boxes[:, 3] != boxes[:, 1]):
            path = (
                out_dir / "images" / subjects[row["subject_idx"]] / actions[row["action_idx"]]
                / cameras[c] / f"{row['frame_idx']}.jpg"
            )  # fmt: skip
            missing += not path.is_file()
    return missing


def _header(out_dir: Path, labels: dict) -> str:
    conversion = labels.get("conversion", {})
    counts = np.bincount(labels["table"]["subject_idx"], minlength=len(labels["subject_names"]))
    empty = [n for n, c in zip(labels["subject_names"], counts, strict=False) if not c]
    origin = conversion.get("origin_lab_mm")
    moved = "" if origin is None else f", origin moved to {np.round(origin, 0).tolist()} mm (lab)"
    return (
        f"check-kinematicnet {out_dir}: {len(labels['subject_names'])} subjects "
        f"({', '.join(empty) or 'none'} without samples), {len(labels['camera_names'])} cameras, "
        f"{len(labels['table'])} samples; frames "
        f"{'undistorted' if conversion.get('undistorted') else 'as recorded'}, rotations "
        f"{conversion.get('rotations', 'unknown')}{moved}"
    )


def check_kinematicnet(
    out_dir: str | Path, settings: KinematicNetCheckSettings | None = None
) -> KinematicNetCheck:
    """Check a to-kinematicnet folder against what the training repository does with it."""
    out_dir, settings = Path(out_dir), settings or KinematicNetCheckSettings()
    labels = load_annotations(out_dir)
    errors: list[str] = []
    warnings: list[str] = []
    _missing_keypoints(labels, errors)
    repository_lines = split_findings(labels, settings, errors, warnings)
    fractions, largest, cuboid_lines = cuboid_findings(labels, settings, errors, warnings)
    figures = view_figures(labels)
    view_lines = judge_views(figures, settings, errors, warnings)
    split_samples, split_lines = _split_lines(labels, warnings)
    missing = _missing_images(out_dir, labels)
    if missing:
        errors.append(f"{missing} images of visible views are missing under {out_dir / 'images'}")
    return KinematicNetCheck(
        lines=(_header(out_dir, labels), *repository_lines, *cuboid_lines, *view_lines,
               *split_lines),
        errors=tuple(errors),
        warnings=tuple(warnings),
        inside_fraction={k: f.inside_fraction for k, f in figures.items()},
        outside_cuboid_fraction=fractions,
        largest_offset_mm=largest,
        distortion_px={k: f.keypoint_shift_px for k, f in figures.items()},
        split_samples=split_samples,
    )  # fmt: skip
