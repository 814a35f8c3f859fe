"""ik.h5's uncertainty/ group: every frame's error bars, written once the trial is solved."""

from __future__ import annotations

import json

import h5py
import numpy as np

from roofing_pipeline.ik.uncertainty_trial import (
    NoiseLevels,
    TrialUncertainty,
    estimate_noise,
    frame_uncertainty,
    weighted_anchors,
)

# Frames converted and written at a time (the NumPy path's interpolation arrays: ~4 kB a
# frame; one block for most trials: each costs 0.3 ms of HDF5 and NumPy calls).
BLOCK_FRAMES = 8192

NOISE_MODEL = (
    "marker noise isotropic, independent between markers, one level per trial and class "
    "(measured, gap-filled), estimated from the fitted residuals with each sample's leverage "
    "and fitted variance (ik.uncertainty_trial), floored; sandwich covariance H^-1 (sum w_i^2 "
    "sigma_i^2 J_i^T J_i + prior) H^-1 with the IK's task weights; coordinates no marker "
    "determines take a uniform prior over their range; coordinates on a bound held "
    "(ik.uncertainty)"
)

DATASETS = {
    "coordinates_sd": ("rad|m", "sd of coordinates' columns (see coordinates attrs units)"),
    "keypoints_cov_m2": ("m^2", "3x3 covariance of keypoints_lab_m, lab frame"),
    "keypoints_sd_m": ("m", "square roots of keypoints_cov_m2's diagonal (lab x, y, z)"),
    "rotations_zxy_sd_deg": ("deg", "sd of rotations/zxy_deg (z, x, y); hinges' x, y: 0"),
    "rotations_angle_sd_deg": ("deg", "sd of the rotation angle of rotations/matrix"),
}


def write_uncertainty(
    h5: h5py.File, trial: TrialUncertainty, *, hinge: np.ndarray, floor_m: float, attrs: dict,
    library=None,
) -> NoiseLevels:  # fmt: skip
    """The uncertainty/ datasets of an ik.h5 whose rotations/zxy_deg are written; returns
    the trial's noise levels. attrs: more group attributes (the low-pass, the anchors);
    library: the C kernel's (UncertaintyMaker.library), None: NumPy."""
    levels = estimate_noise(trial.noise, floor_m=floor_m)
    zxy = h5["rotations/zxy_deg"]
    F, K = zxy.shape[:2]
    C = h5["coordinates"].shape[1]
    group = h5.create_group("uncertainty")
    shapes = {"coordinates_sd": (C,), "keypoints_cov_m2": (K, 3, 3), "keypoints_sd_m": (K, 3),
              "rotations_zxy_sd_deg": (K, 3), "rotations_angle_sd_deg": (K,)}  # fmt: skip
    datasets = {}
    for name, shape in shapes.items():
        ds = group.create_dataset(name, shape=(F, *shape), dtype="f4")
        ds.attrs["units"], ds.attrs["convention"] = DATASETS[name]
        datasets[name] = ds
    datasets["coordinates_sd"].attrs["names"] = h5["coordinates"].attrs["names"]
    datasets["coordinates_sd"].attrs["units"] = h5["coordinates"].attrs["units"]
    weighted = weighted_anchors(trial.parts, levels, n_keypoints=K, n_coordinates=C)
    for start in range(0, F, BLOCK_FRAMES):
        frames = np.arange(start, min(F, start + BLOCK_FRAMES))
        block = slice(frames[0], frames[-1] + 1)
        bars = frame_uncertainty(frames, weighted, trial.solved, zxy[block], hinge,
                                 library=library)  # fmt: skip
        for name, ds in datasets.items():
            ds[block] = np.asarray(getattr(bars, name), dtype=np.float32)
    group.attrs["noise_model"] = NOISE_MODEL
    group.attrs["noise_levels"] = json.dumps(levels.as_dict())
    group.attrs["noise_sd_m"] = levels.sd_m
    group.attrs["noise_classes"] = json.dumps(list(levels.as_dict()))
    group.attrs["noise_floor_m"] = floor_m
    group.attrs["anchor_frames"] = len(weighted.frames)
    for key, value in attrs.items():
        group.attrs[key] = value if isinstance(value, str | int | float) else json.dumps(value)
    return levels
