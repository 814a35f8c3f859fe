"""The KinematicNet training repository's rules, as its own code applies them.

Nyquixt/KinematicNet @ 72710d1a (MIT), read in its files: each constant and function below
names the lines it mirrors, so that it can be followed if the repository changes. Its dataset
class (dataset/roofing.py, RoofingMultiViewDataset) looks up seven hard-coded subject names and
keeps the samples of its own train and test lists; it never reads annotations['split'].
train_roofing.py builds the training set with train=True and the validation set with
test=True; its configs (experiments/roofing/l2/global|local/*.yaml) set the batch sizes and
where the model's cuboid sits (models/kinematic_net_vol.py).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

REPOSITORY = "Nyquixt/KinematicNet @ 72710d1a"
# dataset/roofing.py:63, the names its training set keeps (train=True, train_roofing.py:52-56).
TRAIN_SUBJECTS = ("S04", "S05", "S06", "S07", "S09")
# dataset/roofing.py:64, the names its validation set keeps (test=True, train_roofing.py:81-85):
# every name, its training subjects included.
VALIDATION_SUBJECTS = ("S04", "S05", "S06", "S07", "S08", "S09", "S10")
# The names it keeps out of training: where a held-out subject of ours must go.
HELD_OUT_SUBJECTS = tuple(s for s in VALIDATION_SUBJECTS if s not in TRAIN_SUBJECTS)
N_KEYPOINTS = 14  # dataset/roofing.py:79-80 (asserted)

SOURCE_LOOKUP = "dataset/roofing.py:66-67"
SOURCE_TRAIN = "dataset/roofing.py:63, 66, 70-72"
SOURCE_VALIDATION = "dataset/roofing.py:64, 67, 73-75"
# The configs' opt.batch_size and opt.val_batch_size (KinematicNetCheckSettings); the loaders
# drop the last partial batch, one_epoch divides by the number of batches and concatenates the
# validation results.
SOURCE_BATCHES = "train_roofing.py:68, 77, 96, 104, 208, 237, 239; l2/*/*.yaml opt"
SOURCE_COLLATE = "dataset/roofing_utils.py:16, 25"


@dataclass(frozen=True)
class CuboidCentre:
    """Where a config family centres the model's cuboid (axis-aligned, side model.cuboid_side
    2500 mm in every config).

    keypoint: the table keypoint it is centred on, None for the origin of the written frame.
    """

    root_mode: str
    keypoint: int | None
    source: str


CUBOID_CENTRES = (
    CuboidCentre("global", 6, "models/kinematic_net_vol.py:246-248, 255-257; global/*.yaml"),
    CuboidCentre("local", None, "models/kinematic_net_vol.py:249-250, 255-257; local/*.yaml"),
)


def constructor_fault(labels: dict) -> str | None:
    """Why RoofingMultiViewDataset.__init__ raises on these labels; None when it loads them."""
    names = labels["subject_names"]
    if not isinstance(names, list):
        # It calls list.index on them (dataset/roofing.py:66).
        return (
            f"subject_names is a {type(names).__name__}, not a list: the constructor's "
            f"subject_names.index fails [{SOURCE_LOOKUP}]"
        )
    missing = [s for s in VALIDATION_SUBJECTS if s not in names]
    if missing:
        return (
            f"subject_names lacks {', '.join(missing)}: the constructor looks up every one of "
            f"{', '.join(VALIDATION_SUBJECTS)} and raises ValueError: '{missing[0]}' is not in "
            f"list [{SOURCE_LOOKUP}]"
        )
    keypoints = labels["table"]["keypoints"]
    if keypoints.ndim != 3 or keypoints.shape[1] != N_KEYPOINTS:
        return (
            f"table keypoints have shape {keypoints.shape[1:]}, not ({N_KEYPOINTS}, 3): the "
            "constructor's assertion fails [dataset/roofing.py:79-80]"
        )
    return None


def _rows_of(labels: dict, subjects: Sequence[str]) -> np.ndarray:
    """Table rows of `subjects` as the constructor finds them: list.index gives each name's
    first position. Its np.isin(..., assume_unique=True) takes numpy's loop over the at most
    seven indices (len(ar2) < 10 * len(ar1) ** 0.145), which ignores assume_unique, so a
    plain isin is the same mask."""
    indices = [labels["subject_names"].index(s) for s in subjects]
    return np.nonzero(np.isin(labels["table"]["subject_idx"], indices))[0]


def training_rows(labels: dict) -> np.ndarray:
    """Rows its training set keeps (train=True); the labels must load (constructor_fault)."""
    return _rows_of(labels, TRAIN_SUBJECTS)


def validation_rows(labels: dict, *, retain_every_n_frames_in_test: int = 1) -> np.ndarray:
    """Rows its validation set keeps (test=True; the configs' retain_every_n_frames_in_test
    is 1)."""
    return _rows_of(labels, VALIDATION_SUBJECTS)[::retain_every_n_frames_in_test]


def views_per_sample(table: np.ndarray) -> np.ndarray:
    """(N,) views __getitem__ loads per sample: a box of zero width is a missing view (it
    reorders TLBR to LTRB and tests bbox[2] - bbox[0], dataset/roofing.py:98-102)."""
    boxes = table["bbox_by_camera_tlbr"]
    return ((boxes[..., 3] - boxes[..., 1]) != 0).sum(axis=1)


def cuboid_offsets_mm(keypoints_mm: np.ndarray, centre: CuboidCentre) -> np.ndarray:
    """(N, K) largest |coordinate| of each joint from the cuboid's centre (mm; NaN where a
    keypoint is not finite)."""
    keypoints = np.asarray(keypoints_mm, float)
    if centre.keypoint is None:
        return np.abs(keypoints).max(axis=2)
    base = keypoints[:, centre.keypoint : centre.keypoint + 1]
    return np.abs(keypoints - base).max(axis=2)
