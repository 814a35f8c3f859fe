"""A solved trial folder read back for the report: ik.h5, ik_report.json, markers.clean.json."""

from __future__ import annotations

import json
import warnings
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from roofing_pipeline.errors import InputFileError
from roofing_pipeline.ik.flags import FrameFlag
from roofing_pipeline.report.references import is_translation
from roofing_pipeline.trial.run_ik import CLEAN_REPORT, IK_H5, REPORT


@dataclass(frozen=True)
class TrialData:
    """Everything the report shows of one trial (SI units: m, rad, s; zxy_deg in degrees).

    name: trial folder name; subject: subject name (ik.h5 attribute, else the parent folder).
    errors_m: (F, M) model-measured marker distances, NaN where the marker is missing.
    present, filled: (F, M) marker in the file before cleaning / sample made by gap filling.
    flags: (F,) FrameFlag bits; flag_bits: {name: bit} as stored.
    zxy_deg: (F, K, 3) intrinsic ZXY angles stored (z, x, y); hinges hold [flexion, 0, 0].
    coordinates: (F, C) in coordinate_units ("rad" or "m", as ik.h5 states them; files written
        before the units attribute: by name, *_tx/ty/tz in m). report, clean: the JSON reports.
    measured_lab_m, model_markers_lab_m: (F, M, 3) IK targets (cleaned markers) and model
        markers in the lab frame (m); None in an ik.h5 written before they were stored.
    zxy_sd_deg: (F, K, 3) sd of zxy_deg; keypoints_sd_m: (F, K, 3) sd of keypoints_lab_m per
        lab axis: ik.h5 uncertainty/ (None: the trial was solved without error bars).
    """

    folder: Path
    name: str
    subject: str
    rate_hz: float
    first_frame: int
    time_s: np.ndarray
    marker_names: tuple[str, ...]
    errors_m: np.ndarray
    present: np.ndarray
    filled: np.ndarray
    flags: np.ndarray
    flag_bits: dict[str, int]
    keypoint_names: tuple[str, ...]
    hinge: np.ndarray
    zxy_deg: np.ndarray
    keypoints_lab_m: np.ndarray
    coordinate_names: tuple[str, ...]
    coordinates: np.ndarray
    coordinate_units: tuple[str, ...]
    attrs: dict
    report: dict
    clean: dict
    measured_lab_m: np.ndarray | None = None
    model_markers_lab_m: np.ndarray | None = None
    zxy_sd_deg: np.ndarray | None = None
    keypoints_sd_m: np.ndarray | None = None

    @property
    def n_frames(self) -> int:
        return len(self.time_s)

    @property
    def solved(self) -> np.ndarray:
        """(F,) True where the frame has a solution."""
        return np.isfinite(self.coordinates).all(axis=1)

    @property
    def start_time_s(self) -> float:
        """The first sample's time on the trial's clock (ik.h5 time_s[0]; s), 0 for none."""
        return float(self.time_s[0]) if len(self.time_s) else 0.0

    @property
    def frame_rms_m(self) -> np.ndarray:
        """(F,) RMS over the markers present in each frame (m), NaN where none is."""
        return nan_rms(self.errors_m, axis=1)

    @property
    def frame_max_m(self) -> np.ndarray:
        """(F,) largest marker error of each frame (m), NaN where no marker is present."""
        present = np.isfinite(self.errors_m)
        peak = np.where(present, self.errors_m, -np.inf).max(axis=1, initial=-np.inf)
        return np.where(present.any(axis=1), peak, np.nan)

    @property
    def marker_info(self) -> dict[str, dict]:
        """Per marker: {kind, weight, fixed, static_error_m, note} as the IK recorded them
        (ik_report.json `markers`, trial.marker_record); a trial solved before they were
        recorded: every marker a landmark, no static residual known."""
        recorded = self.report.get("markers") or {}
        default = {"kind": "landmark", "weight": None, "fixed": False, "static_error_m": None,
                   "note": ""}  # fmt: skip
        return {n: {**default, **(recorded.get(n) or {})} for n in self.marker_names}

    def per_marker_rms_m(self) -> dict[str, float]:
        """RMS of each marker over the frames it is present (m); markers never present left out."""
        rms = nan_rms(self.errors_m, axis=0)
        return {
            name: float(rms[k]) for k, name in enumerate(self.marker_names) if np.isfinite(rms[k])
        }


def nan_rms(errors_m: np.ndarray, *, axis: int) -> np.ndarray:
    """RMS of the present (finite) errors along `axis` (m), NaN where none is present."""
    present = np.isfinite(errors_m)
    n = present.sum(axis=axis)
    sq = (np.where(present, errors_m, 0.0) ** 2).sum(axis=axis)
    return np.where(n > 0, np.sqrt(sq / np.maximum(n, 1)), np.nan)


def _strings(values) -> tuple[str, ...]:
    return tuple(v.decode() if isinstance(v, bytes) else str(v) for v in values)


def _attr(value):
    """Attributes stored as JSON text come back decoded; others as plain Python values."""
    if isinstance(value, bytes):
        value = value.decode()
    if isinstance(value, str) and value[:1] in "{[":
        try:
            return json.loads(value)
        except json.JSONDecodeError:
            return value
    return value.item() if isinstance(value, np.generic) else value


def _json(path: Path) -> dict:
    if not path.is_file():
        raise InputFileError(path, "missing: not a trial folder (run roofing-pipeline ik)")
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise InputFileError(path, f"invalid JSON ({exc})") from None


def _read_h5(path: Path) -> dict:
    if not path.is_file():
        raise InputFileError(path, "missing: not a trial folder (run roofing-pipeline ik)")
    try:
        with h5py.File(path, "r") as h5:
            errors = h5["marker_errors_m"][()].astype(np.float64)
            return {
                "attrs": {k: _attr(v) for k, v in h5.attrs.items()},
                "time_s": h5["time_s"][()],
                "marker_names": _strings(h5["marker_names"][()]),
                "errors_m": errors,
                "present": h5["markers/present"][()] if "markers/present" in h5 else None,
                "filled": h5["markers/filled"][()] if "markers/filled" in h5 else None,
                "flags": h5["flags"][()],
                "keypoint_names": _strings(h5["keypoint_names"][()]),
                "hinge": h5["hinge"][()].astype(bool),
                "zxy_deg": h5["rotations/zxy_deg"][()].astype(np.float64),
                "keypoints_lab_m": h5["keypoints_lab_m"][()].astype(np.float64),
                "coordinate_names": _strings(h5["coordinates"].attrs["names"]),
                "coordinates": h5["coordinates"][()],
                "coordinate_units": _units(h5["coordinates"]),
                "measured_lab_m": _optional(h5, "markers/measured_lab_m"),
                "model_markers_lab_m": _optional(h5, "markers/model_lab_m"),
                "zxy_sd_deg": _optional(h5, "uncertainty/rotations_zxy_sd_deg"),
                "keypoints_sd_m": _optional(h5, "uncertainty/keypoints_sd_m"),
            }
    except (OSError, KeyError) as exc:
        raise InputFileError(path, f"not a readable ik.h5 ({exc})") from None


def _optional(h5, key: str) -> np.ndarray | None:
    return h5[key][()].astype(np.float64) if key in h5 else None


def _units(dataset) -> tuple[str, ...]:
    names = _strings(dataset.attrs["names"])
    if "units" in dataset.attrs and not isinstance(dataset.attrs["units"], str):
        return _strings(dataset.attrs["units"])
    return tuple("m" if is_translation(n) else "rad" for n in names)


def _flag_bits(attrs: dict) -> dict:
    bits = attrs.get("flag_bits")
    return dict(bits) if isinstance(bits, dict) else {f.name: int(f) for f in FrameFlag if f}


def read_trial(folder: str | Path) -> TrialData:
    """Read a trial folder written by `roofing-pipeline ik` (or a session run)."""
    folder = Path(folder)
    data = _read_h5(folder / IK_H5)
    report = _json(folder / REPORT)
    clean_path = folder / CLEAN_REPORT
    if clean_path.is_file():
        clean = _json(clean_path)
    else:
        warnings.warn(f"{clean_path}: missing, the gap map shows no fill methods", stacklevel=2)
        clean = {}
    attrs = data.pop("attrs")
    errors = data["errors_m"]
    if data["present"] is None:
        data["present"] = np.isfinite(errors)
    if data["filled"] is None:
        data["filled"] = np.zeros(errors.shape, bool)
    subject = str(attrs.get("subject_name") or folder.parent.name)
    return TrialData(
        folder=folder,
        name=folder.name,
        subject=subject,
        rate_hz=float(attrs.get("rate_hz", clean.get("rate_hz", 100.0))),
        first_frame=int(attrs.get("first_frame", clean.get("first_frame", 1))),
        flag_bits={str(k): int(v) for k, v in _flag_bits(attrs).items()},
        attrs=attrs,
        report=report,
        clean=clean,
        **data,
    )
