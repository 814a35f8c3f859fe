"""Which of a marker file's axes is up, told from the markers themselves.

A file from a Y-up lab read as Z up (or the reverse) shows a subject lying down: a TRC declares
no axis, and a setting can be wrong. A frame's markers spread furthest along the body's long
axis; a frame whose cloud is clearly elongated (its first principal standard deviation at
least MIN_ELONGATION times its second) and whose long axis lies within VOTE_DEG of one of the
file's two candidate up axes (its Z, its Y; X is horizontal in both conventions) votes for it.
Crouching, kneeling and reaching frames are compact or lean towards the walking direction and
mostly do not vote, so the votes of the upright frames decide. The file's axes say `axis`
when at least MIN_VOTE_SHARE of the frames checked vote for it and MIN_MARGIN times as many as
for the other; otherwise the markers cannot tell. Thresholds and the measurements behind them:
docs/markers.md (Lab up axis).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from roofing_pipeline.errors import LabUpError
from roofing_pipeline.markers.lab_frame import LAB_UP_AXES, to_file, to_lab
from roofing_pipeline.markers.trajectories import MarkerTrajectories, finite_points

MIN_MARKERS = 6  # per frame: fewer say little about a body's shape
MIN_ELONGATION = 1.3  # first / second principal standard deviation of a voting frame
VOTE_DEG = 30.0  # a voting frame's long axis from the axis it votes for
MIN_VOTE_SHARE = 0.1  # of the frames checked
MIN_MARGIN = 4.0  # votes for the axis over votes for the other
MAX_FRAMES = 2000  # frames checked, evenly spread over a longer trial


@dataclass(frozen=True)
class UpEvidence:
    """What the markers say about their file's up axis.

    frames: frames checked (at least MIN_MARKERS markers);
    near_z, near_y: of them, those voting for the file's Z and Y axes;
    tilt_z_deg, tilt_y_deg: median angle of the elongated frames' long axes from the file's
        Z and Y (NaN when no frame is elongated).
    """

    frames: int
    near_z: int
    near_y: int
    tilt_z_deg: float
    tilt_y_deg: float

    def votes(self, axis: str) -> int:
        return self.near_z if axis == "Z" else self.near_y

    def says(self) -> str | None:
        """The file's up axis ("Z", "Y") the markers tell, None when they cannot."""
        for axis, other in (("Z", "Y"), ("Y", "Z")):
            votes = self.votes(axis)
            if votes >= max(1.0, MIN_VOTE_SHARE * self.frames) and votes >= (
                MIN_MARGIN * self.votes(other)
            ):
                return axis
        return None

    def describe(self) -> str:
        """One clause for messages: how the long axes lie in the file's axes."""
        if not self.frames:
            return f"no frame has {MIN_MARKERS} markers"
        if self.frames == 1:
            return (
                f"the long axis is {self.tilt_z_deg:.0f} deg from the file's Z, "
                f"{self.tilt_y_deg:.0f} from its Y"
            )
        return (
            f"the long axis is within {VOTE_DEG:.0f} deg of the file's Z in {self.near_z} of "
            f"{self.frames} frames, of its Y in {self.near_y}"
        )

    def to_dict(self) -> dict:
        tilts = {"tilt_z_deg": self.tilt_z_deg, "tilt_y_deg": self.tilt_y_deg}
        return {
            "frames": self.frames,
            "near_z": self.near_z,
            "near_y": self.near_y,
            **{k: (round(v, 2) if np.isfinite(v) else None) for k, v in tilts.items()},
        }


def _long_axes(points_m: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per frame of (F, M, 3) points: markers present (F,), unit long axis (F, 3) and
    elongation (F,): first over second principal standard deviation."""
    valid = finite_points(points_m)
    n = valid.sum(axis=1)
    safe = np.maximum(n, 1)[:, None]
    centre = np.where(valid[..., None], points_m, 0.0).sum(axis=1) / safe
    d = np.where(valid[..., None], points_m - centre[:, None], 0.0)
    cov = np.einsum("fmi,fmj->fij", d, d) / safe[..., None]
    w, v = np.linalg.eigh(cov)  # ascending eigenvalues
    elongation = np.sqrt(w[:, 2] / np.maximum(w[:, 1], 1e-12))
    return n, v[:, :, 2], elongation


def up_evidence(positions_m: np.ndarray, *, read_up: str) -> UpEvidence:
    """The evidence of (frames, markers, 3) lab positions (m) read from a file whose up axis
    was taken to be `read_up`: votes counted in the file's own axes."""
    frames = len(positions_m)
    picked = np.unique(np.linspace(0, frames - 1, min(frames, MAX_FRAMES)).astype(int))
    n, axis, elongation = _long_axes(positions_m[picked] if frames else positions_m)
    checked = n >= MIN_MARKERS
    voting = checked & (elongation >= MIN_ELONGATION)
    # the file's read-up axis is the lab's Z; its other candidate the lab's Y, either sign
    tilt_read = np.degrees(np.arccos(np.clip(np.abs(axis[:, 2]), 0.0, 1.0)))
    tilt_other = np.degrees(np.arccos(np.clip(np.abs(axis[:, 1]), 0.0, 1.0)))
    near_read = int((voting & (tilt_read <= VOTE_DEG)).sum())
    near_other = int((voting & (tilt_other <= VOTE_DEG)).sum())
    median = [float(np.median(t[voting])) if voting.any() else np.nan
              for t in (tilt_read, tilt_other)]  # fmt: skip
    if read_up == "Z":
        return UpEvidence(int(checked.sum()), near_read, near_other, median[0], median[1])
    return UpEvidence(int(checked.sum()), near_other, near_read, median[1], median[0])


def reread(markers: MarkerTrajectories, up: str, source: str) -> MarkerTrajectories:
    """The record as if read with up axis `up` (from `source`): positions turned back into
    the file's axes and into the lab frame again."""
    meta = markers.metadata
    metadata = dataclasses.replace(meta, lab_up=up, lab_up_source=source)
    if up == meta.lab_up:
        return markers.replace(metadata=metadata)
    positions = to_lab(to_file(markers.positions_m, meta.lab_up), up)
    return markers.replace(positions_m=positions, metadata=metadata)


_FIX = 'set --lab-up {axis} (lab_up = "{axis}" in the session file)'


@dataclass(frozen=True)
class PriorUp:
    """An up axis the file's own is expected to share: the subject's static's, for a trial.
    where: what the message names ("the subject's static (file; S1/scale_report.json)")."""

    axis: str
    where: str


def settle_up(
    markers: MarkerTrajectories,
    evidence: UpEvidence,
    *,
    prior: PriorUp | None = None,
    what: str = "markers",
) -> MarkerTrajectories:
    """The record on the up axis the setting, the file or the data give, checked against the
    markers' evidence; LabUpError (one line: the file and the fix) when the evidence
    contradicts the setting, the declaration or the prior, or when nothing tells.

    A setting or declaration stands unless contradicted. A file declaring nothing takes what
    the markers say (source "data"), else the prior's axis (source "subject")."""
    meta = markers.metadata
    path, up, source = meta.source_file or "marker file", meta.lab_up, meta.lab_up_source
    said = evidence.says()
    detail = f"{what}: {evidence.describe()}"
    if source in ("setting", "file"):
        if said is not None and said != up:
            given = "lab_up is" if source == "setting" else "the file declares (POINT:Y_SCREEN)"
            raise LabUpError(
                path,
                f"the markers are {said} up ({detail}) but {given} {up}; if the lab is "
                f"{said} up, " + _FIX.format(axis=said),
            )
        return markers
    if prior is not None:
        if said is not None and said != prior.axis:
            raise LabUpError(
                path,
                f"the markers are {said} up ({detail}) but {prior.where} was {prior.axis} up; "
                f"if this file's axes differ, " + _FIX.format(axis=said),
            )
        return reread(markers, said or prior.axis, "data" if said else "subject")
    if said is None:
        fixes = " or ".join(f"--lab-up {a}" for a in LAB_UP_AXES)
        raise LabUpError(
            path,
            f"cannot tell the up axis from the markers ({detail}) and the file declares "
            f"none: set {fixes} (lab_up in the session file)",
        )
    return reread(markers, said, "data")
