"""Linear (DLT) triangulation from pinhole projection matrices, as the training repository does.

The same linear algebra as learnable-triangulation's
`multiview.triangulate_point_from_multiple_views_linear` (KinematicNet builds on it): for
each view two rows u P[2] - P[0], v P[2] - P[1] of A, the point is the right singular vector
of A with the smallest singular value. It knows nothing of lens distortion: pixels must be
those of a pinhole camera with the given K for the result to be exact.
"""

from __future__ import annotations

import numpy as np

from roofing_pipeline.errors import CalibrationError


def projection_matrix(K_px, R_cam_world, t_cam_world) -> np.ndarray:
    """(3, 4) P = K [R | t]; t in the unit the triangulated points will come out in."""
    Rt = np.hstack([np.asarray(R_cam_world, float), np.asarray(t_cam_world, float).reshape(3, 1)])
    return np.asarray(K_px, float) @ Rt


def triangulate_linear(projections: np.ndarray, points_px: np.ndarray) -> np.ndarray:
    """(..., 3) points from V >= 2 views: projections (V, 3, 4), points_px (..., V, 2) pixels.

    The unit of the result is that of the projection matrices' translations.
    """
    P = np.asarray(projections, float)
    x = np.asarray(points_px, float)
    if P.ndim != 3 or P.shape[1:] != (3, 4) or P.shape[0] < 2 or x.shape[-2:] != (len(P), 2):
        raise CalibrationError(
            f"triangulation needs (V, 3, 4) projections and (..., V, 2) pixels, V >= 2; "
            f"got {P.shape} and {x.shape}"
        )
    rows_u = x[..., 0, None] * P[:, 2] - P[:, 0]  # (..., V, 4)
    rows_v = x[..., 1, None] * P[:, 2] - P[:, 1]
    A = np.stack([rows_u, rows_v], axis=-2).reshape(*x.shape[:-2], 2 * len(P), 4)
    homogeneous = np.linalg.svd(A)[2][..., 3, :]
    return homogeneous[..., :3] / homogeneous[..., 3:]
