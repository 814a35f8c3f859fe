"""A plain folder of C3D files, a calibration, and videos named after the trials and their
cameras (NAME_cam_0.avi, NAME.cam_0.mp4), beside their C3D; subjects in sub-folders or not.
A trial takes the calibration in its folder or the nearest folder above it.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from roofing_pipeline.session.capture.cameras import Calibrations, nearest_calibration
from roofing_pipeline.session.capture.conventions import C3D_SUFFIXES
from roofing_pipeline.session.capture.files import of_kind, videos_beside
from roofing_pipeline.session.capture.records import FoundCapture, FoundTrial

NAME = "plain folder"


def find_plain(root: Path, files: Sequence[Path], calibrations: Calibrations) -> FoundCapture:
    """Every C3D a trial, with the nearest calibration and its videos."""
    c3ds = of_kind(files, C3D_SUFFIXES)
    videos = videos_beside(c3ds, files)
    trials, notes = [], []
    for c3d in c3ds:
        calibration, found = nearest_calibration(c3d.parent, root, files, calibrations)
        notes += found
        trials.append(FoundTrial(c3d.stem, c3d, c3d.parent, calibration, videos[c3d], c3d.stem))
    return FoundCapture(NAME, tuple(trials), (), tuple(notes))
