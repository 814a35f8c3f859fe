"""Qualisys Track Manager exports: C3D files, a .qca (or .qca.txt) calibration, and the
videos QTM names after the measurement and the camera (NAME_Miqus_3_28503.avi: the serial
number last), beside their C3D. QTM keeps its calibrations apart from the measurements (a
Calibrations folder), so the calibration is looked for in the whole capture folder.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from roofing_pipeline.cameras.qca import QCA_SUFFIXES
from roofing_pipeline.session.capture.cameras import Calibrations
from roofing_pipeline.session.capture.conventions import C3D_SUFFIXES
from roofing_pipeline.session.capture.files import of_kind, relative, videos_beside
from roofing_pipeline.session.capture.records import AMBIGUOUS, FoundCapture, FoundTrial, Note

NAME = "Qualisys Track Manager"


def looks_like_qualisys(files: Sequence[Path]) -> bool:
    return bool(of_kind(files, QCA_SUFFIXES))


def find_qualisys(root: Path, files: Sequence[Path], calibrations: Calibrations) -> FoundCapture:
    """Every C3D a trial; one calibration for all (of several, the last by name: QTM names
    them by date and time)."""
    qcas = [p for p in of_kind(files, QCA_SUFFIXES) if calibrations.get(p)]
    notes = []
    if len(qcas) > 1:
        names = ", ".join(relative(p, root) for p in qcas)
        notes.append(
            Note(
                AMBIGUOUS,
                f"{len(qcas)} QTM calibrations ({names}): every trial takes "
                f"{relative(qcas[-1], root)}, the last by name",
            )
        )
    calibration = qcas[-1] if qcas else None
    c3ds = of_kind(files, C3D_SUFFIXES)
    videos = videos_beside(c3ds, files)
    trials = tuple(
        FoundTrial(c3d.stem, c3d, c3d.parent, calibration, videos[c3d], c3d.stem) for c3d in c3ds
    )
    return FoundCapture(NAME, trials, (), tuple(notes))
