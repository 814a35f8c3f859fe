"""The rotation convention to_kinematicnet writes (subject names: kinematicnet_subjects).

"full" writes what we solve; "seed" writes what the original label generator wrote, identity
(zero angles) for the ankles and wrists, so that a model trained on a mix of both datasets gets
one target per pose. Its knees and elbows need nothing more: see SEED_IDENTITY_KEYPOINTS.
"""

from __future__ import annotations

import numpy as np

from roofing_pipeline.errors import ConfigError

ROTATION_MODES = ("seed", "full")
# The seed's generator wrote identity rotations for these keypoints. Its knees and elbows
# (preprocessing/generate_labels.py:164-219): the index list [10, -1, -1] escapes its own
# `an[0] == -1` test, so x and y get the .mot file's last column. With its model (Hamner
# 2010, the roofing marker set's) that column is wrist_dev_l, locked at 0 (its published IK:
# 0 in every row), so its knees are [flexion, 0, 0] as ours; its elbows [0.974 flexion, 0.089,
# 0], its approximation of the oblique axis we solve. Nothing to add here (docs/dataset_h5.md).
SEED_IDENTITY_KEYPOINTS = ("r_ankle", "l_ankle", "r_wrist", "l_wrist")


def label_rotations(zxy_deg: np.ndarray, keypoint_names: list[str], *, mode: str) -> np.ndarray:
    """(N, K, 3) rotations to write: a copy, ankles and wrists zeroed for mode "seed"."""
    if mode not in ROTATION_MODES:
        raise ConfigError(f"rotations must be one of {ROTATION_MODES}, got {mode!r}")
    out = np.array(zxy_deg, dtype=np.float32)
    if mode == "seed":
        missing = sorted(set(SEED_IDENTITY_KEYPOINTS) - set(keypoint_names))
        if missing:
            raise ConfigError(f"rotations seed: the dataset has no keypoint {missing[0]!r}")
        out[:, [keypoint_names.index(n) for n in SEED_IDENTITY_KEYPOINTS]] = 0.0
    return out
