"""uncertainty.npy of a KinematicNet conversion: the samples' error bars, row for row with
annotations.npy's table (the repository's loader does not read it; a training loss may).

A structured (N,) array in the table's row order (the same samples kept), from the dataset's
samples/uncertainty/ (ik.h5 uncertainty/, docs/dataset_h5.md): `keypoints_cov_mm2` (14, 3, 3)
f4 mm^2 (lab axes: moving the origin leaves a covariance unchanged), `keypoints_sd_mm`
(14, 3) f4 mm per lab axis, `rotations_zxy_sd_deg` (14, 3) f4 of the table's `rotations`
(z, x, y); rotations --rotations seed writes as identity (ankles, wrists) have sd 0. NaN
where the dataset has no error bars (an ik run with uncertainty = false).
"""

from __future__ import annotations

import h5py
import numpy as np

from roofing_pipeline.dataset.kinematicnet_labels import label_rotations

FILE = "uncertainty.npy"
_MM2_PER_M2 = 1e6


def uncertainty_dtype() -> np.dtype:
    return np.dtype([
        ("keypoints_cov_mm2", np.float32, (14, 3, 3)),
        ("keypoints_sd_mm", np.float32, (14, 3)),
        ("rotations_zxy_sd_deg", np.float32, (14, 3)),
    ])  # fmt: skip


def uncertainty_table(h5: h5py.File, kept: np.ndarray, *, rotations: str) -> np.ndarray:
    """The rows of uncertainty.npy for the samples `kept` ((N,) bool, as the table keeps
    them), from a dataset that follows the layout (samples/uncertainty/ is one of its
    datasets: NaN where the IK wrote no error bars)."""
    group = h5["samples/uncertainty"]
    rows = np.flatnonzero(kept)
    out = np.empty(len(rows), uncertainty_dtype())
    out["keypoints_cov_mm2"] = group["keypoints_cov_m2"][()][rows] * _MM2_PER_M2
    out["keypoints_sd_mm"] = group["keypoints_sd_m"][()][rows] * 1e3
    # as the table's rotations are written: a rotation written as identity has sd 0
    names = list(h5["keypoint_names"].asstr()[()])
    sd = group["rotations_zxy_sd_deg"][()][rows]
    out["rotations_zxy_sd_deg"] = label_rotations(sd, names, mode=rotations)
    return out
