"""Truth files beside a synthetic session: per subject JSON (+ URDF), per trial HDF5.

truth/<subject>.json: factors, mass, marker placement; truth/<subject>.urdf: the true model.
truth/<subject>_<trial>.h5 (and <subject>_static.h5): time, q on the true model, coordinates,
keypoints and their rotations (as the dataset stores them), the markers before soft tissue,
noise and gaps and each of those parts, and for videos the sync and 2D keypoints.
Every file is written atomically.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from roofing_pipeline.atomic import atomic_path, write_text
from roofing_pipeline.cameras.projection import project_points
from roofing_pipeline.cameras.rig import CameraRig
from roofing_pipeline.cameras.sync import VideoSync
from roofing_pipeline.ik.pose import coordinate_names, pose_outputs_from_q
from roofing_pipeline.model.human import HumanModel
from roofing_pipeline.model.markerset import MarkerSet
from roofing_pipeline.rotations import matrix_to_6d, matrix_to_quat_wxyz, matrix_to_zxy_deg
from roofing_pipeline.session.synth.anthropometry import SubjectTruth
from roofing_pipeline.session.synth.crouching import crouching_mask
from roofing_pipeline.session.synth.markers import SimulatedMarkers

TRUTH_FORMAT = "roofing-pipeline synthetic truth"
TRUTH_VERSION = 1
_FLAT_LIST = re.compile(r"\[\s+([^\[\]{}\"]*?)\s+\]")  # a list of numbers, no nesting


@dataclass(frozen=True)
class VideoTruth:
    """How a trial's videos line up with its mocap samples (see cameras.sync.VideoSync).

    sync_offset_s: time of video frame 0 on the mocap clock (s); rate_ratio: mocap samples per
    video frame; n_frames: frames per video; rig: the true cameras.
    """

    sync_offset_s: float
    rate_ratio: float
    n_frames: int
    rig: CameraRig

    def sync(self, mocap_rate_hz: float) -> VideoSync:
        return VideoSync(self.sync_offset_s, mocap_rate_hz, self.rate_ratio)

    def mocap_index(self, mocap_rate_hz: float) -> np.ndarray:
        """(n_frames,) mocap sample shown by each video frame (exact: whole-sample offsets)."""
        return self.sync(mocap_rate_hz).nearest_mocap_sample(np.arange(self.n_frames))


def subject_dict(subject: SubjectTruth, markerset: MarkerSet, placed: MarkerSet) -> dict:
    """The JSON content of truth/<subject>.json."""
    return {
        "format": TRUTH_FORMAT,
        "version": TRUTH_VERSION,
        "subject": subject.name,
        "seed": subject.seed,
        "mass_kg": subject.mass_kg,
        "stature_m": subject.stature_m,
        "factors": subject.factors,
        "markerset": markerset.name,
        "placement_offsets_m": {k: list(v) for k, v in subject.placement_offsets_m.items()},
        "markers": {
            m.name: {"body": m.body, "offset_m": list(m.offset_m), "anatomical": m.anatomical}
            for m in placed.markers
        },
        "urdf": f"{subject.name}.urdf",
    }


def json_text(data: dict) -> str:
    """Indented JSON with flat lists (vectors) kept on one line."""
    text = json.dumps(data, indent=2)
    return _FLAT_LIST.sub(lambda m: "[" + ", ".join(_split(m.group(1))) + "]", text) + "\n"


def _split(inner: str) -> list[str]:
    return [item.strip() for item in inner.split(",")]


def write_subject_truth(
    folder: Path, subject: SubjectTruth, markerset: MarkerSet, placed: MarkerSet, urdf_xml: str
) -> Path:
    """Write truth/<subject>.json and truth/<subject>.urdf; returns the JSON path."""
    path = Path(folder) / f"{subject.name}.json"
    write_text(Path(folder) / f"{subject.name}.urdf", urdf_xml)
    write_text(path, json_text(subject_dict(subject, markerset, placed)))
    return path


def _strings(group: h5py.Group, name: str, values) -> None:
    group.create_dataset(name, data=np.array(list(values), dtype=object), dtype=h5py.string_dtype())


def _write_pose(f: h5py.File, human: HumanModel, q: np.ndarray, rate_hz: float) -> None:
    pose = pose_outputs_from_q(human, q)
    f.create_dataset("time_s", data=np.arange(len(q)) / rate_hz)
    f.create_dataset("q", data=q)
    f["q"].attrs["convention"] = "Pinocchio: p_lab_root (m), quaternion xyzw, joint angles (rad)"
    _strings(f, "joint_names", human.joint_names)
    f.create_dataset("coordinates", data=pose.coordinates)
    _strings(f, "coordinate_names", coordinate_names(human))
    f.create_dataset("keypoints_lab_m", data=pose.keypoints_lab_m)
    _strings(f, "keypoint_names", [k.name for k in human.definition.keypoints])
    rotations = f.create_group("rotations")
    rotations.attrs["convention"] = "local R_parent_child of each keypoint (models/*.toml)"
    rotations.create_dataset("matrix", data=pose.local_rotations)
    rotations.create_dataset("zxy_deg", data=matrix_to_zxy_deg(pose.local_rotations))
    rotations.create_dataset("quat_wxyz", data=matrix_to_quat_wxyz(pose.local_rotations))
    rotations.create_dataset("6d", data=matrix_to_6d(pose.local_rotations))
    f.create_dataset("crouching", data=crouching_mask(human, q))


def _write_markers(f: h5py.File, markers: SimulatedMarkers) -> None:
    group = f.create_group("markers")
    group.attrs["units"] = "m, lab frame"
    _strings(group, "labels", markers.labels)
    group.create_dataset("true_m", data=markers.clean_m)
    group.create_dataset("soft_tissue_m", data=markers.sta_m)
    group.create_dataset("noise_m", data=markers.noise_m)
    group.create_dataset("gap_mask", data=markers.gap_mask)


def _write_video(f: h5py.File, video: VideoTruth, keypoints_lab_m: np.ndarray) -> None:
    group = f.create_group("video")
    group.attrs["sync_offset_s"] = video.sync_offset_s
    group.attrs["rate_ratio"] = video.rate_ratio
    index = video.mocap_index(float(f.attrs["rate_hz"]))
    group.create_dataset("mocap_index", data=index)
    points = keypoints_lab_m[index]
    for camera in video.rig:
        projection = project_points(camera, points.reshape(-1, 3))
        px = projection.points_px.reshape(len(index), -1, 2)
        group.create_group(camera.name).create_dataset("keypoints_px", data=px)


def write_trial_truth(
    path: Path,
    human: HumanModel,
    q: np.ndarray,
    markers: SimulatedMarkers,
    *,
    subject: str,
    trial: str,
    rate_hz: float,
    video: VideoTruth | None = None,
) -> Path:
    """Write one trial's truth HDF5 (see the module docstring); returns the path."""
    with atomic_path(path) as tmp, h5py.File(tmp, "w") as f:
        f.attrs.update(
            format=TRUTH_FORMAT,
            version=TRUTH_VERSION,
            subject=subject,
            trial=trial,
            rate_hz=rate_hz,
            model=human.definition.name,
        )
        _write_pose(f, human, q, rate_hz)
        _write_markers(f, markers)
        if video is not None:
            _write_video(f, video, f["keypoints_lab_m"][()])
    return path
