"""Per-view sample geometry: keypoint boxes, crops, and the intrinsics of a crop.

Pixels follow docs/cameras.md: (u, v), pixel (0, 0) is the centre of the top-left pixel,
so pixel column j covers u in [j - 0.5, j + 0.5]. A box (top, left, bottom, right) in whole
pixels, as learnable-triangulation's `bbox_by_camera_tlbr`, holds rows top..bottom-1 and
columns left..right-1 (the right and bottom edges are exclusive, as in PIL's crop and numpy
slicing): it covers u in [left - 0.5, right - 0.5], v in [top - 0.5, bottom - 0.5].
An all-zero box marks a view in which the subject is not visible.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from roofing_pipeline.cameras.projection import in_image, project_points
from roofing_pipeline.cameras.rig import Camera
from roofing_pipeline.errors import VideoError


@dataclass(frozen=True)
class ViewBoxes:
    """Boxes of F frames in C cameras.

    keypoints_px: (F, C, K, 2) distorted pixels of the keypoints; NaN where not in front and
        for keypoints the model lacks.
    bbox_tlbr_px: (F, C, 4) int32 (top, left, bottom, right); all zero where not visible.
    visible: (F, C) True where at least `min_keypoints_in_image` keypoints (or every one the
        model has, if fewer) are in front of the camera and inside the image (and the
        frame's keypoints are finite).
    """

    keypoints_px: np.ndarray
    bbox_tlbr_px: np.ndarray
    visible: np.ndarray


def box_tlbr(
    points_px: np.ndarray, *, image_size_px: tuple[int, int], margin_px: float
) -> np.ndarray:
    """(..., 4) int32 boxes around (..., K, 2) pixels, grown by `margin_px`, clamped to the image.

    The box covers every pixel that [min - margin, max + margin] touches; NaN points are
    ignored (a row of only NaN gives garbage: mask it out with the visibility).
    """
    width, height = image_size_px
    missing = np.isnan(points_px)
    lo = np.where(missing, np.inf, points_px).min(axis=-2) - margin_px
    hi = np.where(missing, -np.inf, points_px).max(axis=-2) + margin_px
    lo = np.nan_to_num(lo, posinf=0.0, neginf=0.0)
    hi = np.nan_to_num(hi, posinf=0.0, neginf=0.0)
    left = np.clip(np.floor(lo[..., 0] + 0.5), 0, width)
    top = np.clip(np.floor(lo[..., 1] + 0.5), 0, height)
    right = np.clip(np.ceil(hi[..., 0] + 0.5), 0, width)
    bottom = np.clip(np.ceil(hi[..., 1] + 0.5), 0, height)
    return np.stack([top, left, bottom, right], axis=-1).astype(np.int32)


def view_boxes(
    cameras: Sequence[Camera],
    keypoints_lab_m: np.ndarray,
    *,
    margin_px: float,
    min_keypoints_in_image: int,
    keypoints_present: np.ndarray | None = None,
) -> ViewBoxes:
    """Project (F, K, 3) keypoints (lab, m) into every camera and box them (see ViewBoxes).

    keypoints_present: (K,) False for keypoints the model lacks (NaN in every frame): they
    are left out of the boxes, and a view needs min(min_keypoints_in_image, keypoints
    present) of them in the image (default: every keypoint present).
    """
    F, K = keypoints_lab_m.shape[:2]
    present = np.ones(K, bool) if keypoints_present is None else np.asarray(keypoints_present)
    needed = min(min_keypoints_in_image, int(present.sum()))
    finite = np.isfinite(keypoints_lab_m[:, present]).all(axis=(1, 2))
    points = np.where(finite[:, None, None] & present[:, None], keypoints_lab_m, 0.0)
    points = points.reshape(-1, 3)
    pixels = np.empty((F, len(cameras), K, 2))
    boxes = np.zeros((F, len(cameras), 4), np.int32)
    visible = np.zeros((F, len(cameras)), bool)
    for c, camera in enumerate(cameras):
        projection = project_points(camera, points)
        inside = (in_image(camera, projection.points_px) & projection.in_front).reshape(F, K)
        pixels[:, c] = projection.points_px.reshape(F, K, 2)
        pixels[:, c, ~present] = np.nan  # the box ignores NaN pixels
        visible[:, c] = finite & (inside[:, present].sum(axis=1) >= needed)
        box = box_tlbr(pixels[:, c], image_size_px=camera.image_size_px, margin_px=margin_px)
        # A box of zero area cannot be cropped: the view counts as not visible.
        visible[:, c] &= (box[:, 2] > box[:, 0]) & (box[:, 3] > box[:, 1])
        boxes[:, c] = np.where(visible[:, c, None], box, 0)
    pixels[~finite] = np.nan
    return ViewBoxes(keypoints_px=pixels, bbox_tlbr_px=boxes, visible=visible)


def box_contains(box_tlbr_px: np.ndarray, points_px: np.ndarray) -> np.ndarray:
    """(...,) True where every one of the (..., K, 2) pixels lies inside the (..., 4) box."""
    top, left, bottom, right = np.moveaxis(np.asarray(box_tlbr_px, np.float64), -1, 0)
    u, v = points_px[..., 0], points_px[..., 1]
    with np.errstate(invalid="ignore"):
        inside = (
            (u >= left[..., None] - 0.5)
            & (u <= right[..., None] - 0.5)
            & (v >= top[..., None] - 0.5)
            & (v <= bottom[..., None] - 0.5)
        )
    return inside.all(axis=-1)


def crop_view(frame: np.ndarray, box_tlbr_px: np.ndarray, *, size_px: int) -> np.ndarray:
    """The box's pixels resampled to (size_px, size_px), pixel centres mapped as crop_intrinsics.

    A side shrunk by k >= 2 is first averaged over blocks of k pixels (cv2.INTER_AREA at
    integer factors: anti-aliased, and 5x cheaper than INTER_AREA at the exact factor, which
    also misplaces content by up to 0.08 px); the rest is bilinear (cv2.warpAffine, exact
    mapping). The last < k rows or columns of the box enter only through the border.
    """
    top, left, bottom, right = (int(v) for v in box_tlbr_px)
    patch = frame[top:bottom, left:right]
    if patch.shape[0] != bottom - top or patch.shape[1] != right - left or patch.size == 0:
        raise VideoError(
            f"box {tuple(box_tlbr_px)} does not fit a {frame.shape[1]}x{frame.shape[0]} frame"
        )
    h, w = patch.shape[:2]
    ky, kx = max(h // size_px, 1), max(w // size_px, 1)
    if kx > 1 or ky > 1:
        hk, wk = h // ky, w // kx
        patch = cv2.resize(patch[: hk * ky, : wk * kx], (wk, hk), interpolation=cv2.INTER_AREA)
    # Destination pixel u' samples the box at u = (u' + 0.5) w / size - 0.5, i.e. the
    # block-averaged patch at (u + 0.5) / kx - 0.5 (same in v).
    ax, ay = w / (size_px * kx), h / (size_px * ky)
    M = np.array([[ax, 0.0, 0.5 * ax - 0.5], [0.0, ay, 0.5 * ay - 0.5]])
    return cv2.warpAffine(
        patch,
        M,
        (size_px, size_px),
        flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
        borderMode=cv2.BORDER_REPLICATE,
    )


def crop_intrinsics(K_px: np.ndarray, box_tlbr_px: np.ndarray, *, size_px: int) -> np.ndarray:
    """(3, 3) K of the crop: shift by the box corner, scale by size_px / box size (per axis).

    Pixel centres map as u' = (u + 0.5) * s - 0.5, as crop_view samples them. Distortion
    acts on normalised coordinates, so the crop keeps the full frame's coefficients.
    (learnable-triangulation's update_after_crop/resize drop the half pixel: their cx differs
    from ours by 0.5 * (s - 1) px.)
    """
    top, left, bottom, right = (float(v) for v in box_tlbr_px)
    sx, sy = size_px / (right - left), size_px / (bottom - top)
    K = np.array(K_px, dtype=np.float64)
    return np.array(
        [
            [K[0, 0] * sx, 0.0, (K[0, 2] - left + 0.5) * sx - 0.5],
            [0.0, K[1, 1] * sy, (K[1, 2] - top + 0.5) * sy - 0.5],
            [0.0, 0.0, 1.0],
        ]
    )


def encode_jpeg(image: np.ndarray, *, quality: int) -> np.ndarray:
    """JPEG bytes (1-D uint8) of a BGR uint8 image (cv2.imencode)."""
    ok, data = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise VideoError(f"JPEG encoding failed for an image of shape {image.shape}")
    return data.reshape(-1)


def decode_jpeg(data: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 BGR image of JPEG bytes (cv2.imdecode)."""
    image = cv2.imdecode(np.asarray(data, np.uint8), cv2.IMREAD_COLOR)
    if image is None:
        raise VideoError(f"{len(data)} bytes are not a decodable JPEG image")
    return image
