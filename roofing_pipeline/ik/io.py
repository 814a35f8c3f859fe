"""IK outputs: ik.h5, streamed chunk by chunk (the .mot and .sto text: ik/text.py)."""

from __future__ import annotations

import json

import h5py
import numpy as np

from roofing_pipeline.ik.pose_maker import DerivedRotations, PoseOutputs, derived_rotations
from roofing_pipeline.ik.track import ChunkResult
from roofing_pipeline.model.definition import missing_keypoints
from roofing_pipeline.rotations import matrix_to_6d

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
        chunk_rows: int = 250,
    ) -> None:
        """chunk_rows: frames per HDF5 chunk, best the IK chunk's length: appends of whole IK
        chunks then fill whole HDF5 chunks (250 rows of model markers: 48 us against 135 us
        into chunks of 256)."""
        self.h5 = h5
        K, M, C = len(keypoint_names), len(marker_names), len(coordinate_names)
        shapes = {
            "time_s": ((), "f8", "s", "trial's clock: TRC Time (C3D: 0) + k / rate"),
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
                chunks=(chunk_rows, *shape),
                **compression_for(dtype),
            )
            ds.attrs["units"] = units
            ds.attrs["convention"] = convention
        h5["coordinates"].attrs["names"] = list(coordinate_names)
        h5["coordinates"].attrs["units"] = [
            "rad" if r else "m" for r in np.asarray(coordinate_rotational, bool)
        ]
        h5["marker_errors_m"].attrs["names"] = list(marker_names)
        # The model's keypoints only (any of the 14, in their order); the others are named
        # so that a reader need not know the 14 (docs/dataset_h5.md, ik.h5 keypoints).
        h5.create_dataset("keypoint_names", data=np.array(keypoint_names, dtype="S"))
        h5.attrs["missing_keypoints"] = json.dumps(list(missing_keypoints(keypoint_names)))
        h5.create_dataset("marker_names", data=np.array(marker_names, dtype="S"))
        self.hinge = hinge.astype(bool)
        self._rows = 0  # frames written, the length of every per-frame dataset
        h5.create_dataset("hinge", data=self.hinge)
        for key, value in attrs.items():
            h5.attrs[key] = value if isinstance(value, str | int | float) else json.dumps(value)

    def append(
        self,
        time_s: np.ndarray,
        pose: PoseOutputs,
        chunk: ChunkResult,
        rotations: DerivedRotations | None = None,
    ) -> None:
        """Append a chunk: its times (s), pose outputs and solver results (rotations: the
        pose's derived rotations, if made already)."""
        R = pose.local_rotations
        rotations = rotations or derived_rotations(pose, self.hinge)
        values = {
            "time_s": time_s,
            "q": pose.q,
            "coordinates": pose.coordinates,
            "keypoints_lab_m": pose.keypoints_lab_m,
            "rotations/matrix": R,
            "rotations/zxy_deg": rotations.zxy_deg,
            "rotations/quat_wxyz": rotations.quat_wxyz,
            "rotations/6d": matrix_to_6d(R),
            "marker_errors_m": chunk.marker_errors_m,
            "markers/model_lab_m": chunk.model_markers_lab_m,
            "flags": chunk.flags,
            "iterations": chunk.iterations,
            "restarts": chunk.restarts,
        }
        if not len(time_s):
            return
        for name, value in values.items():
            _append_rows(self._datasets[name], self._rows, value)
        self._rows += len(time_s)


def _append_rows(ds: h5py.Dataset, start: int, value: np.ndarray) -> None:
    """Write value as rows [start, start + len) of ds, extending it. Through h5py's low-level
    calls: its slicing took 150 us a dataset, 2 ms a 13-dataset append, whatever the rows."""
    # converted by NumPy: HDF5's float64 -> float32 conversion took 5x as long (0.8 ms
    # for the model markers of 1000 frames)
    value = np.ascontiguousarray(value, dtype=ds.dtype)
    ds.id.set_extent((start + len(value), *value.shape[1:]))
    rows = ds.id.get_space()
    rows.select_hyperslab((start,) + (0,) * (value.ndim - 1), value.shape)
    ds.id.write(h5py.h5s.create_simple(value.shape), rows, value)
