"""Vicon Nexus' own Plug-in Gait outputs as an accuracy reference that is not our model (issue 13).

The reader (which points are the joint centres, units, refusals) and our human36 keypoints and
flexion angles on the real pycgm pair against Nexus' joint centres and angles.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import ezc3d
import h5py
import numpy as np
import pytest

from roofing_pipeline.errors import InputFileError
from roofing_pipeline.markers.io import read_markers
from roofing_pipeline.markers.nexus_outputs import (
    JOINTS,
    angle_point,
    centre_point,
    read_nexus_outputs,
    read_output_points_m,
    read_segment_frames,
)

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "compare_nexus.py"
MARKER_DIAMETER_MM = 14.0  # Plug-in Gait default, part of its joint-centre offsets


def _load_script():
    spec = importlib.util.spec_from_file_location("compare_nexus", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    sys.modules["compare_nexus"] = module  # dataclasses resolve annotations through it
    spec.loader.exec_module(module)
    return module


cn = _load_script()


def _processing(path: Path) -> dict[str, float]:
    params = ezc3d.c3d(str(path))["parameters"]["PROCESSING"]
    return {
        k: float(v["value"][0]) for k, v in params.items() if isinstance(v, dict) and "value" in v
    }


@pytest.fixture(scope="module", params=["Static_trial.c3d", "Movement_trial.c3d"])
def pycgm_file(real_data, request) -> Path:
    return real_data / "pycgm" / request.param


@pytest.fixture(scope="module")
def movement(real_data) -> Path:
    return real_data / "pycgm" / "Movement_trial.c3d"


@pytest.fixture(scope="module")
def nexus(movement):
    return read_nexus_outputs(movement)


@pytest.fixture(scope="module")
def ik_h5(real_data, movement, tmp_path_factory) -> Path:
    """One scaled subject and one IK run of the movement trial, shared by the comparisons."""
    static = real_data / "pycgm" / "Static_trial.c3d"
    return cn.run_pipeline(static, movement, tmp_path_factory.mktemp("nexus")) / "ik.h5"


@pytest.fixture(scope="module")
def segment_frames(movement) -> np.ndarray:
    return read_segment_frames(movement, [cn.segment_of(j) for j in JOINTS])


# --- the reader: which points are the joint centres ---------------------------------------


def test_knee_and_ankle_centres_sit_half_a_joint_width_medial_of_the_markers(pycgm_file):
    nexus = read_nexus_outputs(pycgm_file)
    markers = read_markers(pycgm_file)
    widths = _processing(pycgm_file)
    R_lab_pelvis = read_segment_frames(pycgm_file, ["PEL"])[:, 0]
    for side, sign in (("L", 1.0), ("R", -1.0)):
        for joint, marker, width in (("knee", "KNE", "KneeWidth"), ("ankle", "ANK", "AnkleWidth")):
            to_centre = nexus.centre(f"{side.lower()}_{joint}") - markers.marker(side + marker)
            # PiG: centre at (joint width + marker diameter) / 2 from the marker; measured
            # within 1e-4 mm in every frame of both trials (79.0 / 76.5 mm at the knees).
            expected_m = (widths[side + width] + MARKER_DIAMETER_MM) / 2 / 1000
            np.testing.assert_allclose(np.linalg.norm(to_centre, axis=1), expected_m, atol=1e-6)
            # Medial: against the pelvis' +Y (the subject's left) on the left leg, along it on
            # the right.
            assert (sign * np.einsum("fi,fi->f", to_centre, R_lab_pelvis[:, :, 1]) < 0).all()
        femur_axis = nexus.centre(f"{side.lower()}_hip") - nexus.centre(f"{side.lower()}_knee")
        to_knee = nexus.centre(f"{side.lower()}_knee") - markers.marker(side + "KNE")
        cos = np.einsum("fi,fi->f", femur_axis, to_knee) / (
            np.linalg.norm(femur_axis, axis=1) * np.linalg.norm(to_knee, axis=1)
        )
        assert np.abs(cos).max() < 1e-4  # measured 1e-6: KNE-KJC is square to the femur


def test_hip_centre_is_the_femur_proximal_point_where_davis_puts_it(pycgm_file):
    p = _processing(pycgm_file)
    R_lab_pelvis = read_segment_frames(pycgm_file, ["PEL"])[:, 0]
    names = ["PELO", "LASI", "RASI", "LFEP", "RFEP", "LFEO", "LTIP"]
    pelo, lasi, rasi, lfep, rfep, lfeo, ltip = np.moveaxis(
        read_output_points_m(pycgm_file, names), 1, 0
    )
    # Davis et al. (1991) as PiG applies it: mm, pelvis frame from the mid-ASIS point.
    C = 0.115 * (p["LLegLength"] + p["RLegLength"]) / 2 - 15.3
    theta, beta, radius = 0.5, 0.314, MARKER_DIAMETER_MM / 2
    for fep, side, sign in ((lfep, "L", 1.0), (rfep, "R", -1.0)):
        local_mm = np.einsum("fki,fk->fi", R_lab_pelvis, fep - (lasi + rasi) / 2) * 1000
        reach = -p[side + "AsisTrocanterDistance"] - radius
        davis = [
            reach * np.cos(beta) + C * np.cos(theta) * np.sin(beta),
            sign * (p["InterAsisDistance"] / 2 - C * np.sin(theta)),
            reach * np.sin(beta) - C * np.cos(theta) * np.cos(beta),
        ]
        # Measured: rigid in the pelvis to 1e-4 mm and on the regression within 3e-4 mm.
        np.testing.assert_allclose(local_mm, np.tile(davis, (len(fep), 1)), atol=0.01)
    np.testing.assert_allclose(pelo, (lfep + rfep) / 2, atol=1e-6)  # measured 1.8e-7 m
    thigh_m = np.linalg.norm(lfep - lfeo, axis=1)
    assert 0.38 < thigh_m.min() and thigh_m.max() < 0.45  # 413.7-431.5 mm: a femur length
    # The tibia's proximal point is not the knee centre: 28.8 mm short of it on the left.
    assert (np.linalg.norm(ltip - lfeo, axis=1) > 0.02).all()


def test_angles_are_degrees_with_flexion_positive(real_data):
    static = read_nexus_outputs(real_data / "pycgm" / "Static_trial.c3d")
    movement = read_nexus_outputs(real_data / "pycgm" / "Movement_trial.c3d")
    for side in "lr":
        knee_static, knee = (
            static.angles(f"{side}_knee")[:, 0],
            movement.angles(f"{side}_knee")[:, 0],
        )
        # Standing: -4.3 / -6.4 deg. In the descent (the pelvis drops 0.96 m) the knees flex to
        # 102.6 / 87.0 deg.
        assert np.abs(knee_static).max() < 10.0
        assert knee.max() > 80.0 and knee.min() < 10.0
        assert static.angles(f"{side}_hip")[:, 0].mean() > 15.0  # 22.2 / 21.1 standing
    assert movement.n_frames == 323 and movement.first_frame == 695
    assert movement.rate_hz == 120.0
    assert not movement.centres_lab_m.flags.writeable


def test_file_without_plug_in_gait_outputs_is_refused_in_one_line(real_data):
    path = real_data / "ktk" / "kinematics_tennis_serve.c3d"
    with pytest.raises(InputFileError) as err:
        read_nexus_outputs(path)
    message = str(err.value)
    assert "\n" not in message
    assert str(path) in message and "point LFEP missing" in message


def _write_outputs(path: Path, **point_params) -> Path:
    """A C3D holding the 12 points the reader needs, value 1 everywhere, POINT:UNITS mm."""
    labels = [centre_point(j) for j in JOINTS] + [angle_point(j) for j in JOINTS]
    c3d = ezc3d.c3d()
    point = c3d["parameters"]["POINT"]
    point["RATE"]["value"] = [100.0]
    point["LABELS"]["value"] = labels
    point["UNITS"]["value"] = ["mm"]
    point["DESCRIPTIONS"]["value"] = [""] * len(labels)
    for name, value in point_params.items():
        c3d.add_parameter("POINT", name, value)
    c3d["data"]["points"] = np.ones((4, len(labels), 5))
    c3d.write(str(path))
    return path


def test_angle_units_are_read_never_guessed(tmp_path):
    angles = [angle_point(j) for j in JOINTS]
    undeclared = _write_outputs(tmp_path / "undeclared.c3d")
    with pytest.raises(InputFileError, match="LHipAngles is not listed in POINT:ANGLES"):
        read_nexus_outputs(undeclared)
    no_unit = _write_outputs(tmp_path / "no_unit.c3d", ANGLES=angles)
    with pytest.raises(InputFileError, match="POINT:ANGLE_UNITS missing"):
        read_nexus_outputs(no_unit)
    radians = read_nexus_outputs(
        _write_outputs(tmp_path / "rad.c3d", ANGLES=angles, ANGLE_UNITS=["rad"])
    )
    np.testing.assert_allclose(radians.angles_deg, np.degrees(1.0))
    np.testing.assert_allclose(radians.centres_lab_m, 0.001)


# --- our human36 keypoints and angles against Nexus ---------------------------------------

# Measured with human36 on the pycgm pair (scripts/compare_nexus.py), per joint: the trial mean
# of ours - Nexus in the Nexus segment the centre is fixed in (mm: anterior, +Y = subject's
# left, proximal), and the mean distance (mm). The models differ (Davis hips 2 cm from our
# scaled hips; Nexus' femur frames here are rotated ~40 deg about the femur, see flexion below,
# which puts its knee centres ~5 cm behind ours), so the distances are large but constant in the
# segment: what drifts when our joints move or our frames slip is that offset vector.
KEYPOINT_REFERENCE = {
    "l_hip": ((11.51, -3.47, -16.78), 20.87),
    "l_knee": ((48.53, 35.98, -5.70), 60.84),
    "l_ankle": ((26.53, 22.00, 4.71), 36.16),
    "r_hip": ((6.08, 12.87, -20.36), 25.04),
    "r_knee": ((53.69, -33.13, 6.38), 63.63),
    "r_ankle": ((17.63, -15.35, -4.41), 24.96),
}
# The bar: the offset vector may move by 2 mm. Runs reproduce it exactly (workers 1 or 2);
# a one-frame lag moves it 2.4 mm (left ankle) to 5.1 mm (hips), a 1 cm shift of the joint
# 9.1-10.0 mm. The mean distance alone cannot be the bar: it hides a shift square to the offset
# (+0.8 mm for 1 cm on 6 cm) and a lag one way shrinks it (the offset points along the travel).
OFFSET_BAR_MM = 2.0
MEAN_MARGIN_MM = 1.0


def _keypoint_failures(distances) -> list[str]:
    failures = []
    for d in distances:
        offset_mm, mean_mm = KEYPOINT_REFERENCE[d.joint]
        moved_mm = np.linalg.norm(np.array(d.offset_m) * 1000 - offset_mm)
        if moved_mm > OFFSET_BAR_MM:
            failures.append(f"{d.joint} offset moved {moved_mm:.1f} mm")
        if d.mean_m * 1000 > mean_mm + MEAN_MARGIN_MM:
            failures.append(f"{d.joint} mean {d.mean_m * 1000:.1f} mm")
    return failures


def test_keypoints_against_nexus_joint_centres(ik_h5, nexus):
    distances, _ = cn.compare(ik_h5, nexus)
    assert [d.joint for d in distances] == list(JOINTS)
    assert all(d.frames == 323 for d in distances)
    assert _keypoint_failures(distances) == []


def test_a_one_frame_lag_or_a_1cm_shift_fails_the_keypoint_check(ik_h5, nexus, segment_frames):
    ours, theirs = cn.our_keypoints_m(ik_h5), nexus.centres_lab_m
    lagged = {
        "ours late": cn.joint_distances(ours[1:], theirs[:-1], segment_frames[:-1], JOINTS),
        "ours early": cn.joint_distances(ours[:-1], theirs[1:], segment_frames[1:], JOINTS),
    }
    for axis in range(3):
        for sign in (1.0, -1.0):
            shift_m = np.zeros(3)
            shift_m[axis] = 0.01 * sign
            lagged[f"shift {shift_m}"] = cn.joint_distances(
                ours + shift_m, theirs, segment_frames, JOINTS
            )
    for what, distances in lagged.items():
        failed = {f.split()[0] for f in _keypoint_failures(distances) if "offset" in f}
        assert failed == set(JOINTS), what


def test_frames_align_best_without_lag(ik_h5, nexus):
    """Our hip and ankle velocities match Nexus' best at lag 0 among -3..3 frames."""
    ours, theirs = cn.our_keypoints_m(ik_h5), nexus.centres_lab_m
    v_ours, v_theirs = np.gradient(ours, axis=0), np.gradient(theirs, axis=0)
    lags = range(-3, 4)
    rms = [
        np.sqrt(np.nanmean((v_ours[5:-5] - np.roll(v_theirs, -k, axis=0)[5:-5]) ** 2, axis=(0, 2)))
        for k in lags
    ]
    best = np.array(lags)[np.argmin(np.array(rms), axis=0)]
    # Knees excluded: Nexus' knee centres sit ~5 cm off the flexion axis here, which tilts their
    # velocity (best lag +1 for both knees, 0.110 against 0.114 m/s at lag 0 on the left).
    for joint in ("l_hip", "r_hip", "l_ankle", "r_ankle"):
        assert best[JOINTS.index(joint)] == 0, joint


# Measured with human36 (scripts/compare_nexus.py): Pearson r and mean offset (ours - Nexus,
# deg) of flexion over the trial. The knee offsets are mostly Nexus': its femur frames are
# rotated internally here (hip internal rotation 31-42 deg throughout, 39-40 deg standing;
# knee "varus" up to 49 / 58 deg rising with flexion, r 0.92 / 0.94, the classic cross-talk of
# a misplaced thigh wand without KAD), which compresses PiG's mid-range knee flexion; standing,
# the knee offsets are 6.1 / 8.7 deg. Hip offsets are the pelvis frames' tilt difference.
FLEXION_REFERENCE = {
    "l_hip": (0.9956, 5.06),
    "l_knee": (0.9853, 14.64),
    "r_hip": (0.9705, 6.29),
    "r_knee": (0.9758, 21.35),
}
# r is no lag detector here (a one-frame lag moves it 0.001-0.015, either way): the keypoint
# offsets are.
R_MARGIN = 0.005
OFFSET_MARGIN_DEG = 1.5


def test_knee_and_hip_flexion_against_nexus(ik_h5, nexus):
    _, flexion = cn.compare(ik_h5, nexus)
    for f in flexion:
        r, offset_deg = FLEXION_REFERENCE[f.joint]
        assert f.correlation >= r - R_MARGIN, f
        assert abs(f.offset_deg - offset_deg) <= OFFSET_MARGIN_DEG, f


def test_flexion_sign_mapping_agrees_with_the_urdf_joints(ik_h5):
    """hip flexion = +z, knee flexion = -z of ZXY: the hip_Z / knee_Z coordinates (axis -Z,
    limits [0, 180] deg for the knee), which are flexion-positive by the URDF's definition."""
    ours = cn.our_flexion_deg(ik_h5)
    with h5py.File(ik_h5, "r") as h5:
        names = list(h5["coordinates"].attrs["names"])
        coordinates_deg = np.degrees(h5["coordinates"][()])
    for j, joint in enumerate(cn.FLEXION_JOINTS):
        side, kind = joint.split("_")
        name = f"{'left' if side == 'l' else 'right'}_{kind}_Z"
        # Measured 3.8e-6 deg: float32 storage of rotations/zxy_deg.
        np.testing.assert_allclose(ours[:, j], coordinates_deg[:, names.index(name)], atol=1e-4)
    assert ours[:, cn.FLEXION_JOINTS.index("l_knee")].max() > 80.0  # 106.5 deg in the descent


def test_frame_mismatch_is_refused(ik_h5, real_data):
    static = read_nexus_outputs(real_data / "pycgm" / "Static_trial.c3d")
    with pytest.raises(InputFileError) as err:
        cn.compare(ik_h5, static)
    message = str(err.value)
    assert "\n" not in message and "323 frames" in message and "498" in message
