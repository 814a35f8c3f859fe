"""A trial's video sync: the time of video frame 0 on the mocap clock and the mocap samples
per video frame. Taken from the trial's file (a Nexus trial file's SYNC_OFFSET_S and
RATE_RATIO fields) where it has them; the ratio else from the files' own rates (the C3D's
POINT:RATE over the videos' frame rate); what nothing says is the loader's default, and
said to be assumed."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from roofing_pipeline.cameras.video import probe_video
from roofing_pipeline.errors import VideoError
from roofing_pipeline.session.capture.conventions import (
    DEFAULT_RATE_RATIO,
    DEFAULT_SYNC_OFFSET_S,
    FPS_TOLERANCE,
)
from roofing_pipeline.session.capture.files import relative
from roofing_pipeline.session.capture.records import ASSUMED, CHOICE, Note, TrialInfo


@dataclass(frozen=True)
class Sync:
    """sync_offset_s (s) and rate_ratio (mocap samples per video frame), where each came
    from (`source`, "offset's/ratio's": trial file, rates or assumed), and the notes."""

    sync_offset_s: float
    rate_ratio: float
    source: str
    notes: tuple[Note, ...]


def _video_fps(videos: Mapping[str, Path]) -> tuple[float | None, str]:
    """(the videos' common frame rate, None when unknown or not common; why)."""
    rates = {}
    for camera, video in videos.items():
        try:
            rates[camera] = probe_video(video).fps
        except VideoError as exc:
            return None, f"cannot read the frame rate of {video.name} ({exc})"
    values = list(rates.values())
    if not values or not all(v > 0 for v in values):
        return None, "the videos give no frame rate"
    if max(values) - min(values) > FPS_TOLERANCE * max(values):
        shown = ", ".join(f"{c} {v:g}" for c, v in rates.items())
        return None, f"the videos' frame rates differ ({shown} fps)"
    return values[0], ""


def trial_sync(
    info: TrialInfo | None,
    videos: Mapping[str, Path],
    *,
    rate_hz: float | None,
    root: Path,
    subject: str,
    trial: str,
) -> Sync:
    """The sync of a trial with `videos` (camera -> file) and a C3D at `rate_hz` (Hz)."""
    where = {"subject": subject, "trial": trial}
    label = f"{subject}/{trial}"
    notes = []
    enf = relative(info.path, root) if info else ""
    if info is not None and info.sync_offset_s is not None:
        offset, source = info.sync_offset_s, "trial file"
        notes.append(
            Note(
                CHOICE,
                f"{label}: sync_offset_s {offset:g} s from {enf} {info.sync_keys[0]}",
                **where,
            )
        )
    else:
        offset, source = DEFAULT_SYNC_OFFSET_S, "assumed"
        notes.append(
            Note(
                ASSUMED,
                f"{label}: sync_offset_s {offset:g} s assumed: nothing in the "
                "capture says when the videos start (0: video frame 0 at the C3D's "
                "first frame)",
                **where,
            )
        )
    if info is not None and info.rate_ratio is not None:
        ratio = info.rate_ratio
        notes.append(
            Note(CHOICE, f"{label}: rate_ratio {ratio:g} from {enf} {info.sync_keys[1]}", **where)
        )
        return Sync(offset, ratio, f"{source}/trial file", tuple(notes))
    fps, why = _video_fps(videos)
    if fps is not None and rate_hz is not None:
        ratio = rate_hz / fps
        notes.append(
            Note(
                CHOICE,
                f"{label}: rate_ratio {ratio:g} from the files' rates (C3D "
                f"{rate_hz:g} Hz, videos {fps:g} fps)",
                **where,
            )
        )
        return Sync(offset, ratio, f"{source}/rates", tuple(notes))
    why = why or "the C3D gives no POINT:RATE"
    notes.append(
        Note(ASSUMED, f"{label}: rate_ratio {DEFAULT_RATE_RATIO:g} assumed ({why})", **where)
    )
    return Sync(offset, DEFAULT_RATE_RATIO, f"{source}/assumed", tuple(notes))
