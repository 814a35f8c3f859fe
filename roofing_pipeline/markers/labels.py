"""Which POINT labels are markers: subject prefixes, model outputs, unlabelled points, duplicates.

Shared by the C3D and TRC readers so that both formats keep and drop the same points.
"""

from __future__ import annotations

import warnings
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

from roofing_pipeline.errors import InputFileError

# POINT groups in which Vicon Nexus (and other model-based software) list the labels of
# points that are model outputs, not markers (C3D user guide, "TYPE_GROUPS").
MODEL_OUTPUT_GROUPS = (
    "ANGLES",
    "FORCES",
    "MOMENTS",
    "POWERS",
    "SCALARS",
    "REACTIONS",
    "MODELED_MARKERS",
)

# Plug-in Gait segment codes whose virtual points PiG writes as POINT entries: pelvis, femur,
# tibia, foot, toe, head, clavicle, thorax, humerus, radius, hand (L/R where sided).
_PIG_SIDED = ("FE", "TI", "FO", "TO", "CL", "HU", "RA", "HN")
_PIG_SEGMENTS = ("PEL", "HED", "TRX", *(side + seg for side in "LR" for seg in _PIG_SIDED))
# Each segment is written as its Origin and three points along its Anterior, Lateral and
# Proximal axes, e.g. PELO PELA PELL PELP, LFEO LFEA LFEL LFEP.
PLUG_IN_GAIT_VIRTUAL_POINTS = frozenset(
    [code + axis for code in _PIG_SEGMENTS for axis in "OALP"]
    + ["CentreOfMass", "CentreOfMassFloor"]
)

KEEP_FIRST = "first"
RAISE = "error"
DUPLICATE_POLICIES = (RAISE, KEEP_FIRST)


@dataclass(frozen=True)
class LabelSelection:
    """Outcome of sorting POINT labels into markers and dropped points.

    columns: index in the file of each kept marker, in file order.
    labels: kept marker names, subject prefix removed.
    subject: the subject the markers belong to ("" when unknown).
    dropped: raw labels not kept, with `dropped_reasons` saying why (same length).
    """

    columns: tuple[int, ...]
    labels: tuple[str, ...]
    subject: str
    dropped: tuple[str, ...]
    dropped_reasons: tuple[str, ...]


def split_subject(label: str) -> tuple[str, str]:
    """`"Derrick:LASI"` -> `("Derrick", "LASI")`; a label without prefix has subject ""."""
    label = label.strip()
    prefix, sep, name = label.partition(":")
    if not sep:
        return "", label
    return prefix.strip(), name.strip()


def is_unlabelled(name: str) -> bool:
    """Vicon writes unlabelled trajectories as `*12`; an empty label is unlabelled too."""
    return name == "" or name.startswith("*")


def _classify(
    raw: str, model_outputs: frozenset[str], description: str, virtual_reason: str
) -> tuple[str, str, str]:
    """(subject, name, reason) where reason is "" for a marker candidate.

    virtual_reason: why a point named like a Plug-in Gait virtual point is one in this file
        ("" when the file shows no Plug-in Gait outputs: such names are then markers).
    """
    subject, name = split_subject(raw)
    if is_unlabelled(name):
        return subject, name, "unlabelled"
    if raw.strip() in model_outputs or name in model_outputs:
        return subject, name, "model output"
    if name in PLUG_IN_GAIT_VIRTUAL_POINTS and virtual_reason and not _says_marker(description):
        return subject, name, virtual_reason
    return subject, name, ""


def _says_marker(description: str) -> bool:
    """A POINT:DESCRIPTIONS entry that calls the point a marker (e.g. "Right foot marker")."""
    return "marker" in description.lower()


def virtual_point_reason(output_groups: Sequence[str]) -> str:
    """The drop reason of Plug-in Gait virtual points in a file whose POINT groups
    `output_groups` (e.g. ["ANGLES", "POWERS"]) list model outputs; "" when none do.

    Nexus writes the PiG segment points (PELO, LFEO, ...) only beside the PiG outputs it
    lists in these groups; without them a point named LFOO is a marker someone named so.
    """
    if not output_groups:
        return ""
    listed = ", ".join(f"POINT:{g}" for g in output_groups)
    return f"Plug-in Gait virtual point: the file lists model outputs in {listed}"


def _choose_subject(
    path: Path, prefixes: Sequence[str], subject: str | None, file_subjects: Sequence[str]
) -> str:
    """The prefix whose markers are kept; error naming the subjects when ambiguous."""
    unique = list(dict.fromkeys(prefixes))
    shown = ", ".join(p if p else "(no prefix)" for p in unique)
    if subject is None:
        if len(unique) > 1:
            raise InputFileError(
                path, f"markers of several subjects ({shown}); choose one with --subject"
            )
        return unique[0] if unique else ""
    if subject in unique:
        return subject
    if unique == [""] and subject in file_subjects:
        return ""
    raise InputFileError(path, f"subject {subject!r} not in file (subjects: {shown or 'none'})")


def select_markers(
    path: Path,
    raw_labels: Sequence[str],
    *,
    model_outputs: Iterable[str] = (),
    subject: str | None = None,
    file_subjects: Sequence[str] = (),
    duplicates: str = RAISE,
    descriptions: Sequence[str] = (),
    output_groups: Sequence[str] = (),
) -> LabelSelection:
    """Sort the POINT labels of `path` into kept markers and dropped points.

    model_outputs: labels the file lists as model outputs (POINT:ANGLES, ...).
    subject: keep only markers with this prefix; None accepts a file with a single subject.
    file_subjects: subject names the file declares (C3D SUBJECTS:NAMES), used when
        markers carry no prefix.
    duplicates: "error" raises on a repeated marker name; "first" keeps the first and warns.
    descriptions: POINT:DESCRIPTIONS, one per label (missing entries count as "").
    output_groups: the POINT groups of the file that list model outputs (MODEL_OUTPUT_GROUPS
        that are present and non-empty); names of Plug-in Gait virtual points are dropped
        only when there are some, and only when their description does not call them markers.
    """
    if duplicates not in DUPLICATE_POLICIES:
        raise ValueError(f"duplicates must be one of {DUPLICATE_POLICIES}, got {duplicates!r}")
    outputs = frozenset(x.strip() for x in model_outputs)
    outputs |= {split_subject(x)[1] for x in outputs}
    virtual = virtual_point_reason(output_groups)
    texts = [*descriptions, *[""] * (len(raw_labels) - len(descriptions))]
    classified = [
        _classify(raw, outputs, str(text), virtual)
        for raw, text in zip(raw_labels, texts, strict=False)
    ]
    prefixes = [s for s, _, reason in classified if not reason]
    chosen = _choose_subject(path, prefixes, subject, file_subjects)
    columns: list[int] = []
    labels: list[str] = []
    dropped: list[str] = []
    reasons: list[str] = []
    for col, (prefix, name, reason) in enumerate(classified):
        if not reason and prefix != chosen:
            reason = "other subject"
        if not reason and name in labels:
            reason = "duplicate"
        if reason:
            dropped.append(raw_labels[col].strip())
            reasons.append(reason)
            continue
        columns.append(col)
        labels.append(name)
    _check_duplicates(path, dropped, reasons, duplicates)
    if not labels:
        raise InputFileError(path, _no_marker_problem(len(raw_labels)))
    if not chosen and len(file_subjects) == 1:
        chosen = file_subjects[0]
    return LabelSelection(tuple(columns), tuple(labels), chosen, tuple(dropped), tuple(reasons))


def _check_duplicates(
    path: Path, dropped: Sequence[str], reasons: Sequence[str], policy: str
) -> None:
    dupes = sorted({d for d, r in zip(dropped, reasons, strict=True) if r == "duplicate"})
    if not dupes:
        return
    names = ", ".join(dupes)
    if policy == RAISE:
        raise InputFileError(
            path,
            f"duplicate marker labels: {names}; keep the first of each with --duplicates first",
        )
    warnings.warn(
        f"{path}: duplicate marker labels {names}: kept the first of each, dropped the others",
        stacklevel=3,
    )


def _no_marker_problem(n_points: int) -> str:
    if n_points == 0:
        return "no marker points in the file"
    return f"no markers among its {n_points} points (all are model outputs or unlabelled)"
