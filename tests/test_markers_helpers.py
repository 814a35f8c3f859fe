"""Tiny generators of marker files for the markers tests (written into tmp_path), and checks
of the generators themselves."""

from __future__ import annotations

from pathlib import Path

import ezc3d
import numpy as np

# The 39 Plug-in Gait full-body markers, as DATA.md lists them.
PIG_39 = (
    *("LFHD", "RFHD", "LBHD", "RBHD", "C7", "T10", "CLAV", "STRN", "RBAK"),
    *("LSHO", "LUPA", "LELB", "LFRM", "LWRA", "LWRB", "LFIN"),
    *("RSHO", "RUPA", "RELB", "RFRM", "RWRA", "RWRB", "RFIN"),
    *("LASI", "RASI", "LPSI", "RPSI"),
    *("LTHI", "LKNE", "LTIB", "LANK", "LHEE", "LTOE"),
    *("RTHI", "RKNE", "RTIB", "RANK", "RHEE", "RTOE"),
)


def make_c3d(
    path: Path,
    labels: list[str],
    xyz: np.ndarray,
    *,
    units: str = "mm",
    rate_hz: float = 100.0,
    residuals: np.ndarray | None = None,
    first_frame: int = 1,
    point_groups: dict[str, list[str]] | None = None,
    subjects: list[str] | None = None,
    descriptions: list[str] | None = None,
    analog_per_frame: int = 0,
) -> Path:
    """Write a C3D through ezc3d: xyz (frames, points, 3) in `units`; residuals (frames, points).

    units "" writes an empty POINT:UNITS (ezc3d writes "mm" when the parameter is absent);
    point_groups adds POINT parameters such as ANGLES; descriptions sets POINT:DESCRIPTIONS.
    analog_per_frame: samples per frame of one analog channel (constant 5000), 0 for none.
    first_frame is the frame number stored in the header (1-based).
    """
    c = ezc3d.c3d()
    point = c["parameters"]["POINT"]
    point["RATE"]["value"] = [rate_hz]
    point["LABELS"]["value"] = list(labels)
    point["UNITS"]["value"] = [units] if units else []
    for name, values in (point_groups or {}).items():
        c.add_parameter("POINT", name, list(values))
    if subjects:
        c.add_parameter("SUBJECTS", "NAMES", list(subjects))
    if descriptions is not None:
        c.add_parameter("POINT", "DESCRIPTIONS", list(descriptions))
    if analog_per_frame:
        c["parameters"]["ANALOG"]["RATE"]["value"] = [rate_hz * analog_per_frame]
        c["parameters"]["ANALOG"]["LABELS"]["value"] = ["F1"]
        c["data"]["analogs"] = np.full((1, 1, len(xyz) * analog_per_frame), 5000.0)
    data = np.ones((4, len(labels), len(xyz)))
    data[:3] = np.asarray(xyz, dtype=float).transpose(2, 1, 0)
    c["data"]["points"] = data
    if residuals is not None:
        c["data"]["meta_points"]["residuals"] = np.asarray(residuals, dtype=float).T[None]
    c["header"]["points"]["first_frame"] = first_frame - 1
    c.write(str(path))
    return path


def smooth_xyz(n_frames: int, n_points: int, *, seed: int = 0, scale: float = 1.0) -> np.ndarray:
    """(frames, points, 3) smooth random trajectories around 1 unit * scale, never zero."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 1, n_frames)[:, None, None]
    base = rng.uniform(0.5, 1.5, (1, n_points, 3))
    amp = rng.uniform(0.05, 0.2, (1, n_points, 3))
    phase = rng.uniform(0, 2 * np.pi, (1, n_points, 3))
    return scale * (base + amp * np.sin(2 * np.pi * 1.5 * t + phase))


def test_make_c3d_writes_what_ezc3d_reads_back(tmp_path):
    xyz = smooth_xyz(5, 2, scale=1000)
    path = make_c3d(tmp_path / "a.c3d", ["A", "B"], xyz, first_frame=7)
    c = ezc3d.c3d(str(path))
    assert c["parameters"]["POINT"]["LABELS"]["value"] == ["A", "B"]
    assert c["header"]["points"]["first_frame"] == 6
    np.testing.assert_allclose(c["data"]["points"][:3].transpose(2, 1, 0), xyz, rtol=1e-6)
