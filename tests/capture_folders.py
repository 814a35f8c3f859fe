"""Small capture folders for the `init` tests: C3D files of a few markers, a 3-camera rig as a
Vicon .xcp (device IDs 5001-5003) or a Pose2Sim Calib.toml, tiny MJPG videos, Vicon trial
(.Trial.enf) and subject (.mp, .vsk) files. Seeded; each file takes milliseconds."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from roofing_pipeline.cameras.synthetic import ring_rig
from roofing_pipeline.cameras.xcp import write_xcp
from roofing_pipeline.markers.c3d_io import write_c3d
from roofing_pipeline.markers.trajectories import MarkerTrajectories, TrajectoryMetadata

RIG = ring_rig(3, image_size_px=(32, 24), f_px=30.0)  # cameras cam_1, cam_2, cam_3
DEVICE_IDS = ("5001", "5002", "5003")
LABELS = ("LASI", "RASI", "LKNE", "RKNE")


def write_trial_c3d(
    path: Path,
    subject: str = "S1",
    *,
    sway_mm: float = 2.0,
    seed: int = 0,
    frames: int = 150,
    rate_hz: float = 100.0,
    labels: tuple[str, ...] = LABELS,
) -> Path:
    """Markers standing at seeded places, swaying `sway_mm` (a static's 2 mm, a task's 100)."""
    rng = np.random.default_rng(seed)
    base = rng.uniform(-0.3, 0.3, (1, len(labels), 3)) + np.array([0.0, 0.0, 1.0])
    t = np.arange(frames)[:, None, None] / rate_hz
    sway = sway_mm / 1000.0 * np.sin(2 * np.pi * 0.8 * t + rng.uniform(0, 6, (1, len(labels), 3)))
    meta = TrajectoryMetadata(subject=subject, original_units="mm")
    markers = MarkerTrajectories(labels, base + sway, rate_hz, metadata=meta)
    path.parent.mkdir(parents=True, exist_ok=True)
    return write_c3d(markers, path, subject_prefix=True)


def write_video(path: Path, *, frames: int = 3, fps: float = 100.0) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, (32, 24))
    for k in range(frames):
        writer.write(np.full((24, 32, 3), 40 * k, np.uint8))
    writer.release()
    return path


def write_xcp_rig(path: Path, ids=DEVICE_IDS) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    return write_xcp(path, RIG, device_ids=ids)


def write_enf(path: Path, **trial_info: str) -> Path:
    """A Nexus trial file: [Node Information] TYPE=TRIAL, then [TRIAL_INFO] KEY=value."""
    lines = ["[Node Information]", "TYPE=TRIAL", "", "[TRIAL_INFO]"]
    lines += [f"{key}={value}" for key, value in trial_info.items()]
    path.write_text("\n".join(lines) + "\n")
    return path


def write_mp(path: Path, *, mass_kg: float | None = 72.5, height_mm: float = 1780.0) -> Path:
    lines = ["{* Vicon Nexus model parameters *}", f"$Height = {height_mm}"]
    if mass_kg is not None:
        lines.insert(1, f"$Bodymass = {mass_kg}")
    path.write_text("\n".join(lines) + "\n")
    return path


def nexus_trial(
    folder: Path,
    name: str,
    *,
    kind: str | None = "Motion",
    subject: str = "S1",
    sway_mm: float = 100.0,
    seed: int = 0,
    videos=DEVICE_IDS,
    **enf: str,
) -> Path:
    """A Nexus trial: NAME.c3d, NAME.xcp, NAME.Trial.enf (TYPE=kind) and NAME.<id>.avi."""
    c3d = write_trial_c3d(folder / f"{name}.c3d", subject, sway_mm=sway_mm, seed=seed)
    write_xcp_rig(folder / f"{name}.xcp")
    fields = ({"TYPE": kind} if kind else {}) | enf
    write_enf(folder / f"{name}.Trial.enf", **fields)
    for device in videos:
        write_video(folder / f"{name}.{device}.avi")
    return c3d


def nexus_subject(folder: Path, subject: str = "S1", *, mass_kg: float | None = 72.5) -> Path:
    """A subject folder: its .mp (mass_kg None: without $Bodymass), a static and a trial."""
    folder.mkdir(parents=True, exist_ok=True)
    write_mp(folder / f"{subject}.mp", mass_kg=mass_kg)
    nexus_trial(folder, "static", kind="Static", subject=subject, sway_mm=2.0, videos=())
    nexus_trial(folder, "walk_01", subject=subject, seed=1, SYNC_OFFSET_S="0.05")
    return folder
