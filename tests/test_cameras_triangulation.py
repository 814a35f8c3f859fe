"""The training repository's linear triangulation, reimplemented: against a known truth, and
against learnable-triangulation's per-point loop, transcribed."""

from __future__ import annotations

import numpy as np
import pytest

from roofing_pipeline.cameras.projection import project_points, undistort_pixels
from roofing_pipeline.cameras.synthetic import ring_rig
from roofing_pipeline.cameras.triangulation import projection_matrix, triangulate_linear
from roofing_pipeline.errors import CalibrationError


def _their_loop(proj_matricies, points):
    """learnable-triangulation multiview.triangulate_point_from_multiple_views_linear
    (numpy version), as written there: one point, a Python loop over views."""
    A = np.zeros((2 * len(proj_matricies), 4))
    for j in range(len(proj_matricies)):
        A[j * 2 + 0] = points[j][0] * proj_matricies[j][2, :] - proj_matricies[j][0, :]
        A[j * 2 + 1] = points[j][1] * proj_matricies[j][2, :] - proj_matricies[j][1, :]
    _, _, vh = np.linalg.svd(A, full_matrices=False)
    point_3d_homo = vh[3, :]
    return point_3d_homo[:-1] / point_3d_homo[-1]


@pytest.fixture(scope="module")
def scene():
    rng = np.random.default_rng(7)
    points_m = rng.uniform([-0.8, -0.8, 0.0], [0.8, 0.8, 1.9], (50, 3))
    rig = ring_rig(4, image_size_px=(1280, 720), f_px=1000, distortion=(-0.3, 0.05, 0, 0, 0))
    # millimetres, as the repository's annotations hold them
    P = np.stack([projection_matrix(c.K_px, c.R_cam_world, c.t_cam_world_m * 1000) for c in rig])
    return points_m, rig, P


def test_triangulates_pinhole_pixels_to_the_truth(scene):
    points_m, rig, P = scene
    pinholes = [c.replace(distortion=np.zeros(5)) for c in rig]
    pixels = np.stack([project_points(c, points_m).points_px for c in pinholes], axis=1)
    ours = triangulate_linear(P, pixels)
    assert np.abs(ours - points_m * 1000).max() < 1e-6  # mm
    theirs = np.array([_their_loop(P, pixels[i]) for i in range(len(pixels))])
    assert np.abs(ours - theirs).max() < 1e-9
    # Two views suffice; batches of any leading shape.
    assert triangulate_linear(P[:2], pixels[:, :2].reshape(5, 10, 2, 2)).shape == (5, 10, 3)


def test_distorted_pixels_are_off_until_undistorted(scene):
    points_m, rig, P = scene
    recorded = np.stack([project_points(c, points_m).points_px for c in rig], axis=1)
    off = np.linalg.norm(triangulate_linear(P, recorded) - points_m * 1000, axis=1)
    assert off.mean() > 2.0  # mm: a pinhole triangulation of distorted pixels
    undistorted = np.stack([undistort_pixels(c, recorded[:, i]) for i, c in enumerate(rig)], 1)
    back = np.linalg.norm(triangulate_linear(P, undistorted) - points_m * 1000, axis=1)
    assert back.max() < 1e-3


def test_refuses_mismatched_shapes(scene):
    _, _, P = scene
    with pytest.raises(CalibrationError, match="V >= 2"):
        triangulate_linear(P, np.zeros((3, 2)))
    with pytest.raises(CalibrationError, match="V >= 2"):
        triangulate_linear(P[:1], np.zeros((1, 2)))
