"""User-facing errors: each carries a one-line message naming the file, marker or field."""

from __future__ import annotations

from pathlib import Path


class RoofingError(Exception):
    """Base of every error the CLI reports as one line with exit code 2."""


class InputFileError(RoofingError):
    """A file that cannot be read or does not hold what it should."""

    def __init__(self, path: str | Path, problem: str) -> None:
        self.path = Path(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")


class MarkerError(RoofingError):
    """A marker that is missing, duplicated or inconsistent with the marker set."""


class MarkerSetError(RoofingError):
    """A marker set file that names unknown bodies, markers or malformed fields."""


class ModelError(RoofingError):
    """A model definition or URDF that cannot be used."""


class ConfigError(RoofingError):
    """A TOML configuration or session file with a missing or invalid field."""


class CalibrationError(RoofingError):
    """A camera calibration that cannot be read or does not fit the videos."""


class VideoError(RoofingError):
    """A video that cannot be read or does not cover the trial."""


class SolverError(RoofingError):
    """An optimisation that cannot be set up (too few markers, no overlap with the set)."""


class OutputError(RoofingError):
    """An output that cannot be written there: a folder where a file goes, a file where a
    folder goes, a folder without write permission."""

    def __init__(self, path: str | Path, problem: str) -> None:
        self.path = Path(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")


class LabUpError(InputFileError):
    """A marker file whose up axis its markers contradict, or cannot tell when nothing else
    does: the message names the file and the --lab-up / lab_up that fixes it."""
