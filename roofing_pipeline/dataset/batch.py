"""Samples accepted but not yet written: their crops, and the rows they add to each dataset."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from roofing_pipeline.cameras.rig import Camera
from roofing_pipeline.dataset.inputs import UNCERTAINTY_FIELDS, IKTrial
from roofing_pipeline.dataset.samples import ViewBoxes, crop_intrinsics, crop_view, encode_jpeg


def view_crops(
    frames: Sequence[np.ndarray],
    boxes_tlbr_px: np.ndarray,
    visible: np.ndarray,
    cameras: Sequence[Camera],
    *,
    mode: str,
    size_px: int,
    jpeg_quality: int,
) -> tuple[list[np.ndarray], np.ndarray]:
    """Per view the crop (mode "jpeg": bytes, empty when not visible; "raw": P x P x 3
    pixels, zeros when not visible) and the (C, 3, 3) crop K (zeros when not visible)."""
    crops, K = [], np.zeros((len(frames), 3, 3))
    for c, frame in enumerate(frames):
        if not visible[c]:
            shape = (0,) if mode == "jpeg" else (size_px, size_px, 3)
            crops.append(np.zeros(shape, np.uint8))
            continue
        crop = crop_view(frame, boxes_tlbr_px[c], size_px=size_px)
        crops.append(encode_jpeg(crop, quality=jpeg_quality) if mode == "jpeg" else crop)
        K[c] = crop_intrinsics(cameras[c].K_px, boxes_tlbr_px[c], size_px=size_px)
    return crops, K


class SampleBatch:
    """Accepted samples of one recording: video frame, mocap row, crops, crop K."""

    def __init__(self, mode: str, n_cameras: int) -> None:
        self.mode, self.n_cameras = mode, n_cameras
        self.frames: list[int] = []
        self.mocap: list[int] = []
        self.crops: list[list[np.ndarray]] = []
        self.K_crop: list[np.ndarray] = []

    def __len__(self) -> int:
        return len(self.frames)

    def add(self, frame: int, mocap: int, crops: list, K_crop: np.ndarray | None) -> None:
        self.frames.append(frame)
        self.mocap.append(mocap)
        self.crops.append(crops)
        self.K_crop.append(K_crop)

    def _crop_column(self) -> np.ndarray:
        if self.mode == "jpeg":  # (n, C) object array of 1-D uint8 arrays
            out = np.empty((len(self), self.n_cameras), dtype=object)
            for i, views in enumerate(self.crops):
                for c, data in enumerate(views):
                    out[i, c] = data
            return out
        return np.stack([np.stack(views) for views in self.crops])

    def columns(self, ik: IKTrial, boxes: ViewBoxes, ids: tuple[int, int, int]) -> dict:
        """Rows for every per-sample dataset (layout names); ids = (recording, subject, trial)."""
        m = np.asarray(self.mocap, np.int64)
        n = len(m)
        rec, subject, trial = ids
        columns = {
            "samples/recording_idx": np.full(n, rec, np.int32),
            "samples/subject_idx": np.full(n, subject, np.int32),
            "samples/trial_idx": np.full(n, trial, np.int32),
            "samples/frame_idx": np.asarray(self.frames, np.int32),
            "samples/mocap_idx": m.astype(np.int32),
            "samples/time_s": ik.time_s[m],
            "samples/keypoints_lab_m": ik.keypoints_lab_m[m],
            "samples/pelvis_translation_lab_m": ik.keypoints_lab_m[m, 0],
            "samples/rotations/matrix": ik.rotation_matrix[m],
            "samples/rotations/zxy_deg": ik.rotation_zxy_deg[m],
            "samples/rotations/quat_wxyz": ik.rotation_quat_wxyz[m],
            "samples/rotations/6d": ik.rotation_6d[m],
            **_uncertainty_columns(ik, m),
            "samples/flags": ik.flags[m],
            "samples/marker_rms_m": ik.marker_rms_m[m],
            "samples/marker_max_m": ik.marker_max_m[m],
            "samples/keypoints_px": boxes.keypoints_px[m],
            "samples/bbox_tlbr_px": boxes.bbox_tlbr_px[m],
            "samples/visible": boxes.visible[m],
        }
        if self.mode != "none":
            columns["samples/K_crop_px"] = np.stack(self.K_crop)
            columns[f"crops/{self.mode}"] = self._crop_column()
        return columns


def _uncertainty_columns(ik: IKTrial, m: np.ndarray) -> dict[str, np.ndarray]:
    """samples/uncertainty/* at mocap rows m: ik.h5's error bars, NaN where it has none."""
    out = {}
    K = ik.keypoints_lab_m.shape[1]
    shapes = {"keypoints_cov_m2": (K, 3, 3), "keypoints_sd_m": (K, 3),
              "rotations_zxy_sd_deg": (K, 3), "rotations_angle_sd_deg": (K,)}  # fmt: skip
    for name in UNCERTAINTY_FIELDS:
        if ik.uncertainty is None:
            value = np.full((len(m), *shapes[name]), np.nan, np.float32)
        else:
            value = ik.uncertainty[name][m]
        out[f"samples/uncertainty/{name}"] = value
    return out
