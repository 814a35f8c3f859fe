"""The images/ folder of a KinematicNet conversion: images/<subject>/<action>/<camera>/<frame>.jpg.

One JPEG per visible view: the stored crops as they are (frames="crops"), or the full video
frames decoded again from the videos the dataset's provenance names, each checked against its
recorded sha256, undistorted on request (kinematicnet_views). Subject folders take the written
names (kinematicnet_subjects).
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import h5py
import numpy as np
from tqdm import tqdm

from roofing_pipeline.dataset.frames import frames_at
from roofing_pipeline.dataset.kinematicnet_views import recording_cameras, undistorter
from roofing_pipeline.errors import ConfigError, InputFileError
from roofing_pipeline.names import inside
from roofing_pipeline.provenance import sha256_file

_READ_ROWS = 512


def names_of(h5: h5py.File, key: str) -> list[str]:
    """The names of dataset `key`, refused (naming the file) if one cannot name a folder."""
    names = list(h5[key].asstr()[()])
    for name in names:
        if name in ("", ".", "..") or any(c in name for c in "/\\\0"):
            raise ConfigError(f"{h5.filename}: {key} entry {name!r} cannot name a folder")
    return names


def _image_paths(h5: h5py.File, images: Path, subjects: list[str]):
    """Make every image folder; return (subject, trial, camera, frame) indices -> jpg path."""
    a_names, c_names = names_of(h5, "trial_names"), names_of(h5, "camera_names")
    rec = h5["recordings"]
    for s, a in zip(rec["subject_idx"][()], rec["trial_idx"][()], strict=True):
        for c in c_names:  # names from a file: never a folder outside `images`
            inside(images, subjects[s], a_names[a], c).mkdir(parents=True, exist_ok=True)

    def path(subject: int, trial: int, camera: int, frame: int) -> Path:
        return images / subjects[subject] / a_names[trial] / c_names[camera] / f"{frame}.jpg"

    return path


def write_crops(h5: h5py.File, images: Path, subjects: list[str], *, progress: bool) -> int:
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


def write_full(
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
    cameras = names_of(h5, "camera_names")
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
