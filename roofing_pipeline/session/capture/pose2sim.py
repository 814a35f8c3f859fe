"""Pose2Sim project folders: calibration/ (a Calib*.toml or a .qca), and trial folders, each
with a videos/ folder (one video per camera, named after it: cam_01.mp4) and, for us, the
trial's marker file: the .c3d directly in the trial folder (the one named after the folder
when there are several). A static trial is a trial folder without videos. Trial folders sit
in the project folder or in participant folders inside it (Pose2Sim's batch layout); a
trial takes the calibration/ of its own folder, else of the nearest folder above it, and
its participant's mass and height from the nearest Config.toml ([project]
participant_mass, kg, participant_height, m).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from roofing_pipeline.errors import ConfigError
from roofing_pipeline.session.capture.cameras import Calibrations, nearest_calibration
from roofing_pipeline.session.capture.conventions import C3D_SUFFIXES, VIDEO_SUFFIXES
from roofing_pipeline.session.capture.files import of_kind, relative
from roofing_pipeline.session.capture.records import (
    AMBIGUOUS,
    FoundCapture,
    FoundTrial,
    Note,
    SubjectParameters,
)
from roofing_pipeline.toml_compat import read_toml

NAME = "Pose2Sim project"
CALIBRATION_DIR = "calibration"
VIDEOS_DIR = "videos"
CONFIG = "config.toml"  # Pose2Sim's settings, at any level: [project] participant_mass


def _child(folder: Path, name: str) -> Path | None:
    """The sub-folder of `folder` called `name`, whatever its case."""
    if not folder.is_dir():
        return None
    return next(
        (p for p in sorted(folder.iterdir()) if p.is_dir() and p.name.lower() == name), None
    )


def looks_like_pose2sim(root: Path, files: Sequence[Path]) -> bool:
    """A calibration/ folder in the project folder and a videos/ folder somewhere."""
    has_videos = any(f.parent.name.lower() == VIDEOS_DIR for f in of_kind(files, VIDEO_SUFFIXES))
    return _child(root, CALIBRATION_DIR) is not None and has_videos


def _number(value) -> float | None:
    """A Pose2Sim participant value: a number, or a list of one (one person); else None."""
    if isinstance(value, list) and len(value) == 1:
        value = value[0]
    ok = isinstance(value, int | float) and not isinstance(value, bool) and value > 0
    return float(value) if ok else None


def _measured(folder: Path, root: Path) -> tuple[SubjectParameters, ...]:
    """The participant's mass (kg) and height (m) in the nearest Config.toml above the trial
    folder (Pose2Sim's [project] participant_mass and participant_height)."""
    for here in (folder, *folder.parents):
        config = next((p for p in sorted(here.glob("*")) if p.name.lower() == CONFIG), None)
        if config is not None and config.is_file():
            project = read_toml(config, ConfigError).get("project", {})
            mass = _number(project.get("participant_mass"))
            height = _number(project.get("participant_height"))
            if mass is not None or height is not None:
                return (
                    SubjectParameters(
                        config,
                        mass,
                        height,
                        "[project] participant_mass",
                        "[project] participant_height",
                    ),
                )
        if here == root:
            break
    return ()


def _trial(folder: Path, root: Path, files: Sequence[Path], calibrations: Calibrations):
    """(FoundTrial, notes) of the trial folder `folder` (holding one .c3d or more)."""
    c3ds = [f for f in of_kind(files, C3D_SUFFIXES) if f.parent == folder]
    named = [c for c in c3ds if c.stem.lower() == folder.name.lower()]
    c3d = named[0] if named else c3ds[0]
    notes = []
    if len(c3ds) > 1 and not named:
        names = ", ".join(c.name for c in c3ds)
        notes.append(
            Note(
                AMBIGUOUS,
                f"trial folder {relative(folder, root)} holds {len(c3ds)} "
                f"C3D files ({names}): took {c3d.name}",
            )
        )
    videos_dir = _child(folder, VIDEOS_DIR)
    videos = tuple(
        f for f in of_kind(files, VIDEO_SUFFIXES) if videos_dir and f.parent == videos_dir
    )
    # What Pose2Sim's calibration/ folder holds is a calibration: a broken one is said.
    calibration, found = nearest_calibration(
        folder, root, files, calibrations, within=lambda here: _child(here, CALIBRATION_DIR),
        strict=True,
    )  # fmt: skip
    name = folder.name if folder != root else c3d.stem
    # The trial's subject is its participant folder: the one holding the trial folder.
    group = folder.parent if folder != root else root
    trial = FoundTrial(name, c3d, group, calibration, videos, "", None, _measured(folder, root))
    return trial, (*notes, *found)


def find_pose2sim(root: Path, files: Sequence[Path], calibrations: Calibrations) -> FoundCapture:
    """Every folder holding a .c3d (but calibration/ and videos/ ones) a trial."""
    skip = (CALIBRATION_DIR, VIDEOS_DIR)
    folders = sorted(
        {f.parent for f in of_kind(files, C3D_SUFFIXES) if f.parent.name.lower() not in skip}
    )
    trials, notes = [], []
    for folder in folders:
        trial, found = _trial(folder, root, files, calibrations)
        trials.append(trial)
        notes += found
    return FoundCapture(NAME, tuple(trials), (), tuple(notes))
