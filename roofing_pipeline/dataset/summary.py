"""What an export did: per-trial frame accounting and timings, and the whole run's summary."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class TrialExport:
    """One trial's export. Every video frame falls in exactly one count, checked in this order:

    frames_without_mocap (no nearest mocap sample), frames_stepped_over (frame_step),
    frames_not_solved (IK NOT_SOLVED), frames_no_visible_view (no camera sees the subject),
    black_frames (a camera's frame is black), samples_written. video_frames is their sum
    (the shortest video's length). views_not_visible counts all-zero boxes of written samples.
    Timings in seconds: inputs (read ik.h5, rig, probe and hash videos), decode (waiting for
    frames), crops (black check, crop, resize, encode), write (HDF5), total.
    """

    subject: str
    trial: str
    video_frames: int
    samples_written: int
    frames_without_mocap: int
    frames_stepped_over: int
    frames_not_solved: int
    frames_no_visible_view: int
    black_frames: int
    views_not_visible: int
    seconds_inputs: float
    seconds_decode: float
    seconds_crops: float
    seconds_write: float
    seconds_total: float

    def counts(self) -> dict[str, int]:
        """The frame counts (for provenance), without the timings."""
        keys = (
            "video_frames",
            "samples_written",
            "frames_without_mocap",
            "frames_stepped_over",
            "frames_not_solved",
            "frames_no_visible_view",
            "black_frames",
            "views_not_visible",
        )
        return {k: int(getattr(self, k)) for k in keys}


@dataclass(frozen=True)
class ExportSummary:
    """A whole export run: the file, the trials exported, those skipped as already present
    (append), and those whose up-to-date shard was merged again (reused)."""

    path: Path
    appended: bool
    trials: tuple[TrialExport, ...]
    already_present: tuple[tuple[str, str], ...]
    seconds: float
    reused: tuple[tuple[str, str], ...] = ()

    @property
    def samples_written(self) -> int:
        return sum(t.samples_written for t in self.trials)


def format_export_summary(summary: ExportSummary) -> str:
    """A few lines: one per trial, then the total."""
    lines = []
    for t in summary.trials:
        rate = t.samples_written / t.seconds_total if t.seconds_total > 0 else 0.0
        lines.append(
            f"{t.subject}/{t.trial}: {t.samples_written}/{t.video_frames} frames written "
            f"({t.frames_without_mocap} without mocap, {t.frames_not_solved} not solved, "
            f"{t.black_frames} black, {t.frames_no_visible_view} unseen, "
            f"{t.frames_stepped_over} stepped over); {t.views_not_visible} views not visible; "
            f"{rate:.0f} samples/s"
        )
    for subject, trial in summary.already_present:
        lines.append(f"{subject}/{trial}: already in the file, left as is")
    for subject, trial in summary.reused:
        lines.append(f"{subject}/{trial}: its shard was up to date, merged as is")
    verb = "appended to" if summary.appended else "wrote"
    lines.append(
        f"{verb} {summary.path}: {summary.samples_written} samples in {summary.seconds:.1f} s"
    )
    return "\n".join(lines)
