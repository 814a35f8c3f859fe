"""build_plan: a capture folder to the plan of its session file (records.CapturePlan).

The layout is recognised first (Pose2Sim, Vicon Nexus, Qualisys, else a plain folder), its
finder lists the trials; then, whatever the layout: each trial's subject, each subject's
static and mass, each task trial's cameras and sync. Nothing is written here.
"""

from __future__ import annotations

from pathlib import Path

from roofing_pipeline.errors import InputFileError
from roofing_pipeline.markers.peek import peek_c3d
from roofing_pipeline.session.capture.cameras import Calibrations, match_videos
from roofing_pipeline.session.capture.conventions import C3D_SUFFIXES
from roofing_pipeline.session.capture.files import of_kind, relative, walk
from roofing_pipeline.session.capture.nexus import find_nexus, looks_like_nexus
from roofing_pipeline.session.capture.plain import find_plain
from roofing_pipeline.session.capture.pose2sim import find_pose2sim, looks_like_pose2sim
from roofing_pipeline.session.capture.qualisys import find_qualisys, looks_like_qualisys
from roofing_pipeline.session.capture.records import (
    MISSING,
    CapturePlan,
    CaptureSubject,
    CaptureTrial,
    FoundCapture,
    FoundTrial,
    Note,
)
from roofing_pipeline.session.capture.statics import choose_static, stillness_of
from roofing_pipeline.session.capture.subjects import (
    SubjectGroup,
    c3d_measurements,
    group_subjects,
    measurements,
)
from roofing_pipeline.session.capture.sync import trial_sync

NOTHING = (
    "nothing recognisable: no .c3d file in it (init reads Vicon Nexus, Qualisys and Pose2Sim "
    "capture folders and plain folders of C3D files: docs/init.md)"
)


def find_capture(root: Path, calibrations: Calibrations) -> FoundCapture:
    """The trials of the capture folder `root`, by the first layout it looks like."""
    if not root.is_dir():
        raise InputFileError(root, "no such folder" if not root.exists() else "not a folder")
    files = walk(root)
    if not of_kind(files, C3D_SUFFIXES):
        raise InputFileError(root, NOTHING)
    if looks_like_pose2sim(root, files):
        return find_pose2sim(root, files, calibrations)
    if looks_like_nexus(files):
        return find_nexus(root, files, calibrations)
    if looks_like_qualisys(files):
        return find_qualisys(root, files, calibrations)
    return find_plain(root, files, calibrations)


def _task(
    trial: FoundTrial,
    calibrations: Calibrations,
    *,
    rate_hz: float | None,
    root: Path,
    subject: str,
):
    """(CaptureTrial, notes) of a task trial: its cameras' videos and its sync."""
    where = {"subject": subject, "trial": trial.name}
    calibration = calibrations.get(trial.calibration) if trial.calibration else None
    if calibration is None:
        videos = ", ".join(relative(v, root) for v in trial.videos) or "none"
        note = Note(
            MISSING,
            f"{subject}/{trial.name}: no calibration: no camera and no video "
            f"(videos beside it: {videos})",
            **where,
        )
        return CaptureTrial(trial.name, trial.c3d, None), (note,)
    match = match_videos(
        trial.videos, trial.video_prefix, calibration, root=root, subject=subject, trial=trial.name
    )
    notes = list(match.notes)
    cameras = calibration.rig.names
    if not match.videos:
        return CaptureTrial(trial.name, trial.c3d, trial.calibration, cameras), tuple(notes)
    sync = trial_sync(
        trial.info, match.videos, rate_hz=rate_hz, root=root, subject=subject, trial=trial.name
    )
    notes += sync.notes
    task = CaptureTrial(
        trial.name,
        trial.c3d,
        trial.calibration,
        cameras,
        dict(match.videos),
        sync.sync_offset_s,
        sync.rate_ratio,
        sync.source,
    )
    return task, tuple(notes)


def _subject(group: SubjectGroup, peeks, calibrations: Calibrations, root: Path):
    """(CaptureSubject, notes) of one subject's trials."""
    stillness = stillness_of(group.name if group.c3d_names_it else None)
    choice = choose_static(group.name, group.trials, root=root, stillness=stillness)
    ordered = [*([choice.static] if choice.static else []), *choice.tasks]
    sources = [*group.files]
    for trial in ordered:
        sources += [*trial.measured, c3d_measurements(peeks[trial.c3d])]
    found = measurements(group.name, sources, root)
    notes = [*choice.notes, *found.notes]
    tasks = []
    for trial in choice.tasks:
        rate_hz = peeks[trial.c3d].rate_hz
        task, said = _task(trial, calibrations, rate_hz=rate_hz, root=root, subject=group.name)
        tasks.append(task)
        notes += said
    static = choice.static.c3d if choice.static else None
    subject = CaptureSubject(group.name, static, found.mass_kg, tuple(tasks))
    return subject, notes


def build_plan(folder: str | Path) -> CapturePlan:
    """Everything a session file of the capture folder needs, and every note on it; an
    InputFileError naming the file for what cannot be read, or the folder when nothing in
    it is recognisable."""
    root = Path(folder).resolve()
    calibrations = Calibrations()
    found = find_capture(root, calibrations)
    peeks = {t.c3d: peek_c3d(t.c3d) for t in found.trials}
    groups, notes = group_subjects(found.trials, peeks, found.subject_files, root)
    notes = [*found.notes, *notes]
    subjects = []
    for group in groups:
        subject, said = _subject(group, peeks, calibrations, root)
        subjects.append(subject)
        notes += said
    labels = {path: peek.labels for path, peek in peeks.items()}
    return CapturePlan(root, found.layout, tuple(subjects), tuple(dict.fromkeys(notes)), labels)
