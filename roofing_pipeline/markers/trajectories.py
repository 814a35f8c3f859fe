"""The marker trajectories record that flows through the pipeline."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from roofing_pipeline.errors import MarkerError


def finite_points(xyz: np.ndarray) -> np.ndarray:
    """(...,) bool of (..., 3) points: True where all three coordinates are finite.
    np.all(np.isfinite(xyz), axis=-1) is the same, 5x slower (a reduction over a short
    axis: 7 ms for 6000 frames of 56 markers)."""
    finite = np.isfinite(xyz)
    return finite[..., 0] & finite[..., 1] & finite[..., 2]


@dataclass(frozen=True)
class TrajectoryMetadata:
    """Where a trajectories record came from.

    subject: subject name (from a `Subject:` label prefix or the file), "" when unknown.
    source_file: path of the file read, "" when generated.
    original_units: POINT:UNITS or TRC units as stored ("mm", "m").
    manufacturer: acquisition software as stored (Vicon Nexus 2.6, Motive, ...), "" when unknown.
    dropped_points: POINT labels that were not kept (model outputs, unlabelled, other subjects).
    dropped_reasons: why each of dropped_points was dropped ("model output", "unlabelled",
        "Plug-in Gait virtual point", "other subject", "duplicate"); empty when not recorded.
    declared_up: the up axis the file declares ("Z", "Y"; C3D POINT:Y_SCREEN), "" if none.
    lab_up: the file's up axis the positions were rotated from into the lab frame (Z up;
        markers.lab_frame); lab_up_source: "setting", "file" or "default" as read; "data" or
        "subject" once `scale` / `ik` settled it from the markers (markers.up_axis).
    non_finite_samples: samples the file wrote as numbers that are not finite (nan, inf,
        out of range), read as missing.
    """

    subject: str = ""
    source_file: str = ""
    original_units: str = "m"
    manufacturer: str = ""
    dropped_points: tuple[str, ...] = ()
    dropped_reasons: tuple[str, ...] = ()
    declared_up: str = ""
    lab_up: str = "Z"
    lab_up_source: str = "default"
    non_finite_samples: int = 0


@dataclass(frozen=True)
class MarkerTrajectories:
    """Labelled 3D marker positions over time, in the lab frame.

    labels: marker names, without subject prefix.
    positions_m: (frames, markers, 3) float64 in metres, NaN where missing.
    rate_hz: sampling rate in Hz.
    first_frame: frame number of the first sample as stored (C3D first_frame, TRC Frame#).
    filled: (frames, markers) bool, True where a sample was produced by gap filling.
    metadata: provenance, see TrajectoryMetadata.
    start_time_s: time of the first sample (s) on the trial's own clock: a TRC's first Time,
        0 for a C3D (as OpenSim 4.6 reads both); sample k is at start_time_s + k / rate_hz,
        unless the file keeps each sample's time:
    sample_times_s: (frames,) the file's own time of each sample (s, increasing; a TRC's Time
        column, as OpenSim reads it), None when it keeps none; its first is start_time_s.
    The validity mask is derived from positions (`valid`), so it can never disagree with them.
    """

    labels: tuple[str, ...]
    positions_m: np.ndarray
    rate_hz: float
    first_frame: int = 1
    filled: np.ndarray | None = None
    metadata: TrajectoryMetadata = field(default_factory=TrajectoryMetadata)
    start_time_s: float = 0.0
    sample_times_s: np.ndarray | None = None

    def __post_init__(self) -> None:
        positions = np.array(self.positions_m, dtype=np.float64)
        if positions.ndim != 3 or positions.shape[2] != 3:
            raise MarkerError(f"positions must be (frames, markers, 3), got {positions.shape}")
        if positions.shape[1] != len(self.labels):
            raise MarkerError(f"{len(self.labels)} labels for {positions.shape[1]} marker columns")
        if len(set(self.labels)) != len(self.labels):
            dupes = sorted({x for x in self.labels if self.labels.count(x) > 1})
            raise MarkerError(f"duplicate marker labels: {', '.join(dupes)}")
        if not self.rate_hz > 0:
            raise MarkerError(f"rate must be positive, got {self.rate_hz} Hz")
        if not np.isfinite(self.start_time_s):
            raise MarkerError(f"start time must be finite, got {self.start_time_s} s")
        filled = (
            np.zeros(positions.shape[:2], dtype=bool)
            if self.filled is None
            else np.array(self.filled, dtype=bool)
        )
        if filled.shape != positions.shape[:2]:
            raise MarkerError(f"filled mask shape {filled.shape} != {positions.shape[:2]}")
        positions.setflags(write=False)
        filled.setflags(write=False)
        object.__setattr__(self, "labels", tuple(self.labels))
        object.__setattr__(self, "positions_m", positions)
        object.__setattr__(self, "filled", filled)
        object.__setattr__(self, "rate_hz", float(self.rate_hz))
        object.__setattr__(self, "start_time_s", float(self.start_time_s))
        if self.sample_times_s is not None:
            times = np.array(self.sample_times_s, dtype=np.float64)
            if times.shape != (positions.shape[0],) or not np.all(np.isfinite(times)):
                raise MarkerError(f"sample times must be ({positions.shape[0]},) finite values")
            if len(times) > 1 and not np.all(np.diff(times) > 0):
                raise MarkerError("sample times must increase")
            if len(times):
                object.__setattr__(self, "start_time_s", float(times[0]))
            times.setflags(write=False)
            object.__setattr__(self, "sample_times_s", times)

    @property
    def n_frames(self) -> int:
        return self.positions_m.shape[0]

    @property
    def n_markers(self) -> int:
        return self.positions_m.shape[1]

    @property
    def time_s(self) -> np.ndarray:
        """Time of each sample (s) on the trial's own clock: the file's own times when it keeps
        them (sample_times_s), else start_time_s + k / rate_hz."""
        if self.sample_times_s is not None:
            return self.sample_times_s.copy()
        return self.start_time_s + np.arange(self.n_frames) / self.rate_hz

    @property
    def valid(self) -> np.ndarray:
        """(frames, markers) bool: True where the marker has a position."""
        return finite_points(self.positions_m)

    def index(self, label: str) -> int:
        """Column of a marker; MarkerError naming it when absent."""
        try:
            return self.labels.index(label)
        except ValueError:
            raise MarkerError(f"marker {label!r} not in trajectories") from None

    def marker(self, label: str) -> np.ndarray:
        """(frames, 3) positions of one marker in metres."""
        return self.positions_m[:, self.index(label)]

    def replace(self, **changes) -> MarkerTrajectories:
        """A new record with some fields changed (the record itself is never mutated)."""
        return dataclasses.replace(self, **changes)

    def select(self, labels: list[str] | tuple[str, ...]) -> MarkerTrajectories:
        """A record with only the given markers, in the given order."""
        cols = [self.index(x) for x in labels]
        return self.replace(
            labels=tuple(labels),
            positions_m=self.positions_m[:, cols],
            filled=self.filled[:, cols],
        )

    def slice_frames(self, start: int, stop: int) -> MarkerTrajectories:
        """Frames [start, stop) as a new record; first_frame and start_time_s follow."""
        first = range(self.n_frames)[start:stop].start  # a negative or past-the-end start
        times = None if self.sample_times_s is None else self.sample_times_s[start:stop]
        return self.replace(
            positions_m=self.positions_m[start:stop],
            filled=self.filled[start:stop],
            first_frame=self.first_frame + first,
            start_time_s=self.start_time_s + first / self.rate_hz,
            sample_times_s=times,
        )
