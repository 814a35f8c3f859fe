"""What the IK result is compared with: a synthetic session's truth HDF5, or a reference .mot."""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from roofing_pipeline.errors import InputFileError

# OpenSim names its translational coordinates *_tx, *_ty, *_tz; every other one is an angle.
_TRANSLATION = re.compile(r"_t[xyz]$")


def is_translation(name: str) -> bool:
    """True for a translational coordinate (metres), False for an angle (radians)."""
    return bool(_TRANSLATION.search(name))


@dataclass(frozen=True)
class VideoTruthData:
    """True 2D keypoints of a synthetic trial's videos.

    mocap_index: (V,) mocap sample of each video frame; keypoints_px: camera -> (V, K, 2).
    """

    mocap_index: np.ndarray
    keypoints_px: dict[str, np.ndarray]


@dataclass(frozen=True)
class TruthData:
    """A synthetic trial's truth: same conventions as ik.h5 (m, rad; zxy_deg in degrees)."""

    path: Path
    time_s: np.ndarray
    coordinate_names: tuple[str, ...]
    coordinates: np.ndarray
    keypoint_names: tuple[str, ...]
    zxy_deg: np.ndarray
    keypoints_lab_m: np.ndarray
    video: VideoTruthData | None


@dataclass(frozen=True)
class MotData:
    """An OpenSim .mot (or .sto) of coordinates, in SI: translations in m, angles in rad."""

    path: Path
    time_s: np.ndarray
    columns: dict[str, np.ndarray]


def _strings(values) -> tuple[str, ...]:
    return tuple(v.decode() if isinstance(v, bytes) else str(v) for v in values)


def _video_truth(h5: h5py.File) -> VideoTruthData | None:
    if "video" not in h5 or "mocap_index" not in h5["video"]:
        return None
    group = h5["video"]
    cameras = {
        name: item["keypoints_px"][()]
        for name, item in group.items()
        if isinstance(item, h5py.Group) and "keypoints_px" in item
    }
    return VideoTruthData(group["mocap_index"][()].astype(np.int64), cameras)


def read_truth(path: str | Path) -> TruthData:
    """Read truth/<subject>_<trial>.h5 written by the synthetic session generator."""
    path = Path(path)
    if not path.is_file():
        raise InputFileError(path, "truth file not found")
    try:
        with h5py.File(path, "r") as h5:
            coords = h5["coordinates"]
            names = (
                h5["coordinate_names"][()] if "coordinate_names" in h5 else coords.attrs["names"]
            )
            return TruthData(
                path=path,
                time_s=h5["time_s"][()].astype(np.float64),
                coordinate_names=_strings(names),
                coordinates=coords[()].astype(np.float64),
                keypoint_names=_strings(h5["keypoint_names"][()]),
                zxy_deg=h5["rotations/zxy_deg"][()].astype(np.float64),
                keypoints_lab_m=h5["keypoints_lab_m"][()].astype(np.float64),
                video=_video_truth(h5),
            )
    except (OSError, KeyError) as exc:
        raise InputFileError(path, f"not a truth HDF5 ({exc})") from None


def _mot_header(lines: list[str], path: Path) -> tuple[int, bool]:
    """Index of the column-name line and whether angles are in degrees."""
    in_degrees = True
    for i, line in enumerate(lines):
        key, _, value = line.strip().partition("=")
        if key.strip().lower() == "indegrees":
            in_degrees = value.strip().lower().startswith("y")
        if line.strip().lower() == "endheader":
            return i + 1, in_degrees
    raise InputFileError(path, "no 'endheader' line: not an OpenSim .mot/.sto file")


def read_mot(path: str | Path, *, translational: frozenset[str] | None = None) -> MotData:
    """Read an OpenSim .mot/.sto; angles become radians when the header says inDegrees=yes.

    translational: the columns in metres (those of the ik.h5 it is shown with); None keeps
        OpenSim's naming convention (*_tx, *_ty, *_tz in metres).
    """
    path = Path(path)
    if not path.is_file():
        raise InputFileError(path, "reference motion file not found")
    lines = path.read_text(encoding="utf-8", errors="replace").splitlines()
    start, in_degrees = _mot_header(lines, path)
    if start >= len(lines):
        raise InputFileError(path, "no column line after 'endheader'")
    names = lines[start].split()
    rows = [line.split() for line in lines[start + 1 :] if line.strip()]
    try:
        table = np.array(rows, dtype=np.float64).reshape(len(rows), len(names))
    except ValueError:
        raise InputFileError(path, f"rows do not hold {len(names)} numbers each") from None
    if not names or names[0].lower() != "time":
        raise InputFileError(path, "the first column must be 'time'")
    columns = {}
    for k, name in enumerate(names[1:], start=1):
        values = table[:, k]
        metres = is_translation(name) if translational is None else name in translational
        columns[name] = values if metres or not in_degrees else np.deg2rad(values)
    return MotData(path, table[:, 0], columns)
