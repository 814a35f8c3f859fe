"""IK outputs: ik.h5 (streamed chunk by chunk), OpenSim .mot and marker-error .sto files."""

from __future__ import annotations

import json

import h5py
import numpy as np

from roofing_pipeline.ik.pose import PoseOutputs
from roofing_pipeline.ik.track import ChunkResult
from roofing_pipeline.rotations import matrix_to_6d, matrix_to_quat_wxyz, matrix_to_zxy_deg

COMPRESSION = {"compression": "gzip", "compression_opts": 4, "shuffle": True}


def compression_for(dtype) -> dict:
    """HDF5 filters of an ik.h5 dataset: gzip for integers, flags and masks, which shrink
    many times; none for floats, noisy values that gzip shrank by a quarter at 75 us of
    the main process per frame (more than solving the frame)."""
    return {} if np.dtype(dtype).kind == "f" else COMPRESSION


class IKH5Writer:
    """Appends solved chunks to an open ik.h5 (datasets are resizable along frames)."""

    def __init__(
        self,
        h5: h5py.File,
        *,
        coordinate_names: tuple[str, ...],
        coordinate_rotational: np.ndarray,
        marker_names: tuple[str, ...],
        keypoint_names: tuple[str, ...],
        hinge: np.ndarray,
        nq: int,
        attrs: dict,
    ) -> None:
        self.h5 = h5
        K, M, C = len(keypoint_names), len(marker_names), len(coordinate_names)
        shapes = {
            "time_s": ((), "f8", "s", "time from the first sample of the trial"),
            "q": ((nq,), "f8", "m|rad", "Pinocchio q: root position (lab), quat xyzw, joints"),
            "coordinates": ((C,), "f8", "m|rad", "see attributes names, units, root"),
            "keypoints_lab_m": ((K, 3), "f4", "m", "joint centres in the lab frame"),
            "rotations/matrix": ((K, 3, 3), "f4", "1", "R_parent_child"),
            "rotations/zxy_deg": ((K, 3), "f4", "deg", "intrinsic ZXY, stored (z, x, y)"),
            "rotations/quat_wxyz": ((K, 4), "f4", "1", "scalar first, w >= 0"),
            "rotations/6d": ((K, 6), "f4", "1", "first two matrix columns"),
            "marker_errors_m": ((M,), "f4", "m", "model-measured distance, NaN if missing"),
            "markers/model_lab_m": ((M, 3), "f4", "m", "model markers in the lab frame"),
            "flags": ((), "u2", "1", "FrameFlag bits, see attribute flag_bits"),
            "iterations": ((), "i4", "1", "Levenberg-Marquardt iterations"),
            "restarts": ((), "i4", "1", "random limb restarts (the last resort)"),
        }
        # Handles stay open: reopening a dataset per chunk closes the last handle, which
        # compresses its partly filled chunk, only to decompress it at the next append.
        self._datasets = {}
        for name, (shape, dtype, units, convention) in shapes.items():
            ds = self._datasets[name] = h5.create_dataset(
                name,
                shape=(0, *shape),
                maxshape=(None, *shape),
                dtype=dtype,
                chunks=(256, *shape),
                **compression_for(dtype),
            )
            ds.attrs["units"] = units
            ds.attrs["convention"] = convention
        h5["coordinates"].attrs["names"] = list(coordinate_names)
        h5["coordinates"].attrs["units"] = [
            "rad" if r else "m" for r in np.asarray(coordinate_rotational, bool)
        ]
        h5["marker_errors_m"].attrs["names"] = list(marker_names)
        h5.create_dataset("keypoint_names", data=np.array(keypoint_names, dtype="S"))
        h5.create_dataset("marker_names", data=np.array(marker_names, dtype="S"))
        self.hinge = hinge.astype(bool)
        h5.create_dataset("hinge", data=self.hinge)
        for key, value in attrs.items():
            h5.attrs[key] = value if isinstance(value, str | int | float) else json.dumps(value)

    def append(self, time_s: np.ndarray, pose: PoseOutputs, chunk: ChunkResult) -> None:
        """Append a chunk: its times (s), pose outputs and solver results."""
        R = pose.local_rotations
        solved = np.isfinite(pose.q[:, 0])
        R_safe = np.where(solved[:, None, None, None], R, np.eye(3))
        quat = matrix_to_quat_wxyz(R_safe)
        values = {
            "time_s": time_s,
            "q": pose.q,
            "coordinates": pose.coordinates,
            "keypoints_lab_m": pose.keypoints_lab_m,
            "rotations/matrix": R,
            "rotations/zxy_deg": keypoint_zxy_deg(R, solved=solved, hinge=self.hinge),
            "rotations/quat_wxyz": np.where(solved[:, None, None], quat, np.nan),
            "rotations/6d": matrix_to_6d(R),
            "marker_errors_m": chunk.marker_errors_m,
            "markers/model_lab_m": chunk.model_markers_lab_m,
            "flags": chunk.flags,
            "iterations": chunk.iterations,
            "restarts": chunk.restarts,
        }
        for name, value in values.items():
            ds = self._datasets[name]
            n0 = ds.shape[0]
            ds.resize(n0 + len(value), axis=0)
            ds[n0:] = value


def keypoint_zxy_deg(local_rotations: np.ndarray, *, solved: np.ndarray, hinge: np.ndarray):
    """(F, K, 3) the zxy_deg labels of (F, K, 3, 3) R_parent_child: intrinsic ZXY degrees
    stored (z, x, y), NaN for frames not `solved` (F,), hinges (K,) [flexion, 0, 0].

    z is the rotation about the parent body's lateral axis (+Z, to the subject's right, in
    the Y-up model frames), right-handed: see README "Conventions" for each joint's sign.
    """
    R_safe = np.where(solved[:, None, None, None], local_rotations, np.eye(3))
    zxy = np.where(solved[:, None, None], matrix_to_zxy_deg(R_safe), np.nan)
    zxy[:, np.asarray(hinge, bool), 1:] = 0.0  # hinges store [flexion, 0, 0]
    return zxy


def mot_header(name: str, n_rows: int, names: tuple[str, ...]) -> str:
    """OpenSim .mot header and column line: angles in degrees, translations in metres."""
    return (
        f"{name}\nversion=1\nnRows={n_rows}\nnColumns={len(names) + 1}\ninDegrees=yes\n\n"
        "Units are S.I. units (second, meters, Newtons, ...)\nAngles are in degrees.\n\n"
        "endheader\n" + "\t".join(("time", *names)) + "\n"
    )


def mot_rows(time_s: np.ndarray, rotational: np.ndarray, coords: np.ndarray) -> np.ndarray:
    """Rows of a .mot file: time, then coordinates with the rotational ones (mask (C,)) in
    degrees and the translational ones in metres."""
    values = coords.copy()
    values[:, rotational] = np.rad2deg(values[:, rotational])
    return np.column_stack([time_s, values])


MARKER_ERROR_COLUMNS = ("time", "total_squared_error", "marker_error_RMS", "marker_error_max")


def marker_errors_header(name: str, n_rows: int) -> str:
    """Header of a marker-error .sto like OpenSim's _ik_marker_errors.sto (metres)."""
    return (
        f"{name}\nversion=1\nnRows={n_rows}\nnColumns=4\ninDegrees=no\n"
        "# RMS over the markers present in each frame; metres\nendheader\n"
        + "\t".join(MARKER_ERROR_COLUMNS)
        + "\n"
    )


def marker_error_rows(time_s: np.ndarray, errors_m: np.ndarray) -> np.ndarray:
    """Per frame: time, total squared error (m^2), RMS and max (m) over present markers."""
    present = np.isfinite(errors_m)
    any_present = present.any(axis=1)
    sq = np.where(present, errors_m, 0.0) ** 2
    total = np.where(any_present, sq.sum(axis=1), np.nan)
    rms = np.sqrt(total / np.maximum(present.sum(axis=1), 1))
    peak = np.where(any_present, np.where(present, errors_m, -1.0).max(axis=1), np.nan)
    return np.column_stack([time_s, total, rms, peak])


def append_rows(fh, rows: np.ndarray) -> None:
    """Tab-separated rows with 8 significant digits (NaN written as nan)."""
    # What np.savetxt(fh, rows, delimiter="\t", fmt="%.8g") writes, formatted in one go
    # rather than row by row (a quarter faster).
    rows = np.asarray(rows, dtype=float)
    if not rows.size:
        return
    rows = rows.reshape(len(rows), -1)
    line = "\t".join(["%.8g"] * rows.shape[1]) + "\n"
    fh.write((line * len(rows)) % tuple(rows.ravel().tolist()))
