"""The 3D viewer of a trial page: frames packed as JSON for viewer.js (plotly.js scatter3d).

Positions are sent in the lab frame in whole millimetres (the viewer's display unit), errors
in tenths of a millimetre, so that a long trial stays small; frames are subsampled to at most
`max_frames` (the page says so). Nothing is drawn here: viewer.js restyles the traces of one
plotly figure at each frame.
"""

from __future__ import annotations

import base64
import json
import zlib
from dataclasses import dataclass
from importlib import resources

import numpy as np

from roofing_pipeline.report.html import esc
from roofing_pipeline.report.marker_checks import gross_frames
from roofing_pipeline.report.reprojection import SKELETON
from roofing_pipeline.report.trial_data import TrialData
from roofing_pipeline.report.verdict import Thresholds
from roofing_pipeline.report.viewer_video import VideoThumbnails

MAX_FRAMES = 1000  # 3D frames sent to the page (a 4000-frame trial: every 4th sample)
VIEWER_ID = "viewer"


@dataclass(frozen=True)
class ViewerFrames:
    """Which mocap samples the viewer shows: every `step`-th of `n_samples`."""

    samples: np.ndarray
    step: int
    n_samples: int


def viewer_frames(n_samples: int, *, max_frames: int = MAX_FRAMES) -> ViewerFrames:
    """Every step-th sample, step the smallest that keeps at most max_frames frames."""
    step = max(1, -(-n_samples // max_frames))
    return ViewerFrames(np.arange(0, n_samples, step), step, n_samples)


# Packed series (viewer.js unpacks them): int16 in the series' unit (clipped to +-32767), a
# missing value carried from the frame before and marked in a bit mask; per column the change
# from the frame before; low bytes then high bytes; deflated (zlib) and base64. Markers move
# little between frames: a tenth of the bytes of JSON numbers for a trial's every marker.
MISSING_INT16 = -32768


def _packed(values: np.ndarray, *, per_unit: float) -> dict:
    """(F, ...) values times per_unit, flattened per frame, packed as above:
    {"deflate_b64", "missing_b64" (np.packbits of the (F, N) mask), "frames", "per_frame"}."""
    scaled = np.round(np.asarray(values, float) * per_unit)
    flat = scaled.reshape(len(scaled), -1)
    missing = ~np.isfinite(flat)
    ints = np.where(missing, 0.0, np.clip(flat, -32767, 32767)).astype(np.int64)
    for f in range(1, len(ints)):  # a missing value repeats the one before: no jump to code
        ints[f] = np.where(missing[f], ints[f - 1], ints[f])
    steps = np.diff(ints, axis=0, prepend=0).astype("<i2")  # wraps like the int16 sum in JS
    pairs = np.frombuffer(steps.tobytes(), np.uint8).reshape(-1, 2)
    planar = pairs[:, 0].tobytes() + pairs[:, 1].tobytes()
    return {
        "deflate_b64": base64.b64encode(zlib.compress(planar, 9)).decode("ascii"),
        "missing_b64": base64.b64encode(np.packbits(missing).tobytes()).decode("ascii"),
        "frames": int(flat.shape[0]),
        "per_frame": int(flat.shape[1]),
    }


def _mm(values_m: np.ndarray) -> dict:
    """Metres as whole millimetres, packed (see _packed)."""
    return _packed(values_m, per_unit=1000.0)


def _tenths_mm(values_m: np.ndarray) -> dict:
    return _packed(values_m, per_unit=1e4)


def _bits(mask: np.ndarray) -> list[str]:
    return ["".join("1" if b else "0" for b in row) for row in np.asarray(mask, bool)]


def _bounds_mm(*arrays: np.ndarray | None) -> list[list[float]]:
    """Per lab axis [low, high] (mm) over every finite point, padded by 10 cm."""
    points = np.concatenate([a.reshape(-1, 3) for a in arrays if a is not None])
    points = points[np.isfinite(points).all(axis=1)]
    if not len(points):
        return [[-1000.0, 1000.0]] * 3
    low, high = points.min(axis=0) * 1000 - 100, points.max(axis=0) * 1000 + 100
    return [[round(float(a)), round(float(b))] for a, b in zip(low, high, strict=True)]


def _flag_names(bits: dict[str, int], value: int) -> str:
    return ", ".join(name for name, bit in bits.items() if value & bit)


def flagged_samples(trial: TrialData, thresholds: Thresholds) -> list[dict]:
    """Every sample the verdict blames: carrying one of its flags, or with a landmark or
    technical marker beyond its gross-error limit ("gross error"): index, time (s), names."""
    wanted = 0
    for name in thresholds.flags:
        wanted |= trial.flag_bits.get(name, 0)
    bits = trial.flags.astype(np.int64) & wanted
    gross = gross_frames(trial, thresholds.gross_error_m)
    hits = np.flatnonzero((bits != 0) | gross)
    return [{"sample": int(s), "t": round(float(trial.time_s[s]), 4),
             "flags": ", ".join(filter(None, (_flag_names(trial.flag_bits, int(bits[s])),
                                              "gross error" if gross[s] else "")))}
            for s in hits]  # fmt: skip


def viewer_payload(
    trial: TrialData,
    thresholds: Thresholds,
    *,
    frames: ViewerFrames,
    video: VideoThumbnails | None = None,
) -> dict:
    """The JSON object viewer.js reads (see viewer.js for how each field is drawn)."""
    s = frames.samples
    names = trial.keypoint_names
    index = {n: k for k, n in enumerate(names)}
    pairs = [(a, b) for a, b in SKELETON if a in index and b in index]
    has_markers = trial.measured_lab_m is not None and trial.model_markers_lab_m is not None
    payload = {
        "rate_hz": trial.rate_hz,
        "first_frame": trial.first_frame,
        "step": frames.step,
        "n_samples": frames.n_samples,
        "samples": s.tolist(),
        "time_s": [round(float(t), 4) for t in trial.time_s[s]],
        "keypoint_names": list(names),
        "bones": [[index[a], index[b]] for a, b in pairs],
        "bone_sides": [b[0] if b[:2] in ("r_", "l_") else "" for _, b in pairs],
        "keypoints_mm": _mm(trial.keypoints_lab_m[s]),
        "bounds_mm": _bounds_mm(trial.keypoints_lab_m[s],
                                trial.measured_lab_m[s] if has_markers else None),
        "guides_mm": [thresholds.landmark_rms_m * 1000, thresholds.gross_error_m * 1000],
        "flagged": flagged_samples(trial, thresholds),
        "frame_rms_mm": [None if v != v else round(v * 1000, 2) for v in trial.frame_rms_m[s]],
        "frame_max_mm": [None if v != v else round(v * 1000, 2) for v in trial.frame_max_m[s]],
        "markers": None,
        "video": video.payload(s) if video is not None else None,
    }  # fmt: skip
    if has_markers:
        payload["markers"] = {
            "names": list(trial.marker_names),
            "measured_mm": _mm(trial.measured_lab_m[s]),
            "model_mm": _mm(trial.model_markers_lab_m[s]),
            "errors_tenth_mm": _tenths_mm(trial.errors_m[s]),
            "filled": _bits(trial.filled[s] & ~trial.present[s]),
        }
    return payload


def _json_for_script(value: dict) -> str:
    """JSON safe inside a <script> element (no "</" can close it)."""
    return json.dumps(value, separators=(",", ":"), allow_nan=False).replace("</", "<\\/")


def viewer_script() -> str:
    """viewer.js, shipped beside this module as package data."""
    return resources.files(__package__).joinpath("viewer.js").read_text(encoding="utf-8")


def _note(trial: TrialData, frames: ViewerFrames, video: VideoThumbnails | None) -> str:
    shown = len(frames.samples)
    if frames.step > 1:
        parts = [f"3D: every {frames.step} samples ({trial.rate_hz / frames.step:.3g} Hz, "
                 f"{shown} of {frames.n_samples} frames) to keep the page small."]  # fmt: skip
    else:
        parts = [f"3D: every sample ({shown} frames at {trial.rate_hz:g} Hz)."]
    if video is not None:
        parts.append(video.note())
    if trial.measured_lab_m is None or trial.model_markers_lab_m is None:
        parts.append("This ik.h5 holds no marker positions (written before they were stored): "
                     "skeleton only; solve the trial again to see the markers.")  # fmt: skip
    return " ".join(parts)


def viewer_html(
    trial: TrialData,
    thresholds: Thresholds,
    *,
    video: VideoThumbnails | None = None,
    max_frames: int = MAX_FRAMES,
) -> str:
    """The viewer's markup, its data and its script (plotly.js must be on the page first)."""
    frames = viewer_frames(trial.n_frames, max_frames=max_frames)
    payload = viewer_payload(trial, thresholds, frames=frames, video=video)
    return (
        f'<div id="{VIEWER_ID}" class="viewer"></div>'
        f'<p class="note">{esc(_note(trial, frames, video))}</p>'
        f'<script type="application/json" id="{VIEWER_ID}-data">{_json_for_script(payload)}'
        f"</script><script>{viewer_script()}</script>"
    )
