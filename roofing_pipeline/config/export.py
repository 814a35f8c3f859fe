"""Export settings: every default of the training-set export lives here."""

from __future__ import annotations

from dataclasses import dataclass, field

from roofing_pipeline.rules import check_fields, flag, number, whole


@dataclass(frozen=True)
class ExportSettings:
    """How samples are cut from the videos.

    bbox_margin_px: margin around the projected keypoints' box (px), clamped to the image.
    crops: store per-camera crops; crop_size_px: their side (px, square, resized).
    jpeg: store crops JPEG-compressed (else raw uint8 BGR); jpeg_quality: 0-100.
    black_threshold: mean intensity (0-255) below which a frame counts as black and is skipped.
    frame_step: keep every n-th video frame (1 = all).
    min_keypoints_in_image: a view counts as visible when at least this many of the 14
        keypoints (of those the model has, if fewer) project in front of the camera and
        inside the image (14: all of them, so that every stored box contains every
        keypoint); other views get an all-zero box.
    """

    bbox_margin_px: float = field(default=100.0, metadata=number(at_least=0))
    crops: bool = field(default=True, metadata=flag())
    crop_size_px: int = field(default=256, metadata=whole(at_least=8))
    jpeg: bool = field(default=True, metadata=flag())
    jpeg_quality: int = field(default=90, metadata=whole(at_least=0, at_most=100))
    black_threshold: float = field(default=10.0, metadata=number(at_least=0, at_most=255))
    frame_step: int = field(default=1, metadata=whole(at_least=1))
    min_keypoints_in_image: int = field(default=14, metadata=whole(at_least=1, at_most=14))

    def __post_init__(self) -> None:
        check_fields(self, "settings.export")


@dataclass(frozen=True)
class KinematicNetCheckSettings:
    """Limits of `check-kinematicnet` (see docs/dataset_h5.md, "Checking a conversion").

    cuboid_half_side_mm: half side of the training repository's cuboid (its configs'
        model.cuboid_side 2500 mm: 1250). A sample with its pelvis outside is an error (the
        volume misses the body), one with another joint outside a warning.
    root_modes: the configs checked, by their model.root_mode: "global" centres the cuboid
        on keypoint 6, "local" on the origin of the written frame.
    batch_size, val_batch_size: the configs' opt.batch_size and opt.val_batch_size; the
        repository's loaders drop a last partial batch, so fewer samples is an error.
    min_inside_fraction: per subject and camera, the least fraction (0-1) of keypoints of
        visible views whose pinhole projection lies inside the box; less is an error.
    max_distortion_px: the largest shift (px) the written cameras' dist makes at the
        keypoints that is still a warning; more is an error (a pinhole trainer puts its
        targets that far from what the images show). Any shift above 0.5 px is warned about.
    """

    cuboid_half_side_mm: float = 1250.0
    root_modes: tuple[str, ...] = ("global", "local")
    batch_size: int = 32
    val_batch_size: int = 8
    min_inside_fraction: float = 0.99
    max_distortion_px: float = 5.0
