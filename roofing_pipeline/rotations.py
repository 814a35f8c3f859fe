"""Rotation conventions used at the pipeline's outputs, named explicitly.

- `zxy_deg`: intrinsic Z-X'-Y'' Euler angles in degrees, stored in the order (z, x, y), as the
  training repository stores them: R = Rz(z) @ Rx(x) @ Ry(y).
- `quat_wxyz`: unit quaternion, scalar first, w >= 0.
- `6d`: the first two columns of the matrix, concatenated (Zhou et al. 2019), shape (6,).
Every function is vectorised over leading axes: matrices are (..., 3, 3).
"""

from __future__ import annotations

import numpy as np


def _flat(R: np.ndarray) -> tuple[np.ndarray, tuple[int, ...]]:
    R = np.asarray(R, dtype=float)
    return R.reshape(-1, 3, 3), R.shape[:-2]


def matrix_to_zxy_deg(R: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation matrices -> (..., 3) intrinsic ZXY degrees, order (z, x, y).

    x in [-90, 90]; at gimbal lock (|cos x| < 1e-7) y is 0, as SciPy's as_euler sets the
    third angle (without its warning). Closed form: SciPy's is 10x slower per matrix.
    """
    flat, lead = _flat(R)
    cos_x = np.sqrt(flat[:, 0, 1] ** 2 + flat[:, 1, 1] ** 2)
    x = np.arctan2(flat[:, 2, 1], cos_x)  # exact near +-90, where arcsin is not
    locked = cos_x < 1e-7
    z = np.where(
        locked,
        np.arctan2(flat[:, 1, 0], flat[:, 0, 0]),
        np.arctan2(-flat[:, 0, 1], flat[:, 1, 1]),
    )
    y = np.where(locked, 0.0, np.arctan2(-flat[:, 2, 0], flat[:, 2, 2]))
    return np.degrees(np.stack([z, x, y], axis=1)).reshape(*lead, 3)


def zxy_deg_to_matrix(angles_deg: np.ndarray) -> np.ndarray:
    """(..., 3) intrinsic ZXY angles in degrees, order (z, x, y) -> (..., 3, 3) matrices."""
    z, x, y = np.moveaxis(np.radians(np.asarray(angles_deg, dtype=float)), -1, 0)
    return (
        axis_rotation(np.array([0.0, 0.0, 1.0]), z)
        @ axis_rotation(np.array([1.0, 0.0, 0.0]), x)
        @ axis_rotation(np.array([0.0, 1.0, 0.0]), y)
    )


def matrix_to_quat_wxyz(R: np.ndarray) -> np.ndarray:
    """(..., 3, 3) -> (..., 4) unit quaternions (w, x, y, z), sign chosen so that w >= 0.

    Shepperd's method (as SciPy's from_matrix): from the largest of the trace and the
    diagonal, so no division is by a small number.
    """
    flat, lead = _flat(R)
    m = flat.reshape(-1, 9)
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = m.T
    trace = r00 + r11 + r22
    # (4 candidates, N, xyzw): the one from the largest of r00, r11, r22 and the trace
    candidates = np.array(
        [
            [1.0 + 2.0 * r00 - trace, r10 + r01, r20 + r02, r21 - r12],
            [r01 + r10, 1.0 + 2.0 * r11 - trace, r21 + r12, r02 - r20],
            [r02 + r20, r12 + r21, 1.0 + 2.0 * r22 - trace, r10 - r01],
            [r21 - r12, r02 - r20, r10 - r01, 1.0 + trace],
        ]
    )
    pick = np.argmax(np.stack([r00, r11, r22, trace]), axis=0)
    q = candidates[pick, :, np.arange(len(m))]
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    wxyz = np.concatenate([q[:, 3:], q[:, :3]], axis=1)
    wxyz *= np.where(wxyz[:, :1] < 0, -1.0, 1.0)
    return wxyz.reshape(*lead, 4)


def matrix_to_6d(R: np.ndarray) -> np.ndarray:
    """(..., 3, 3) -> (..., 6): first column then second column of each matrix."""
    R = np.asarray(R, dtype=float)
    return np.concatenate([R[..., :, 0], R[..., :, 1]], axis=-1)


def wrap_deg(angles_deg: np.ndarray) -> np.ndarray:
    """Angles wrapped to [-180, 180) degrees."""
    return (np.asarray(angles_deg) + 180.0) % 360.0 - 180.0


def axis_rotation(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotations by `angle` (rad, (...)) about the unit `axis` (3,)."""
    angle = np.asarray(angle, dtype=float)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    s, c = np.sin(angle)[..., None, None], np.cos(angle)[..., None, None]
    return np.eye(3) + s * K + (1 - c) * (K @ K)


def exp_so3(omega: np.ndarray) -> np.ndarray:
    """Rotation matrix of a rotation vector (rad), Rodrigues' formula; small angles exact."""
    omega = np.asarray(omega, dtype=float)
    theta = float(np.linalg.norm(omega))
    K = np.array([[0, -omega[2], omega[1]], [omega[2], 0, -omega[0]], [-omega[1], omega[0], 0]])
    if theta < 1e-8:
        return np.eye(3) + K + 0.5 * K @ K
    return np.eye(3) + np.sin(theta) / theta * K + (1 - np.cos(theta)) / theta**2 * K @ K


def kabsch_batch(source: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares rigid transforms per frame: rotations (n, 3, 3), translations (n, 3) with
    target[f] ~ R[f] @ source + t[f]. source: (k, 3) points, k >= 3; target: (n, k, 3)."""
    src_c = source.mean(axis=0)
    tgt_c = target.mean(axis=1)
    h = np.einsum("ki,nkj->nij", source - src_c, target - tgt_c[:, None, :])
    u, _, vt = np.linalg.svd(h)
    d = np.sign(np.linalg.det(np.einsum("nij,njk->nik", u, vt).transpose(0, 2, 1)))
    fix = np.ones((len(target), 3))
    fix[:, 2] = d
    rot = np.einsum("nji,nj,nkj->nik", vt, fix, u)
    trans = tgt_c - np.einsum("nij,j->ni", rot, src_c)
    return rot, trans


def kabsch(source: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares rigid transform (R, t) with target ~ R @ source + t; points (n, 3), n >= 3."""
    rot, trans = kabsch_batch(np.asarray(source, float), np.asarray(target, float)[None])
    return rot[0], trans[0]
