"""check-kinematicnet's repository rules: would its loader take the export and train on our split?

Each rule runs the repository's code path as kinematicnet_repository mirrors it, and each
finding names its source there (file:lines of Nyquixt/KinematicNet @ 72710d1a):
- its constructor's lookups of its seven names (an error: it raises);
- its train and validation lists against our split (annotations['split'], which it never
  reads): a held-out subject it trains on, a train subject it does not, a subject it never
  loads (errors);
- its batch sizes (fewer samples than a batch: no batch, a division by zero; an error) and
  its collate (a sample without a view: an error);
- the cuboid of its global/ configs (keypoint 6) and of its local/ configs (the origin): a
  sample whose pelvis is outside is an error (the volume misses the body), another joint
  outside a warning (it cannot place that joint; the rest trains).
"""

from __future__ import annotations

import numpy as np

from roofing_pipeline.config.export import KinematicNetCheckSettings
from roofing_pipeline.dataset.kinematicnet_repository import (
    CUBOID_CENTRES,
    HELD_OUT_SUBJECTS,
    REPOSITORY,
    SOURCE_BATCHES,
    SOURCE_COLLATE,
    SOURCE_TRAIN,
    SOURCE_VALIDATION,
    TRAIN_SUBJECTS,
    VALIDATION_SUBJECTS,
    CuboidCentre,
    constructor_fault,
    cuboid_offsets_mm,
    training_rows,
    validation_rows,
    views_per_sample,
)
from roofing_pipeline.errors import ConfigError

_PELVIS = 0


def keypoint_names(labels: dict) -> list[str]:
    """The table's keypoint names (their indices for a table made without them)."""
    keypoints = labels["table"]["keypoints"]
    return labels.get("keypoint_names") or [str(k) for k in range(keypoints.shape[1])]


def _subjects_of(labels: dict, rows: np.ndarray) -> list[str]:
    names, idx = labels["subject_names"], labels["table"]["subject_idx"][rows]
    return [names[i] for i in sorted(set(idx.tolist()))]


def _parts(split: dict, name: str) -> str:
    parts = [part for part, members in split.items() if name in members]
    return f"split {', '.join(parts)}" if parts else "no split part"


def _subject_faults(labels: dict, trained: list[str], validated: list[str]) -> list[str]:
    """One error per subject with samples that the repository does not treat as our split
    says: never loaded, trained on although held out, or not trained on although in train."""
    names, split = labels["subject_names"], labels.get("split")
    counts = np.bincount(labels["table"]["subject_idx"], minlength=len(names))
    ours_train = set((split or {}).get("train", ()))
    errors = []
    for i, name in enumerate(names):
        if not counts[i]:
            continue
        if names.index(name) != i:
            errors.append(
                f"a second subject named {name}: the constructor's list.index finds the first "
                f"only, so these {counts[i]} samples are never loaded [{SOURCE_TRAIN}]"
            )
        elif name not in validated:
            errors.append(
                f"subject {name} is never loaded: the repository loads only "
                f"{', '.join(VALIDATION_SUBJECTS)} [{SOURCE_VALIDATION}]"
            )
        elif split is not None and name not in ours_train and name in trained:
            errors.append(
                f"held-out subject {name} ({_parts(split, name)}) is trained on: the "
                f"repository's own list trains on {', '.join(TRAIN_SUBJECTS)} and ignores "
                f"annotations['split'] [{SOURCE_TRAIN}]; name it {' or '.join(HELD_OUT_SUBJECTS)}"
            )
        elif name in ours_train and name not in trained:
            errors.append(
                f"train subject {name} is never trained on: the repository trains only on "
                f"{', '.join(TRAIN_SUBJECTS)} [{SOURCE_TRAIN}]"
            )
    return errors


def _batch_faults(n_train: int, n_val: int, settings: KinematicNetCheckSettings, warnings):
    """Errors for a set with fewer samples than a batch; an empty one is another finding's
    (no subject it loads: _subject_faults), or an export for --eval only."""
    errors = []
    if 0 < n_train < settings.batch_size:
        errors.append(
            f"the repository's training set has {n_train} samples, fewer than a batch "
            f"({settings.batch_size}): its loader drops the partial batch and one_epoch "
            f"divides by zero batches [{SOURCE_BATCHES}]"
        )
    elif not n_train:
        warnings.append("no training samples: train_roofing.py can only --eval this")
    if 0 < n_val < settings.val_batch_size:
        errors.append(
            f"the repository's validation set has {n_val} samples, fewer than a batch "
            f"({settings.val_batch_size}): no batch, and one_epoch concatenates no results "
            f"[{SOURCE_BATCHES}]"
        )
    return errors


def split_findings(labels: dict, settings: KinematicNetCheckSettings, errors, warnings) -> list:
    """Report lines of the constructor, split, batch and collate rules; appends findings."""
    lines = [f"the repository's own rules ({REPOSITORY}), as its code applies them:"]
    fault = constructor_fault(labels)
    if fault:
        errors.append(fault)
        return [*lines, "  its constructor raises: nothing is loaded"]
    train, val = training_rows(labels), validation_rows(labels)
    trained, validated = _subjects_of(labels, train), _subjects_of(labels, val)
    lines += [
        f"  train=True [{SOURCE_TRAIN}]: {len(train)} samples of "
        f"{', '.join(trained) or 'no subject'}",
        f"  test=True, its validation [{SOURCE_VALIDATION}]: {len(val)} samples of "
        f"{', '.join(validated) or 'no subject'} (its training subjects included)",
    ]
    if labels.get("split") is None:
        lines.append("  no annotations['split']: nothing to compare the lists with")
    errors += _subject_faults(labels, trained, validated)
    errors += _batch_faults(len(train), len(val), settings, warnings)
    empty = int((views_per_sample(labels["table"]) == 0).sum())
    if empty:
        errors.append(
            f"{empty} of {len(labels['table'])} samples have no visible view: the "
            f"repository's collate_fn stacks no image for them and fails [{SOURCE_COLLATE}]"
        )
    return lines


def _centre_name(centre: CuboidCentre, names: list[str]) -> str:
    return "the origin" if centre.keypoint is None else names[centre.keypoint]


def _judge_cuboid(labels, centre, outside, root_out, around, largest, worst, errors, warnings):
    """The error (a pelvis outside) or warning (another joint outside) of one cuboid."""
    where = f"{centre.root_mode}/ configs (root_mode {centre.root_mode})"
    if root_out.any():
        origin = labels.get("conversion", {}).get("origin_lab_mm")
        kept_lab = centre.keypoint is None and origin is not None and not np.any(origin)
        errors.append(
            f"{int(root_out.sum())} of {len(root_out)} samples have the pelvis outside the "
            f"{around} of the {where}: the volume misses the body [{centre.source}]"
            + ("; convert with --origin centre" if kept_lab else "")
        )
    elif outside.any():
        warnings.append(
            f"{int(outside.sum())} of {len(outside)} samples have a joint outside the {around} "
            f"({where}; largest {largest:.0f} mm, {worst}): the volumetric model cannot place it"
        )


def _cuboid(labels: dict, centre: CuboidCentre, half_side_mm: float, errors, warnings):
    """(fraction of samples with a joint outside, largest offset mm, report line)."""
    names = keypoint_names(labels)
    offsets = cuboid_offsets_mm(labels["table"]["keypoints"], centre)
    # A keypoint that is not finite is an error of its own (check_kinematicnet), not an offset.
    per_joint = np.where(np.isfinite(offsets), offsets, 0.0)
    outside, root_out = (per_joint > half_side_mm).any(axis=1), per_joint[:, _PELVIS] > half_side_mm
    n, k = np.unravel_index(np.argmax(per_joint), per_joint.shape) if per_joint.size else (0, 0)
    largest = float(per_joint[n, k]) if per_joint.size else 0.0
    fraction, root_fraction = (float(a.mean()) if len(a) else 0.0 for a in (outside, root_out))
    around = f"+-{half_side_mm:g} mm cuboid around {_centre_name(centre, names)}"
    _judge_cuboid(labels, centre, outside, root_out, around, largest, names[k], errors, warnings)
    line = (
        f"  cuboid of the {centre.root_mode}/ configs (root_mode {centre.root_mode}), {around} "
        f"[{centre.source}]: {100 * fraction:.2f} % of samples have a joint outside, "
        f"{100 * root_fraction:.2f} % the pelvis; largest offset {largest:.0f} mm ({names[k]}, "
        f"sample {n})"
    )
    return fraction, largest, line


def cuboid_findings(labels: dict, settings: KinematicNetCheckSettings, errors, warnings):
    """({root_mode: fraction outside}, {root_mode: largest offset mm}, report lines)."""
    unknown = sorted(set(settings.root_modes) - {c.root_mode for c in CUBOID_CENTRES})
    if unknown:
        raise ConfigError(f"root mode {unknown[0]!r} is not one of global, local")
    fractions, largest, lines = {}, {}, []
    for centre in CUBOID_CENTRES:
        if centre.root_mode in settings.root_modes:
            fractions[centre.root_mode], largest[centre.root_mode], line = _cuboid(
                labels, centre, settings.cuboid_half_side_mm, errors, warnings
            )
            lines.append(line)
    return fractions, largest, lines
