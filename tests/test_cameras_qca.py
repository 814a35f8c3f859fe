"""Qualisys calibrations (.qca.txt) against physics and against Pose2Sim's conversion.

The shared file is QTM's export of Pose2Sim's demo (4 video cameras, 1088x1920 portrait).
Pose2Sim's own conversion (Pose2Sim/Utilities/calib_qca_to_toml.py, perfanalytics/pose2sim
@ b31215c8, read_qca, world_to_camera_persp, rotate_cam, calib_qca_to_toml_func) is
reproduced rule by rule below as the reference to check against; where ours differs, the test
says which is right and why.
"""

from __future__ import annotations

import shutil
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from conftest import SHARED

from roofing_pipeline.cameras.io import read_rig
from roofing_pipeline.cameras.projection import project_points
from roofing_pipeline.cameras.qca import read_qca
from roofing_pipeline.errors import CalibrationError

QCA = SHARED / "real" / "pose2sim_demo" / "Calib.qca.txt"


def _pose2sim(path) -> dict[str, dict[str, np.ndarray]]:
    """Pose2Sim's conversion of each camera (binning factor 1), as its code computes it."""
    root = ET.parse(path).getroot()
    out = {}
    for camera in root.findall("cameras/camera"):
        video, intr, tf = (
            camera.find("fov_video"),
            camera.find("intrinsic"),
            camera.find("transform"),
        )
        g = lambda e, k: float(e.get(k))  # noqa: E731
        size = (g(video, "right") - g(video, "left"), g(video, "bottom") - g(video, "top"))
        dist = np.array([g(intr, k) / 64 for k in ("radialDistortion1", "radialDistortion2",
                         "tangentalDistortion1", "tangentalDistortion2")])  # fmt: skip
        fu, fv = g(intr, "focalLengthU") / 64, g(intr, "focalLengthV") / 64
        cu = g(intr, "centerPointU") / 64 - g(video, "left")
        cv = g(intr, "centerPointV") / 64 - g(video, "top")
        K = np.array([[fu, 0, cu], [0, fv, cv], [0, 0, 1]])
        r = np.array([[g(tf, f"r{i}{j}") for j in "123"] for i in "123"])
        T = np.array([g(tf, k) for k in "xyz"]) / 1000
        by_line = r.T  # read_qca: "Rotation (by-column to by-line)"
        R = by_line.T  # world_to_camera_persp: r = r.T
        t = -R @ T
        Rx = np.diag([1.0, -1.0, -1.0])  # rotate_cam(ang_x=pi)
        out[camera.get("serial")] = {
            "size": np.array(size), "K": K, "dist": dist, "R": Rx @ R, "t": Rx @ t / 1000,
        }  # fmt: skip
    return out


def test_against_pose2sims_conversion_each_difference_explained():
    ours, theirs = read_qca(QCA), _pose2sim(QCA)
    assert ours.names == ("cam01", "cam02", "cam03", "cam04") == tuple(theirs)
    for camera in ours:
        ref = theirs[camera.name]
        # Same: K (focal lengths and principal point, CU / 64 less the window's corner) and R.
        np.testing.assert_allclose(camera.K_px, ref["K"], rtol=0, atol=1e-9)
        np.testing.assert_allclose(camera.R_cam_world, ref["R"], rtol=0, atol=1e-12)
        # Image size: the window's edges are pixels (0..1087), so 1088 wide; Pose2Sim's
        # right - left drops one (1087 x 1919), for a video whose frames are 1088 x 1920.
        assert camera.image_size_px == (1088, 1920)
        np.testing.assert_array_equal(ref["size"], (1087, 1919))
        # Translation: Pose2Sim divides the mm by 1000 twice (read_qca, then the last step):
        # its cameras would sit 2-4 mm from the origin; ours are where x, y, z (mm) say.
        np.testing.assert_allclose(ref["t"] * 1000, camera.t_cam_world_m, rtol=0, atol=1e-12)
        # Distortion: coefficients of normalised coordinates carry no unit, so no pixel
        # factor can apply to them (one in CU would scale k1 by 64^2 and k2 by 64^4, not both
        # by 64): ours are the file's, Pose2Sim's the file's / 64.
        np.testing.assert_allclose(ref["dist"] * 64, camera.distortion[:4], rtol=0, atol=1e-15)


def test_the_cameras_look_at_the_capture_volume():
    """Physics: each camera has the lab's origin and a point 1.5 m above it in front of it,
    inside its image, with the higher point higher in the image (portrait cameras, upright).
    The other reading of QTM's rotation (its columns as the camera's axes) fails it."""
    rig = read_qca(QCA)
    points = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 1.5]])
    for camera in rig:
        projected = project_points(camera, points)
        assert projected.in_front.all(), camera.name
        (u0, v0), (u1, v1) = projected.points_px
        for u, v in ((u0, v0), (u1, v1)):
            assert 0 <= u < camera.width_px and 0 <= v < camera.height_px, (camera.name, u, v)
        assert v1 < v0, camera.name
        columns = camera.replace(
            R_cam_world=np.diag([1.0, -1.0, -1.0])
            @ (np.diag([1.0, -1.0, -1.0]) @ camera.R_cam_world).T
        )
        columns = columns.replace(t_cam_world_m=-columns.R_cam_world @ camera.center_world_m)
        wrong = project_points(columns, points)
        inside = wrong.in_front & np.all(
            (wrong.points_px >= 0) & (wrong.points_px < camera.image_size_px), axis=1
        )
        assert not inside.all(), camera.name


def test_read_rig_takes_both_suffixes(tmp_path):
    copy = tmp_path / "session.qca"
    shutil.copyfile(QCA, copy)
    assert read_rig(copy).allclose(read_rig(QCA))


def _edited(tmp_path, **changes):
    tree = ET.parse(QCA)
    camera = tree.getroot().find("cameras/camera")
    for key, (tag, value) in changes.items():
        (camera if tag is None else camera.find(tag)).set(key, value)
    path = tmp_path / "edited.qca.txt"
    tree.write(path)
    return path


def test_bad_calibrations_are_one_line_naming_the_camera(tmp_path):
    with pytest.raises(CalibrationError, match=r"camera 'cam01': viewrotation 90 is not supported"):
        read_qca(_edited(tmp_path, viewrotation=(None, "90")))
    with pytest.raises(CalibrationError, match=r"camera 'cam01': intrinsic focalLengthU"):
        read_qca(_edited(tmp_path, focalLengthU=("intrinsic", "wide")))
    assert read_qca(_edited(tmp_path, active=(None, "0"))).names == ("cam02", "cam03", "cam04")
