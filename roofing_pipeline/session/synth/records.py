"""The records generate_session returns: where each file is and the truth behind it."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from roofing_pipeline.cameras.rig import CameraRig
from roofing_pipeline.errors import ConfigError
from roofing_pipeline.session.synth.anthropometry import SubjectTruth
from roofing_pipeline.session.synth.markers import SimulatedMarkers
from roofing_pipeline.session.synth.roof import Roof


@dataclass(frozen=True)
class TrialTruth:
    """One task trial: its files and what generated it.

    videos: camera name -> .avi (empty without video). sync_offset_s: time of video frame 0
    on the mocap clock (s); rate_ratio: mocap samples per video frame.
    q: (F, nq) true configurations; markers: the simulated markers and their parts.
    """

    subject: str
    name: str
    c3d: Path
    truth_h5: Path
    videos: dict[str, Path]
    sync_offset_s: float
    rate_ratio: float
    q: np.ndarray
    markers: SimulatedMarkers


@dataclass(frozen=True)
class SubjectRecord:
    """One subject: its truth, files, static trial and task trials."""

    truth: SubjectTruth
    truth_json: Path
    urdf: Path
    static_c3d: Path
    static_truth_h5: Path
    static_q: np.ndarray
    trials: tuple[TrialTruth, ...]

    @property
    def name(self) -> str:
        return self.truth.name


@dataclass(frozen=True)
class SyntheticSession:
    """A generated session: where everything is and the truth behind it."""

    out_dir: Path
    session_toml: Path
    calibration: Path
    cameras_toml: Path
    session_json: Path
    rig: CameraRig
    roof: Roof
    seed: int
    rate_hz: float
    subjects: tuple[SubjectRecord, ...]
    layout: str = "ours"  # synth.layouts.LAYOUTS
    extra_files: tuple[Path, ...] = ()  # a capture layout's own files (Nexus .xcp, .enf, .mp)

    @property
    def trials(self) -> tuple[TrialTruth, ...]:
        return tuple(t for s in self.subjects for t in s.trials)

    def subject(self, name: str) -> SubjectRecord:
        for s in self.subjects:
            if s.name == name:
                return s
        raise ConfigError(f"{self.session_toml}: no subject {name!r}")

    def files(self) -> tuple[Path, ...]:
        """Every file written, in writing order (session.toml last)."""
        out: list[Path] = [self.calibration, self.cameras_toml]
        for s in self.subjects:
            out += [s.truth_json, s.urdf, s.static_c3d, s.static_truth_h5]
            for t in s.trials:
                out += [t.c3d, *t.videos.values(), t.truth_h5]
        return (*out, *self.extra_files, self.session_json, self.session_toml)
