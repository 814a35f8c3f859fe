"""The capture folder's files by kind, and the files that go with a trial (its trial file,
calibration and videos). Hidden files and folders are never read."""

from __future__ import annotations

import os
from collections.abc import Iterable, Sequence
from pathlib import Path

from roofing_pipeline.session.capture.conventions import (
    CALIBRATION_SUFFIXES,
    ENF_SUFFIXES,
    SEPARATORS,
    VIDEO_SUFFIXES,
)


def has_suffix(path: Path, suffixes: Sequence[str]) -> bool:
    return path.name.lower().endswith(tuple(suffixes))


def walk(folder: Path) -> list[Path]:
    """Every file below `folder` (hidden ones left out), sorted."""
    found = []
    for root, dirs, files in os.walk(folder):
        dirs[:] = sorted(d for d in dirs if not d.startswith("."))
        found += [Path(root) / f for f in files if not f.startswith(".")]
    return sorted(found)


def of_kind(files: Iterable[Path], suffixes: Sequence[str]) -> list[Path]:
    return [f for f in files if has_suffix(f, suffixes)]


def trial_file(c3d: Path, files: Iterable[Path]) -> Path | None:
    """A Nexus trial's information file beside its C3D: NAME.Trial.enf, NAME.enf, NAME.ENF."""
    wanted = {f"{c3d.stem}{s}".lower() for s in ENF_SUFFIXES}
    beside = sorted(f for f in files if f.parent == c3d.parent and f.name.lower() in wanted)
    return beside[0] if beside else None


def named_calibration(c3d: Path, files: Iterable[Path]) -> Path | None:
    """A Nexus trial's own calibration: NAME.xcp beside its C3D."""
    wanted = f"{c3d.stem}.xcp".lower()
    return next((f for f in files if f.parent == c3d.parent and f.name.lower() == wanted), None)


def calibrations_in(
    folder: Path, files: Iterable[Path], *, exclude: Iterable[Path] = ()
) -> list[Path]:
    """The calibration files directly in `folder`, those in `exclude` (trials' own) left out."""
    skip = set(exclude)
    return [
        f
        for f in files
        if f.parent == folder and has_suffix(f, CALIBRATION_SUFFIXES) and f not in skip
    ]


def videos_beside(c3ds: Sequence[Path], files: Iterable[Path]) -> dict[Path, tuple[Path, ...]]:
    """{C3D: the videos beside it named after it}: a video in a C3D's folder whose name starts
    with the C3D's stem and a separator goes to the longest such stem (walk_fast.1.avi is
    walk_fast's, not walk's)."""
    stems: dict[Path, list[Path]] = {}
    for c3d in c3ds:
        stems.setdefault(c3d.parent, []).append(c3d)
    found: dict[Path, list[Path]] = {c3d: [] for c3d in c3ds}
    for f in files:
        if not has_suffix(f, VIDEO_SUFFIXES):
            continue
        owners = [c for c in stems.get(f.parent, []) if starts_with(f.stem, c.stem)]
        if owners:
            found[max(owners, key=lambda c: len(c.stem))].append(f)
    return {c3d: tuple(videos) for c3d, videos in found.items()}


def starts_with(stem: str, prefix: str) -> bool:
    """`stem` is `prefix`, a separator and more (case-insensitive); any stem for prefix ""."""
    if not prefix:
        return True
    return (
        len(stem) > len(prefix) + 1
        and stem[: len(prefix)].lower() == prefix.lower()
        and stem[len(prefix)] in SEPARATORS
    )


def relative(path: Path, folder: Path) -> str:
    """`path` as the summary shows it: relative to the capture folder when inside it."""
    try:
        return path.relative_to(folder).as_posix()
    except ValueError:
        return str(path)
