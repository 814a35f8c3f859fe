"""Small synthetic trials for tests and benchmarks: a fake but consistent ik.h5, a rig file,
and videos in which the projected keypoints are drawn as coloured discs.

The figure stands about 1.5 m tall around the lab origin (z up) and sways; video frame i
shows mocap sample sync.nearest_mocap_sample(i). Not a model: for a realistic session use
roofing_pipeline.session.synth.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import h5py
import numpy as np

from roofing_pipeline.cameras.io import write_rig
from roofing_pipeline.cameras.projection import project_points
from roofing_pipeline.cameras.rig import CameraRig
from roofing_pipeline.cameras.sync import VideoSync
from roofing_pipeline.config.export import ExportSettings
from roofing_pipeline.config.session import (
    PipelineSettings,
    SessionConfig,
    SubjectConfig,
    TrialConfig,
)
from roofing_pipeline.ik.flags import FrameFlag
from roofing_pipeline.ik.io import IKH5Writer
from roofing_pipeline.ik.pose import PoseOutputs
from roofing_pipeline.ik.track import ChunkResult
from roofing_pipeline.model.definition import GENERATOR_MODEL, KEYPOINT_ORDER
from roofing_pipeline.rotations import zxy_deg_to_matrix

# Standing pose (lab, m, z up), in KEYPOINT_ORDER.
STANDING_LAB_M = np.array(
    [
        (0.0, 0.0, 1.0), (0.0, -0.1, 0.95), (0.02, -0.1, 0.52), (0.0, -0.1, 0.08),
        (0.0, 0.1, 0.95), (0.02, 0.1, 0.52), (0.0, 0.1, 0.08), (0.0, 0.0, 1.3),
        (0.0, -0.2, 1.45), (0.03, -0.26, 1.17), (0.05, -0.28, 0.92),
        (0.0, 0.2, 1.45), (0.03, 0.26, 1.17), (0.05, 0.28, 0.92),
    ]
)  # fmt: skip
HINGE = np.array([name in ("r_knee", "l_knee", "r_elbow", "l_elbow") for name in KEYPOINT_ORDER])
BACKGROUND_BGR = (110, 110, 110)
# Distinct saturated colours, one per keypoint (BGR).
COLOURS_BGR = tuple(
    tuple(int(v) for v in cv2.cvtColor(np.uint8([[[h, 255, 255]]]), cv2.COLOR_HSV2BGR)[0, 0])
    for h in np.linspace(0, 170, len(KEYPOINT_ORDER)).astype(int)
)
MARKERS = ("M1", "M2", "M3", "M4")


def keypoints_at(time_s: np.ndarray, *, seed: int) -> np.ndarray:
    """(F, 14, 3) keypoints (lab, m): the standing pose swaying smoothly, arms swinging."""
    rng = np.random.default_rng(seed)
    phase = rng.uniform(0, 2 * np.pi, 3)
    t = np.asarray(time_s)[:, None]
    sway = np.concatenate(
        [
            0.3 * np.sin(2 * np.pi * 0.5 * t + phase[0]),
            0.2 * np.sin(2 * np.pi * 0.3 * t + phase[1]),
        ],
        axis=1,
    )
    points = np.repeat(STANDING_LAB_M[None], len(t), axis=0)
    points[:, :, :2] += sway[:, None, :]
    swing = 0.15 * np.sin(2 * np.pi * 0.8 * t[:, 0] + phase[2])
    for k in (9, 10, 12, 13):  # elbows and wrists
        points[:, k, 0] += swing * (1 if k < 12 else -1) * (1.5 if k in (10, 13) else 1.0)
    return points


def rotations_at(time_s: np.ndarray, *, seed: int) -> np.ndarray:
    """(F, 14, 3, 3) local rotations from smooth ZXY angles (hinges: flexion only)."""
    rng = np.random.default_rng(seed + 1)
    amplitude = rng.uniform(5, 40, (len(KEYPOINT_ORDER), 3))
    amplitude[HINGE, 1:] = 0.0
    t = np.asarray(time_s)[:, None, None]
    angles = amplitude * np.sin(2 * np.pi * 0.4 * t + rng.uniform(0, 2 * np.pi, amplitude.shape))
    return zxy_deg_to_matrix(angles)


def write_ik_h5(
    path: Path,
    *,
    time_s,
    keypoints_lab_m,
    rotations,
    not_solved: Sequence[int],
    seed: int,
    keypoint_names: tuple[str, ...] = KEYPOINT_ORDER,
):
    """An ik.h5 through IKH5Writer; frames in `not_solved` are NaN and flagged NOT_SOLVED.

    keypoint_names: the model's keypoints (a subset of KEYPOINT_ORDER, in order): the ik.h5
    holds those columns of the (F, 14, ...) keypoints and rotations only.
    """
    F = len(time_s)
    slots = [KEYPOINT_ORDER.index(n) for n in keypoint_names]
    keypoints_lab_m, rotations = keypoints_lab_m[:, slots], rotations[:, slots]
    bad = np.zeros(F, bool)
    bad[list(not_solved)] = True
    q = np.zeros((F, 7))
    q[bad] = np.nan
    keypoints = np.where(bad[:, None, None], np.nan, keypoints_lab_m)
    errors = np.random.default_rng(seed + 2).uniform(0.002, 0.012, (F, len(MARKERS)))
    errors[bad] = np.nan
    flags = np.where(bad, FrameFlag.NOT_SOLVED, FrameFlag.NONE).astype(np.uint16)
    pose = PoseOutputs(
        q=q, coordinates=q.copy(), keypoints_lab_m=keypoints, local_rotations=rotations
    )
    chunk = ChunkResult(
        p_lab_root_m=keypoints[:, 0],
        R_lab_root=rotations[:, 0],
        coordinates=np.zeros((F, 0)),
        marker_errors_m=errors,
        model_markers_lab_m=np.full((F, len(MARKERS), 3), np.nan),
        flags=flags,
        iterations=np.ones(F, np.int32),
        restarts=np.zeros(F, np.int32),
    )
    rate_hz = 1.0 / (time_s[1] - time_s[0])
    attrs = {
        "rate_hz": float(rate_hz),
        "input_sha256": "0" * 64,
        "settings": {"synthetic": True},
        "versions": {"roofing-pipeline": "synthetic"},
        "flag_bits": {f.name: int(f) for f in FrameFlag if f},
    }
    with h5py.File(path, "w") as h5:
        writer = IKH5Writer(
            h5,
            coordinate_names=tuple(f"c{i}" for i in range(7)),
            coordinate_rotational=np.array([False] * 3 + [True] * 4),
            marker_names=MARKERS,
            keypoint_names=tuple(keypoint_names),
            hinge=HINGE[slots],
            nq=7,
            attrs=attrs,
        )
        writer.append(np.asarray(time_s), pose, chunk)


def background(camera, *, texture_grey: float, seed: int) -> np.ndarray:
    """(h, w, 3) uint8 grey background, plus fixed noise of SD texture_grey (grey levels).

    The noise makes frames as costly to encode and decode as real footage.
    """
    w, h = camera.image_size_px
    frame = np.empty((h, w, 3), np.uint8)
    frame[:] = BACKGROUND_BGR
    if texture_grey > 0:
        noise = np.random.default_rng(seed).normal(0.0, texture_grey, (h, w, 1))
        frame[:] = np.clip(frame + noise, 0, 255).astype(np.uint8)
    return frame


def draw_frame(camera, keypoints_lab_m, *, radius_px: int, base: np.ndarray | None = None):
    """A frame of the camera: the background, one coloured disc per keypoint in front.

    keypoints_lab_m: (14, 3) in KEYPOINT_ORDER (colour k for keypoint k), NaN rows for
    keypoints a model lacks (not drawn); None or any other NaN: the background only.
    """
    frame = base.copy() if base is not None else background(camera, texture_grey=0.0, seed=0)
    if keypoints_lab_m is None:
        return frame
    drawn = ~np.isnan(keypoints_lab_m).all(axis=1)
    if not drawn.any() or not np.isfinite(keypoints_lab_m[drawn]).all():
        return frame
    projection = project_points(camera, np.where(drawn[:, None], keypoints_lab_m, 0.0))
    for k, (u, v) in enumerate(projection.points_px):
        if drawn[k] and projection.in_front[k]:
            cv2.circle(frame, (round(u), round(v)), radius_px, COLOURS_BGR[k], -1)
    return frame


@dataclass(frozen=True)
class SyntheticTrial:
    """Paths of a synthetic trial and the truth drawn into its videos (keypoints_lab_m:
    (F, 14, 3) lab m, NaN for the keypoints its model lacks)."""

    folder: Path
    calibration: Path
    videos: dict[str, Path]
    sync: VideoSync
    keypoints_lab_m: np.ndarray
    n_video_frames: int
    black_frames: tuple[int, ...] = ()
    not_solved: tuple[int, ...] = ()

    def config(self, name: str) -> TrialConfig:
        return TrialConfig(
            name=name,
            c3d=self.folder / "unused.c3d",
            calibration=self.calibration,
            videos=dict(self.videos),
            sync_offset_s=self.sync.offset_s,
            rate_ratio=self.sync.rate_ratio,
        )


@dataclass(frozen=True)
class TrialSpec:
    """How to make a synthetic trial (times in s, rates in Hz)."""

    n_mocap_samples: int = 50
    mocap_rate_hz: float = 100.0
    video_fps: float = 50.0
    sync_offset_s: float = 0.0
    n_video_frames: int | None = None  # None: every frame with mocap, plus extra_video_frames
    extra_video_frames: int = 3
    black_frames: tuple[int, ...] = ()
    not_solved: tuple[int, ...] = ()
    fourcc: str = "MJPG"
    suffix: str = ".avi"
    radius_px: int = 5
    texture_grey: float = 0.0  # SD of the background noise (grey levels), see background()
    video_size_px: dict[str, tuple[int, int]] = field(default_factory=dict)  # override per camera
    # the model's keypoints (KEYPOINT_ORDER or a subset in its order): ik.h5 holds these
    keypoints: tuple[str, ...] = KEYPOINT_ORDER


def write_synthetic_trial(folder: Path, rig: CameraRig, spec: TrialSpec, *, seed: int):
    """Write ik.h5, calibration.toml and one video per camera into `folder`."""
    folder.mkdir(parents=True, exist_ok=True)
    time_s = np.arange(spec.n_mocap_samples) / spec.mocap_rate_hz
    keypoints = keypoints_at(time_s, seed=seed)
    rotations = rotations_at(time_s, seed=seed)
    write_ik_h5(
        folder / "ik.h5",
        time_s=time_s,
        keypoints_lab_m=keypoints,
        rotations=rotations,
        not_solved=spec.not_solved,
        seed=seed,
        keypoint_names=spec.keypoints,
    )
    # the truth as the dataset lays it out: NaN for the keypoints the model lacks
    keypoints[:, [n not in spec.keypoints for n in KEYPOINT_ORDER]] = np.nan
    calibration = write_rig(folder / "calibration.toml", rig)
    sync = VideoSync.from_rates(
        offset_s=spec.sync_offset_s, video_fps=spec.video_fps, mocap_rate_hz=spec.mocap_rate_hz
    )
    last = int(np.floor((spec.n_mocap_samples - 0.5 - spec.sync_offset_s * spec.mocap_rate_hz)
                        / sync.rate_ratio))  # fmt: skip
    n_frames = spec.n_video_frames or last + 1 + spec.extra_video_frames
    videos = {}
    for camera in rig:
        size = spec.video_size_px.get(camera.name, camera.image_size_px)
        path = folder / f"{camera.name}{spec.suffix}"
        writer = cv2.VideoWriter(
            str(path), cv2.VideoWriter_fourcc(*spec.fourcc), spec.video_fps, size
        )
        base = background(camera, texture_grey=spec.texture_grey, seed=seed)
        for i in range(n_frames):
            m = int(sync.nearest_mocap_sample(i))
            points = keypoints[m] if 0 <= m < len(keypoints) else None
            frame = draw_frame(camera, points, radius_px=spec.radius_px, base=base)
            if i in spec.black_frames:
                frame[:] = 0
            writer.write(cv2.resize(frame, size) if size != camera.image_size_px else frame)
        writer.release()
        videos[camera.name] = path
    return SyntheticTrial(
        folder, calibration, videos, sync, keypoints, n_frames, spec.black_frames, spec.not_solved
    )


def synthetic_session(
    folder: Path,
    rig: CameraRig,
    *,
    subjects: Sequence[str] = ("S01",),
    trials: Sequence[str] = ("T1",),
    spec: TrialSpec | None = None,
    settings: ExportSettings | None = None,
    split: dict[str, tuple[str, ...]] | None = None,
    seed: int = 0,
) -> tuple[SessionConfig, dict[tuple[str, str], SyntheticTrial]]:
    """A SessionConfig over freshly written synthetic trials (one folder per trial)."""
    spec = spec or TrialSpec()
    made: dict[tuple[str, str], SyntheticTrial] = {}
    subject_configs = []
    for s, subject in enumerate(subjects):
        configs = []
        for t, trial in enumerate(trials):
            made[(subject, trial)] = write_synthetic_trial(
                folder / subject / trial, rig, spec, seed=seed + 100 * s + t
            )
            configs.append(made[(subject, trial)].config(trial))
        subject_configs.append(SubjectConfig(subject, folder / "unused.c3d", 70.0, tuple(configs)))
    session = SessionConfig(
        name="synthetic",
        path=folder / "session.toml",
        model=GENERATOR_MODEL,
        markerset="synthetic",
        subjects=tuple(subject_configs),
        split=split or {"train": tuple(subjects)},
        settings=PipelineSettings(export=settings or ExportSettings()),
    )
    return session, made
