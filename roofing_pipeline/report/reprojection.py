"""Reprojection check: solved keypoints and skeleton drawn over a few frames of each video.

For each chosen video frame, the keypoints of the nearest mocap sample (cameras.sync) are
projected with the calibration (cameras.project_points) and drawn with OpenCV; the true 2D
keypoints of a synthetic trial, when known, are drawn as white crosses.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from roofing_pipeline.cameras import project_points, read_rig
from roofing_pipeline.cameras.rig import Camera, CameraRig
from roofing_pipeline.cameras.sync import VideoSync, frames_with_mocap
from roofing_pipeline.cameras.video import VideoReader
from roofing_pipeline.dataset.inputs import cameras_in_lab
from roofing_pipeline.errors import RoofingError
from roofing_pipeline.report.references import TruthData
from roofing_pipeline.report.trial_data import TrialData

SKELETON = (
    ("pelvis", "r_hip"), ("r_hip", "r_knee"), ("r_knee", "r_ankle"),
    ("pelvis", "l_hip"), ("l_hip", "l_knee"), ("l_knee", "l_ankle"),
    ("pelvis", "back"), ("back", "r_shoulder"), ("r_shoulder", "r_elbow"),
    ("r_elbow", "r_wrist"), ("back", "l_shoulder"), ("l_shoulder", "l_elbow"),
    ("l_elbow", "l_wrist"),
)  # fmt: skip
# Overlay colours (BGR), chosen to stand out on video: right yellow, left cyan, trunk magenta.
SIDE_BGR = {"r": (0, 220, 255), "l": (255, 255, 0), "": (255, 0, 255)}
JPEG_QUALITY = 85


@dataclass(frozen=True)
class TrialVideos:
    """A trial's videos and how they line up with the mocap.

    calibration: camera rig file (any format cameras.read_rig reads); videos: camera name ->
    video file; sync_offset_s: time of video frame 0 on the mocap clock (s); rate_ratio: mocap
    samples per video frame.
    """

    calibration: Path
    videos: Mapping[str, Path] = field(default_factory=dict)
    sync_offset_s: float = 0.0
    rate_ratio: float = 1.0


@dataclass(frozen=True)
class ReprojectionView:
    """One drawn frame: PNG bytes, which video frame and mocap sample, keypoints drawn."""

    camera: str
    video_frame: int
    mocap_sample: int
    time_s: float
    jpeg: bytes
    keypoints_drawn: int


@dataclass(frozen=True)
class Reprojection:
    """The drawn frames, and one note per camera (or file) that could not be shown."""

    views: tuple[ReprojectionView, ...]
    notes: tuple[str, ...]


def _side(name: str) -> str:
    return name.split("_")[0] if name[:2] in ("r_", "l_") else ""


def _pixel(point: np.ndarray) -> tuple[int, int]:
    return round(float(point[0])), round(float(point[1]))


def draw_skeleton(image: np.ndarray, points_px: np.ndarray, names) -> int:
    """Draw keypoints (K, 2 pixels, NaN = not drawn) and bones in place; returns points drawn."""
    index = {n: k for k, n in enumerate(names)}
    size = max(2, round(image.shape[1] / 400))
    ok = np.isfinite(points_px).all(axis=1)
    for a, b in SKELETON:
        ia, ib = index.get(a), index.get(b)
        if ia is None or ib is None or not (ok[ia] and ok[ib]):
            continue
        p, q = (_pixel(points_px[i]) for i in (ia, ib))
        cv2.line(image, p, q, SIDE_BGR[_side(b)], size, cv2.LINE_AA)
    for k, name in enumerate(names):
        if ok[k]:
            centre = _pixel(points_px[k])
            cv2.circle(image, centre, size + 2, SIDE_BGR[_side(name)], -1, cv2.LINE_AA)
            cv2.circle(image, centre, size + 2, (0, 0, 0), 1, cv2.LINE_AA)
    return int(ok.sum())


def draw_crosses(image: np.ndarray, points_px: np.ndarray) -> None:
    """White crosses with a black outline at the finite (K, 2) pixels, in place."""
    size = max(4, round(image.shape[1] / 150))
    for p in points_px[np.isfinite(points_px).all(axis=1)]:
        centre = _pixel(p)
        for colour, width in (((0, 0, 0), 4), ((255, 255, 255), 2)):
            cv2.drawMarker(image, centre, colour, cv2.MARKER_CROSS, size, width)


def chosen_frames(sync: VideoSync, trial: TrialData, n_video: int, count: int) -> np.ndarray:
    """`count` video frames spread over the video, each with a solved nearest mocap sample."""
    frames = frames_with_mocap(sync, n_video_frames=n_video, n_mocap_samples=trial.n_frames)
    frames = frames[trial.solved[sync.nearest_mocap_sample(frames)]]
    if len(frames) == 0:
        return frames
    picks = ((np.arange(count) + 0.5) / count * len(frames)).astype(int)
    return np.unique(frames[np.minimum(picks, len(frames) - 1)])


def _encode(image: np.ndarray, width_px: int) -> bytes:
    if image.shape[1] > width_px:
        height = round(image.shape[0] * width_px / image.shape[1])
        image = cv2.resize(image, (width_px, height), interpolation=cv2.INTER_AREA)
    # JPEG: a video frame holds camera noise PNG cannot compress (3x the bytes, measured)
    ok, jpeg = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
    if not ok:
        raise RuntimeError("OpenCV could not encode a JPEG")
    return jpeg.tobytes()


def _camera_views(
    camera: Camera, path: Path, trial: TrialData, sync: VideoSync, truth_px, *, count, width_px
) -> list[ReprojectionView]:
    views = []
    with VideoReader(path) as reader:
        for i in chosen_frames(sync, trial, len(reader), count):
            sample = int(sync.nearest_mocap_sample(i))
            image = reader.read(int(i)).copy()
            px = project_points(camera, trial.keypoints_lab_m[sample]).points_px
            drawn = draw_skeleton(image, px, trial.keypoint_names)
            if truth_px is not None and i < len(truth_px):
                draw_crosses(image, truth_px[i])
            jpeg = _encode(image, width_px)
            views.append(ReprojectionView(camera.name, int(i), sample,
                                          float(trial.time_s[sample]), jpeg, drawn))  # fmt: skip
    return views


def rig_and_sync(videos: TrialVideos, trial: TrialData) -> tuple[CameraRig, VideoSync]:
    """The trial's camera rig and its video-mocap sync (RoofingError if unreadable)."""
    rig = read_rig(videos.calibration)
    return rig, VideoSync(videos.sync_offset_s, trial.rate_hz, videos.rate_ratio)


def camera_in_lab(rig: CameraRig, name: str, trial: TrialData) -> Camera:
    """Camera `name` of the rig, seeing the trial's lab frame: a Y-up lab's calibration sees
    the lab-frame keypoints once turned as its markers were (ik.h5's R_lab_file)."""
    R_lab_file = np.asarray(trial.attrs.get("R_lab_file", np.eye(3)), dtype=np.float64)
    (camera,) = cameras_in_lab((rig.camera(name),), R_lab_file)
    return camera


def reprojection_views(
    videos: TrialVideos,
    trial: TrialData,
    *,
    truth: TruthData | None = None,
    frames_per_camera: int = 3,
    width_px: int = 480,
) -> Reprojection:
    """Draw the trial's keypoints over `frames_per_camera` frames of every video."""
    try:
        rig, sync = rig_and_sync(videos, trial)
    except RoofingError as exc:
        return Reprojection((), (str(exc),))
    views: list[ReprojectionView] = []
    notes: list[str] = []
    for name, path in videos.videos.items():
        truth_px = truth.video.keypoints_px.get(name) if truth and truth.video else None
        try:
            camera = camera_in_lab(rig, name, trial)
            found = _camera_views(camera, Path(path), trial, sync, truth_px,
                                  count=frames_per_camera, width_px=width_px)  # fmt: skip
        except RoofingError as exc:
            notes.append(f"camera {name}: {exc}")
            continue
        if not found:
            notes.append(f"camera {name}: no video frame has a solved mocap sample")
        views += found
    return Reprojection(tuple(views), tuple(notes))
