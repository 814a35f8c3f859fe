"""What to_kinematicnet can change in the labels: subject names and the rotation convention.

- Subject names: the training repository hard-codes its split lists (subjects S04 to S10,
  in its dataset/roofing.py), so a session with other names is renamed on the way out:
  `--subject-map S1=S04,S2=S05`.
- Rotations: "full" writes what we solve; "seed" writes what the original label generator
  wrote, identity (zero angles) for the ankles and wrists, so that a model trained on a mix
  of both datasets gets one target per pose.
"""

from __future__ import annotations

import numpy as np

from roofing_pipeline.errors import ConfigError

ROTATION_MODES = ("seed", "full")
# The seed's generator wrote identity rotations for these keypoints.
SEED_IDENTITY_KEYPOINTS = ("r_ankle", "l_ankle", "r_wrist", "l_wrist")


def parse_subject_map(text: str) -> dict[str, str]:
    """{old: new} of "OLD=NEW,OLD=NEW" (the --subject-map flag)."""
    mapping: dict[str, str] = {}
    for item in (part.strip() for part in text.split(",")):
        old, sep, new = (s.strip() for s in item.partition("="))
        if not sep or not old or not new:
            raise ConfigError(f"--subject-map entry {item!r} is not OLD=NEW")
        if old in mapping:
            raise ConfigError(f"--subject-map names subject {old!r} twice")
        mapping[old] = new
    return mapping


def mapped_subjects(names: list[str], subject_map: dict[str, str] | None) -> list[str]:
    """Subject names after `subject_map` (unmapped names kept); refuses unknown or clashing."""
    subject_map = subject_map or {}
    unknown = sorted(set(subject_map) - set(names))
    if unknown:
        raise ConfigError(f"--subject-map names {unknown[0]!r}, not a subject of the dataset")
    out = [subject_map.get(n, n) for n in names]
    for new in out:
        if new in ("", ".", "..") or any(c in new for c in "/\\\0"):
            raise ConfigError(f"--subject-map: {new!r} cannot name a folder")
    if len(set(out)) != len(out):
        twice = next(n for n in out if out.count(n) > 1)
        raise ConfigError(f"--subject-map gives two subjects the name {twice!r}")
    return out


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
