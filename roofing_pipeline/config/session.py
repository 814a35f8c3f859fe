"""The session file (TOML): subjects, trials, cameras, split, and pipeline settings.

Loaded once into frozen dataclasses. Settings tables ([settings.clean], [settings.ik],
[settings.scale], [settings.export]) override the defaults of the dataclasses that own them
(CleanSettings, IKSettings, ScaleSettings, ExportSettings); an unknown key is an error.
Paths are relative to the session file.
"""

from __future__ import annotations

import dataclasses
import inspect
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from roofing_pipeline import toml_compat as tomllib
from roofing_pipeline.config.export import ExportSettings
from roofing_pipeline.errors import ConfigError
from roofing_pipeline.ik.settings import IKSettings
from roofing_pipeline.markers.cleaning import CleanSettings
from roofing_pipeline.markers.lab_frame import lab_up_setting
from roofing_pipeline.model.definition import DEFAULT_MODEL


@dataclass(frozen=True)
class ScaleSettings:
    """Scaling choices shared by every subject of a session (see subject.scale.ScaleOptions)."""

    pooled: bool = True
    refine_iterations: int = 0


@dataclass(frozen=True)
class PipelineSettings:
    clean: CleanSettings = field(default_factory=CleanSettings)
    ik: IKSettings = field(default_factory=IKSettings)
    scale: ScaleSettings = field(default_factory=ScaleSettings)
    export: ExportSettings = field(default_factory=ExportSettings)


@dataclass(frozen=True)
class TrialConfig:
    """One task trial: its C3D, calibration, one video per camera name, and sync.

    sync_offset_s: time of video frame 0 on the mocap clock (s).
    rate_ratio: mocap samples per video frame.
    lab_up: the up axis of the trial's file and calibration ("Z", "Y"); None: the file's
        declaration, else Z (markers.lab_frame). `lab_up` of the trial, else of its subject,
        else of [session].
    """

    name: str
    c3d: Path
    calibration: Path | None
    videos: dict[str, Path]
    sync_offset_s: float = 0.0
    rate_ratio: float = 1.0
    lab_up: str | None = None


@dataclass(frozen=True)
class SubjectConfig:
    """A subject: static trial, mass, task trials; time_range_s: the static window (s, on the
    static's own clock: a TRC's Time column); lab_up: the static file's up axis (the
    subject's `lab_up`, else [session]'s; None: the file's declaration, else what its
    markers tell, markers.up_axis)."""

    name: str
    static: Path
    mass_kg: float | None
    trials: tuple[TrialConfig, ...]
    time_range_s: tuple[float, float] | None = None
    lab_up: str | None = None


@dataclass(frozen=True)
class SessionConfig:
    name: str
    path: Path
    model: str
    markerset: str | None
    subjects: tuple[SubjectConfig, ...]
    split: dict[str, tuple[str, ...]]
    settings: PipelineSettings

    def subject(self, name: str) -> SubjectConfig:
        for s in self.subjects:
            if s.name == name:
                return s
        raise ConfigError(f"{self.path}: no subject named {name!r}")


def _override(cls, table: dict[str, Any], where: str, path: Path):
    known = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(table) - set(known))
    if unknown:
        raise ConfigError(f"{path}: unknown key {where}.{unknown[0]} (known: {', '.join(known)})")
    defaults = cls()
    for key, value in table.items():
        default = getattr(defaults, key)
        if not _same_kind(value, default):
            raise ConfigError(
                f"{path}: {where}.{key} must be {type(default).__name__} like its default "
                f"{default!r}, got {value!r}"
            )
    try:
        return cls(**table)
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None


def _same_kind(value: Any, default: Any) -> bool:
    """A TOML value fits a setting whose default is `default` (None: anything; an int
    stands for a float, never a bool for a number)."""
    if default is None:
        return True
    if isinstance(default, bool) or isinstance(value, bool):
        return isinstance(value, bool) and isinstance(default, bool)
    if isinstance(default, float):
        return isinstance(value, int | float)
    if isinstance(default, tuple):
        return isinstance(value, list | tuple)
    return isinstance(value, type(default))


SETTINGS_OWNERS = {
    "clean": CleanSettings,
    "ik": IKSettings,
    "scale": ScaleSettings,
    "export": ExportSettings,
}


def _settings(raw: dict[str, Any], path: Path) -> PipelineSettings:
    owners = SETTINGS_OWNERS
    unknown = sorted(set(raw) - set(owners))
    if unknown:
        raise ConfigError(f"{path}: unknown settings table [settings.{unknown[0]}]")
    return PipelineSettings(
        **{k: _override(cls, raw.get(k, {}), f"settings.{k}", path) for k, cls in owners.items()}
    )


def _model(value: Any, path: Path) -> str:
    """A model name, or a model folder / definition file relative to the session file."""
    if not isinstance(value, str) or not value:
        raise ConfigError(f"{path}: session.model must be a model name or folder")
    return _relative_to_session(value, path, folders=True)


def _markerset(value: Any, path: Path) -> str | None:
    """None (the model's own set), a marker set name, or a file relative to the session."""
    if value is None:
        return None
    if not isinstance(value, str) or not value:
        raise ConfigError(f"{path}: session.markerset must be a marker set name or file")
    return _relative_to_session(value, path, folders=False)


def _relative_to_session(value: str, path: Path, *, folders: bool) -> str:
    """`value` resolved against the session file's folder when it names a file (a "/" in it,
    or .toml) or, with `folders`, an existing folder there; else as given (a shipped name)."""
    candidate = path.parent / value
    if "/" in value or value.endswith(".toml") or (folders and candidate.is_dir()):
        return str(candidate.resolve())
    return value


def _need(table: dict, key: str, where: str, path: Path):
    if key not in table:
        raise ConfigError(f"{path}: {where} is missing the field {key!r}")
    return table[key]


def _file(base: Path, value: str, where: str, path: Path) -> Path:
    resolved = (base / value).resolve()
    if not resolved.exists():
        raise ConfigError(f"{path}: {where} names {value!r}, which does not exist")
    return resolved


def _lab_up(raw: dict, where: str, path: Path, inherited: str | None) -> str | None:
    if "lab_up" not in raw:
        return inherited
    return lab_up_setting(raw["lab_up"], where=f"{path}: {where}.lab_up")


def _trial(raw: dict, where: str, base: Path, path: Path, lab_up: str | None) -> TrialConfig:
    calibration = raw.get("calibration")
    return TrialConfig(
        name=str(_need(raw, "name", where, path)),
        c3d=_file(base, _need(raw, "c3d", where, path), f"{where}.c3d", path),
        calibration=_file(base, calibration, f"{where}.calibration", path) if calibration else None,
        videos={
            cam: _file(base, v, f"{where}.videos.{cam}", path)
            for cam, v in raw.get("videos", {}).items()
        },
        sync_offset_s=float(raw.get("sync_offset_s", 0.0)),
        rate_ratio=float(raw.get("rate_ratio", 1.0)),
        lab_up=_lab_up(raw, where, path, lab_up),
    )


def _subject(
    raw: dict, index: int, base: Path, path: Path, session_up: str | None
) -> SubjectConfig:
    where = f"subjects[{index}]"
    name = str(_need(raw, "name", where, path))
    lab_up = _lab_up(raw, f"subject {name}", path, session_up)
    trials = tuple(
        _trial(t, f"subject {name} trials[{k}]", base, path, lab_up)
        for k, t in enumerate(raw.get("trials", []))
    )
    mass = raw.get("mass_kg")
    if mass is not None and not float(mass) > 0:
        raise ConfigError(f"{path}: subject {name} mass_kg must be positive, got {mass}")
    window = raw.get("time_range_s")
    return SubjectConfig(
        name=name,
        static=_file(base, _need(raw, "static", where, path), f"subject {name} static", path),
        mass_kg=None if mass is None else float(mass),
        trials=trials,
        time_range_s=tuple(window) if window else None,
        lab_up=lab_up,
    )


def load_settings(path: str | Path) -> PipelineSettings:
    """Settings from a TOML file with [settings.clean|ik|scale|export] tables, as in a
    session file (`roofing-pipeline settings` prints every default in that form)."""
    path = Path(path).resolve()
    if not path.is_file():
        raise ConfigError(f"{path}: settings file not found")
    raw = tomllib.read_toml(path, ConfigError)
    unknown = sorted(set(raw) - {"settings"})
    if unknown:
        raise ConfigError(f"{path}: unknown table [{unknown[0]}] (expected [settings.*])")
    return _settings(raw.get("settings", {}), path)


def defaults_toml() -> str:
    """Every setting with its default, as commented TOML (the dataclasses are the source)."""
    lines = [
        "# roofing-pipeline settings: the defaults. Copy the tables you change into a",
        "# session file or a --config file; SI units (m, s, rad) unless the key says so.",
    ]
    for table, cls in SETTINGS_OWNERS.items():
        doc = inspect.cleandoc(cls.__doc__ or "")
        lines += ["", *[f"# {line}".rstrip() for line in doc.splitlines()]]
        lines.append(f"[settings.{table}]")
        for f in dataclasses.fields(cls):
            value = getattr(cls(), f.name)
            if value is None:
                lines.append(f"# {f.name} = (unset by default)")
            else:
                lines.append(f"{f.name} = {_toml_value(value)}")
    return "\n".join(lines) + "\n"


def _toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f'"{value}"'
    return repr(value)


def load_session(path: str | Path) -> SessionConfig:
    """Read and check a session file (every referenced file must exist)."""
    path = Path(path).resolve()
    if not path.is_file():
        raise ConfigError(f"{path}: session file not found")
    raw = tomllib.read_toml(path, ConfigError)
    session = raw.get("session", {})
    session_up = _lab_up(session, "session", path, None)
    subjects = tuple(
        _subject(s, i, path.parent, path, session_up) for i, s in enumerate(raw.get("subjects", []))
    )
    if not subjects:
        raise ConfigError(f"{path}: no [[subjects]]")
    names = [s.name for s in subjects]
    if len(set(names)) != len(names):
        raise ConfigError(f"{path}: duplicate subject names in {names}")
    split = {k: tuple(v) for k, v in raw.get("split", {"train": names}).items()}
    for part, members in split.items():
        for m in members:
            if m not in names:
                raise ConfigError(f"{path}: split.{part} names unknown subject {m!r}")
    return SessionConfig(
        name=str(session.get("name", path.stem)),
        path=path,
        model=_model(session.get("model", DEFAULT_MODEL), path),
        markerset=_markerset(session.get("markerset"), path),
        subjects=subjects,
        split=split,
        settings=_settings(raw.get("settings", {}), path),
    )
