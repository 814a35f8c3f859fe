"""Create or extend a dataset HDF5 file laid out as layout.LAYOUT (resizable, chunked, gzip).

The writer works on an open h5py.File; atomicity (a temporary copy renamed on success) is
the caller's (export.export_session_dataset).
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Mapping, Sequence

import h5py
import numpy as np

from roofing_pipeline.cameras.rig import Camera
from roofing_pipeline.config.export import ExportSettings
from roofing_pipeline.dataset import layout
from roofing_pipeline.errors import ConfigError

_NUMERIC = {"compression": "gzip", "compression_opts": 4, "shuffle": True}
_RAW_CROPS = {"compression": "gzip", "compression_opts": 1}  # pixels: fast over small
_CHUNK_BYTES = 1 << 18
_COPY_BYTES = 1 << 25  # rows copied per read/write when merging shards: about 32 MiB
UNITS = "SI: metres, radians, seconds; rotations/zxy_deg in degrees; pixels px"


def crop_mode(settings: ExportSettings) -> str:
    """The `crops` attribute for these settings: "jpeg", "raw" or "none"."""
    if not settings.crops:
        return "none"
    return "jpeg" if settings.jpeg else "raw"


def _h5_dtype(code: str):
    if code == "str":
        return h5py.string_dtype()
    if code == "vlen_u1":
        return h5py.vlen_dtype(np.uint8)
    return np.dtype(code)


def _create(h5: h5py.File, spec: layout.DatasetSpec, dims: Mapping[str, int]) -> h5py.Dataset:
    shape = tuple(0 if d in layout.GROWING else dims.get(d, d) for d in spec.shape)
    maxshape = tuple(
        None if d in layout.GROWING else s for d, s in zip(spec.shape, shape, strict=True)
    )
    dtype = _h5_dtype(spec.dtype)
    row = shape[1:]
    if spec.shape[0] not in layout.GROWING:  # small fixed lists: contiguous
        ds = h5.create_dataset(spec.name, shape=shape, dtype=dtype)
    else:
        ds = h5.create_dataset(spec.name, shape=shape, maxshape=maxshape, dtype=dtype,
                               **_storage(spec, dtype, row))  # fmt: skip
    ds.attrs["units"] = spec.units
    ds.attrs["convention"] = spec.convention
    return ds


def _storage(spec: layout.DatasetSpec, dtype: np.dtype, row: tuple[int, ...]) -> dict:
    """Chunks and filters of a growing dataset: about _CHUNK_BYTES per chunk."""
    if spec.name == "crops/raw":
        options, chunks = _RAW_CROPS, (1, 1, *row[1:])  # one view per chunk
    elif spec.dtype in ("str", "vlen_u1"):
        options, chunks = {}, (256 if spec.shape[0] == "N" else 64, *row)
    else:
        most = 4096 if spec.shape[0] == "N" else 64  # recordings and names stay few
        rows = int(np.clip(_CHUNK_BYTES // max(dtype.itemsize * int(np.prod(row)), 1), 1, most))
        options, chunks = _NUMERIC, (rows, *row)
    return {"chunks": chunks, **options}


def _append(ds: h5py.Dataset, values) -> None:
    n0 = ds.shape[0]
    ds.resize(n0 + len(values), axis=0)
    ds[n0:] = values


def _copy_rows(ds: h5py.Dataset) -> int:
    """Rows per block when copying ds: about _COPY_BYTES (JPEG views: about 20 kB each)."""
    row_bytes = 20_000 if ds.dtype.kind == "O" else ds.dtype.itemsize
    return max(1, _COPY_BYTES // (row_bytes * int(np.prod(ds.shape[1:]))))


def _names(ds: h5py.Dataset) -> list[str]:
    return list(ds.asstr()[()])


def keypoints_present(h5: h5py.File) -> np.ndarray:
    """(K,) bool: the root attribute keypoints_present; a file written before it had every
    keypoint."""
    stored = h5.attrs.get(layout.PRESENT_ATTR)
    return np.ones(len(h5["keypoint_names"]), bool) if stored is None else np.asarray(stored, bool)


class DatasetWriter:
    """Appends recordings and their samples to an open dataset file."""

    def __init__(self, h5: h5py.File) -> None:
        self.h5 = h5
        self.crops = str(h5.attrs["crops"])
        self.camera_names = tuple(_names(h5["camera_names"]))
        self.hinge = h5["hinge"][()]
        self.keypoints_present = keypoints_present(h5)
        self._sample_keys = {
            s.name for s in layout.LAYOUT if s.shape[0] == "N" and layout.present(s, self.crops)
        }

    @classmethod
    def create(
        cls,
        h5: h5py.File,
        *,
        camera_names: Sequence[str],
        keypoint_names: Sequence[str],
        hinge: np.ndarray,
        settings: ExportSettings,
        flag_bits: Mapping[str, int],
        versions: Mapping[str, str],
        present: np.ndarray | None = None,
    ) -> DatasetWriter:
        """Write the root attributes and empty datasets of a new file.

        present: (K,) the keypoints_present mask (default: every keypoint present).
        """
        present = np.ones(len(keypoint_names), bool) if present is None else present
        mode = crop_mode(settings)
        h5.attrs.update(
            {
                "format": layout.FORMAT,
                "format_version": layout.FORMAT_VERSION,
                "crops": mode,
                "crop_size_px": int(settings.crop_size_px),
                "settings": json.dumps(dataclasses.asdict(settings)),
                "versions": json.dumps(dict(versions)),
                "flag_bits": json.dumps(dict(flag_bits)),
                "units": UNITS,
                layout.PRESENT_ATTR: np.asarray(present, bool),
            }
        )
        dims = {"C": len(camera_names), "K": len(keypoint_names), "P": settings.crop_size_px}
        for spec in layout.LAYOUT:
            if layout.present(spec, mode):
                _create(h5, spec, dims)
        h5["camera_names"][:] = list(camera_names)
        h5["keypoint_names"][:] = list(keypoint_names)
        h5["hinge"][:] = np.asarray(hinge, bool)
        # Every keypoint a model has has a DoF in it; the flag is kept for readers that also
        # take models whose joints may store zeros. A keypoint it lacks has none (NaN).
        h5["rotation_has_dof"][:] = np.asarray(present, bool)
        h5.create_group(layout.SPLIT_GROUP)
        return cls(h5)

    @classmethod
    def open(cls, h5: h5py.File, *, settings: ExportSettings, flag_bits: Mapping) -> DatasetWriter:
        """A writer for an existing file; ConfigError if its settings differ from these."""
        stored = json.loads(h5.attrs["settings"])
        wanted = dataclasses.asdict(settings)
        differ = sorted(k for k in set(stored) | set(wanted) if stored.get(k) != wanted.get(k))
        if differ:
            k = differ[0]
            raise ConfigError(
                f"{h5.filename}: was written with export setting {k} = {stored.get(k)!r}, "
                f"the session asks {wanted.get(k)!r}; append needs the same settings"
            )
        if json.loads(h5.attrs["flag_bits"]) != dict(flag_bits):
            raise ConfigError(f"{h5.filename}: flag_bits differ from those of the ik.h5 files")
        return cls(h5)

    @property
    def n_samples(self) -> int:
        return self.h5["samples/frame_idx"].shape[0]

    def has_recording(self, subject: str, trial: str) -> bool:
        subjects, trials = _names(self.h5["subject_names"]), _names(self.h5["trial_names"])
        if subject not in subjects or trial not in trials:
            return False
        rec = self.h5["recordings"]
        pairs = set(zip(rec["subject_idx"][()], rec["trial_idx"][()], strict=True))
        return (subjects.index(subject), trials.index(trial)) in pairs

    def _index(self, name: str, value: str) -> int:
        names = _names(self.h5[name])
        if value in names:
            return names.index(value)
        _append(self.h5[name], [value])
        return len(names)

    def begin_recording(
        self,
        *,
        subject: str,
        trial: str,
        cameras: Sequence[Camera],
        n_video_frames: int,
        mocap_rate_hz: float,
        sync_offset_s: float,
        rate_ratio: float,
    ) -> tuple[int, int, int]:
        """Add a recording row (no samples yet); returns (recording, subject, trial) indices."""
        s, a = self._index("subject_names", subject), self._index("trial_names", trial)
        rec = self.h5["recordings/subject_idx"].shape[0]
        row = {
            "subject_idx": [s],
            "trial_idx": [a],
            "sample_start": [self.n_samples],
            "sample_count": [0],
            "n_video_frames": [n_video_frames],
            "mocap_rate_hz": [mocap_rate_hz],
            "sync_offset_s": [sync_offset_s],
            "rate_ratio": [rate_ratio],
            "provenance_json": ["{}"],
            "cameras/image_size_px": [[c.image_size_px for c in cameras]],
            "cameras/K_px": [[c.K_px for c in cameras]],
            "cameras/distortion": [[c.distortion for c in cameras]],
            "cameras/R_cam_world": [[c.R_cam_world for c in cameras]],
            "cameras/t_cam_world_m": [[c.t_cam_world_m for c in cameras]],
        }
        for key, value in row.items():
            _append(self.h5[f"recordings/{key}"], value)
        return rec, s, a

    def append_samples(self, columns: Mapping[str, np.ndarray]) -> None:
        """Append rows to every per-sample dataset (keys: their layout names, all of them)."""
        if set(columns) != self._sample_keys:
            extra = sorted(set(columns) ^ self._sample_keys)
            raise ValueError(f"sample columns do not match the layout: {extra}")
        lengths = {len(v) for v in columns.values()}
        if len(lengths) != 1:
            raise ValueError(f"sample columns of different lengths {sorted(lengths)}")
        for key, value in columns.items():
            _append(self.h5[key], value)

    def copy_recording(self, src: h5py.File) -> tuple[int, int]:
        """Append the one recording of a shard file `src` (same layout, cameras and settings,
        written by export_shard) with its samples: values copied as stored, only the
        recording/subject/trial indices renumbered. Returns (recording index, samples)."""
        row_src = src["recordings"]
        subject = _names(src["subject_names"])[int(row_src["subject_idx"][0])]
        trial = _names(src["trial_names"])[int(row_src["trial_idx"][0])]
        s, a = self._index("subject_names", subject), self._index("trial_names", trial)
        rec, start = self.h5["recordings/subject_idx"].shape[0], self.n_samples
        n = src["samples/frame_idx"].shape[0]
        renumbered = {"subject_idx": [s], "trial_idx": [a], "sample_start": [start]}
        for spec in layout.LAYOUT:
            if spec.name.startswith("recordings/"):
                key = spec.name.removeprefix("recordings/")
                _append(self.h5[spec.name], renumbered.get(key, src[spec.name][0:1]))
        ids = {"samples/recording_idx": rec, "samples/subject_idx": s, "samples/trial_idx": a}
        for key in sorted(self._sample_keys):
            target = self.h5[key]
            target.resize(start + n, axis=0)
            if key in ids:
                target[start:] = np.full(n, ids[key], target.dtype)
                continue
            step = _copy_rows(target)
            for i in range(0, n, step):
                target[start + i : start + min(n, i + step)] = src[key][i : i + step]
        return rec, n

    def end_recording(self, rec: int, *, provenance: Mapping) -> None:
        """Close a recording: its sample count and provenance JSON."""
        start = int(self.h5["recordings/sample_start"][rec])
        self.h5["recordings/sample_count"][rec] = self.n_samples - start
        self.h5["recordings/provenance_json"][rec] = json.dumps(provenance)

    def merge_split(self, split: Mapping[str, Sequence[str]]) -> None:
        """Add the subjects present in the file to their split parts (union with the file's)."""
        subjects = _names(self.h5["subject_names"])
        group = self.h5[layout.SPLIT_GROUP]
        for part, members in split.items():
            names = _names(group[part]) if part in group else []
            names += [m for m in members if m in subjects and m not in names]
            if part in group:
                del group[part]
            group.create_dataset(part, data=np.array(names, dtype=object), dtype=_h5_dtype("str"))
