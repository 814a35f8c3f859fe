"""Vicon Nexus session folders: one per session, sometimes one per subject inside it.

A trial is the files sharing its name: NAME.c3d, NAME.xcp (the calibration of that trial,
video cameras with their DEVICEID), NAME.Trial.enf (or NAME.enf: its type), and
NAME.<DeviceID>.avi or .mp4 (one video per camera). A subject's .mp or .vsk sits in its
folder. A trial without its own .xcp takes the calibration nearest above it.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from roofing_pipeline.session.capture.cameras import Calibrations, nearest_calibration
from roofing_pipeline.session.capture.conventions import (
    C3D_SUFFIXES,
    ENF_SUFFIXES,
    SUBJECT_SUFFIXES,
)
from roofing_pipeline.session.capture.files import (
    named_calibration,
    of_kind,
    trial_file,
    videos_beside,
)
from roofing_pipeline.session.capture.records import FoundCapture, FoundTrial
from roofing_pipeline.session.capture.vicon_files import read_enf, read_subject_file

NAME = "Vicon Nexus"


def looks_like_nexus(files: Sequence[Path]) -> bool:
    """A trial file (.enf), a subject file (.mp, .vsk) or a trial's own .xcp."""
    if of_kind(files, ENF_SUFFIXES) or of_kind(files, SUBJECT_SUFFIXES):
        return True
    return any(named_calibration(c3d, files) for c3d in of_kind(files, C3D_SUFFIXES))


def find_nexus(root: Path, files: Sequence[Path], calibrations: Calibrations) -> FoundCapture:
    """Every C3D a trial, with its trial file, own .xcp and device-ID videos."""
    c3ds = of_kind(files, C3D_SUFFIXES)
    own = {c3d: named_calibration(c3d, files) for c3d in c3ds}
    videos = videos_beside(c3ds, files)
    trials, notes = [], []
    for c3d in c3ds:
        calibration = own[c3d]
        if calibration is None:
            calibration, found = nearest_calibration(
                c3d.parent,
                root,
                files,
                calibrations,
                exclude=[p for p in own.values() if p],
            )
            notes += found
        enf = trial_file(c3d, files)
        info = read_enf(enf) if enf else None
        trials.append(
            FoundTrial(c3d.stem, c3d, c3d.parent, calibration, videos[c3d], c3d.stem, info)
        )
    subjects = tuple(read_subject_file(p) for p in of_kind(files, SUBJECT_SUFFIXES))
    return FoundCapture(NAME, tuple(trials), subjects, tuple(notes))
