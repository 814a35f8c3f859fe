"""Full frames for KinematicNet's pinhole model: undistortion, boxes, what a lens leaves.

The training repository projects with K, R and t only (its `dist` is stored, never used).
Undistorted frames keep K and the image size: pixel u of the written frame shows what an
ideal pinhole camera with the same K would see there (cv2.initUndistortRectifyMap with
newCameraMatrix = K, then cv2.remap, bilinear). So K is exact for the new frames and `dist`
is written as zeros. The price of keeping K: with barrel distortion (k1 < 0) the edge of
the recorded frame falls outside the pinhole image and is cut off; with pincushion
distortion the corners come out black. Views whose keypoints then leave the image are
dropped as the export drops them (min_keypoints_in_image).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import h5py
import numpy as np

from roofing_pipeline.cameras.projection import distort_normalized
from roofing_pipeline.cameras.rig import Camera
from roofing_pipeline.dataset.samples import view_boxes

_NO_DISTORTION = np.zeros(5)


def recording_cameras(h5: h5py.File, recording: int) -> tuple[Camera, ...]:
    """The cameras of one recording of a dataset file, in camera_names order."""
    cams = h5["recordings/cameras"]
    names = list(h5["camera_names"].asstr()[()])
    return tuple(
        Camera(
            name=name,
            image_size_px=tuple(int(v) for v in cams["image_size_px"][recording, c]),
            K_px=cams["K_px"][recording, c],
            distortion=cams["distortion"][recording, c],
            R_cam_world=cams["R_cam_world"][recording, c],
            t_cam_world_m=cams["t_cam_world_m"][recording, c],
        )
        for c, name in enumerate(names)
    )


def pinhole(camera: Camera) -> Camera:
    """The camera with the same K and pose and no distortion (what undistorted frames show)."""
    return camera.replace(distortion=_NO_DISTORTION)


@dataclass(frozen=True)
class PinholeViews:
    """Boxes of F samples in C cameras on the undistorted frames.

    bbox_tlbr_px: (F, C, 4) int32 (top, left, bottom, right), all zero where not visible.
    visible: (F, C) the export's visibility, and still visible on the pinhole image.
    """

    bbox_tlbr_px: np.ndarray
    visible: np.ndarray


def pinhole_views(
    cameras: Sequence[Camera],
    keypoints_lab_m: np.ndarray,
    visible: np.ndarray,
    *,
    margin_px: float,
    min_keypoints_in_image: int,
) -> PinholeViews:
    """Boxes of (F, K, 3) keypoints (lab, m) projected by the undistorted cameras.

    Same rule as the export's boxes (margin_px around the keypoints, clamped; a view needs
    min_keypoints_in_image keypoints in the image), restricted to the export's visible views.
    """
    views = view_boxes(
        [pinhole(c) for c in cameras],
        keypoints_lab_m,
        margin_px=margin_px,
        min_keypoints_in_image=min_keypoints_in_image,
    )
    keep = views.visible & np.asarray(visible, bool)
    return PinholeViews(np.where(keep[..., None], views.bbox_tlbr_px, 0).astype(np.int32), keep)


@dataclass(frozen=True)
class Undistorter:
    """cv2.remap maps taking a recorded frame of `camera` to its pinhole image (same K)."""

    camera: Camera
    map_x: np.ndarray
    map_y: np.ndarray

    def __call__(self, image: np.ndarray) -> np.ndarray:
        return cv2.remap(image, self.map_x, self.map_y, cv2.INTER_LINEAR, cv2.BORDER_CONSTANT)


def undistorter(camera: Camera) -> Undistorter:
    """One cv2.initUndistortRectifyMap per camera (newCameraMatrix = K, no rectification)."""
    K = np.asarray(camera.K_px, np.float64)
    map_x, map_y = cv2.initUndistortRectifyMap(
        K, np.asarray(camera.distortion, np.float64), None, K, camera.image_size_px, cv2.CV_16SC2
    )
    return Undistorter(camera, map_x, map_y)


def distortion_shift_px(
    K_px: np.ndarray, distortion: np.ndarray, points_px: np.ndarray
) -> np.ndarray:
    """(N,) px between pinhole pixels (N, 2) and where the lens (OpenCV model) puts them."""
    K = np.asarray(K_px, np.float64)
    f, c = K[[0, 1], [0, 1]], K[:2, 2]
    xy = (np.asarray(points_px, np.float64) - c) / f
    moved = distort_normalized(xy, np.asarray(distortion, np.float64)) * f + c
    return np.linalg.norm(moved - points_px, axis=1)


def image_distortion_px(
    K_px: np.ndarray, distortion: np.ndarray, image_size_px: tuple[int, int], *, n: int = 33
) -> float:
    """Largest shift (px) the lens model makes over an n x n grid spanning the image."""
    width, height = image_size_px
    u, v = np.meshgrid(np.linspace(-0.5, width - 0.5, n), np.linspace(-0.5, height - 0.5, n))
    grid = np.stack([u.ravel(), v.ravel()], axis=1)
    return float(distortion_shift_px(K_px, distortion, grid).max())


def max_distortion_coefficient(cameras: Sequence[Camera]) -> float:
    """Largest |coefficient| of the cameras' (k1, k2, p1, p2, k3), for messages."""
    return float(max(np.abs(c.distortion).max() for c in cameras))
