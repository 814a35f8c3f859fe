"""Whose trial is it, and what the subject files say of the subject.

A trial's subject is the one its C3D names (SUBJECTS:NAMES or the `S1:` label prefix, as
Nexus writes them), else the one subject file (.mp, .vsk) of its folder (or the nearest
above it), else its folder's name. A subject's measurements come from its subject file: the
.mp or .vsk named after it, nearest the trial first (.mp first: Nexus keeps the measured
values there). A trial named after its subject loses the prefix (S1_walk_01 -> walk_01).
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from roofing_pipeline.markers.peek import C3dPeek
from roofing_pipeline.names import name_problem
from roofing_pipeline.session.capture.conventions import SEPARATORS
from roofing_pipeline.session.capture.files import relative
from roofing_pipeline.session.capture.records import (
    AMBIGUOUS,
    CHOICE,
    MISSING,
    FoundTrial,
    Note,
    SubjectParameters,
)

_MM_PER_M = 1000.0  # Vicon writes lengths in mm


@dataclass(frozen=True)
class SubjectGroup:
    """A subject's trials as found, and its subject files (nearest first)."""

    name: str
    trials: tuple[FoundTrial, ...]
    files: tuple[SubjectParameters, ...]
    c3d_names_it: bool  # its C3D files carry the name (read_markers can select it)


def _plain(name: str) -> str:
    """`name` made a plain name (names.name_problem): other characters become '_'."""
    fixed = re.sub(r"[^0-9A-Za-z_.\-]", "_", name).lstrip(".").replace("..", "_")[:64]
    return fixed or "subject"


def _nearest(files: Sequence[SubjectParameters], trial: FoundTrial, root: Path):
    """The subject files of the trial's folder, else of the nearest folder above holding any."""
    for here in (trial.folder, *trial.folder.parents):
        found = [f for f in files if f.path.parent == here]
        if found or here == root:
            return found
    return []


def _subject(trial: FoundTrial, peek: C3dPeek, files, root: Path) -> tuple[str, bool, list[Note]]:
    """(subject name, whether the C3D names it, notes) of one trial."""
    notes = []
    if len(peek.subjects) == 1:
        return peek.subjects[0], True, notes
    if len(peek.subjects) > 1:
        notes.append(
            Note(
                AMBIGUOUS,
                f"{relative(trial.c3d, root)} holds the markers of "
                f"{len(peek.subjects)} subjects ({', '.join(peek.subjects)}): it goes to "
                "the subject of its folder",
            )
        )
    near = {f.name for f in _nearest(files, trial, root)}
    if len(near) == 1:
        return near.pop(), False, notes
    return (trial.folder.name or "subject"), False, notes


def group_subjects(
    trials: Sequence[FoundTrial],
    peeks: dict[Path, C3dPeek],
    files: Sequence[SubjectParameters],
    root: Path,
) -> tuple[list[SubjectGroup], list[Note]]:
    """The trials by subject (subjects by name), with their subject files."""
    by_name: dict[str, list[FoundTrial]] = {}
    named: dict[str, bool] = {}
    notes: list[Note] = []
    for trial in trials:
        name, in_c3d, found = _subject(trial, peeks[trial.c3d], files, root)
        notes += found
        if name_problem(name):
            notes.append(
                Note(
                    CHOICE,
                    f"subject {name!r} is written {_plain(name)!r} (a name "
                    "becomes a folder: letters, digits, '_', '-', '.')",
                )
            )
            name, in_c3d = _plain(name), False
        by_name.setdefault(name, []).append(trial)
        named[name] = named.get(name, True) and in_c3d
    groups = []
    for name in sorted(by_name):
        own = [
            f
            for t in by_name[name]
            for f in _nearest(files, t, root)
            if f.name.lower() == name.lower()
        ]
        own += [f for f in files if f.name.lower() == name.lower() and f not in own]
        own.sort(key=lambda f: f.path.suffix.lower() != ".mp")  # .mp first, stable otherwise
        trials_named = _trial_names(name, by_name[name], notes)
        groups.append(SubjectGroup(name, trials_named, tuple(dict.fromkeys(own)), named[name]))
    return groups, notes


def _trial_names(
    subject: str, trials: list[FoundTrial], notes: list[Note]
) -> tuple[FoundTrial, ...]:
    """The trials renamed: the subject's name left out of a name that starts with it, and
    a name that is not a plain name made one; names kept where that would repeat one."""
    wanted = []
    for trial in trials:
        name = trial.name
        cut = len(subject) + 1
        if (
            name[: len(subject)].lower() == subject.lower()
            and len(name) > cut
            and name[cut - 1] in SEPARATORS
        ):
            name = name[cut:]
        wanted.append(name if not name_problem(name) else _plain(name))
    out = []
    for trial, name in zip(trials, wanted, strict=True):
        if wanted.count(name) > 1:
            name = _plain(trial.name)
        if name != trial.name:
            notes.append(Note(CHOICE, f"{subject}: trial {trial.name} is named {name}", subject))
        out.append(dataclasses.replace(trial, name=name))
    return tuple(out)


@dataclass(frozen=True)
class Measurements:
    """A subject's mass (kg), with the notes of where it and the height come from (the
    height is said, not used)."""

    mass_kg: float | None
    notes: tuple[Note, ...]


def c3d_measurements(peek: C3dPeek) -> SubjectParameters:
    """What a C3D's PROCESSING group says of its subject (Nexus: Bodymass kg, Height mm)."""
    mass, height_mm = peek.processing.get("BODYMASS"), peek.processing.get("HEIGHT")
    return SubjectParameters(
        peek.path,
        mass if mass and mass > 0 else None,
        height_mm / _MM_PER_M if height_mm and height_mm > 0 else None,
        "PROCESSING:Bodymass",
        "PROCESSING:Height",
    )


def measurements(name: str, sources: Sequence[SubjectParameters], root: Path) -> Measurements:
    """Mass and height from the first of `sources` giving each (subject files first, then
    what its trials' folders and C3D files say); sources that disagree said as ambiguous."""
    notes = []
    with_mass = [f for f in sources if f.mass_kg is not None]
    mass = with_mass[0] if with_mass else None
    if len({f.mass_kg for f in with_mass}) > 1:
        shown = ", ".join(f"{relative(f.path, root)} {f.mass_kg:g} kg" for f in with_mass)
        notes.append(
            Note(
                AMBIGUOUS,
                f"{name}: the files disagree on the mass ({shown}): "
                f"took {relative(mass.path, root)}'s",
                name,
            )
        )
    if mass is not None:
        notes.append(
            Note(
                CHOICE,
                f"{name}: mass {mass.mass_kg:g} kg from "
                f"{relative(mass.path, root)} {mass.mass_key}",
                name,
            )
        )
    else:
        files = ", ".join(dict.fromkeys(relative(f.path, root) for f in sources))
        where = f"none in {files}" if files else "no subject file (.mp, .vsk)"
        notes.append(
            Note(
                MISSING,
                f"{name}: no mass ({where}): mass_kg is a placeholder, and "
                "run refuses the session until it is filled",
                name,
            )
        )
    height = next((f for f in sources if f.height_m is not None), None)
    if height is not None:
        notes.append(
            Note(
                CHOICE,
                f"{name}: height {height.height_m:g} m from "
                f"{relative(height.path, root)} {height.height_key} (not used by the "
                "pipeline)",
                name,
            )
        )
    return Measurements(mass.mass_kg if mass else None, tuple(notes))
