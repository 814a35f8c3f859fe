"""The dataset HDF5 layout as data (docs/dataset_h5.md is its table) and a checker for files.

Shapes use named dimensions: N samples, R recordings (one per (subject, trial) pair),
S subjects, A trial names, C cameras, K keypoints (14), P crop side (root attribute
crop_size_px). N, R, S and A grow when trials are appended. Every dataset carries the
attributes `units` and `convention` of its spec. A model without some keypoints (no arms)
still fills the 14 slots: NaN in those, marked by the root attribute keypoints_present.
"""

from __future__ import annotations

from dataclasses import dataclass

import h5py
import numpy as np

from roofing_pipeline.errors import InputFileError

FORMAT = "roofing-pipeline multi-view dataset"
# 2: samples/uncertainty/* (issue 25); 1: before it
FORMAT_VERSION = 2
GROWING = ("N", "R", "S", "A")
CROP_MODES = ("jpeg", "raw", "none")
# Root attributes every file carries (JSON ones are marked).
ROOT_ATTRS = {
    "format": f"exactly {FORMAT!r}",
    "format_version": f"{FORMAT_VERSION}",
    "crops": "jpeg | raw | none: which crops dataset the file holds",
    "crop_size_px": "P, side of the square crops (px)",
    "settings": "JSON of the ExportSettings used (equal for every appended trial)",
    "versions": "JSON of package versions of the run that created the file",
    "flag_bits": "JSON {flag name: bit} of samples/flags (from ik.h5)",
    "units": "summary of the unit conventions",
}
# (K,) bool, False for a keypoint the model lacks (NaN in every sample); files written
# before it had every keypoint, and may lack it.
PRESENT_ATTR = "keypoints_present"
# Subject names of each split part live in split/<part> (S_part,) str datasets.
SPLIT_GROUP = "split"


@dataclass(frozen=True)
class DatasetSpec:
    """One dataset: path, shape in named dims, dtype, units, convention, when present.

    dtype: numpy code ("i4", "f4", "bool", ...), "str" (variable-length UTF-8) or
    "vlen_u1" (variable-length uint8 arrays). when: "always", "crops" (jpeg or raw),
    "jpeg" or "raw" (the root attribute `crops`).
    """

    name: str
    shape: tuple[str | int, ...]
    dtype: str
    units: str
    convention: str
    when: str = "always"


def _s(name, shape, dtype, units, convention, when="always") -> DatasetSpec:
    return DatasetSpec(name, tuple(shape), dtype, units, convention, when)


LAYOUT: tuple[DatasetSpec, ...] = (
    _s("subject_names", "S", "str", "1", "subject_idx indexes this list"),
    _s("trial_names", "A", "str", "1", "trial_idx indexes this list (KinematicNet actions)"),
    _s("camera_names", "C", "str", "1", "camera axis of every per-view dataset"),
    _s("keypoint_names", "K", "str", "1", "pelvis, r_hip, ..., l_wrist (14, fixed order)"),
    _s("hinge", "K", "bool", "1", "keypoint stores one angle: zxy_deg = [flexion, 0, 0]"),
    _s("rotation_has_dof", "K", "bool", "1", "joint has a DoF in the model (else zeros)"),
    _s("recordings/subject_idx", "R", "i4", "index", "into subject_names"),
    _s("recordings/trial_idx", "R", "i4", "index", "into trial_names"),
    _s("recordings/sample_start", "R", "i8", "index", "first sample of the recording"),
    _s("recordings/sample_count", "R", "i8", "1", "samples [start, start + count)"),
    _s("recordings/n_video_frames", "R", "i4", "1", "frames of the shortest video"),
    _s("recordings/mocap_rate_hz", "R", "f8", "Hz", "rate of ik.h5 (rate_hz)"),
    _s("recordings/sync_offset_s", "R", "f8", "s", "video frame 0 after mocap sample 0"),
    _s("recordings/rate_ratio", "R", "f8", "1", "mocap samples per video frame"),
    _s("recordings/provenance_json", "R", "str", "1", "JSON: inputs, sha256, counts, versions"),
    _s("recordings/cameras/image_size_px", ("R", "C", 2), "i4", "px", "(width, height)"),
    _s(
        "recordings/cameras/K_px",
        ("R", "C", 3, 3),
        "f8",
        "px",
        "full frame [[fx,0,cx],[0,fy,cy],[0,0,1]]; pixel (0,0) = centre of top-left pixel",
    ),
    _s("recordings/cameras/distortion", ("R", "C", 5), "f8", "1", "OpenCV k1 k2 p1 p2 k3"),
    _s(
        "recordings/cameras/R_cam_world",
        ("R", "C", 3, 3),
        "f8",
        "1",
        "x_cam = R_cam_world @ x_lab + t_cam_world_m; OpenCV axes",
    ),
    _s("recordings/cameras/t_cam_world_m", ("R", "C", 3), "f8", "m", "lab origin in camera"),
    _s("samples/recording_idx", "N", "i4", "index", "into recordings/*"),
    _s("samples/subject_idx", "N", "i4", "index", "into subject_names"),
    _s("samples/trial_idx", "N", "i4", "index", "into trial_names"),
    _s("samples/frame_idx", "N", "i4", "index", "video frame (0-based, same in every camera)"),
    _s("samples/mocap_idx", "N", "i4", "index", "ik.h5 row: nearest mocap sample"),
    _s("samples/time_s", "N", "f8", "s", "ik.h5 time_s of that row (trial clock: TRC Time)"),
    _s("samples/keypoints_lab_m", ("N", "K", 3), "f4", "m", "joint centres, lab frame"),
    _s(
        "samples/pelvis_translation_lab_m",
        ("N", 3),
        "f4",
        "m",
        "root position = keypoints_lab_m[:, 0], lab frame",
    ),
    _s("samples/rotations/matrix", ("N", "K", 3, 3), "f4", "1", "local R_parent_child"),
    _s(
        "samples/rotations/zxy_deg",
        ("N", "K", 3),
        "f4",
        "deg",
        "intrinsic ZXY, stored (z, x, y); hinges [flexion, 0, 0]",
    ),
    _s("samples/rotations/quat_wxyz", ("N", "K", 4), "f4", "1", "scalar first, w >= 0"),
    _s("samples/rotations/6d", ("N", "K", 6), "f4", "1", "first two matrix columns"),
    _s(
        "samples/uncertainty/keypoints_cov_m2",
        ("N", "K", 3, 3),
        "f4",
        "m^2",
        "3x3 covariance of keypoints_lab_m, lab frame (ik.h5 uncertainty/); NaN: none",
    ),
    _s("samples/uncertainty/keypoints_sd_m", ("N", "K", 3), "f4", "m", "sd per lab axis"),
    _s(
        "samples/uncertainty/rotations_zxy_sd_deg",
        ("N", "K", 3),
        "f4",
        "deg",
        "sd of rotations/zxy_deg (z, x, y); hinges' x, y: 0",
    ),
    _s(
        "samples/uncertainty/rotations_angle_sd_deg",
        ("N", "K"),
        "f4",
        "deg",
        "sd of the rotation angle of rotations/matrix",
    ),
    _s("samples/flags", "N", "u2", "1", "ik.h5 FrameFlag bits, see attribute flag_bits"),
    _s("samples/marker_rms_m", "N", "f4", "m", "RMS marker error over present markers"),
    _s("samples/marker_max_m", "N", "f4", "m", "largest marker error"),
    _s(
        "samples/keypoints_px",
        ("N", "C", "K", 2),
        "f4",
        "px",
        "(u, v) distorted, full frame; NaN behind the camera",
    ),
    _s(
        "samples/bbox_tlbr_px",
        ("N", "C", 4),
        "i4",
        "px",
        "(top, left, bottom, right), bottom/right exclusive, clamped; all 0 = not visible",
    ),
    _s("samples/visible", ("N", "C"), "bool", "1", "view visible (box not all zero)"),
    _s(
        "samples/K_crop_px",
        ("N", "C", 3, 3),
        "f8",
        "px",
        "K of the P x P crop (same distortion); zeros when not visible",
        "crops",
    ),
    _s(
        "crops/jpeg",
        ("N", "C"),
        "vlen_u1",
        "1",
        "JPEG bytes of the BGR crop (cv2.imdecode); empty when not visible",
        "jpeg",
    ),
    _s(
        "crops/raw",
        ("N", "C", "P", "P", 3),
        "u1",
        "1",
        "BGR crop as OpenCV reads it; zeros when not visible",
        "raw",
    ),
)
SPECS = {spec.name: spec for spec in LAYOUT}


def present(spec: DatasetSpec, crops: str) -> bool:
    """Whether a file whose `crops` attribute is `crops` holds the dataset."""
    return spec.when == "always" or spec.when == crops or (spec.when == "crops" and crops != "none")


def dtype_ok(dataset: h5py.Dataset, dtype: str) -> bool:
    """Whether an HDF5 dataset's type is the spec's dtype code."""
    if dtype == "str":
        return h5py.check_string_dtype(dataset.dtype) is not None
    if dtype == "vlen_u1":
        return h5py.check_vlen_dtype(dataset.dtype) == np.dtype(np.uint8)
    return dataset.dtype == np.dtype(dtype)


def _dims(h5: h5py.File, crop_size_px: int) -> dict[str, int]:
    def length(name: str) -> int:
        return len(h5[name]) if name in h5 else -1

    return {
        "S": length("subject_names"),
        "A": length("trial_names"),
        "C": length("camera_names"),
        "K": length("keypoint_names"),
        "R": length("recordings/subject_idx"),
        "N": length("samples/frame_idx"),
        "P": crop_size_px,
    }


def _check_attrs(h5: h5py.File) -> list[str]:
    problems = [f"root attribute {k!r} is missing" for k in ROOT_ATTRS if k not in h5.attrs]
    if h5.attrs.get("format") != FORMAT:
        problems.append(f"attribute format is {h5.attrs.get('format')!r}, expected {FORMAT!r}")
    if h5.attrs.get("format_version") != FORMAT_VERSION:
        problems.append(
            f"format_version {_plain(h5.attrs.get('format_version'))!r} is not {FORMAT_VERSION} "
            "(another roofing-pipeline wrote it: export it again)"
        )
    if h5.attrs.get("crops") not in CROP_MODES:
        problems.append(f"attribute crops is {h5.attrs.get('crops')!r}, not one of {CROP_MODES}")
    return problems + _check_present(h5)


def _plain(value):
    """An attribute as the file's writer meant it: 1, not np.int64(1)."""
    return value.item() if isinstance(value, np.generic) else value


def _check_present(h5: h5py.File) -> list[str]:
    """The keypoints_present attribute, when there: one bool per keypoint, one True at least."""
    if PRESENT_ATTR not in h5.attrs:
        return []
    mask = np.asarray(h5.attrs[PRESENT_ATTR])
    n = len(h5["keypoint_names"]) if "keypoint_names" in h5 else -1
    if mask.dtype != bool or mask.shape != (n,):
        return [f"attribute {PRESENT_ATTR} is not {n} booleans ({mask.dtype}, {mask.shape})"]
    if not mask.any():
        return [f"attribute {PRESENT_ATTR} marks no keypoint present"]
    return []


def _check_dataset(h5: h5py.File, spec: DatasetSpec, dims: dict[str, int]) -> list[str]:
    ds = h5[spec.name]
    if not isinstance(ds, h5py.Dataset):
        return [f"{spec.name} is not a dataset"]
    problems = []
    expected = tuple(dims[d] if isinstance(d, str) else d for d in spec.shape)
    if ds.shape != expected:
        problems.append(f"{spec.name} has shape {ds.shape}, expected {spec.shape} = {expected}")
    if not dtype_ok(ds, spec.dtype):
        problems.append(f"{spec.name} has dtype {ds.dtype}, expected {spec.dtype}")
    for key in ("units", "convention"):
        if ds.attrs.get(key) != getattr(spec, key):
            problems.append(f"{spec.name} attribute {key} is {ds.attrs.get(key)!r}")
    return problems


def _check_unknown(h5: h5py.File, expected: set[str]) -> list[str]:
    found: list[str] = []
    h5.visititems(lambda name, obj: found.append(name) if isinstance(obj, h5py.Dataset) else None)
    return [
        f"{name} is not in the documented layout"
        for name in found
        if name not in expected and not name.startswith(f"{SPLIT_GROUP}/")
    ]


def _check_split(h5: h5py.File) -> list[str]:
    if SPLIT_GROUP not in h5:
        return [f"group {SPLIT_GROUP}/ is missing"]
    subjects = set(h5["subject_names"].asstr()[()]) if "subject_names" in h5 else set()
    problems = []
    for part, ds in h5[SPLIT_GROUP].items():
        if not isinstance(ds, h5py.Dataset) or h5py.check_string_dtype(ds.dtype) is None:
            problems.append(f"{SPLIT_GROUP}/{part} is not a dataset of strings")
            continue
        unknown = sorted(set(ds.asstr()[()]) - subjects)
        if unknown:
            problems.append(f"{SPLIT_GROUP}/{part} names unknown subjects {unknown}")
    return problems


def _check_indices(h5: h5py.File, dims: dict[str, int]) -> list[str]:
    """Cross-dataset consistency: index ranges and recordings' sample ranges."""
    start = h5["recordings/sample_start"][()]
    count = h5["recordings/sample_count"][()]
    problems = []
    if len(start) and (start[0] != 0 or np.any(start[1:] != start[:-1] + count[:-1])):
        problems.append("recordings sample ranges are not contiguous from 0")
    if int(count.sum()) != dims["N"]:
        problems.append(f"recordings hold {int(count.sum())} samples, the file {dims['N']}")
    for name, bound in (("subject_idx", "S"), ("trial_idx", "A"), ("recording_idx", "R")):
        idx = h5[f"samples/{name}"][()]
        if len(idx) and (idx.min() < 0 or idx.max() >= dims[bound]):
            problems.append(f"samples/{name} outside [0, {dims[bound]})")
    rec = np.repeat(np.arange(len(count)), count)
    if len(rec) == dims["N"] and np.any(h5["samples/recording_idx"][()] != rec):
        problems.append("samples/recording_idx does not follow recordings sample ranges")
    pairs = list(zip(h5["recordings/subject_idx"][()], h5["recordings/trial_idx"][()], strict=True))
    if len(set(pairs)) != len(pairs):
        problems.append("a (subject, trial) pair is recorded twice")
    return problems


def _check_boxes(h5: h5py.File) -> list[str]:
    box = h5["samples/bbox_tlbr_px"][()]
    visible = h5["samples/visible"][()]
    sizes = h5["recordings/cameras/image_size_px"][()]
    rec = h5["samples/recording_idx"][()]
    problems = []
    if np.any(visible != box.any(axis=-1)):
        problems.append("samples/visible disagrees with the all-zero boxes")
    size = sizes[rec]  # (N, C, 2) width, height
    ok = (box[..., 0] < box[..., 2]) & (box[..., 1] < box[..., 3]) & (box[..., :2] >= 0).all(-1)
    ok &= (box[..., 2] <= size[..., 1]) & (box[..., 3] <= size[..., 0])
    if np.any(visible & ~ok):
        problems.append("a visible box is empty or leaves its image")
    return problems


def validate_h5(path) -> tuple[str, ...]:
    """Problems of a dataset file against LAYOUT (empty when it conforms).

    InputFileError when the file cannot be opened as HDF5.
    """
    try:
        h5 = h5py.File(path, "r")
    except OSError as exc:
        raise InputFileError(path, f"not a readable HDF5 file ({exc})") from None
    with h5:
        problems = _check_attrs(h5)
        crops = h5.attrs.get("crops", "none")
        dims = _dims(h5, int(h5.attrs.get("crop_size_px", 0)))
        expected = {s.name for s in LAYOUT if present(s, crops)}
        for spec in LAYOUT:
            if spec.name in expected and spec.name not in h5:
                problems.append(f"dataset {spec.name} is missing")
            elif spec.name in expected:
                problems += _check_dataset(h5, spec, dims)
        problems += _check_unknown(h5, expected)
        if dims["K"] != 14:
            problems.append(f"keypoint_names has {dims['K']} entries, expected 14")
        problems += _check_split(h5)
        if not problems:  # the cross checks assume the shapes are right
            problems += _check_indices(h5, dims) + _check_boxes(h5)
    return tuple(problems)
