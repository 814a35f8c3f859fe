"""Export settings: every default of the training-set export lives here."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class ExportSettings:
    """How samples are cut from the videos.

    bbox_margin_px: margin around the projected keypoints' box (px), clamped to the image.
    crops: store per-camera crops; crop_size_px: their side (px, square, resized).
    jpeg: store crops JPEG-compressed (else raw uint8 BGR); jpeg_quality: 0-100.
    black_threshold: mean intensity (0-255) below which a frame counts as black and is skipped.
    frame_step: keep every n-th video frame (1 = all).
    min_keypoints_in_image: a view counts as visible when at least this many of the 14
        keypoints project in front of the camera and inside the image (14: all of them, so
        that every stored box contains every keypoint); other views get an all-zero box.
    """

    bbox_margin_px: float = 100.0
    crops: bool = True
    crop_size_px: int = 256
    jpeg: bool = True
    jpeg_quality: int = 90
    black_threshold: float = 10.0
    frame_step: int = 1
    min_keypoints_in_image: int = 14
