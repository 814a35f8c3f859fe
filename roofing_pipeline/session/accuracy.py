"""Accuracy against a synthetic session's truth, as the roofing paper's Table 1 reports it.

MPJAE follows the training repository: the difference of the ZXY Euler angles (degrees),
wrapped to +-180, absolute, averaged over the three angles; hinge joints (knees, elbows) on
their flexion angle only. MPJPE: mean Euclidean keypoint error (mm). A model without some
keypoints (no arms) is scored on those it has; the table shows "-" for the others.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from roofing_pipeline.errors import InputFileError
from roofing_pipeline.rotations import wrap_deg

TABLE_JOINTS = (
    "r_hip",
    "l_hip",
    "r_knee",
    "l_knee",
    "r_shoulder",
    "l_shoulder",
    "r_elbow",
    "l_elbow",
)


@dataclass(frozen=True)
class TrialAccuracy:
    """Errors of one trial: per keypoint MPJAE (deg; the keypoints the model has), MPJPE
    (mm) over the `frames` solved frames; frames_not_solved were left out (NaN in ik.h5)."""

    subject: str
    trial: str
    mpjae_deg: dict[str, float]
    mpjpe_mm: float
    frames: int
    frames_not_solved: int

    @property
    def table_mean_deg(self) -> float:
        """Mean MPJAE over the TABLE_JOINTS the model has (NaN if none)."""
        values = [self.mpjae_deg[j] for j in TABLE_JOINTS if j in self.mpjae_deg]
        return float(np.mean(values)) if values else float("nan")


def _read(path: Path) -> dict[str, np.ndarray]:
    with h5py.File(path, "r") as h5:
        names = [n.decode() if isinstance(n, bytes) else str(n) for n in h5["keypoint_names"][()]]
        return {
            "names": names,
            "time_s": h5["time_s"][()],
            "zxy": h5["rotations/zxy_deg"][()].astype(float),
            "keypoints": h5["keypoints_lab_m"][()].astype(float),
            "hinge": h5["hinge"][()] if "hinge" in h5 else np.zeros(len(names), bool),
        }


def _truth_columns(est: dict, true: dict, ik_h5: Path, truth_h5: Path) -> dict:
    """The truth's keypoints that the estimate has, in its order (a model without arms is
    scored on the others); InputFileError for a keypoint the truth lacks."""
    unknown = [n for n in est["names"] if n not in true["names"]]
    if unknown:
        raise InputFileError(ik_h5, f"keypoints {unknown} are not in {truth_h5}")
    k = [true["names"].index(n) for n in est["names"]]
    return {**true, "names": est["names"], "zxy": true["zxy"][:, k],
            "keypoints": true["keypoints"][:, k], "hinge": true["hinge"][k]}  # fmt: skip


def _check_same_frames(est: dict, true: dict, ik_h5: Path, truth_h5: Path) -> None:
    """InputFileError unless both files hold the same instants: a truncated or shifted file
    must not pass for a shorter comparison."""
    n_est, n_true = len(est["time_s"]), len(true["time_s"])
    if n_est != n_true:
        raise InputFileError(ik_h5, f"{n_est} frames, but the truth {truth_h5} has {n_true}")
    shift = np.abs(est["time_s"] - true["time_s"]).max(initial=0.0)
    if not shift <= 1e-9:
        raise InputFileError(ik_h5, f"time_s differs from {truth_h5}'s by up to {shift:.6g} s")


def _without_offsets(est_zxy: np.ndarray, true_zxy: np.ndarray) -> np.ndarray:
    """The true ZXY angles (F, K, 3) carried into the estimate's body frames: R_true R_offset,
    R_offset per keypoint the chordal mean of R_true^T R_est over the frames. Another model's
    thigh frame is not the truth's, so the raw angles differ by a constant even where the
    motion agrees."""
    from scipy.spatial.transform import Rotation

    from roofing_pipeline.rotations import matrix_to_zxy_deg, zxy_deg_to_matrix

    R_est, R_true = zxy_deg_to_matrix(est_zxy), zxy_deg_to_matrix(true_zxy)
    relative = np.einsum("fkji,fkjl->fkil", R_true, R_est)
    offset = np.stack(
        [Rotation.from_matrix(relative[:, k]).mean().as_matrix() for k in range(relative.shape[1])]
    )
    return matrix_to_zxy_deg(np.einsum("fkij,kjl->fkil", R_true, offset))


def trial_accuracy(
    ik_h5: Path, truth_h5: Path, *, subject: str, trial: str, remove_offsets: bool = False
) -> TrialAccuracy:
    """Compare an ik.h5 with the truth file of the same trial, frame by frame (the same
    frames: InputFileError otherwise). Unsolved frames are counted, not scored.

    remove_offsets: for a model other than the truth's, compare rotations after removing
        each keypoint's constant frame offset (see _without_offsets); positions as they are.
    """
    est, true = _read(ik_h5), _read(truth_h5)
    true = _truth_columns(est, true, Path(ik_h5), Path(truth_h5))
    _check_same_frames(est, true, Path(ik_h5), Path(truth_h5))
    solved = np.isfinite(est["zxy"]).all(axis=(1, 2))
    solved &= np.isfinite(est["keypoints"]).all(axis=(1, 2))
    n_solved = int(solved.sum())
    reference = true["zxy"][solved]
    if remove_offsets and n_solved:
        reference = _without_offsets(est["zxy"][solved], reference)
    diff = np.abs(wrap_deg(est["zxy"][solved] - reference))
    err = np.linalg.norm(est["keypoints"][solved] - true["keypoints"][solved], axis=2)
    mpjae = {}
    for k, name in enumerate(est["names"]):
        per_angle = diff[:, k, :1] if est["hinge"][k] else diff[:, k, :]
        mpjae[name] = float(per_angle.mean()) if n_solved else float("nan")
    mpjpe = float(err.mean() * 1000) if n_solved else float("nan")
    return TrialAccuracy(subject, trial, mpjae, mpjpe, n_solved, len(solved) - n_solved)


def accuracy_table(
    trials: list[TrialAccuracy],
    factor_errors_pct: dict[str, dict[str, float]],
    *,
    title: str = "MPJAE (deg, ZXY wrapped, hinges on flexion; unsolved frames not scored)",
) -> str:
    """Table 1 style text: MPJAE per joint and mean (deg), MPJPE (mm), scale-factor errors (%)."""
    head = (
        f"{'trial':<22}"
        + "".join(f"{j:>11}" for j in TABLE_JOINTS)
        + f"{'mean':>8}{'MPJPE mm':>10}{'unsolved':>10}"
    )
    lines = [title]
    lines += [head, "-" * len(head)]
    for t in trials:
        row = f"{t.subject + '/' + t.trial:<22}" + "".join(
            _cell(t.mpjae_deg.get(j)) for j in TABLE_JOINTS
        )
        lines.append(row + f"{t.table_mean_deg:>8.2f}{t.mpjpe_mm:>10.1f}{t.frames_not_solved:>10}")
    if trials:
        mean = {
            j: float(np.mean([t.mpjae_deg[j] for t in trials if j in t.mpjae_deg]))
            for j in TABLE_JOINTS
            if any(j in t.mpjae_deg for t in trials)
        }
        row = f"{'all':<22}" + "".join(_cell(mean.get(j)) for j in TABLE_JOINTS)
        total = float(np.mean(list(mean.values()))) if mean else float("nan")
        mpjpe = float(np.mean([t.mpjpe_mm for t in trials]))
        unsolved = sum(t.frames_not_solved for t in trials)
        lines.append(row + f"{total:>8.2f}{mpjpe:>10.1f}{unsolved:>10}")
    if not factor_errors_pct:
        return "\n".join(lines)
    lines.append("")
    lines.append("scale factors: estimated vs true (% error)")
    for subject, errors in factor_errors_pct.items():
        worst = max(errors, key=lambda k: abs(errors[k]))
        mean_abs = float(np.mean(np.abs(list(errors.values()))))
        lines.append(
            f"  {subject}: mean |error| {mean_abs:.2f}%, worst {worst} {errors[worst]:+.2f}%"
        )
    return "\n".join(lines)


def _cell(value: float | None) -> str:
    """A table cell: degrees, or "-" for a joint the model lacks."""
    return f"{'-':>11}" if value is None else f"{value:>11.2f}"


def factor_errors_pct(estimated: dict[str, float], true: dict[str, float]) -> dict[str, float]:
    """Per segment 100 * (estimated - true) / true."""
    return {k: 100.0 * (estimated[k] - true[k]) / true[k] for k in true if k in estimated}
