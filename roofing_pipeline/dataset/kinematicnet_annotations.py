"""annotations.npy of a KinematicNet conversion: the dict the repository's dataset class reads.

np.save of a dict (np.load(..., allow_pickle=True).item()) with subject_names (ours, then the
placeholders its constructor looks up: kinematicnet_subjects), camera_names, action_names
(= trial names), cameras (S, C) CAMERA_DTYPE (R 3x3, t (3,) mm, K 3x3 full frame px, dist (5,);
NaN for a placeholder, which has no samples), table (N,) table_dtype (subject_idx, action_idx,
frame_idx int32; keypoints (14, 3) mm; translations (3,) mm = pelvis; rotations (14, 3) ZXY
degrees stored (z, x, y); bbox_by_camera_tlbr (C, 4) int32), and what the reader ignores:
split ({part: written names}), keypoint_names and conversion (how the files were made).

Millimetres and degrees are converted here only. Positions keep the lab's axes; their origin is
moved to conversion['origin_lab_mm'] (lab = written + origin_lab_mm; cameras' t follow), by
default the centre of the samples' extent, as the repository's local/ configs centre the
model's cuboid on the origin. Samples without a visible view are left out (its collate stacks
no image for them).
"""

from __future__ import annotations

import json
import warnings
from dataclasses import dataclass

import h5py
import numpy as np

from roofing_pipeline.dataset.kinematicnet_images import names_of
from roofing_pipeline.dataset.kinematicnet_labels import label_rotations
from roofing_pipeline.dataset.kinematicnet_subjects import SubjectPlan
from roofing_pipeline.dataset.kinematicnet_views import pinhole_views, recording_cameras
from roofing_pipeline.errors import ConfigError

CAMERA_DTYPE = np.dtype(
    [("R", np.float32, (3, 3)), ("t", np.float32, (3,)), ("K", np.float32, (3, 3)),
     ("dist", np.float32, 5)]
)  # fmt: skip
ORIGINS = ("centre", "lab")
_M_TO_MM = 1000.0


def table_dtype(n_cameras: int) -> np.dtype:
    """dtype of annotations['table'] for n_cameras cameras."""
    return np.dtype(
        [
            ("subject_idx", np.int32),
            ("action_idx", np.int32),
            ("frame_idx", np.int32),
            ("keypoints", np.float32, (14, 3)),
            ("translations", np.float32, (3,)),
            ("rotations", np.float32, (14, 3)),
            ("bbox_by_camera_tlbr", np.int32, (n_cameras, 4)),
        ]
    )


@dataclass(frozen=True)
class Views:
    """Per sample and camera (N, C): the box to write and whether an image is written."""

    bbox_tlbr_px: np.ndarray
    visible: np.ndarray


def stored_views(h5: h5py.File) -> Views:
    """The dataset's own boxes and visibility (recorded, distorted frames)."""
    return Views(h5["samples/bbox_tlbr_px"][()], h5["samples/visible"][()].astype(bool))


def pinhole_dataset_views(h5: h5py.File) -> Views:
    """Boxes and visibility of every sample on the undistorted frames."""
    samples, rec = h5["samples"], h5["recordings"]
    settings = json.loads(h5.attrs["settings"])
    boxes = np.zeros(samples["bbox_tlbr_px"].shape, np.int32)
    visible = np.zeros(samples["visible"].shape, bool)
    for r in range(rec["subject_idx"].shape[0]):
        start = int(rec["sample_start"][r])
        rows = slice(start, start + int(rec["sample_count"][r]))
        views = pinhole_views(
            recording_cameras(h5, r),
            samples["keypoints_lab_m"][rows],
            samples["visible"][rows],
            margin_px=float(settings["bbox_margin_px"]),
            min_keypoints_in_image=int(settings["min_keypoints_in_image"]),
        )
        boxes[rows], visible[rows] = views.bbox_tlbr_px, views.visible
    return Views(boxes, visible)


def _subject_cameras(h5: h5py.File, names: list[str], *, undistorted: bool) -> np.ndarray:
    """(S, C) CAMERA_DTYPE (t in mm, lab origin) from each subject's first recording, NaN for
    subjects without one (the placeholders); warns on a later recording's other calibration.
    Undistorted frames get dist = 0 (K is kept, see kinematicnet_views)."""
    trials, subjects = names_of(h5, "trial_names"), names_of(h5, "subject_names")
    rec = h5["recordings"]
    cams = {k: rec[f"cameras/{k}"][()] for k in ("K_px", "distortion", "R_cam_world")}
    cams["t_mm"] = rec["cameras/t_cam_world_m"][()] * _M_TO_MM
    out = np.full((len(names), len(h5["camera_names"])), np.nan, CAMERA_DTYPE)
    first: dict[int, int] = {}
    for r, (s, a) in enumerate(zip(rec["subject_idx"][()], rec["trial_idx"][()], strict=True)):
        if s not in first:
            first[s] = r
            out[s]["R"], out[s]["t"] = cams["R_cam_world"][r], cams["t_mm"][r]
            out[s]["K"] = cams["K_px"][r]
            out[s]["dist"] = 0.0 if undistorted else cams["distortion"][r]
        elif not all(np.allclose(v[r], v[first[s]], rtol=0, atol=1e-9) for v in cams.values()):
            a0 = trials[rec["trial_idx"][first[s]]]
            warnings.warn(
                f"subject {subjects[s]}: trial {trials[a]} has another calibration than trial "
                f"{a0}; annotations.npy keeps {a0}'s (one camera set per subject)",
                stacklevel=3,
            )
    return out


def _table(h5: h5py.File, views: Views, *, rotations: str) -> np.ndarray:
    """The table of every sample (lab origin), in the dataset's order."""
    samples = h5["samples"]
    n, n_cameras = samples["bbox_tlbr_px"].shape[:2]
    table = np.empty(n, table_dtype(n_cameras))
    table["subject_idx"] = samples["subject_idx"][()]
    table["action_idx"] = samples["trial_idx"][()]
    table["frame_idx"] = samples["frame_idx"][()]
    table["keypoints"] = samples["keypoints_lab_m"][()] * _M_TO_MM
    table["translations"] = samples["pelvis_translation_lab_m"][()] * _M_TO_MM
    keypoint_names = list(h5["keypoint_names"].asstr()[()])
    table["rotations"] = label_rotations(
        samples["rotations/zxy_deg"][()], keypoint_names, mode=rotations
    )
    table["bbox_by_camera_tlbr"] = views.bbox_tlbr_px
    return table


def origin_lab_mm(keypoints_mm: np.ndarray, *, origin: str) -> np.ndarray:
    """(3,) the written frame's origin in the lab (mm, whole millimetres): the centre of the
    samples' extent per lab axis ("centre"), or the lab's own ("lab")."""
    if origin not in ORIGINS:
        raise ConfigError(f"origin must be one of {ORIGINS}, got {origin!r}")
    finite = np.asarray(keypoints_mm, np.float64).reshape(-1, 3)
    finite = finite[np.isfinite(finite).all(axis=1)]
    if origin == "lab" or not len(finite):
        return np.zeros(3)
    return np.round((finite.min(axis=0) + finite.max(axis=0)) / 2.0)


def _move_origin(table: np.ndarray, cameras: np.ndarray, origin_mm: np.ndarray) -> None:
    """Express positions from origin_mm (in place): p' = p - o; x_cam = R p + t = R p' + t',
    t' = t + R o."""
    table["keypoints"] -= origin_mm.astype(np.float32)
    table["translations"] -= origin_mm.astype(np.float32)
    R = cameras["R"].astype(np.float64)
    cameras["t"] = cameras["t"].astype(np.float64) + R @ origin_mm


def annotations(
    h5: h5py.File,
    plan: SubjectPlan,
    *,
    undistorted: bool = False,
    rotations: str = "seed",
    origin: str = "centre",
    views: Views | None = None,
) -> dict:
    """The annotations.npy dict of an open dataset file (see the module docstring).

    plan: written subject names; views: boxes to write (default: the stored ones);
    undistorted: write dist as zeros.
    """
    names = plan.subject_names
    renamed = plan.mapping
    split = {part: [renamed[n] for n in ds.asstr()[()]] for part, ds in h5["split"].items()}
    views = views or stored_views(h5)
    kept = views.visible.any(axis=1)
    table = _table(h5, views, rotations=rotations)[kept]
    cameras = _subject_cameras(h5, names, undistorted=undistorted)
    centre = origin_lab_mm(table["keypoints"], origin=origin)
    _move_origin(table, cameras, centre)
    sizes = h5["recordings/cameras/image_size_px"][()]
    image_size = np.zeros((len(names), *sizes.shape[1:]), sizes.dtype)
    for r, s in reversed(list(enumerate(h5["recordings/subject_idx"][()]))):
        image_size[s] = sizes[r]  # (width, height) px of the subject's first recording
    return {
        "subject_names": names,
        "camera_names": names_of(h5, "camera_names"),
        "action_names": names_of(h5, "trial_names"),
        "cameras": cameras,
        "table": table,
        "split": split,
        "keypoint_names": list(h5["keypoint_names"].asstr()[()]),
        "conversion": {
            "undistorted": undistorted,
            "rotations": rotations,
            "subject_map": dict(plan.mapping),
            "placeholder_subjects": list(plan.placeholders),
            "origin_lab_mm": centre,
            "samples_without_view": int((~kept).sum()),
            "image_size_px": image_size,
        },
    }
