"""The covariance of a solved frame, from its Jacobian, weights and the prior: NumPy only.

The estimate x^ minimises sum_i w_i ||m_i(x) - y_i||^2 + the pulls (coordinate tasks, the 1e-7
regularisation, couplings). Linearised at the solution, with J the weighted residual's Jacobian
(rows sqrt(w_i) dm_i/dx, then the pull rows sqrt(p) d(pull)/dx) and H = J^T J:

    x^ - x = H^-1 [ sum_i w_i J_i^T e_i  +  sum_pull p J_pull^T (x - target) ]

for marker errors e_i (3,) and the truth's offset from each pull's target. The weights are
OpenSim's task weights, not inverse variances, so the covariance is the sandwich

    Cov = H^-1 ( sum_i w_i sigma_c(i)^2 Jw_i^T Jw_i  +  sum_pull sigma_p^2 p Jw_p^T Jw_p ) H^-1

with sigma_c the marker noise of the marker's class (per trial, estimated afterwards from the
residuals: ik.uncertainty_noise) and sigma_p the prior spread of what a pull holds (a
coordinate's range / sqrt(12), a uniform prior over the range): a coordinate that no marker
moves gets H = p and so Cov = sigma_p^2, its range, not the 1e-7 pull's nothing. A coordinate
on a bound is held there: the others' covariance is conditional on it (its row and column
dropped) and its own variance is the conditional one, (M_jj) / H_jj^2, with no covariance.

Since sigma_c is known only once the whole trial is solved, a chunk returns the covariance of
each component at unit variance (classes at 1 m^2, then the prior's), at anchor frames
(ik.uncertainty_anchors), and the sums the noise estimate needs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Noise classes: a sample as measured, or filled in a gap (spline or rigid body: an
# interpolation, whose error is not the cameras').
NOISE_CLASSES = ("measured", "filled")
G = len(NOISE_CLASSES) + 1  # components: the classes at unit variance, then the prior


@dataclass(frozen=True)
class AnchorCovariances:
    """Output covariances at a chunk's anchor frames, per component (NOISE_CLASSES at unit
    variance, 1 m^2 per axis; then the prior, in its own units).

    frames: (A,) frame indices in the chunk.
    keypoints: (A, G, K, 3, 3) lab frame, m^2 (per m^2 for a class).
    rotations: (A, G, K, 3, 3) of delta_theta, R_parent_child -> exp([delta_theta]x) R,
        in the parent body's frame, rad^2.
    coordinates: (A, G, C) variances of ik.h5/coordinates' columns, rad^2 or m^2.
    """

    frames: np.ndarray
    keypoints: np.ndarray
    rotations: np.ndarray
    coordinates: np.ndarray


@dataclass(frozen=True)
class NoiseSums:
    """What the noise estimate needs, summed over anchor frames (ik.uncertainty_trial), one
    row per chunk (rows join as chunks do; `total` sums them).

    For class c: residual_m2[:, c] = sum ||r_i||^2 over its present samples (m^2); the
    model of its expectation is sum_g sigma_g^2 design[:, c, g] + prior[:, c], where design
    holds sum (3 - 2 h_i) on the diagonal (h_i the sample's leverage) plus sum tr(J_i Cov_g
    J_i^T) (the fitted marker's own variance at unit sigma_g); samples[:, c]: how many.
    """

    residual_m2: np.ndarray
    design: np.ndarray
    prior: np.ndarray
    samples: np.ndarray

    @staticmethod
    def zero() -> NoiseSums:
        c = len(NOISE_CLASSES)
        return NoiseSums(np.zeros((1, c)), np.zeros((1, c, c)), np.zeros((1, c)), np.zeros((1, c)))

    def __add__(self, other: NoiseSums) -> NoiseSums:
        return NoiseSums(
            self.residual_m2 + other.residual_m2,
            self.design + other.design,
            self.prior + other.prior,
            self.samples + other.samples,
        )

    def total(self) -> NoiseSums:
        """The rows summed (one row)."""
        return NoiseSums(*(v.sum(axis=0, keepdims=True) for v in (self.residual_m2,
                           self.design, self.prior, self.samples)))  # fmt: skip


@dataclass(frozen=True)
class AnchorInputs:
    """One batch of anchor frames.

    J: (A, R, nx) weighted residual Jacobian at the solution (3M marker rows, then the pull
        rows); sqrt_w: (A, M) the frames' sqrt marker weights (0: missing); filled: (A, M);
    prior_var: (A, R - 3M) sigma_p^2 * p per pull row (cost units); free: (A, nx) False
        for a coordinate held on a bound; errors_m: (A, M) marker errors (m, NaN missing);
    outputs: (J_keypoints (A, 3K, nx), J_rotations (A, 3K, nx), J_coordinates (A, C, nx)).
    """

    J: np.ndarray
    sqrt_w: np.ndarray
    filled: np.ndarray
    prior_var: np.ndarray
    free: np.ndarray
    errors_m: np.ndarray
    outputs: tuple[np.ndarray, np.ndarray, np.ndarray]


def row_weights(inputs: AnchorInputs) -> np.ndarray:
    """(A, G, R): each component's weight per residual row in the sandwich's middle: w_i on
    the marker rows of its class, sigma_p^2 p on the pull rows for the prior."""
    A, R, _ = inputs.J.shape
    M = inputs.sqrt_w.shape[1]
    d = np.zeros((A, G, R))
    w = np.repeat(inputs.sqrt_w**2, 3, axis=1)
    filled = np.repeat(inputs.filled, 3, axis=1)
    d[:, 0, : 3 * M] = np.where(filled, 0.0, w)
    d[:, 1, : 3 * M] = np.where(filled, w, 0.0)
    d[:, 2, 3 * M :] = inputs.prior_var
    return d


def _weighted_grams(J: np.ndarray, d: np.ndarray) -> np.ndarray:
    """(A, G, nx, nx): J^T diag(d_g) J for (A, R, nx) J and (A, G, R) d; only the rows a
    component weighs (the prior's: the pull rows) and only components with any."""
    A, Gc, _ = d.shape
    nx = J.shape[2]
    out = np.zeros((A, Gc, nx, nx))
    for g in range(Gc):
        rows = np.flatnonzero(d[:, g].any(axis=0))
        if len(rows):
            scaled = J[:, rows] * np.sqrt(d[:, g, rows])[..., None]
            out[:, g] = np.swapaxes(scaled, -1, -2) @ scaled
    return out


def covariances(inputs: AnchorInputs, *, noise: np.ndarray):
    """((keypoints, rotations, coordinates) as in AnchorCovariances, NoiseSums) of a batch
    of anchors; noise: (A,) bool, the anchors whose residuals the noise estimate uses."""
    J, free = inputs.J, inputs.free.astype(float)
    nx = J.shape[2]
    H = np.swapaxes(J, -1, -2) @ J
    d = row_weights(inputs)
    Mg = _weighted_grams(J, d)
    keep = free[:, :, None] * free[:, None, :]
    held = 1.0 - free
    H_free = H * keep + held[:, :, None] * np.eye(nx)
    H_inv = np.linalg.inv(H_free) * keep  # held coordinates: no row or column
    # a held coordinate's own (conditional) variance, per component
    diag_H = np.diagonal(H, axis1=-2, axis2=-1)
    held_var = held[:, None] * np.diagonal(Mg, axis1=-2, axis2=-1) / diag_H[:, None] ** 2
    cov = H_inv[:, None] @ (Mg * keep[:, None]) @ H_inv[:, None]
    idx = np.arange(nx)
    cov[..., idx, idx] += held_var
    outputs = _propagate(cov, inputs.outputs)
    sums = NoiseSums.zero()
    rows = np.flatnonzero(noise)
    if len(rows):
        sums = _noise_sums(_rows(inputs, rows), H_inv[rows], cov[rows])
    return outputs, sums


def _rows(inputs: AnchorInputs, rows: np.ndarray) -> AnchorInputs:
    """The anchors `rows` of a batch."""
    return AnchorInputs(
        inputs.J[rows], inputs.sqrt_w[rows], inputs.filled[rows], inputs.prior_var[rows],
        inputs.free[rows], inputs.errors_m[rows], tuple(o[rows] for o in inputs.outputs),
    )  # fmt: skip


def _propagate(cov: np.ndarray, outputs) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Keypoints' and rotations' 3 x 3 blocks and the coordinates' variances of (A, G, nx,
    nx) covariances through the output Jacobians."""
    Jk, Jr, Jc = outputs
    A, Gc, nx = cov.shape[:3]

    def blocks(Jo):
        K = Jo.shape[1] // 3
        T = (Jo[:, None] @ cov).reshape(A, Gc, K, 3, nx)
        return T @ np.swapaxes(Jo.reshape(A, 1, K, 3, nx), -1, -2)

    coords = np.sum((Jc[:, None] @ cov) * Jc[:, None], axis=-1)
    return blocks(Jk), blocks(Jr), coords


def _noise_sums(inputs: AnchorInputs, H_inv: np.ndarray, cov: np.ndarray) -> NoiseSums:
    """The NoiseSums of a batch: leverages h_i = tr(Jw_i H^-1 Jw_i^T) and the fitted
    markers' variances tr(J_i Cov_g J_i^T), summed by class."""
    J, sqrt_w, filled = inputs.J, inputs.sqrt_w, inputs.filled
    A, M = sqrt_w.shape
    Jm = J[:, : 3 * M]
    present = sqrt_w > 0
    leverage = np.sum((Jm @ H_inv) * Jm, axis=-1).reshape(A, M, 3).sum(axis=2)
    # tr(J_i Cov_g J_i^T) of the unweighted rows J_i = Jw_i / sqrt(w_i)
    fitted = np.sum((Jm[:, None] @ cov) * Jm[:, None], axis=-1).reshape(A, G, M, 3).sum(axis=3)
    w = np.where(present, sqrt_w**2, 1.0)
    fitted = fitted / w[:, None]
    errors = np.where(present, inputs.errors_m, 0.0)
    c = len(NOISE_CLASSES)
    residual, design = np.zeros(c), np.zeros((c, c))
    prior, samples = np.zeros(c), np.zeros(c)
    for k, mask in enumerate((present & ~filled, present & filled)):
        residual[k] = np.sum(errors[mask] ** 2)
        samples[k] = np.count_nonzero(mask)
        design[k, k] = np.sum(3.0 - 2.0 * leverage[mask])
        for g in range(c):
            design[k, g] += np.sum(fitted[:, g][mask])
        prior[k] = np.sum(fitted[:, c][mask])
    return NoiseSums(residual[None], design[None], prior[None], samples[None])
