"""Convert a dataset HDF5 into what the KinematicNet training repository reads today.

OUT_DIR/annotations.npy: np.save of a dict (np.load(..., allow_pickle=True).item()) with
subject_names, camera_names, action_names (= trial names), cameras (S, C) structured
(R 3x3, t (3,) mm, K 3x3 full frame px, dist (5,)), table (N,) structured (subject_idx,
action_idx, frame_idx int32; keypoints (14, 3) mm lab; translations (3,) mm = pelvis;
rotations (14, 3) ZXY degrees stored (z, x, y); bbox_by_camera_tlbr (C, 4) int32), plus
split ({part: subject names}), keypoint_names and conversion (how the files were made),
which the reader ignores.
OUT_DIR/images/<subject>/<action>/<camera>/<frame_idx>.jpg, one per visible view:
- frames="full": the full video frames (read again from the videos named in the file's
  provenance, checked by sha256). This is what the reader's default (crop: true) expects:
  it crops with bbox_by_camera_tlbr and updates the full-frame K itself. By default the
  frames are undistorted (kinematicnet_views: K kept, dist written as zeros, boxes of the
  pinhole projection), as the reader projects with a pinhole model.
- frames="crops": the stored P x P crops, without decoding any video. The reader must then
  run with crop: false, and its projection matrices use the full-frame K of `cameras` (one
  set per subject, it cannot hold per-sample crop K): wrong for the crops, which also keep
  the lens distortion (dist is written). A warning says so.
KinematicNet keeps one camera set per subject: the subject's first recording's; a later
recording with another calibration is warned about.
"""

from __future__ import annotations

import json
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

import cv2
import h5py
import numpy as np
from tqdm import tqdm

from roofing_pipeline.atomic import atomic_dir
from roofing_pipeline.dataset.frames import frames_at
from roofing_pipeline.dataset.h5_writer import keypoints_present
from roofing_pipeline.dataset.kinematicnet_labels import label_rotations, mapped_subjects
from roofing_pipeline.dataset.kinematicnet_views import (
    image_distortion_px,
    max_distortion_coefficient,
    pinhole_views,
    recording_cameras,
    undistorter,
)
from roofing_pipeline.dataset.layout import validate_h5
from roofing_pipeline.errors import ConfigError, InputFileError
from roofing_pipeline.names import inside
from roofing_pipeline.provenance import sha256_file

CAMERA_DTYPE = np.dtype(
    [("R", np.float32, (3, 3)), ("t", np.float32, (3,)), ("K", np.float32, (3, 3)),
     ("dist", np.float32, 5)]
)  # fmt: skip
FRAME_MODES = ("full", "crops")
_OUTPUTS = {"annotations.npy", "images"}
_M_TO_MM = 1000.0
_READ_ROWS = 512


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
class KinematicNetSummary:
    """What a conversion wrote.

    undistorted: frames written undistorted (dist zeros); views_dropped: visible views of
    the dataset left out because their keypoints leave the undistorted image.
    """

    out_dir: Path
    frames: str
    n_samples: int
    n_images: int
    seconds: float
    undistorted: bool = False
    rotations: str = "seed"
    views_dropped: int = 0


@dataclass(frozen=True)
class _Views:
    """Per sample and camera: the box to write and whether an image is written."""

    bbox_tlbr_px: np.ndarray
    visible: np.ndarray


def _names(h5: h5py.File, key: str) -> list[str]:
    names = list(h5[key].asstr()[()])
    for name in names:
        if name in ("", ".", "..") or any(c in name for c in "/\\\0"):
            raise ConfigError(f"{h5.filename}: {key} entry {name!r} cannot name a folder")
    return names


def _subject_cameras(h5: h5py.File, subjects: list[str], *, undistorted: bool) -> np.ndarray:
    """(S, C) CAMERA_DTYPE from each subject's first recording; warns on differing ones.
    Undistorted frames get dist = 0 (K is kept, see kinematicnet_views)."""
    trials = _names(h5, "trial_names")
    rec = h5["recordings"]
    cams = {k: rec[f"cameras/{k}"][()] for k in ("K_px", "distortion", "R_cam_world")}
    cams["t_mm"] = rec["cameras/t_cam_world_m"][()] * _M_TO_MM
    out = np.zeros((len(subjects), len(h5["camera_names"])), CAMERA_DTYPE)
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


def _pinhole_views(h5: h5py.File) -> _Views:
    """Boxes and visibility of every sample on the undistorted frames."""
    samples, rec = h5["samples"], h5["recordings"]
    settings = json.loads(h5.attrs["settings"])
    boxes = np.zeros(samples["bbox_tlbr_px"].shape, np.int32)
    visible = np.zeros(samples["visible"].shape, bool)
    for r in range(rec["subject_idx"].shape[0]):
        rows = slice(
            int(rec["sample_start"][r]), int(rec["sample_start"][r] + rec["sample_count"][r])
        )
        views = pinhole_views(
            recording_cameras(h5, r),
            samples["keypoints_lab_m"][rows],
            samples["visible"][rows],
            margin_px=float(settings["bbox_margin_px"]),
            min_keypoints_in_image=int(settings["min_keypoints_in_image"]),
        )
        boxes[rows], visible[rows] = views.bbox_tlbr_px, views.visible
    return _Views(boxes, visible)


def _table(h5: h5py.File, views: _Views, *, rotations: str) -> np.ndarray:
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


def _stored_views(h5: h5py.File) -> _Views:
    return _Views(h5["samples/bbox_tlbr_px"][()], h5["samples/visible"][()].astype(bool))


def annotations(
    h5: h5py.File,
    *,
    undistorted: bool = False,
    rotations: str = "seed",
    subject_map: dict[str, str] | None = None,
    views: _Views | None = None,
) -> dict:
    """The annotations.npy dict of an open dataset file (see the module docstring).

    views: boxes to write (default: the stored ones); undistorted: write dist as zeros.
    """
    subjects = mapped_subjects(_names(h5, "subject_names"), subject_map)
    renamed = dict(zip(_names(h5, "subject_names"), subjects, strict=True))
    split = {part: [renamed[n] for n in ds.asstr()[()]] for part, ds in h5["split"].items()}
    sizes = h5["recordings/cameras/image_size_px"][()]
    first = {int(s): r for r, s in reversed(list(enumerate(h5["recordings/subject_idx"][()])))}
    return {
        "subject_names": subjects,
        "camera_names": _names(h5, "camera_names"),
        "action_names": _names(h5, "trial_names"),
        "cameras": _subject_cameras(h5, subjects, undistorted=undistorted),
        "table": _table(h5, views or _stored_views(h5), rotations=rotations),
        "split": split,
        "keypoint_names": list(h5["keypoint_names"].asstr()[()]),
        "conversion": {
            "undistorted": undistorted,
            "rotations": rotations,
            "subject_map": dict(subject_map or {}),
            # (S, C, 2) (width, height) px of each subject's cameras (first recording).
            "image_size_px": np.array([sizes[first[s]] for s in range(len(subjects))]),
        },
    }


def _image_paths(h5: h5py.File, images: Path, subjects: list[str]):
    """Make every image folder; return (subject, trial, camera, frame) indices -> jpg path."""
    a_names, c_names = _names(h5, "trial_names"), _names(h5, "camera_names")
    rec = h5["recordings"]
    for s, a in zip(rec["subject_idx"][()], rec["trial_idx"][()], strict=True):
        for c in c_names:  # names from a file: never a folder outside `images`
            inside(images, subjects[s], a_names[a], c).mkdir(parents=True, exist_ok=True)

    def path(subject: int, trial: int, camera: int, frame: int) -> Path:
        return images / subjects[subject] / a_names[trial] / c_names[camera] / f"{frame}.jpg"

    return path


def _write_crops(h5: h5py.File, images: Path, subjects: list[str], *, progress: bool) -> int:
    """Write every visible view's stored crop; returns the number of images."""
    path = _image_paths(h5, images, subjects)
    samples, mode = h5["samples"], h5.attrs["crops"]
    quality = int(json.loads(h5.attrs["settings"])["jpeg_quality"])
    n, written = samples["frame_idx"].shape[0], 0
    for i0 in tqdm(range(0, n, _READ_ROWS), desc="crops", disable=not progress):
        rows = slice(i0, min(i0 + _READ_ROWS, n))
        crops = h5[f"crops/{mode}"][rows]
        visible = samples["visible"][rows]
        ids = [samples[k][rows] for k in ("subject_idx", "trial_idx", "frame_idx")]
        for i, (s, a, f) in enumerate(zip(*ids, strict=True)):
            for c in np.flatnonzero(visible[i]):
                data = crops[i, c]
                if mode == "raw":
                    data = cv2.imencode(".jpg", data, [cv2.IMWRITE_JPEG_QUALITY, quality])[1]
                path(s, a, c, f).write_bytes(np.asarray(data, np.uint8).tobytes())
                written += 1
    return written


def _video_of(h5: h5py.File, recording: int, camera: str) -> Path:
    """The recording's video of `camera`, checked against the sha256 stored at export."""
    entry = json.loads(h5["recordings/provenance_json"][recording])["videos"][camera]
    video = Path(entry["path"])
    if not video.is_file():
        raise InputFileError(video, f"video of {h5.filename} recording {recording} is missing")
    if sha256_file(video) != entry["sha256"]:
        raise InputFileError(video, f"sha256 differs from the one {h5.filename} recorded")
    return video


def _write_full(
    h5: h5py.File,
    images: Path,
    subjects: list[str],
    visible_views: np.ndarray,
    *,
    undistort: bool,
    progress: bool,
) -> int:
    """Decode the videos again and write the full frame of every view in visible_views
    (N, C) as JPEG, undistorted if asked (one map per recording and camera)."""
    path = _image_paths(h5, images, subjects)
    samples, rec = h5["samples"], h5["recordings"]
    quality = int(json.loads(h5.attrs["settings"])["jpeg_quality"])
    cameras = _names(h5, "camera_names")
    written = 0
    for r in tqdm(range(rec["subject_idx"].shape[0]), desc="videos", disable=not progress):
        start, count = int(rec["sample_start"][r]), int(rec["sample_count"][r])
        s, a = int(rec["subject_idx"][r]), int(rec["trial_idx"][r])
        frames = samples["frame_idx"][start : start + count]
        visible = visible_views[start : start + count]
        rig = recording_cameras(h5, r)
        for c, name in enumerate(cameras):
            wanted = frames[visible[:, c]]
            w, h = rig[c].image_size_px
            remap = undistorter(rig[c]) if undistort and len(wanted) else None
            for f, image in zip(wanted, frames_at(_video_of(h5, r, name), wanted), strict=True):
                if image.shape[:2] != (h, w):
                    raise InputFileError(path(s, a, c, f), f"video frame is not {w}x{h} px")
                if remap is not None:
                    image = remap(image)
                data = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, quality])[1]
                path(s, a, c, f).write_bytes(data.tobytes())
                written += 1
    return written


def _check_every_keypoint(dataset_path: Path) -> None:
    """InputFileError naming the keypoints the dataset's model lacks: the reader's table,
    loss and cuboid take all 14 in every sample."""
    with h5py.File(dataset_path, "r") as h5:
        names = _names(h5, "keypoint_names")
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


def to_kinematicnet(
    dataset_path: str | Path,
    out_dir: str | Path,
    *,
    frames: str = "full",
    undistort: bool = True,
    rotations: str = "seed",
    subject_map: dict[str, str] | None = None,
    progress: bool = True,
) -> KinematicNetSummary:
    """Write annotations.npy and images/ for KinematicNet into out_dir (replaced atomically).

    frames: "full" (video frames, for the reader's default crop: true) or "crops" (the stored
    crops; needs crop: false and gives it full-frame K, see the module docstring).
    undistort: full frames undistorted for the reader's pinhole model (ignored for crops).
    rotations: "seed" (ankles and wrists identity, as the original data) or "full".
    subject_map: {dataset name: name to write}, e.g. {"S1": "S04"}.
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
        if frames == "crops":
            warnings.warn(
                "images are the stored crops: run KinematicNet with crop: false; its cameras "
                "keep full-frame K, so projections do not match the crops (which keep the "
                "lens distortion)",
                stacklevel=2,
            )
        elif not undistort:
            _warn_distorted(h5)
        views = _pinhole_views(h5) if undistort else _stored_views(h5)
        labels = annotations(
            h5, undistorted=undistort, rotations=rotations, subject_map=subject_map, views=views
        )
        with atomic_dir(out_dir) as tmp:
            np.save(tmp / "annotations.npy", np.array(labels, dtype=object), allow_pickle=True)
            subjects = labels["subject_names"]
            if frames == "full":
                n_images = _write_full(
                    h5, tmp / "images", subjects, views.visible, undistort=undistort,
                    progress=progress,
                )  # fmt: skip
            else:
                n_images = _write_crops(h5, tmp / "images", subjects, progress=progress)
        dropped = int(h5["samples/visible"][()].sum() - views.visible.sum())
    return KinematicNetSummary(
        out_dir, frames, len(labels["table"]), n_images, time.perf_counter() - t0,
        undistorted=undistort, rotations=rotations, views_dropped=dropped,
    )  # fmt: skip
