"""`check-kinematicnet OUT_DIR`: would a conversion train right in the KinematicNet repository?

Read back from what was written (annotations.npy, images/), projected as the reader
projects (K [R | t], pinhole, millimetres). Errors are what makes training wrong: samples
the reader drops or cannot load (subject names outside its lists, missing images), 2D
targets off the image content (keypoints outside their boxes, distortion beyond
max_distortion_px). Warnings are what only degrades it: joints outside the cuboid the
volumetric model sees, residual distortion below the error limit, an empty split.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from roofing_pipeline.cameras.triangulation import projection_matrix
from roofing_pipeline.config.export import KinematicNetCheckSettings
from roofing_pipeline.dataset.kinematicnet_views import distortion_shift_px, image_distortion_px
from roofing_pipeline.errors import InputFileError

# The training repository's split lists hard-code these subject names (its dataset/roofing.py,
# RoofingMultiViewDataset, as found by the trial run of issue 14; the repository is not
# vendored here): samples of any other subject are never loaded.
REPOSITORY_SUBJECTS = tuple(f"S{i:02d}" for i in range(4, 11))
CUBOID_CENTRE_KEYPOINT = 6  # the reader centres its cuboid on keypoint 6 (l_ankle here)
_WARN_DISTORTION_PX = 0.5


@dataclass(frozen=True)
class KinematicNetCheck:
    """What check_kinematicnet found; `lines` is the report, exit_code 2 on any error.

    inside_fraction: {(subject, camera): fraction of visible keypoints inside their box}.
    outside_cuboid_fraction: fraction of samples with a joint outside the cuboid.
    largest_offset_mm: largest |coordinate| of a joint relative to keypoint 6.
    distortion_px: {(subject, camera): largest shift the written dist makes at a keypoint}.
    split_samples: {part: number of samples of its subjects}.
    """

    lines: tuple[str, ...]
    errors: tuple[str, ...]
    warnings: tuple[str, ...]
    inside_fraction: dict = field(default_factory=dict)
    outside_cuboid_fraction: float = 0.0
    largest_offset_mm: float = 0.0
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


def _pixels(camera: np.void, keypoints_mm: np.ndarray) -> np.ndarray:
    """(N, K, 2) pinhole pixels of (N, K, 3) mm points, as the reader projects them."""
    P = projection_matrix(camera["K"], camera["R"], camera["t"])
    x = np.concatenate([keypoints_mm, np.ones((*keypoints_mm.shape[:-1], 1))], -1) @ P.T
    with np.errstate(divide="ignore", invalid="ignore"):
        return x[..., :2] / x[..., 2:]


def _inside(boxes: np.ndarray, pixels: np.ndarray) -> np.ndarray:
    """(N, K) keypoints inside their (N, 4) TLBR box (bottom/right exclusive, centre pixels)."""
    top, left, bottom, right = (boxes[:, i, None].astype(float) for i in range(4))
    u, v = pixels[..., 0], pixels[..., 1]
    return (u >= left - 0.5) & (u <= right - 0.5) & (v >= top - 0.5) & (v <= bottom - 0.5)


@dataclass(frozen=True)
class ViewFigures:
    """One subject and camera: visible views, fraction of their keypoints inside the boxes,
    largest shift (px) the written dist makes at a keypoint and at the image edge (NaN if
    the image size is not recorded)."""

    n_views: int
    inside_fraction: float
    keypoint_shift_px: float
    edge_shift_px: float


def view_figures(labels: dict) -> dict[tuple[str, str], ViewFigures]:
    """{(subject, camera): ViewFigures} of an annotations dict, projected as the reader."""
    table, cams = labels["table"], labels["cameras"]
    sizes = labels.get("conversion", {}).get("image_size_px")
    out = {}
    for s, subject in enumerate(labels["subject_names"]):
        rows = table[table["subject_idx"] == s]
        for c, camera in enumerate(labels["camera_names"]):
            boxes = rows["bbox_by_camera_tlbr"][:, c]
            seen = boxes.any(axis=1)
            if not seen.any():
                continue
            K, dist = cams[s, c]["K"], cams[s, c]["dist"].astype(float)
            pixels = _pixels(cams[s, c], rows["keypoints"][seen].astype(float))
            edge = np.nan if sizes is None else image_distortion_px(K, dist, tuple(sizes[s, c]))
            out[subject, camera] = ViewFigures(
                n_views=int(seen.sum()),
                inside_fraction=float(_inside(boxes[seen], pixels).mean()),
                keypoint_shift_px=float(distortion_shift_px(K, dist, pixels.reshape(-1, 2)).max()),
                edge_shift_px=float(edge),
            )
    return out


def _judge_views(figures, settings: KinematicNetCheckSettings, errors, warnings) -> list[str]:
    """Report lines of view_figures; appends its errors and warnings."""
    lines = ["per subject and camera (pinhole projection, as the reader):"]
    for (subject, camera), f in figures.items():
        edge = "" if np.isnan(f.edge_shift_px) else f", {f.edge_shift_px:.1f} px at the image edge"
        lines.append(
            f"  {subject} {camera}: {f.n_views} views, keypoints inside boxes "
            f"{100 * f.inside_fraction:.2f} %, distortion left {f.keypoint_shift_px:.2f} px at "
            f"the keypoints{edge}"
        )
        if f.inside_fraction < settings.min_inside_fraction:
            errors.append(
                f"{subject} {camera}: only {100 * f.inside_fraction:.2f} % of keypoints inside "
                f"their boxes (limit {100 * settings.min_inside_fraction:.2f} %)"
            )
        bent = f"{subject} {camera}: the images keep lens distortion of up to "
        bent += f"{f.keypoint_shift_px:.1f} px at the keypoints"
        if f.keypoint_shift_px > settings.max_distortion_px:
            errors.append(
                f"{bent} (limit {settings.max_distortion_px:g} px) and the reader ignores "
                "dist: convert with --undistort"
            )
        elif f.keypoint_shift_px > _WARN_DISTORTION_PX:
            warnings.append(f"{bent}; convert with --undistort")
    return lines


def _keypoint_names(labels: dict) -> list[str]:
    keypoints = labels["table"]["keypoints"]
    return labels.get("keypoint_names") or [str(k) for k in range(keypoints.shape[1])]


def _missing_keypoints(labels: dict, errors) -> None:
    """An error naming the keypoints that are not finite in some sample (a model without
    them; to-kinematicnet refuses such a dataset, a table made otherwise may hold them)."""
    keypoints = labels["table"]["keypoints"]
    bad = ~np.isfinite(keypoints).all(axis=2)  # (N, K)
    if bad.any():
        names = [n for n, b in zip(_keypoint_names(labels), bad.any(axis=0), strict=True) if b]
        errors.append(
            f"keypoints {', '.join(names)} are not finite in {int(bad.any(axis=1).sum())} of "
            f"{len(keypoints)} samples: the reader needs all {keypoints.shape[1]} in every one"
        )


def _cuboid(labels: dict, half_side_mm: float, warnings) -> tuple[float, float, str]:
    keypoints = labels["table"]["keypoints"].astype(float)
    names = _keypoint_names(labels)
    offsets = np.abs(keypoints - keypoints[:, CUBOID_CENTRE_KEYPOINT : CUBOID_CENTRE_KEYPOINT + 1])
    # (N, K): the cuboid is axis-aligned in the lab; a keypoint that is not finite is an
    # error of its own (_missing_keypoints), not an offset
    per_joint = np.where(np.isfinite(offsets).all(axis=2), offsets.max(axis=2), 0.0)
    outside = (per_joint > half_side_mm).any(axis=1)
    fraction = float(outside.mean()) if len(outside) else 0.0
    n, k = np.unravel_index(np.argmax(per_joint), per_joint.shape) if per_joint.size else (0, 0)
    largest = float(per_joint[n, k]) if per_joint.size else 0.0
    line = (
        f"cuboid +-{half_side_mm:g} mm around keypoint {CUBOID_CENTRE_KEYPOINT} "
        f"({names[CUBOID_CENTRE_KEYPOINT]}): {100 * fraction:.2f} % of samples have a joint "
        f"outside; largest offset {largest:.0f} mm ({names[k]}, sample {n})"
    )
    if outside.any():
        warnings.append(
            f"{int(outside.sum())} of {len(outside)} samples have a joint outside the "
            f"+-{half_side_mm:g} mm cuboid around {names[CUBOID_CENTRE_KEYPOINT]} (largest "
            f"{largest:.0f} mm, {names[k]}): the volumetric model cannot place it"
        )
    return fraction, largest, line


def _subjects_and_splits(labels: dict, errors, warnings) -> tuple[dict, list[str]]:
    subjects = labels["subject_names"]
    unknown = [s for s in subjects if s not in REPOSITORY_SUBJECTS]
    lines = [
        f"subjects: {', '.join(subjects)}; the repository's split lists hold "
        f"{REPOSITORY_SUBJECTS[0]}..{REPOSITORY_SUBJECTS[-1]}"
    ]
    free = [s for s in REPOSITORY_SUBJECTS if s not in subjects]
    suggestion = ",".join(f"{old}={new}" for old, new in zip(unknown, free, strict=False))
    hint = f" (e.g. --subject-map {suggestion})" if len(free) >= len(unknown) else ""
    for name in unknown:
        errors.append(
            f"subject {name} is not in the repository's split lists: its samples are never "
            f"loaded; rename it{hint}"
        )
    counts = np.bincount(labels["table"]["subject_idx"], minlength=len(subjects))
    split_samples = {}
    for part, names in labels.get("split", {}).items():
        split_samples[part] = int(sum(counts[subjects.index(n)] for n in names if n in subjects))
        lines.append(f"split {part}: {split_samples[part]} samples ({', '.join(names) or '-'})")
        if not split_samples[part]:
            warnings.append(f"split {part} has no samples")
    return split_samples, lines


def _missing_images(out_dir: Path, labels: dict) -> int:
    table = labels["table"]
    subjects, cameras = labels["subject_names"], labels["camera_names"]
    actions = labels.get("action_names", [])
    missing = 0
    for row in table:
        for c in np.flatnonzero(row["bbox_by_camera_tlbr"].any(axis=1)):
            path = (
                out_dir / "images" / subjects[row["subject_idx"]] / actions[row["action_idx"]]
                / cameras[c] / f"{row['frame_idx']}.jpg"
            )  # fmt: skip
            missing += not path.is_file()
    return missing


def check_kinematicnet(
    out_dir: str | Path, settings: KinematicNetCheckSettings | None = None
) -> KinematicNetCheck:
    """Check a to-kinematicnet folder against what the training repository needs."""
    out_dir, settings = Path(out_dir), settings or KinematicNetCheckSettings()
    labels = load_annotations(out_dir)
    errors: list[str] = []
    warnings: list[str] = []
    conversion = labels.get("conversion", {})
    lines = [
        f"check-kinematicnet {out_dir}: {len(labels['subject_names'])} subjects, "
        f"{len(labels['camera_names'])} cameras, {len(labels['table'])} samples; frames "
        f"{'undistorted' if conversion.get('undistorted') else 'as recorded'}, rotations "
        f"{conversion.get('rotations', 'unknown')}"
    ]
    _missing_keypoints(labels, errors)
    figures = view_figures(labels)
    view_lines = _judge_views(figures, settings, errors, warnings)
    fraction, largest, cuboid_line = _cuboid(labels, settings.cuboid_half_side_mm, warnings)
    split_samples, split_lines = _subjects_and_splits(labels, errors, warnings)
    missing = _missing_images(out_dir, labels)
    if missing:
        errors.append(f"{missing} images of visible views are missing under {out_dir / 'images'}")
    return KinematicNetCheck(
        lines=tuple([*lines, *view_lines, cuboid_line, *split_lines]),
        errors=tuple(errors),
        warnings=tuple(warnings),
        inside_fraction={k: f.inside_fraction for k, f in figures.items()},
        outside_cuboid_fraction=fraction,
        largest_offset_mm=largest,
        distortion_px={k: f.keypoint_shift_px for k, f in figures.items()},
        split_samples=split_samples,
    )
