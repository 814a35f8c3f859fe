"""A trial's uncertainty: its marker noise from the residuals, then every frame's error bars.

The noise of a class (ik.uncertainty.NOISE_CLASSES) is one level per trial, sigma_c (m per
axis), from the residuals of the anchor frames: the sum of squared marker residuals of a class
is, in expectation, sum_g sigma_g^2 design[c, g] + prior[c] (ik.uncertainty.NoiseSums: the
leverage of each fitted sample, 3 - 2 h_i, plus the fitted marker's own variance), solved for
the sigma_c^2. So the residuals, which the fit has shrunk, are inflated by what the fit took
from them, as measured at each frame. Floor: `noise_floor_m` (IKSettings); a filled sample
is taken as no more precise than a measured one (a class without samples: the measured level).
The residuals are those of the markers the IK fitted, after cleaning and its low-pass (20 Hz
by default): the level is that of the filtered markers, which the per-frame covariance needs.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from roofing_pipeline.ik.uncertainty import NOISE_CLASSES, AnchorCovariances, NoiseSums
from roofing_pipeline.ik.uncertainty_native import native_frames, native_frames_fit


@dataclass(frozen=True)
class NoiseLevels:
    """sd_m: (classes,) the marker noise per axis (m) after the floor; estimated_m: before
    it (NaN: no samples); samples: (classes,) fitted samples the estimate used."""

    sd_m: np.ndarray
    estimated_m: np.ndarray
    samples: np.ndarray

    def as_dict(self) -> dict:
        rows = zip(NOISE_CLASSES, self.sd_m, self.estimated_m, self.samples, strict=True)
        return {
            name: {"sd_m": float(s), "estimated_m": float(e), "samples": int(n)}
            for name, s, e, n in rows
        }


def estimate_noise(sums: NoiseSums, *, floor_m: float) -> NoiseLevels:
    """The trial's noise levels from its NoiseSums (module docstring)."""
    sums = sums.total()
    sums = NoiseSums(sums.residual_m2[0], sums.design[0], sums.prior[0], sums.samples[0])
    have = sums.samples > 0
    variance = np.full(len(NOISE_CLASSES), np.nan)
    if have.any():
        A = sums.design[np.ix_(have, have)]
        b = sums.residual_m2[have] - sums.prior[have]
        try:
            variance[have] = np.linalg.solve(A, b)
        except np.linalg.LinAlgError:
            variance[have] = b / np.diag(A)
    estimated = np.sqrt(np.clip(variance, 0.0, None))
    measured = estimated[0] if np.isfinite(estimated[0]) else floor_m
    sd = np.where(np.isfinite(estimated), estimated, measured)
    sd[1:] = np.maximum(sd[1:], sd[0])  # a fill is never more precise than a measurement
    sd = np.maximum(sd, floor_m)
    return NoiseLevels(sd, estimated, sums.samples.astype(int))


class TrialUncertainty:
    """The anchors of a trial's chunks, gathered in frame order, and their noise sums;
    seconds: the time their making took (s, summed over the processes that made them)."""

    def __init__(self, n_frames: int) -> None:
        self.noise = NoiseSums.zero()
        self._parts: list[AnchorCovariances] = []
        self.solved = np.zeros(n_frames, bool)
        self.seconds = 0.0

    def add(self, start: int, chunk, solved: np.ndarray) -> None:
        """A batch's ChunkUncertainty (anchor frames: the trial's) whose first frame is
        `start`; solved: its (F,) mask."""
        self.noise = self.noise + chunk.noise.total()
        self._parts.append(chunk.anchors)
        self.seconds += chunk.seconds
        self.solved[start : start + len(solved)] = solved

    @property
    def parts(self) -> tuple[AnchorCovariances, ...]:
        """The batches' AnchorCovariances, in frame order."""
        return tuple(self._parts)


@dataclass(frozen=True)
class FrameUncertainty:
    """Error bars of frames (NaN where not solved).

    keypoints_cov_m2: (F, K, 3, 3) lab frame; keypoints_sd_m: (F, K, 3) the square roots of
    its diagonal; rotations_zxy_sd_deg: (F, K, 3) of the stored (z, x, y) angles (hinges:
    x and y are stored as 0, their sd 0); rotations_angle_sd_deg: (F, K) the rotation
    angle's, sqrt(trace) of delta_theta's covariance (for the matrix, quaternion, 6D forms);
    coordinates_sd: (F, C) rad or m per column.
    """

    keypoints_cov_m2: np.ndarray
    keypoints_sd_m: np.ndarray
    rotations_zxy_sd_deg: np.ndarray
    rotations_angle_sd_deg: np.ndarray
    coordinates_sd: np.ndarray


def _interpolation(frames: np.ndarray, anchors: np.ndarray, solved: np.ndarray):
    """(i0, i1, t) for each of `frames`: its anchors before and after and the weight of the
    second; i0 = -1 where the frame is not solved."""
    i1 = np.searchsorted(anchors, frames, side="left")
    i1 = np.minimum(i1, len(anchors) - 1)
    exact = anchors[i1] == frames
    i0 = np.where(exact, i1, i1 - 1)
    a0, a1 = anchors[np.maximum(i0, 0)], anchors[i1]
    span = np.where(a1 > a0, a1 - a0, 1)
    t = np.where(exact, 0.0, (frames - a0) / span)
    i0 = np.where(solved[frames] & (i0 >= 0), i0, -1)
    return i0, i1, t


def _euler_rates_inverse(zxy_rad: np.ndarray) -> np.ndarray:
    """(..., 3, 3) E^-1: d(z, x, y) = E^-1 delta_theta for R = Rz(z) Rx(x) Ry(y), delta_theta
    the rotation increment in the parent frame (E's columns: e_z, Rz e_x, Rz Rx e_y; det E =
    cos x, so the closed form below)."""
    a, b = zxy_rad[..., 0], zxy_rad[..., 1]
    ca, sa, cb, sb = np.cos(a), np.sin(a), np.cos(b), np.sin(b)
    zero, one = np.zeros_like(a), np.ones_like(a)
    return np.stack([
        np.stack([sb * sa / cb, -sb * ca / cb, one], -1),
        np.stack([ca, sa, zero], -1),
        np.stack([-sa / cb, ca / cb, zero], -1),
    ], -2)  # fmt: skip


@dataclass(frozen=True)
class WeightedAnchors:
    """The anchors' outputs weighted by the trial's noise variances (1 for the prior), side
    by side, once per trial: frames (A,) global; values (A, 18 K + C): the keypoints' 3 x 3
    covariances (m^2), the rotations' (rad^2), the coordinates' variances."""

    frames: np.ndarray
    values: np.ndarray


def weighted_anchors(
    parts: Sequence[AnchorCovariances], levels: NoiseLevels, *, n_keypoints: int,
    n_coordinates: int,
) -> WeightedAnchors:  # fmt: skip
    """The WeightedAnchors of a trial's anchors, given by batch (TrialUncertainty.parts;
    none: one row of NaN, no frame)."""
    frames = np.concatenate([p.frames for p in parts]) if parts else np.zeros(0, int)
    width = 18 * n_keypoints + n_coordinates
    if not len(frames):
        return WeightedAnchors(frames, np.full((1, width), np.nan))
    scale = np.concatenate([levels.sd_m**2, [1.0]])
    values = np.empty((len(frames), width))
    row = 0
    for part in parts:  # into one array, part by part: no joined copy of the anchors
        A, column = len(part.frames), 0
        if not A:  # a batch of frames none of which was solved
            continue
        for name in ("keypoints", "rotations", "coordinates"):
            block = getattr(part, name).reshape(A, len(scale), -1)
            out = values[row : row + A, column : column + block.shape[2]]
            np.einsum("agd,g->ad", block, scale, out=out)
            column += block.shape[2]
        row += A
    return WeightedAnchors(frames, values)


def frame_uncertainty(
    frames: np.ndarray,
    weighted: WeightedAnchors,
    solved: np.ndarray,
    zxy_deg: np.ndarray,
    hinge: np.ndarray,
    *,
    library=None,
) -> FrameUncertainty:
    """The error bars of `frames` (global indices, (F,)): the weighted anchors interpolated
    linearly; zxy_deg: (F, K, 3) the frames' stored angles; hinge: (K,) bool; library: the C
    kernel's (uncertainty_native: float32 results, the same to rounding), None: NumPy
    (float64)."""
    F, K = len(frames), len(hinge)
    combined = weighted.values
    C = combined.shape[1] - 18 * K
    if len(weighted.frames):
        i0, i1, t = _interpolation(frames, weighted.frames, solved)
    else:
        i0, i1, t = np.full(F, -1), np.zeros(F, int), np.zeros(F)
    if library is not None and native_frames_fit(K, C):
        return FrameUncertainty(*native_frames(library, combined, i0, i1, t, zxy_deg, hinge))
    start = combined[np.maximum(i0, 0)]
    values = start + t[:, None] * (combined[i1] - start)
    values[i0 < 0] = np.nan
    kp = values[:, : K * 9].reshape(F, K, 3, 3)
    rot = values[:, K * 9 : 2 * K * 9].reshape(F, K, 3, 3)
    coords = values[:, 2 * K * 9 :]
    kp_sd = np.sqrt(np.clip(np.diagonal(kp, axis1=-2, axis2=-1), 0.0, None))
    E_inv = _euler_rates_inverse(np.deg2rad(np.nan_to_num(zxy_deg.astype(float))))
    # the diagonal of E^-1 rot E^-T only: sum_jm E_ij rot_jm E_im
    zxy_var = np.zeros(E_inv.shape[:-1])
    for j in range(3):  # nine whole-array products: faster than a stacked matmul of 3 x 3s
        for m in range(3):
            zxy_var += E_inv[..., :, j] * E_inv[..., :, m] * rot[..., None, j, m]
    zxy_sd = np.rad2deg(np.sqrt(np.clip(zxy_var, 0.0, None)))
    zxy_sd[:, np.asarray(hinge, bool), 1:] = np.where(
        np.isfinite(zxy_sd[:, np.asarray(hinge, bool), 1:]), 0.0, np.nan
    )
    angle_sd = np.rad2deg(np.sqrt(np.clip(np.trace(rot, axis1=-2, axis2=-1), 0.0, None)))
    return FrameUncertainty(kp, kp_sd, zxy_sd, angle_sd, np.sqrt(np.clip(coords, 0.0, None)))
