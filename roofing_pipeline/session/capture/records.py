"""The records that flow through `init`: what a layout finds, and the plan a session file is
written from. Paths are absolute; the writer makes them relative to the session file."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

# Note kinds, in the order the summary lists them.
CHOICE, GUESS, ASSUMED, MISSING, AMBIGUOUS, KEPT, ADDED = (
    "choice",
    "guess",
    "assumed",
    "missing",
    "ambiguous",
    "kept",
    "added",
)
NOTE_KINDS = (CHOICE, GUESS, ASSUMED, MISSING, AMBIGUOUS, KEPT, ADDED)


@dataclass(frozen=True)
class Note:
    """One line of the printed summary, and a comment in the written file in the table of
    its subject (and trial), or at the top when it names neither."""

    kind: str
    text: str
    subject: str | None = None
    trial: str | None = None

    def line(self) -> str:
        return f"{self.kind}: {self.text}"


@dataclass(frozen=True)
class TrialInfo:
    """What a Vicon trial file (.Trial.enf) says of its trial.

    kind: "static", "motion" (any other type it declares) or None (it declares none);
    declared: the type as written ("" when none), under the key `type_key`.
    sync_offset_s: time of video frame 0 on the mocap clock (s), rate_ratio: mocap samples
    per video frame, when the file holds them (Eclipse fields a lab adds), else None.
    """

    path: Path
    kind: str | None = None
    declared: str = ""
    type_key: str = ""
    sync_offset_s: float | None = None
    rate_ratio: float | None = None
    sync_keys: tuple[str, str] = ("", "")


@dataclass(frozen=True)
class SubjectParameters:
    """A subject's measurements as one file gives them: mass (kg) and height (m), None
    where it gives none (or 0, Nexus's blank); mass_key and height_key: what the file calls
    them, for the notes (a Vicon .mp $Bodymass, a C3D's PROCESSING:Bodymass, a Pose2Sim
    Config.toml participant_mass)."""

    path: Path
    mass_kg: float | None
    height_m: float | None
    mass_key: str = "Bodymass"
    height_key: str = "Height"

    @property
    def name(self) -> str:
        return self.path.stem


@dataclass(frozen=True)
class FoundTrial:
    """A trial as a layout finds it, before its subject, role and cameras are decided.

    name: its name (the C3D's stem, a Pose2Sim trial folder); folder: where its files are;
    calibration: its calibration file (None: none found); videos: the video files that may
    be its cameras'; video_prefix: what their names start with before the camera ("" in a
    Pose2Sim videos/ folder); info: its Nexus trial file, None where there is none;
    measured: its subject's measurements as the layout gives them beside the trial (a
    Pose2Sim Config.toml).
    """

    name: str
    c3d: Path
    folder: Path
    calibration: Path | None
    videos: tuple[Path, ...]
    video_prefix: str
    info: TrialInfo | None = None
    measured: tuple[SubjectParameters, ...] = ()


@dataclass(frozen=True)
class FoundCapture:
    """What a layout finder returns: the layout's name, its trials, the subject files seen,
    and its notes (a calibration chosen among several, ...)."""

    layout: str
    trials: tuple[FoundTrial, ...]
    subject_files: tuple[SubjectParameters, ...]
    notes: tuple[Note, ...] = ()


@dataclass(frozen=True)
class CaptureTrial:
    """A task trial of the plan: one [[subjects.trials]] table.

    cameras: the calibration's cameras; videos: camera name -> video file, matched by device
    ID, serial number or name (a camera without a video is left out); sync_offset_s
    (s) and rate_ratio (mocap samples per video frame) with `sync_source`, what they came
    from (a trial file, the files' rates, or "assumed").
    """

    name: str
    c3d: Path
    calibration: Path | None
    cameras: tuple[str, ...] = ()
    videos: Mapping[str, Path] = field(default_factory=dict)
    sync_offset_s: float = 0.0
    rate_ratio: float = 1.0
    sync_source: str = "assumed"


@dataclass(frozen=True)
class CaptureSubject:
    """A subject of the plan: one [[subjects]] table (none is written without a static)."""

    name: str
    static: Path | None
    mass_kg: float | None
    trials: tuple[CaptureTrial, ...]


@dataclass(frozen=True)
class CapturePlan:
    """Everything `init` found in a capture folder, and what it said about it. labels: each
    C3D's point labels, `Subject:` prefixes removed (markers.peek.C3dPeek.labels)."""

    folder: Path
    layout: str
    subjects: tuple[CaptureSubject, ...]
    notes: tuple[Note, ...]
    labels: Mapping[Path, tuple[str, ...]] = field(default_factory=dict)

    def notes_of(self, subject: str | None, trial: str | None = None) -> tuple[Note, ...]:
        return tuple(n for n in self.notes if (n.subject, n.trial) == (subject, trial))
