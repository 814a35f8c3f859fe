"""Vicon Nexus' own Plug-in Gait outputs in a C3D: joint centres and joint angles, a reference.

Nexus writes the Plug-in Gait (PiG) model outputs as POINT entries beside the markers (the
marker reader drops them). Each segment is four points, "Plug-in Gait bones" in the Nexus
documentation: origin O, and one point along each of the Anterior, Lateral and Proximal axes
(LFEO "Left Femur Origin", LFEP "Left Femur Proximal", ...), each one segment length from O.
Which point is which joint centre, as established on the pycgm Nexus 2.6 recordings (and
checked in tests/test_nexus_reference.py):

- knee centre = femur origin {L,R}FEO: (KneeWidth + 14 mm marker diameter) / 2 from the KNE
  marker in every frame (79.0 / 76.5 mm for knee widths 144 / 139 mm), on the medial side,
  perpendicular to the femur's long axis;
- hip centre = femur proximal {L,R}FEP: fixed in the pelvis frame (PEL* points, spread below
  0.001 mm) exactly where the Davis et al. (1991) regression of the PROCESSING parameters
  puts it; the pelvis origin PELO is the midpoint of LFEP and RFEP, and LFEP-LFEO is the
  femur length of the frame;
- ankle centre = tibia origin {L,R}TIO: (AnkleWidth + 14 mm) / 2 from the ANK marker;
- the tibia proximal point TIP is not the knee centre (it lies on the tibia axis 28.8 /
  27.8 mm short of FEO), and the "lateral" point is along the segment's +Y axis, which points
  to the subject's left on both sides (lateral for the left leg, medial for the right).

Angles are PiG's (Nexus "Lower body angles as output from Plug-in Gait"): Cardan angles of the
distal segment relative to the proximal one, order YXZ (flexion first; the ankle YZX), stored
as the point's (x, y, z) = (flexion, adduction, internal rotation), the same clinical sense
on both sides: hip flexion +, hip adduction +, internal rotation +; knee flexion +, varus +;
ankle dorsiflexion +, inversion +, internal rotation +. Their units are POINT:ANGLE_UNITS.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from roofing_pipeline.errors import InputFileError
from roofing_pipeline.markers.c3d_io import C3dPoints, open_c3d_points
from roofing_pipeline.markers.labels import split_subject

# Our keypoint names (models/human36.toml) for the joints Nexus gives a centre and angles of.
JOINTS = ("l_hip", "l_knee", "l_ankle", "r_hip", "r_knee", "r_ankle")
CENTRE_POINTS = {"hip": "FEP", "knee": "FEO", "ankle": "TIO"}
ANGLE_POINTS = {"hip": "HipAngles", "knee": "KneeAngles", "ankle": "AnkleAngles"}
ANGLE_COMPONENTS = ("flexion", "adduction", "internal_rotation")
_DEGREES_PER_UNIT = {"deg": 1.0, "degree": 1.0, "degrees": 1.0, "rad": 180.0 / np.pi}


def centre_point(joint: str) -> str:
    """The C3D point holding the centre of `joint` ("l_knee" -> "LFEO")."""
    side, kind = joint.split("_")
    return side.upper() + CENTRE_POINTS[kind]


def angle_point(joint: str) -> str:
    """The C3D point holding the angles of `joint` ("l_knee" -> "LKneeAngles")."""
    side, kind = joint.split("_")
    return side.upper() + ANGLE_POINTS[kind]


@dataclass(frozen=True)
class NexusOutputs:
    """Nexus' Plug-in Gait joint centres and angles of one trial, frame by frame.

    joints: joint names, our keypoint names (JOINTS).
    centres_lab_m: (frames, joints, 3) joint centres in the C3D lab frame, metres, NaN where
        Nexus wrote none.
    angles_deg: (frames, joints, 3) PiG angles (flexion, adduction, internal rotation) in
        degrees, NaN where missing; signs as in the module docstring.
    rate_hz: POINT:RATE. first_frame: first frame number as stored (1-based).
    source_file: the C3D read.
    """

    joints: tuple[str, ...]
    centres_lab_m: np.ndarray
    angles_deg: np.ndarray
    rate_hz: float
    first_frame: int
    source_file: str

    def __post_init__(self) -> None:
        for name in ("centres_lab_m", "angles_deg"):
            value = np.array(getattr(self, name), dtype=np.float64)
            if value.shape != (value.shape[0], len(self.joints), 3):
                raise ValueError(f"{name} must be (frames, {len(self.joints)}, 3): {value.shape}")
            value.setflags(write=False)
            object.__setattr__(self, name, value)
        if self.centres_lab_m.shape != self.angles_deg.shape:
            raise ValueError("centres_lab_m and angles_deg differ in frames")
        object.__setattr__(self, "joints", tuple(self.joints))

    @property
    def n_frames(self) -> int:
        return self.centres_lab_m.shape[0]

    def centre(self, joint: str) -> np.ndarray:
        """(frames, 3) centre of `joint` in the lab frame, metres."""
        return self.centres_lab_m[:, self.joints.index(joint)]

    def angles(self, joint: str) -> np.ndarray:
        """(frames, 3) PiG angles of `joint`: flexion, adduction, internal rotation (deg)."""
        return self.angles_deg[:, self.joints.index(joint)]


def read_nexus_outputs(path: str | Path) -> NexusOutputs:
    """Read Nexus' Plug-in Gait hip, knee and ankle centres and angles from a C3D file.

    InputFileError (one line, naming the file and the point) when the file holds no PiG
    outputs, or when their units are missing or unknown.
    """
    opened = open_c3d_points(path)
    names = [centre_point(j) for j in JOINTS] + [angle_point(j) for j in JOINTS]
    values = opened.points(_columns(opened, names))
    centres, angles = values[:, : len(JOINTS)], values[:, len(JOINTS) :]
    declared = {split_subject(x)[1] for x in opened.labels("ANGLES")}
    undeclared = [angle_point(j) for j in JOINTS if angle_point(j) not in declared]
    if undeclared:
        raise InputFileError(
            opened.path, f"{undeclared[0]} is not listed in POINT:ANGLES, so its unit is unknown"
        )
    return NexusOutputs(
        joints=JOINTS,
        centres_lab_m=centres * opened.metres_per_unit(),
        angles_deg=angles * _degrees_per_unit(opened),
        rate_hz=opened.rate_hz(),
        first_frame=opened.header.first_frame,
        source_file=str(opened.path),
    )


def read_output_points_m(path: str | Path, names: Sequence[str]) -> np.ndarray:
    """(frames, len(names), 3) positions in metres of named model-output points (e.g. PELO).

    NaN where missing; InputFileError naming the first point the file does not hold.
    """
    opened = open_c3d_points(path)
    return opened.points(_columns(opened, names), scale=opened.metres_per_unit())


def read_segment_frames(path: str | Path, segments: Sequence[str]) -> np.ndarray:
    """(frames, len(segments), 3, 3) R_lab_segment of PiG segments ("PEL", "LFE", "LTI", ...).

    Columns: unit vectors from the origin O to the A, L and P points, i.e. the segment's
    anterior, +Y (to the subject's left on both sides) and proximal axes; NaN where missing.
    """
    points = read_output_points_m(path, [s + axis for s in segments for axis in "OALP"])
    points = points.reshape(points.shape[0], len(segments), 4, 3)
    axes = points[:, :, 1:] - points[:, :, :1]
    axes = axes / np.linalg.norm(axes, axis=3, keepdims=True)
    return np.swapaxes(axes, 2, 3)


def _columns(opened: C3dPoints, names: Sequence[str]) -> list[int]:
    """Column of each named point (subject prefix ignored); error naming one missing or doubled."""
    path = opened.path
    columns: dict[str, list[int]] = {}
    for col, raw in enumerate(opened.labels()):
        columns.setdefault(split_subject(raw)[1], []).append(col)
    missing = [n for n in names if n not in columns]
    if missing:
        more = f" (and {len(missing) - 1} more)" if len(missing) > 1 else ""
        raise InputFileError(
            path,
            f"no Plug-in Gait output: point {missing[0]} missing{more}; export the trial "
            "from Nexus after running the Plug-in Gait model",
        )
    doubled = [n for n in names if len(columns[n]) > 1]
    if doubled:
        raise InputFileError(path, f"point {doubled[0]} appears twice in POINT:LABELS")
    return [columns[n][0] for n in names]


def _degrees_per_unit(opened: C3dPoints) -> float:
    path, units = opened.path, opened.param("ANGLE_UNITS")
    if not units or not str(units[0]).strip():
        raise InputFileError(path, "POINT:ANGLE_UNITS missing: cannot tell degrees from radians")
    key = str(units[0]).strip().lower()
    if key not in _DEGREES_PER_UNIT:
        raise InputFileError(path, f"unknown angle unit {key!r} in POINT:ANGLE_UNITS")
    return _DEGREES_PER_UNIT[key]
