"""Video thumbnails of the 3D viewer: small JPEG frames of every camera, written as files in
the page's media folder (MEDIA_DIR) and named in the page by relative paths, so a page stays
small and its folder opens offline wherever it is copied.

Each thumbnail is a video frame with the solved keypoints of its own nearest mocap sample
projected and drawn on it (reprojection.draw_skeleton), so the picture and its overlay always
agree; the viewer shows, for the frame on screen, the thumbnail nearest in time. The number of
thumbnails per camera is set by a byte budget, measured on the first one encoded.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from roofing_pipeline.cameras import project_points
from roofing_pipeline.cameras.sync import VideoSync
from roofing_pipeline.cameras.video import VideoReader
from roofing_pipeline.errors import RoofingError
from roofing_pipeline.report.reprojection import (
    TrialVideos,
    camera_in_lab,
    chosen_frames,
    draw_skeleton,
    rig_and_sync,
)
from roofing_pipeline.report.trial_data import TrialData

BUDGET_BYTES = 1_500_000  # JPEG bytes of the thumbnails of all cameras together (files)
MEDIA_DIR = "report_media"  # beside report.html
WIDTH_PX = 256
JPEG_QUALITY = 65
MAX_PER_CAMERA = 1000


@dataclass(frozen=True)
class CameraThumbnails:
    """One camera's thumbnails: video frame, mocap sample and JPEG bytes of each."""

    camera: str
    video_frames: tuple[int, ...]
    samples: tuple[int, ...]
    jpegs: tuple[bytes, ...]


@dataclass(frozen=True)
class VideoThumbnails:
    """Thumbnails of every camera that could be read, and a note per one that could not."""

    cameras: tuple[CameraThumbnails, ...]
    notes: tuple[str, ...]

    def files(self) -> dict[str, bytes]:
        """The thumbnails by path relative to the page: MEDIA_DIR/c<camera index>/<k>.jpg
        (the index, not the camera's name: a name is no file name)."""
        return {
            _path(i, k): jpeg
            for i, cam in enumerate(self.cameras)
            for k, jpeg in enumerate(cam.jpegs)
        }

    def payload(self, viewer_samples: np.ndarray) -> dict:
        """For viewer.js: per camera its images' paths and, per viewer frame, the nearest."""
        out = {}
        for i, cam in enumerate(self.cameras):
            samples = np.asarray(cam.samples)
            nearest = np.abs(viewer_samples[:, None] - samples[None, :]).argmin(axis=1)
            out[cam.camera] = {
                "images": [_path(i, k) for k in range(len(cam.jpegs))],
                "video_frames": list(cam.video_frames),
                "samples": list(cam.samples),
                "nearest": nearest.tolist(),
            }
        return {"cameras": out, "notes": list(self.notes)}

    def note(self) -> str:
        counts = ", ".join(f"{c.camera} {len(c.samples)}" for c in self.cameras)
        text = (f"Video: thumbnails per camera ({counts}), the nearest in time shown; the "
                "keypoints drawn on each are those of its own nearest mocap sample.")  # fmt: skip
        return " ".join((text, *self.notes))


def _path(camera_index: int, k: int) -> str:
    return f"{MEDIA_DIR}/c{camera_index}/{k:05d}.jpg"


def _encode(image: np.ndarray, width_px: int) -> bytes:
    height = round(image.shape[0] * width_px / image.shape[1])
    small = cv2.resize(image, (width_px, height), interpolation=cv2.INTER_AREA)
    ok, jpeg = cv2.imencode(".jpg", small, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
    if not ok:
        raise RuntimeError("OpenCV could not encode a JPEG")
    return jpeg.tobytes()


def _thumbnail(reader, camera, trial: TrialData, sync: VideoSync, frame: int) -> tuple[int, bytes]:
    sample = int(sync.nearest_mocap_sample(frame))
    image = reader.read(frame).copy()
    px = project_points(camera, trial.keypoints_lab_m[sample]).points_px
    draw_skeleton(image, px, trial.keypoint_names)
    return sample, _encode(image, WIDTH_PX)


def _camera(camera, path: Path, trial: TrialData, sync: VideoSync, budget: int):
    with VideoReader(path) as reader:
        every = chosen_frames(sync, trial, len(reader), MAX_PER_CAMERA)
        if not len(every):
            return None
        first = _thumbnail(reader, camera, trial, sync, int(every[0]))
        count = int(np.clip(budget // max(len(first[1]), 1), 1, len(every)))
        picks = every[np.unique(np.linspace(0, len(every) - 1, count).round().astype(int))]
        made = [first] + [_thumbnail(reader, camera, trial, sync, int(i)) for i in picks[1:]]
    return CameraThumbnails(camera.name, tuple(int(i) for i in picks),
                            tuple(s for s, _ in made), tuple(b for _, b in made))  # fmt: skip


def video_thumbnails(
    videos: TrialVideos, trial: TrialData, *, budget_bytes: int = BUDGET_BYTES
) -> VideoThumbnails:
    """Thumbnails of every video of the trial, the budget (JPEG bytes) shared evenly."""
    try:
        rig, sync = rig_and_sync(videos, trial)
    except RoofingError as exc:
        return VideoThumbnails((), (str(exc),))
    cameras, notes = [], []
    share = budget_bytes // max(len(videos.videos), 1)
    for name, path in videos.videos.items():
        try:
            found = _camera(camera_in_lab(rig, name, trial), Path(path), trial, sync, share)
        except RoofingError as exc:
            notes.append(f"camera {name}: {exc}")
            continue
        if found is None:
            notes.append(f"camera {name}: no video frame has a solved mocap sample")
        else:
            cameras.append(found)
    return VideoThumbnails(tuple(cameras), tuple(notes))
