"""Checks of the `ik` step's outputs shared by tests: ik.mot against ik.h5, by unit."""

from __future__ import annotations

from pathlib import Path

import numpy as np

# README, "Coordinates": pelvis_tx/ty/tz are translations (m); every other column an angle.
TRANSLATIONS = ("pelvis_tx", "pelvis_ty", "pelvis_tz")


def check_mot_against_coordinates(
    mot: Path, names: list[str], time_s: np.ndarray, coordinates: np.ndarray
) -> None:
    """Every row and column of an ik.mot against ik.h5: time (s), translations in metres,
    angles in degrees of the radians stored. coordinates: (F, C) m | rad, columns `names`."""
    lines = mot.read_text().splitlines()
    assert "inDegrees=yes" in lines
    header = lines.index("endheader") + 1
    assert lines[header].split("\t") == ["time", *names]
    rows = np.loadtxt(mot, skiprows=header + 1, delimiter="\t", ndmin=2)
    assert rows.shape == (len(time_s), len(names) + 1)
    angular = np.array([n not in TRANSLATIONS for n in names])
    assert angular.sum() == len(names) - 3
    expected = coordinates.copy()
    expected[:, angular] = np.rad2deg(expected[:, angular])
    # 8 significant digits are written: a relative rounding error up to 5e-8.
    np.testing.assert_allclose(rows[:, 0], time_s, rtol=1e-7, atol=1e-12)
    np.testing.assert_allclose(rows[:, 1:], expected, rtol=1e-7, atol=1e-12, equal_nan=True)
