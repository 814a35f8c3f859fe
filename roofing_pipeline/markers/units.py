"""Length units as stored in marker files: only names we know, never a guess from magnitudes."""

from __future__ import annotations

from pathlib import Path

from roofing_pipeline.errors import InputFileError

# Metres per stored unit. Names are matched after stripping and lower-casing.
METRES_PER_UNIT = {"mm": 1e-3, "cm": 1e-2, "m": 1.0}
# Spelled-out names; a truncation of one of them (C3D systems write 4-character fields, e.g.
# "mete") is accepted when it is at least _MIN_TRUNCATED long and all names it starts agree.
_SPELLED = {
    f"{prefix}{stem}{plural}": scale
    for prefix, scale in (("", 1.0), ("centi", 1e-2), ("milli", 1e-3))
    for stem in ("meter", "metre")
    for plural in ("", "s")
}
_MIN_TRUNCATED = 4


def _scale_of(key: str) -> float | None:
    if key in METRES_PER_UNIT:
        return METRES_PER_UNIT[key]
    if len(key) < _MIN_TRUNCATED:
        return None
    scales = {scale for name, scale in _SPELLED.items() if name.startswith(key)}
    return scales.pop() if len(scales) == 1 else None


def metres_per_unit(path: Path, units: str | None, *, where: str) -> float:
    """Scale from the stored unit to metres; InputFileError when missing, unknown or ambiguous.

    Accepts mm, cm, m, their spelled-out names (metres, millimeters, ...) and truncations of
    those of 4 or more characters ("mete", "mill").
    where: the field the unit came from (e.g. "POINT:UNITS"), named in the error.
    """
    if units is None or not units.strip():
        raise InputFileError(path, f"{where} missing: cannot tell millimetres from metres")
    scale = _scale_of(units.strip().lower())
    if scale is None:
        known = ", ".join(METRES_PER_UNIT)
        raise InputFileError(
            path,
            f"unknown length unit {units.strip()!r} in {where} (known: {known}, or a spelled-out "
            "name such as metres)",
        )
    return scale


def file_metres_per_unit(
    path: Path, stored: str, units: str | None, *, field: str, missing: str
) -> float:
    """Metres per unit of a marker file: its stored unit (`stored`, from `field`), else
    `units` (--units: mm, cm, m); InputFileError with `missing` when neither says, or when
    --units contradicts the file."""
    if not stored:
        if units is None:
            raise InputFileError(path, missing)
        return metres_per_unit(path, units, where="--units")
    scale = metres_per_unit(path, stored, where=field)
    if units is not None and metres_per_unit(path, units, where="--units") != scale:
        raise InputFileError(path, f"--units {units} contradicts the file's {field} {stored!r}")
    return scale


def units_as_read(stored: str, units: str | None) -> str:
    """The unit a file was read in, as its metadata records it: as stored, else the flag's."""
    return stored or f"{units} (--units)"
