"""Rotation conventions checked by value: matrices built by hand give the documented ZXY
angles, quaternions and 6D, and what ik.h5, the dataset and KinematicNet's annotations hold
agrees with rotations recomputed by hand from the stored matrices (`rotations/matrix`)."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import h5py
import numpy as np
import pytest
from rotations_by_hand import matrix_of_quat_wxyz, rx, ry, rz, wrapped_deg, zxy_deg

from roofing_pipeline.dataset.kinematicnet import to_kinematicnet
from roofing_pipeline.rotations import (
    matrix_to_6d,
    matrix_to_quat_wxyz,
    matrix_to_zxy_deg,
    zxy_deg_to_matrix,
)

ANGLES = [(30.0, -20.0, 50.0), (-120.0, 45.0, 10.0), (170.0, -80.0, -135.0), (0.0, 0.0, 90.0)]
HALF = np.sqrt(0.5)
HINGES = {"r_knee": "right_knee_Z", "l_knee": "left_knee_Z"}
HINGES |= {"r_elbow": "right_elbow_Z", "l_elbow": "left_elbow_Z"}
# Stored rotations are float32: recomputed from the float32 matrices, measured within
# 9.3e-6 deg (ZXY) and 1.3e-7 (quaternion -> matrix) on the shared session's trials.
ANGLE_TOL_DEG = 1e-4
QUAT_TOL = 1e-6


@pytest.mark.parametrize("angles", ANGLES)
def test_zxy_angles_are_rz_rx_ry_stored_z_x_y(angles):
    z, x, y = angles
    R = rz(z) @ rx(x) @ ry(y)
    np.testing.assert_allclose(matrix_to_zxy_deg(R), angles, rtol=0, atol=1e-10)
    np.testing.assert_allclose(zxy_deg_to_matrix(np.array(angles)), R, rtol=0, atol=1e-14)
    np.testing.assert_allclose(zxy_deg(R), angles, rtol=0, atol=1e-10)  # the helper itself


def test_quarter_turns_give_the_documented_quaternions():
    cases = [
        (rx(90), (HALF, HALF, 0, 0)),
        (ry(90), (HALF, 0, HALF, 0)),
        (rz(90), (HALF, 0, 0, HALF)),
        (rx(-90), (HALF, -HALF, 0, 0)),
        (rx(270), (HALF, -HALF, 0, 0)),  # w = cos 135 deg < 0: the sign flips to w >= 0
    ]
    for R, quat in cases:
        np.testing.assert_allclose(matrix_to_quat_wxyz(R), quat, rtol=0, atol=1e-15)


def test_6d_is_the_first_column_then_the_second():
    R = rz(30) @ rx(-20) @ ry(50)
    six = matrix_to_6d(R)
    expected = [R[0, 0], R[1, 0], R[2, 0], R[0, 1], R[1, 1], R[2, 1]]
    assert six.tolist() == expected


def test_conversions_keep_leading_axes():
    R = np.stack([[rz(a) @ rx(b) @ ry(c) for a, b, c in ANGLES]] * 2)  # (2, 4, 3, 3)
    np.testing.assert_allclose(matrix_to_zxy_deg(R), np.stack([ANGLES] * 2), atol=1e-10)
    assert matrix_to_quat_wxyz(R).shape == (2, 4, 4) and matrix_to_6d(R).shape == (2, 4, 6)


def _check_stored(R, zxy, quat, six, hinge):
    """Stored rotations (F, K, ...) against the hand conversions of the stored matrices."""
    by_hand = zxy_deg(R)
    diff = np.abs(wrapped_deg(zxy - by_hand))
    assert diff[:, ~hinge].max() <= ANGLE_TOL_DEG
    assert diff[:, hinge, 0].max() <= ANGLE_TOL_DEG  # flexion
    assert np.all(zxy[:, hinge, 1:] == 0)
    # Hinge matrices are pure rotations about z (the matrix itself is never zeroed).
    off_axis = R[:, hinge][..., [0, 1, 2, 2], [2, 2, 0, 1]]
    assert np.abs(off_axis).max() <= 1e-12 and np.all(R[:, hinge, 2, 2] == 1)
    assert (quat[..., 0] >= 0).all()
    assert np.abs(matrix_of_quat_wxyz(quat) - R).max() <= QUAT_TOL
    assert np.array_equal(six, np.concatenate([R[..., :, 0], R[..., :, 1]], axis=-1))


def _urdf_axes(urdf: Path) -> dict[str, tuple[float, ...]]:
    joints = ET.parse(urdf).getroot().iter("joint")
    return {
        j.get("name"): tuple(float(v) for v in j.find("axis").get("xyz").split())
        for j in joints
        if j.find("axis") is not None
    }


def test_ik_h5_rotations_agree_with_their_matrices(synthetic_run):
    for trial in synthetic_run.ik:
        with h5py.File(trial.folder / "ik.h5", "r") as h5:
            r = {k: h5[f"rotations/{k}"][()] for k in ("matrix", "zxy_deg", "quat_wxyz", "6d")}
            hinge = h5["hinge"][()]
        assert r["matrix"].shape[0] == 150 and np.isfinite(r["matrix"]).all()
        _check_stored(r["matrix"], r["zxy_deg"], r["quat_wxyz"], r["6d"], hinge)


def test_hinge_flexion_is_the_urdf_coordinate_in_degrees(synthetic_run):
    """The knee's and elbow's first ZXY angle is its URDF coordinate in degrees, signed by
    the joint axis: the URDF's knees turn about -z (so flexion is stored negative, as
    OpenSim's knee_angle), its elbows about +z."""
    trial = synthetic_run.ik[0]
    axes = _urdf_axes(trial.folder.parents[2] / "subjects" / trial.key[0] / "model.urdf")
    assert {HINGES[k]: axes[HINGES[k]] for k in HINGES} == {
        "right_knee_Z": (0, 0, -1), "left_knee_Z": (0, 0, -1),
        "right_elbow_Z": (0, 0, 1), "left_elbow_Z": (0, 0, 1),
    }  # fmt: skip
    with h5py.File(trial.folder / "ik.h5", "r") as h5:
        keypoints = [n.decode() for n in h5["keypoint_names"][()]]
        names = list(h5["coordinates"].attrs["names"])
        coordinates, zxy = h5["coordinates"][()], h5["rotations/zxy_deg"][()]
    for keypoint, joint in HINGES.items():
        flexion = np.rad2deg(coordinates[:, names.index(joint)])
        assert flexion.max() > 60  # the trial bends it (crouching, hammering)
        stored = zxy[:, keypoints.index(keypoint), 0]
        # Measured within 7.4e-6 deg (float32 storage).
        np.testing.assert_allclose(stored, axes[joint][2] * flexion, rtol=0, atol=ANGLE_TOL_DEG)


def test_dataset_rotations_agree_with_their_matrices_and_the_ik_rows(synthetic_run):
    with h5py.File(synthetic_run.dataset, "r") as h5:
        s = h5["samples"]
        r = {k: s[f"rotations/{k}"][()] for k in ("matrix", "zxy_deg", "quat_wxyz", "6d")}
        hinge = h5["hinge"][()]
        recording, mocap = s["recording_idx"][()], s["mocap_idx"][()]
        rec = h5["recordings"]
        keys = [
            (h5["subject_names"].asstr()[i], h5["trial_names"].asstr()[j])
            for i, j in zip(rec["subject_idx"][()], rec["trial_idx"][()], strict=True)
        ]
        frames = rec["n_video_frames"][()]
    _check_stored(r["matrix"], r["zxy_deg"], r["quat_wxyz"], r["6d"], hinge)
    folders = {t.key: t.folder for t in synthetic_run.ik}
    assert sorted(keys) == sorted(folders)
    for k, key in enumerate(keys):
        with h5py.File(folders[key] / "ik.h5", "r") as h5:
            ik_matrix = h5["rotations/matrix"][()]
        rows = recording == k
        assert rows.sum() == frames[k]  # every video frame is a sample here
        np.testing.assert_array_equal(r["matrix"][rows], ik_matrix[mocap[rows]])


def test_kinematicnet_rotations_are_the_zxy_angles_of_the_matrices(synthetic_run, tmp_path):
    with pytest.warns(UserWarning, match="crop: false"):  # stored crops: no video decoding
        to_kinematicnet(
            synthetic_run.dataset, tmp_path / "kn", frames="crops", rotations="full",
            progress=False,
        )  # fmt: skip
    table = np.load(tmp_path / "kn" / "annotations.npy", allow_pickle=True).item()["table"]
    with h5py.File(synthetic_run.dataset, "r") as h5:
        R, hinge = h5["samples/rotations/matrix"][()], h5["hinge"][()]
    expected = zxy_deg(R)
    expected[:, hinge, 1:] = 0.0
    diff = np.abs(wrapped_deg(table["rotations"] - expected))
    assert table["rotations"].shape == (len(R), 14, 3) and diff.max() <= ANGLE_TOL_DEG
