"""Subject names for the KinematicNet repository: a map that honours our split.

The repository trains on its own list of names and validates on all seven
(kinematicnet_repository); it never reads our split. So to_kinematicnet writes our train
subjects (split `train`) under its training names and every other subject, held out, under
the names it keeps out of training (S08, S10), and writes the names it looks up that no subject
takes as placeholders (NaN cameras, no samples), so that its constructor finds all seven.
A subject already named to fit keeps its name; `--subject-map` entries are applied first and
refused, in one line, when they would train on a held-out subject or not train on a train one.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from roofing_pipeline.dataset.kinematicnet_repository import (
    HELD_OUT_SUBJECTS,
    TRAIN_SUBJECTS,
    VALIDATION_SUBJECTS,
)
from roofing_pipeline.errors import ConfigError

_TRAIN, _HELD = ", ".join(TRAIN_SUBJECTS), " or ".join(HELD_OUT_SUBJECTS)


@dataclass(frozen=True)
class SubjectPlan:
    """How the subjects are written.

    mapping: {dataset name: written name} for every subject of the dataset, in its order.
    held_out: dataset names outside split `train` (written under HELD_OUT_SUBJECTS).
    placeholders: names the repository looks up that no subject takes (written last).
    """

    mapping: dict[str, str]
    held_out: tuple[str, ...]
    placeholders: tuple[str, ...]

    @property
    def subject_names(self) -> list[str]:
        """annotations['subject_names']: ours in the dataset's order, then the placeholders."""
        return [*self.mapping.values(), *self.placeholders]

    def as_json(self) -> dict:
        """The content of subject_map.json."""
        return {
            "subject_map": dict(self.mapping),
            "train": [new for old, new in self.mapping.items() if old not in self.held_out],
            "held_out": [self.mapping[old] for old in self.held_out],
            "placeholders": list(self.placeholders),
            "repository_train_subjects": list(TRAIN_SUBJECTS),
            "repository_validation_subjects": list(VALIDATION_SUBJECTS),
        }

    @property
    def text(self) -> str:
        """One line for the command's output."""
        pairs = ", ".join(
            f"{old}={new} ({'held out' if old in self.held_out else 'train'})"
            for old, new in self.mapping.items()
        )
        spare = ", ".join(self.placeholders) or "none"
        return f"subjects: {pairs}; placeholders (no samples): {spare}"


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


def _refuse_entry(old: str, new: str, *, held_out: bool) -> None:
    """ConfigError for an entry that does not honour the split."""
    entry = f"--subject-map {old}={new}"
    if held_out and new in TRAIN_SUBJECTS:
        raise ConfigError(
            f"{entry} would train on {old}, which the split holds out: {new} is one of the "
            f"repository's training names ({_TRAIN}); give it {_HELD}"
        )
    if held_out and new not in VALIDATION_SUBJECTS:
        raise ConfigError(
            f"{entry}: the repository never loads a subject named {new} (it loads "
            f"{', '.join(VALIDATION_SUBJECTS)}); give {old} {_HELD}"
        )
    if not held_out and new not in TRAIN_SUBJECTS:
        raise ConfigError(
            f"{entry}: {old} is in split train, but the repository trains only on {_TRAIN}: "
            f"{new} would never be trained on"
        )


def _check_counts(train: list[str], held_out: list[str], where: str) -> None:
    if len(train) > len(TRAIN_SUBJECTS):
        raise ConfigError(
            f"{where}: split train has {len(train)} subjects; the repository trains on at "
            f"most {len(TRAIN_SUBJECTS)} names ({_TRAIN}, its dataset/roofing.py:63)"
        )
    if len(held_out) > len(HELD_OUT_SUBJECTS):
        raise ConfigError(
            f"{where}: {len(held_out)} subjects are outside split train "
            f"({', '.join(held_out)}); the repository keeps only {len(HELD_OUT_SUBJECTS)} "
            f"names out of training ({', '.join(HELD_OUT_SUBJECTS)}, its dataset/roofing.py:63-64)"
        )


def _assign(names: list[str], pool: Sequence[str], taken: set[str]) -> dict[str, str]:
    """Names of `pool` for `names`: a name already in the pool and free is kept, the others
    take the pool's free names in its order."""
    out = {n: n for n in names if n in pool and n not in taken}
    free = [s for s in pool if s not in taken and s not in out]
    for n in (n for n in names if n not in out):
        out[n] = free.pop(0)
    return out


def plan_subjects(
    names: Sequence[str],
    split: Mapping[str, Sequence[str]],
    explicit: Mapping[str, str] | None = None,
    *,
    where: str = "dataset",
) -> SubjectPlan:
    """The written names of `names` (dataset order) honouring `split` (its `train` part is
    trained on, every other subject held out); `explicit` entries are applied first.

    where: the file the split comes from, for messages.
    """
    explicit = dict(explicit or {})
    unknown = sorted(set(explicit) - set(names))
    if unknown:
        raise ConfigError(f"--subject-map names {unknown[0]!r}, not a subject of the dataset")
    trained = set(split.get("train", ()))
    train = [n for n in names if n in trained]
    held_out = [n for n in names if n not in trained]
    for old, new in explicit.items():
        _refuse_entry(old, new, held_out=old in held_out)
    twice = [new for new in explicit.values() if list(explicit.values()).count(new) > 1]
    if twice:
        raise ConfigError(f"--subject-map gives two subjects the name {twice[0]!r}")
    _check_counts(train, held_out, where)
    taken = set(explicit.values())
    chosen = {
        **_assign([n for n in train if n not in explicit], TRAIN_SUBJECTS, taken),
        **_assign([n for n in held_out if n not in explicit], HELD_OUT_SUBJECTS, taken),
        **explicit,
    }
    mapping = {n: chosen[n] for n in names}
    placeholders = tuple(s for s in VALIDATION_SUBJECTS if s not in mapping.values())
    return SubjectPlan(mapping, tuple(held_out), placeholders)
