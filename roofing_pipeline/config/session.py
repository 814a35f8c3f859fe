"""The session file (TOML): subjects, trials, cameras, split, and pipeline settings.

Loaded once into frozen dataclasses, after the whole document passed its schema
(config.schema: every table, key, type and range; docs/session_file.md). Settings tables
([settings.clean], [settings.ik], [settings.scale], [settings.export]) override the defaults
of the dataclasses that own them (CleanSettings, IKSettings, ScaleSettings, ExportSettings).
Paths are relative to the session file.
"""

from __future__ import annotations

import dataclasses
import inspect
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from roofing_pipeline import toml_compat as tomllib
from roofing_pipeline.config.export import ExportSettings
from roofing_pipeline.config.schema import check_document, check_settings_tables
from roofing_pipeline.errors import ConfigError, RoofingError
from roofing_pipeline.ik.settings import IKSettings
from roofing_pipeline.markers.cleaning import CleanSettings
from roofing_pipeline.markers.lab_frame import lab_up_setting
from roofing_pipeline.model.definition import DEFAULT_MODEL
from roofing_pipeline.rules import check_fields, flag, rule_of, whole


@dataclass(frozen=True)
class ScaleSettings:
    """Scaling choices shared by every subject of a session (see subject.scale.ScaleOptions)."""

    pooled: bool = field(default=True, metadata=flag())
    refine_iterations: int = field(default=0, metadata=whole(at_least=0))

    def __post_init__(self) -> None:
        check_fields(self, "settings.scale")


@dataclass(frozen=True)
class PipelineSettings:
    """The settings of every step; origins: where each setting that is not a default came
    from ({"clean.lowpass_hz": "session.toml [settings.clean]"}), for the errors that judge
    a value against a trial (a cut-off above its Nyquist frequency)."""

    clean: CleanSettings = field(default_factory=CleanSettings)
    ik: IKSettings = field(default_factory=IKSettings)
    scale: ScaleSettings = field(default_factory=ScaleSettings)
    export: ExportSettings = field(default_factory=ExportSettings)
    origins: Mapping[str, str] = field(default_factory=dict, compare=False, repr=False)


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
    units: str | None = None


@dataclass(frozen=True)
class SubjectConfig:
    """A subject: static trial, mass, task trials; time_range_s: the static window (s, on the
    static's own clock: a TRC's Time column); lab_up: the static file's up axis (the
    subject's `lab_up`, else [session]'s; None: the file's declaration, else what its
    markers tell, markers.up_axis); units: the length unit of marker files that do not say
    (a C3D without POINT:UNITS; `units` of the trial, else the subject, else [session])."""

    name: str
    static: Path
    mass_kg: float | None
    trials: tuple[TrialConfig, ...]
    time_range_s: tuple[float, float] | None = None
    lab_up: str | None = None
    units: str | None = None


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


SETTINGS_OWNERS = {
    "clean": CleanSettings,
    "ik": IKSettings,
    "scale": ScaleSettings,
    "export": ExportSettings,
}


def _settings(raw: dict[str, Any], path: Path) -> PipelineSettings:
    """The settings of a document whose [settings.*] tables passed the schema."""
    tables = {k: cls(**raw.get(k, {})) for k, cls in SETTINGS_OWNERS.items()}
    origins = {
        f"{table}.{key}": f"{path} [settings.{table}]"
        for table, values in raw.items()
        for key in values
    }
    return PipelineSettings(**tables, origins=origins)


def _model(value: str, path: Path) -> str:
    """A model name, or a model folder / definition file relative to the session file."""
    return _relative_to_session(value, path, folders=True)


def _markerset(value: str | None, path: Path) -> str | None:
    """None (the model's own set), a marker set name, or a file relative to the session."""
    return None if value is None else _relative_to_session(value, path, folders=False)


def _relative_to_session(value: str, path: Path, *, folders: bool) -> str:
    """`value` resolved against the session file's folder when it names a file (a "/" in it,
    or .toml) or, with `folders`, an existing folder there; else as given (a shipped name)."""
    candidate = path.parent / value
    if "/" in value or value.endswith(".toml") or (folders and candidate.is_dir()):
        return str(candidate.resolve())
    return value


def _check_model(model: str, markerset: str | None, path: Path) -> None:
    """ConfigError naming the session file when its model or marker set does not resolve
    (a misspelt name fails here, not at the first subject's scaling)."""
    from roofing_pipeline.model.definition import load_model_definition
    from roofing_pipeline.model.markerset_io import markerset_path

    try:
        markerset_path(markerset, load_model_definition(model))
    except RoofingError as exc:
        raise ConfigError(f"{path}: [session] {exc}") from None


def _file(base: Path, value: str, where: str, path: Path) -> Path:
    resolved = (base / value).resolve()
    if not resolved.exists():
        raise ConfigError(f"{path}: {where} names {value!r}, which does not exist")
    return resolved


def _inherited(raw: dict, key: str, inherited: str | None) -> str | None:
    """`lab_up` / `units` of a table, else the one it inherits (lab_up in capitals)."""
    if key not in raw:
        return inherited
    # the schema has checked it: lab_up_setting only spells it as the rest of the code does
    return lab_up_setting(raw[key], where=key) if key == "lab_up" else raw[key]


def _trial(raw: dict, where: str, base: Path, path: Path, outer: dict) -> TrialConfig:
    calibration = raw.get("calibration")
    return TrialConfig(
        name=raw["name"],
        c3d=_file(base, raw["c3d"], f"{where} c3d", path),
        calibration=_file(base, calibration, f"{where} calibration", path) if calibration else None,
        videos={
            cam: _file(base, v, f"{where} videos.{cam}", path)
            for cam, v in raw.get("videos", {}).items()
        },
        sync_offset_s=float(raw.get("sync_offset_s", 0.0)),
        rate_ratio=float(raw.get("rate_ratio", 1.0)),
        lab_up=_inherited(raw, "lab_up", outer["lab_up"]),
        units=_inherited(raw, "units", outer["units"]),
    )


def _subject(raw: dict, base: Path, path: Path, session: dict) -> SubjectConfig:
    name = raw["name"]
    where = f"[[subjects]] {name!r}"
    own = {key: _inherited(raw, key, session[key]) for key in ("lab_up", "units")}
    trials = tuple(
        _trial(t, f"[[subjects.trials]] {name!r}/{t['name']!r}", base, path, own)
        for t in raw.get("trials", [])
    )
    names = [t.name for t in trials]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise ConfigError(f"{path}: {where} has two trials named {twice[0]!r}")
    mass, window = raw.get("mass_kg"), raw.get("time_range_s")
    return SubjectConfig(
        name=name,
        static=_file(base, raw["static"], f"{where} static", path),
        mass_kg=None if mass is None else float(mass),
        trials=trials,
        time_range_s=(float(window[0]), float(window[1])) if window else None,
        lab_up=own["lab_up"],
        units=own["units"],
    )


def load_settings(path: str | Path) -> PipelineSettings:
    """Settings from a TOML file with [settings.clean|ik|scale|export] tables, as in a
    session file (`roofing-pipeline settings` prints every default in that form)."""
    path = Path(path).resolve()
    if not path.is_file():
        raise ConfigError(f"{path}: settings file not found")
    raw = tomllib.read_toml(path, ConfigError)
    for table in raw:
        if table != "settings":
            raise ConfigError(f"{path}: unknown table [{table}] (a settings file holds "
                              "[settings.clean|ik|scale|export] tables)")  # fmt: skip
    check_settings_tables(raw.get("settings", {}), path, SETTINGS_OWNERS)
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
            value, rule = getattr(cls(), f.name), rule_of(f).describe()
            if value is None:
                lines.append(f"# {f.name} = (unset by default; {rule})")
            else:
                lines.append(f"{f.name} = {_toml_value(value)}  # {rule}")
    return "\n".join(lines) + "\n"


def _toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f'"{value}"'
    return repr(value)


def _check_split(split: dict[str, tuple[str, ...]], names: list[str], path: Path) -> None:
    """ConfigError for a split naming an unknown subject, or one subject twice: a subject
    in two parts would be trained on and judged on (its frames leak across the split)."""
    part_of: dict[str, str] = {}
    for part, members in split.items():
        for m in members:
            if m not in names:
                raise ConfigError(f"{path}: [split] {part} names unknown subject {m!r}")
            if m in part_of:
                where = "twice" if part_of[m] == part else f"and in {part_of[m]}"
                raise ConfigError(
                    f"{path}: [split] {part} names subject {m!r} {where}: a subject belongs "
                    "to one part (its frames would be trained on and judged on)"
                )
            part_of[m] = part


def load_session(path: str | Path) -> SessionConfig:
    """Read and check a session file: its schema (config.schema), then that every file it
    names exists, names are not repeated, and the split names its subjects."""
    path = Path(path).resolve()
    if not path.is_file():
        raise ConfigError(f"{path}: session file not found")
    raw = tomllib.read_toml(path, ConfigError)
    check_document(raw, path, SETTINGS_OWNERS)
    session = raw.get("session", {})
    inherited = {key: _inherited(session, key, None) for key in ("lab_up", "units")}
    subjects = tuple(_subject(s, path.parent, path, inherited) for s in raw.get("subjects", []))
    if not subjects:
        raise ConfigError(f"{path}: no [[subjects]]")
    names = [s.name for s in subjects]
    if len(set(names)) != len(names):
        raise ConfigError(f"{path}: duplicate subject names in {names}")
    split = {k: tuple(v) for k, v in raw.get("split", {"train": names}).items()}
    _check_split(split, names, path)
    model = _model(session.get("model", DEFAULT_MODEL), path)
    markerset = _markerset(session.get("markerset"), path)
    _check_model(model, markerset, path)
    return SessionConfig(
        name=str(session.get("name", path.stem)),
        path=path,
        model=model,
        markerset=markerset,
        subjects=subjects,
        split=split,
        settings=_settings(raw.get("settings", {}), path),
    )
