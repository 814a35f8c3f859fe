"""Locations of the data folders (`models/`, `markersets/`): inside the package when it was
installed from a wheel (setup.py copies them to roofing_pipeline/_data/), else at the top of
the repository (an editable install)."""

from __future__ import annotations

from pathlib import Path

from roofing_pipeline.errors import ConfigError

PACKAGED = Path(__file__).resolve().parent / "_data"
REPO_ROOT = Path(__file__).resolve().parents[1]


def data_dir(name: str) -> Path:
    """Path of a data folder, e.g. `models` or `markersets`."""
    for base in (PACKAGED, REPO_ROOT):
        if (base / name).is_dir():
            return base / name
    raise ConfigError(
        f"data folder {name} found neither in {PACKAGED} nor in {REPO_ROOT} (install the "
        "package from a wheel or the repository)"
    )


def resolve_named_file(name_or_path: str | Path, *, folder: str, suffix: str = ".toml") -> Path:
    """A file given by path, or by bare name inside a data folder (`hamner2010` -> .toml)."""
    candidate = Path(name_or_path)
    if candidate.suffix == suffix or candidate.parent != Path("."):
        if not candidate.is_file():
            raise ConfigError(f"{candidate}: file not found")
        return candidate
    path = data_dir(folder) / f"{name_or_path}{suffix}"
    if not path.is_file():
        known = sorted(p.stem for p in data_dir(folder).glob(f"*{suffix}"))
        raise ConfigError(f"no {folder} entry named {name_or_path!r} (known: {', '.join(known)})")
    return path
