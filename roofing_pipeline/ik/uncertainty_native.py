"""The anchors' covariances and their choice in C (uncertainty_kernel.c, package data).

The kernel reads the Jacobians' nonzeros as the compiled functions write them (their `raw`
rows) and computes what ik.uncertainty.covariances computes from dense arrays, for a small
part of the work (the C file says how). Built once per machine into the IK cache, like
ik_lm.c's library; without a compiler the IK itself runs uncompiled and the uncertainty takes
the NumPy path. NumPy and ctypes only (a worker's).
"""

from __future__ import annotations

import ctypes
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from roofing_pipeline.ik.uncertainty import NOISE_CLASSES, G, NoiseSums

NAME = "ik_uncertainty"
# The kernel keeps a few rows of nx doubles on its stack.
MAX_UNKNOWNS = 64
# The kernel's flags, the first the compiler takes. Its sums may be reassociated (vectorised:
# a rounding-level change; NaN and infinities keep their meaning, unlike -ffast-math), for
# this CPU's instructions; AVX-512 off: on rows of ~40 unknowns its masked tails made the
# kernel slower than AVX2 (25 ms a 6000-frame trial at -O3, 20 with AVX-512, 18.5 without).
REASSOCIATE = "-fassociative-math -fno-signed-zeros -fno-trapping-math"
KERNEL_FLAGS = (
    f"-O3 -march=native -mno-avx512f {REASSOCIATE}",
    f"-O3 -march=native {REASSOCIATE}",
    f"-O3 {REASSOCIATE}",
)

_LIBRARIES: dict[Path, ctypes.CDLL] = {}


def kernel_source() -> str:
    from roofing_pipeline.ik.c_build import package_c_source

    return package_c_source("cholesky.c") + package_c_source("uncertainty_kernel.c")


def kernel_library(cache_dir: Path) -> ctypes.CDLL:
    """The kernel's library, built once per machine into `cache_dir`, loaded once per
    process (SolverError without a compiler)."""
    if cache_dir not in _LIBRARIES:
        from roofing_pipeline.ik.c_build import build_first_library

        library = build_first_library(NAME, kernel_source(), cache_dir, KERNEL_FLAGS)
        lib = ctypes.CDLL(str(library))
        lib.unc_covariances.restype = ctypes.c_int
        lib.unc_covariances.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
        lib.unc_pattern.restype = None
        lib.unc_pattern.argtypes = [ctypes.c_void_p] * 6
        lib.unc_anchors.restype = ctypes.c_longlong
        lib.unc_anchors.argtypes = [ctypes.c_void_p] * 4 + [ctypes.c_double, ctypes.c_void_p]
        lib.unc_frames.restype = None
        lib.unc_frames.argtypes = [ctypes.c_void_p] * 12
        _LIBRARIES[cache_dir] = lib
    return _LIBRARIES[cache_dir]


@dataclass(frozen=True)
class SparseLayout:
    """A (rows, cols) matrix's nonzeros row by row, as a compiled function writes them
    (column-major flat `pattern`; None: dense): layout = [rowptr (rows + 1), col, pos (the
    nonzero's index among the written values)], columns ascending within a row."""

    rows: int
    cols: int
    nnz: int
    layout: np.ndarray

    @staticmethod
    def of(rows: int, cols: int, pattern: np.ndarray | None) -> SparseLayout:
        from roofing_pipeline.ik.compiled import row_layout

        nnz = rows * cols if pattern is None else len(pattern)
        return SparseLayout(rows, cols, nnz, row_layout(rows, cols, pattern))

    def support(self) -> list[np.ndarray]:
        """Per row, its nonzero columns."""
        rowptr = self.layout[: self.rows + 1]
        col = self.layout[self.rows + 1 : self.rows + 1 + self.nnz]
        return [col[rowptr[k] : rowptr[k + 1]] for k in range(self.rows)]

    def dense(self, values: np.ndarray) -> np.ndarray:
        """(A, rows, cols) from (A, nnz) written values."""
        rowptr = self.layout[: self.rows + 1]
        col = self.layout[self.rows + 1 : self.rows + 1 + self.nnz]
        pos = self.layout[self.rows + 1 + self.nnz :]
        row = np.repeat(np.arange(self.rows), np.diff(rowptr))
        out = np.zeros((len(values), self.rows, self.cols))
        out[:, row, col] = values[:, pos]
        return out


def needed_pairs(nx: int, blocks: list[list[np.ndarray]]) -> np.ndarray:
    """(N, 2) the covariance entries (p <= q) the kernel computes: every pair of unknowns
    that one block of rows reads together (an output's 3 rows, a marker's 3, a
    coordinate's 1), the diagonal included."""
    needed = np.eye(nx, dtype=bool)
    for group in blocks:
        support = np.zeros(nx, bool)
        support[np.concatenate(group) if group else []] = True
        needed |= np.outer(support, support)
    p, q = np.nonzero(np.triu(needed))
    return np.stack([p, q], axis=1).astype(np.int64)


@dataclass(frozen=True)
class KernelShape:
    """What the kernel needs of a problem besides the anchors: the layouts of J (residual)
    and of the keypoints', rotations' and coordinates' Jacobians; the elimination order;
    the entries to compute (needed_pairs); marker count M."""

    J: SparseLayout
    keypoints: SparseLayout
    rotations: SparseLayout
    coordinates: SparseLayout
    order: np.ndarray
    pairs: np.ndarray
    n_markers: int


def kernel_shape(J, outputs: tuple[SparseLayout, ...], order, n_markers: int) -> KernelShape:
    kp, rot, coords = outputs
    rows_J = J.support()
    blocks = [rows_J[3 * m : 3 * m + 3] for m in range(n_markers)]
    for layout in (kp, rot):
        rows = layout.support()
        blocks += [rows[3 * b : 3 * b + 3] for b in range(layout.rows // 3)]
    blocks += [[row] for row in coords.support()]
    pairs = needed_pairs(J.cols, blocks)
    return KernelShape(J, kp, rot, coords, np.asarray(order, np.int64), pairs, n_markers)


def _iwork_size(shape: KernelShape) -> int:
    """The kernel's integer work: the free list and marks (nx each), then each block
    support's starts and columns and places (the markers', keypoints', rotations')."""
    blocks = ((shape.n_markers, shape.J), (shape.keypoints.rows // 3, shape.keypoints),
              (shape.rotations.rows // 3, shape.rotations))  # fmt: skip
    return 2 * shape.J.cols + sum(n + 1 + 2 * layout.nnz for n, layout in blocks)


def _ptr(a: np.ndarray) -> int:
    return a.ctypes.data


def native_covariances(
    lib, shape: KernelShape, values: tuple[np.ndarray, ...], *, sqrt_w, filled, prior_var,
    free, errors_m, noise,
):  # fmt: skip
    """((keypoints, rotations, coordinates), NoiseSums) as ik.uncertainty.covariances gives
    them, from the written nonzeros values = (J (A, nnz), keypoints', rotations',
    coordinates' (A, nnz)); the other arguments as AnchorInputs' fields; noise: (A,) bool."""
    Jv, Kv, Pv, Cv = (np.ascontiguousarray(v, dtype=float) for v in values)
    A, nx, M = len(Jv), shape.J.cols, shape.n_markers
    K, P, C = shape.keypoints.rows // 3, shape.rotations.rows // 3, shape.coordinates.rows
    kp, rot = np.empty((A, G, K, 3, 3)), np.empty((A, G, P, 3, 3))
    coords = np.empty((A, G, C))
    sums = np.zeros(10)
    c_ = np.ascontiguousarray
    arrays = [
        shape.J.layout, shape.keypoints.layout, shape.rotations.layout,
        shape.coordinates.layout, shape.order, shape.pairs, Jv, Kv, Pv, Cv,
        c_(sqrt_w, dtype=float), c_(prior_var, dtype=float), c_(errors_m, dtype=float),
        c_(filled, dtype=np.uint8), c_(free, dtype=np.uint8), c_(noise, dtype=np.uint8),
        kp, rot, coords, sums, np.zeros((6 + 2 * G) * nx * nx + nx),
        np.zeros(_iwork_size(shape), dtype=np.int64),
    ]  # fmt: skip
    ints = np.array(
        [
            A,
            nx,
            shape.J.rows,
            M,
            K,
            P,
            C,
            shape.J.nnz,
            shape.keypoints.nnz,
            shape.rotations.nnz,
            shape.coordinates.nnz,
            len(shape.pairs),
        ],
        np.int64,
    )
    pointers = (ctypes.c_void_p * len(arrays))(*[_ptr(a) for a in arrays])
    lib.unc_covariances(_ptr(ints), ctypes.addressof(pointers))
    c = len(NOISE_CLASSES)
    noise_sums = NoiseSums(
        sums[0:2][None], sums[2:6].reshape(1, c, c), sums[6:8][None], sums[8:10][None]
    )
    return (kp, rot, coords), noise_sums


def native_pattern(lib, sqrt_w, filled, held, solved, *, settle: int):
    """ik.uncertainty_chunk's settled(held, frames=settle) and runs' changed mask in C:
    (held (F, n) bool, settled; flags (F, 2) uint8: solved, changed) from (F, M) sqrt_w and
    filled, (F, n) held (on a bound) and (F,) solved."""
    F, n = held.shape
    sqrt_w = np.ascontiguousarray(sqrt_w, dtype=float)
    filled = np.ascontiguousarray(filled, dtype=np.uint8)
    out = np.array(held, dtype=np.uint8, order="C")
    flags = np.zeros((F, 2), np.uint8)
    flags[:, 0] = solved
    ints = np.array([F, sqrt_w.shape[1], n, settle], np.int64)
    scratch = np.empty(2 * F, np.int64)
    lib.unc_pattern(_ptr(ints), _ptr(sqrt_w), _ptr(filled), _ptr(out), _ptr(flags), _ptr(scratch))
    return out.view(bool), flags


def native_anchors(lib, coordinates, R_lab_root, flags, *, stride, anchor_rad):
    """ik.uncertainty_chunk.choose_anchors' loop in C: (A,) anchor frames from (F, n)
    coordinates, (F, 3, 3) rotations and native_pattern's (F, 2) flags."""
    F, n = coordinates.shape
    # NaN where not solved: the rule reads solved frames only
    x = np.ascontiguousarray(coordinates, dtype=float)
    R = np.ascontiguousarray(R_lab_root, dtype=float)
    ints = np.array([F, n, stride], np.int64)
    out = np.empty(F, np.int64)
    count = lib.unc_anchors(_ptr(ints), _ptr(x), _ptr(R), _ptr(flags), float(anchor_rad), _ptr(out))
    return out[:count].astype(int)


def native_frames_fit(K: int, C: int) -> bool:
    """Whether unc_frames' buffer holds a frame of K keypoints and C coordinates."""
    return K <= 64 and 18 * K + C <= 18 * 64 + 256


def native_frames(lib, combined, i0, i1, t, zxy_deg, hinge):
    """frame_uncertainty's per-frame part in C: (keypoints_cov_m2, keypoints_sd_m,
    rotations_zxy_sd_deg, rotations_angle_sd_deg, coordinates_sd), float32, from the
    anchors' weighted outputs combined (A, 18 K + C), the interpolation (i0, i1, t) and
    the stored angles zxy_deg (F, K, 3), read as float32 (as ik.h5 keeps them)."""
    F, K = len(i0), len(hinge)
    C = combined.shape[1] - 18 * K
    combined = np.ascontiguousarray(combined, dtype=float)
    i0 = np.ascontiguousarray(i0, dtype=np.int64)
    i1 = np.ascontiguousarray(i1, dtype=np.int64)
    t = np.ascontiguousarray(t, dtype=float)
    zxy = np.ascontiguousarray(zxy_deg, dtype=np.float32)
    hinge = np.ascontiguousarray(hinge, dtype=np.uint8)
    outs = [np.empty((F, K, 3, 3), np.float32), np.empty((F, K, 3), np.float32),
            np.empty((F, K, 3), np.float32), np.empty((F, K), np.float32),
            np.empty((F, C), np.float32)]  # fmt: skip
    ints = np.array([F, K, C, combined.shape[1]], np.int64)
    arrays = [ints, combined, i0, i1, t, zxy, hinge, *outs]
    lib.unc_frames(*[_ptr(a) for a in arrays])
    return tuple(outs)
