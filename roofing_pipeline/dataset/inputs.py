"""Inputs of one trial's export, read and checked: the ik.h5 outputs, the rig and the videos.

Every problem raises an error naming the file: a calibration lacking a camera of the
videos, a video whose size differs from its calibration, a video too short for the trial.
"""

from __future__ import annotations

import json
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np

from roofing_pipeline.cameras.io import read_rig
from roofing_pipeline.cameras.rig import Camera
from roofing_pipeline.cameras.sync import VideoSync, frames_with_mocap
from roofing_pipeline.cameras.video import VideoInfo, probe_video
from roofing_pipeline.config.session import TrialConfig
from roofing_pipeline.errors import CalibrationError, ConfigError, InputFileError, VideoError
from roofing_pipeline.ik.flags import FrameFlag
from roofing_pipeline.ik.text import marker_error_rows
from roofing_pipeline.model.definition import KEYPOINT_ORDER, keypoint_order_problem

IK_H5 = "ik.h5"  # name of the ik step's output in a trial folder (trial.run_ik.IK_H5)
_IK_DATASETS = (
    "time_s",
    "keypoints_lab_m",
    "rotations/matrix",
    "rotations/zxy_deg",
    "rotations/quat_wxyz",
    "rotations/6d",
    "marker_errors_m",
    "flags",
    "keypoint_names",
    "hinge",
)

_PER_KEYPOINT = _IK_DATASETS[1:6]  # (F, K, ...): keypoints and their rotations
# ik.h5 uncertainty/'s per-keypoint error bars, copied per sample (samples/uncertainty/)
UNCERTAINTY_FIELDS = (
    "keypoints_cov_m2",
    "keypoints_sd_m",
    "rotations_zxy_sd_deg",
    "rotations_angle_sd_deg",
)


@dataclass(frozen=True)
class IKTrial:
    """What the dataset takes from a trial's ik.h5 (F mocap samples, K = 14 keypoint slots,
    in KEYPOINT_ORDER whatever keypoints the model has).

    keypoints_lab_m: (F, K, 3) m, lab frame; rotation_*: (F, K, ...) local rotations as in
    ik.h5 (matrix, ZXY degrees (z, x, y), quaternion wxyz, 6D); flags: (F,) FrameFlag bits;
    marker_rms_m, marker_max_m: (F,) over the markers present; NaN rows where not solved.
    keypoints_present: (K,) False for a keypoint the model lacks (its slots are NaN in
        every frame); hinge is False there.
    R_lab_file: (3, 3) rotation the trial's marker file was read with (v_lab = R_lab_file
        v_file; identity for a Z-up lab): the calibration of a Y-up lab needs it too.
    uncertainty: ik.h5 uncertainty/'s per-keypoint error bars by name (UNCERTAINTY_FIELDS,
        (F, K, ...), NaN in the slots of missing keypoints); None: the ik.h5 has none.
    """

    path: Path
    rate_hz: float
    time_s: np.ndarray
    keypoints_lab_m: np.ndarray
    rotation_matrix: np.ndarray
    rotation_zxy_deg: np.ndarray
    rotation_quat_wxyz: np.ndarray
    rotation_6d: np.ndarray
    flags: np.ndarray
    marker_rms_m: np.ndarray
    marker_max_m: np.ndarray
    hinge: np.ndarray
    flag_bits: dict
    input_sha256: str
    R_lab_file: np.ndarray = field(default_factory=lambda: np.eye(3))
    keypoints_present: np.ndarray = field(default_factory=lambda: np.ones(14, bool))
    uncertainty: dict[str, np.ndarray] | None = None

    @property
    def n_samples(self) -> int:
        return len(self.time_s)

    @property
    def solved(self) -> np.ndarray:
        """(F,) True where the frame was solved (no NOT_SOLVED flag, finite keypoints of
        those the model has)."""
        present = self.keypoints_lab_m[:, self.keypoints_present]
        finite = np.isfinite(present).all(axis=(1, 2))
        return finite & ((self.flags & FrameFlag.NOT_SOLVED) == 0)


def _in_slots(values: np.ndarray, slots: np.ndarray, *, fill) -> np.ndarray:
    """(F, 14, ...) from (F, K, ...) values of the keypoints at `slots` (K,) of KEYPOINT_ORDER:
    `fill` in the other slots (NaN: a keypoint the model lacks)."""
    if len(slots) == len(KEYPOINT_ORDER):  # every keypoint: as read, no copy
        return values
    out = np.full((values.shape[0], len(KEYPOINT_ORDER), *values.shape[2:]), fill, values.dtype)
    out[:, slots] = values
    return out


def _keypoint_slots(path: Path, h5: h5py.File) -> np.ndarray:
    """Slots in KEYPOINT_ORDER of the ik.h5's keypoints; InputFileError if they are not a
    subset of the 14 in that order."""
    names = tuple(n.decode() if isinstance(n, bytes) else n for n in h5["keypoint_names"])
    problem = keypoint_order_problem(names) if names else "no keypoint"
    if problem:
        raise InputFileError(path, f"keypoint_names: {problem}")
    return np.array([KEYPOINT_ORDER.index(n) for n in names], np.int64)


def read_ik_h5(path: str | Path) -> IKTrial:
    """The arrays of an ik.h5 the export needs; InputFileError naming the file and field."""
    path = Path(path)
    try:
        h5 = h5py.File(path, "r")
    except OSError as exc:
        raise InputFileError(path, f"cannot be read as HDF5 ({exc})") from None
    with h5:
        missing = [n for n in _IK_DATASETS if n not in h5]
        missing += [a for a in ("rate_hz", "flag_bits") if a not in h5.attrs]
        if missing:
            raise InputFileError(path, f"not an ik.h5: {missing[0]!r} is missing")
        slots = _keypoint_slots(path, h5)
        errors = h5["marker_errors_m"][()]
        rows = marker_error_rows(np.zeros(len(errors)), errors)
        # Missing keypoints take NaN in every frame (positions and rotations alike).
        kp = {k: _in_slots(h5[k][()], slots, fill=np.nan) for k in _PER_KEYPOINT}
        present = np.zeros(len(KEYPOINT_ORDER), bool)
        present[slots] = True
        return IKTrial(
            path=path,
            rate_hz=float(h5.attrs["rate_hz"]),
            time_s=h5["time_s"][()],
            keypoints_lab_m=kp["keypoints_lab_m"],
            rotation_matrix=kp["rotations/matrix"],
            rotation_zxy_deg=kp["rotations/zxy_deg"],
            rotation_quat_wxyz=kp["rotations/quat_wxyz"],
            rotation_6d=kp["rotations/6d"],
            flags=h5["flags"][()].astype(np.uint16),
            marker_rms_m=rows[:, 2],
            marker_max_m=rows[:, 3],
            hinge=_in_slots(h5["hinge"][()].astype(bool)[None], slots, fill=False)[0],
            keypoints_present=present,
            flag_bits=json.loads(h5.attrs["flag_bits"]),
            input_sha256=str(h5.attrs.get("input_sha256", "")),
            R_lab_file=np.array(
                json.loads(h5.attrs.get("R_lab_file", "[[1,0,0],[0,1,0],[0,0,1]]"))
            ),
            uncertainty=_uncertainty(h5, slots),
        )


def _uncertainty(h5: h5py.File, slots: np.ndarray) -> dict[str, np.ndarray] | None:
    """ik.h5 uncertainty/'s per-keypoint fields in KEYPOINT_ORDER slots (None: no group, an
    ik run with uncertainty = false)."""
    group = h5.get("uncertainty")
    if group is None or any(n not in group for n in UNCERTAINTY_FIELDS):
        return None
    return {n: _in_slots(group[n][()], slots, fill=np.nan) for n in UNCERTAINTY_FIELDS}


@dataclass(frozen=True)
class TrialVideos:
    """The videos of a trial and their cameras, both in the dataset's camera order."""

    calibration: Path
    cameras: tuple[Camera, ...]
    videos: tuple[VideoInfo, ...]

    @property
    def n_frames(self) -> int:
        """Frames of the shortest video (later frames lack a view)."""
        return min(v.frame_count for v in self.videos)


def cameras_in_lab(cameras: tuple[Camera, ...], R_lab_file: np.ndarray) -> tuple[Camera, ...]:
    """Cameras calibrated in a marker file's axes, seeing the lab frame the markers were
    rotated into (v_lab = R_lab_file v_file): R_cam_lab = R_cam_file R_lab_file^T."""
    if np.allclose(R_lab_file, np.eye(3)):
        return cameras
    return tuple(c.replace(R_cam_world=c.R_cam_world @ R_lab_file.T) for c in cameras)


def trial_videos(
    trial: TrialConfig,
    camera_names: tuple[str, ...],
    *,
    where: str,
    R_lab_file: np.ndarray | None = None,
) -> TrialVideos:
    """Read the trial's calibration and probe its videos; check names and image sizes.

    R_lab_file: the rotation the trial's markers were read with (IKTrial.R_lab_file); the
    extrinsics, calibrated in the same lab as the marker file, get it too, so that the
    cameras see the lab-frame keypoints as they saw the markers (x_cam = R R_lab_file^T
    x_lab + t).
    """
    if trial.calibration is None:
        raise ConfigError(f"{where}: the trial has no calibration")
    if set(trial.videos) != set(camera_names):
        raise ConfigError(
            f"{where}: videos for cameras {sorted(trial.videos)}, but the dataset's cameras "
            f"are {sorted(camera_names)}"
        )
    rig = read_rig(trial.calibration)
    missing = [n for n in camera_names if n not in rig]
    if missing:
        raise CalibrationError(
            f"{trial.calibration}: {len(rig)} cameras ({', '.join(rig.names)}) for "
            f"{len(camera_names)} videos of {where}; no camera {', '.join(missing)}"
        )
    cameras = tuple(rig[n] for n in camera_names)
    if R_lab_file is not None:
        cameras = cameras_in_lab(cameras, R_lab_file)
    videos = tuple(probe_video(trial.videos[n]) for n in camera_names)
    for camera, video in zip(cameras, videos, strict=True):
        if video.image_size_px != camera.image_size_px:
            w, h = video.image_size_px
            cw, ch = camera.image_size_px
            raise CalibrationError(
                f"{video.path}: frames are {w}x{h} px but camera {camera.name!r} of "
                f"{trial.calibration} is calibrated for {cw}x{ch} px"
            )
    return TrialVideos(trial.calibration, cameras, videos)


def warn_unlikely_rate_ratio(videos: TrialVideos, sync: VideoSync, *, tolerance: float = 0.05):
    """Warn when a video's fps and the mocap rate disagree with the rate ratio by > tolerance
    (relative): most likely a session file that left rate_ratio at its default."""
    for video in videos.videos:
        if video.fps > 0:
            implied = sync.mocap_rate_hz / video.fps
            if abs(sync.rate_ratio / implied - 1.0) > tolerance:
                warnings.warn(
                    f"{video.path}: {video.fps:g} fps with mocap at {sync.mocap_rate_hz:g} Hz "
                    f"implies rate_ratio {implied:g}, the session says {sync.rate_ratio:g}",
                    stacklevel=2,
                )
                return


def frames_needed(sync: VideoSync, *, n_mocap_samples: int) -> int:
    """Video frames 0..last that a video must hold: the last has the last mocap sample.

    ConfigError when no video frame has a mocap sample (offset beyond the trial).
    """
    last = (n_mocap_samples + 1 - sync.offset_s * sync.mocap_rate_hz) / sync.rate_ratio
    frames = frames_with_mocap(
        sync, n_video_frames=max(int(np.ceil(last)) + 2, 1), n_mocap_samples=n_mocap_samples
    )
    if len(frames) == 0:
        raise ConfigError(
            f"no video frame meets the mocap: offset {sync.offset_s} s, rate ratio "
            f"{sync.rate_ratio}, {n_mocap_samples} samples at {sync.mocap_rate_hz} Hz"
        )
    return int(frames[-1]) + 1


def check_video_lengths(videos: TrialVideos, sync: VideoSync, *, n_mocap_samples: int) -> int:
    """Frames the trial needs; VideoError naming the first video shorter than that."""
    try:
        needed = frames_needed(sync, n_mocap_samples=n_mocap_samples)
    except ConfigError as exc:
        raise ConfigError(f"{videos.videos[0].path}: {exc}") from None
    for video in videos.videos:
        if video.frame_count < needed:
            raise VideoError(
                f"{video.path}: {video.frame_count} frames, but the trial needs {needed} "
                f"(mocap {n_mocap_samples} samples at {sync.mocap_rate_hz:g} Hz, sync offset "
                f"{sync.offset_s:g} s, {sync.rate_ratio:g} mocap samples per frame)"
            )
    return needed
