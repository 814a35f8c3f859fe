"""The session file's schema: every table, every key, its type and range, checked at load.

One check per key, said the same way: `PATH: unknown key 'modle' in [session]; did you mean
'model'? (known: ...)`, `PATH: [[subjects]] 'S1' mass_kg must be a number > 0, got -70`.
The [settings.*] tables take their keys and rules from the dataclasses that own them
(rules.Rule in each field's metadata), the rules those dataclasses check themselves, so a
value is judged alike from a session file, a --config file, a flag or code. Paths are
checked to exist by the loader (config.session), which builds the records from a document
this module passed. docs/session_file.md is this schema as a table (tests/test_session_schema
checks it).
"""

from __future__ import annotations

import dataclasses
import difflib
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from roofing_pipeline.errors import ConfigError
from roofing_pipeline.markers.lab_frame import LAB_UP_AXES
from roofing_pipeline.markers.units import METRES_PER_UNIT
from roofing_pipeline.names import name_problem
from roofing_pipeline.rules import Rule, rule_of

Check = Callable[[Any], "str | None"]  # None when the value is right, else "must be ..."


def _text(value: Any) -> str | None:
    if isinstance(value, str) and value.strip():
        return None
    return f"must be a text, got {value!r}"


def _axis(value: Any) -> str | None:
    if isinstance(value, str) and value.strip().upper() in LAB_UP_AXES:
        return None
    return f"must be 'Z' or 'Y' (the marker files' up axis), got {value!r}"


def _range(value: Any) -> str | None:
    """[start, end] in seconds, finite, start not after end."""
    numbers = isinstance(value, list) and len(value) == 2
    numbers = numbers and all(
        isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) for v in value
    )
    if not numbers:
        return f"must be [start, end] in seconds, got {value!r}"
    if value[0] > value[1]:
        return f"is reversed: {value!r} (the start must come before the end)"
    return None


def _names(value: Any) -> str | None:
    if not isinstance(value, list):
        return f"must be a list of subject names, got {value!r}"
    for item in value:
        problem = name_problem(item)
        if problem:
            return f"holds {item!r}, which {problem.replace('must be', 'is not')}"
    return None


def _videos(value: Any) -> str | None:
    """{camera name: video path}: cameras name folders and files, so they are names."""
    if not isinstance(value, dict):
        return f'must be a table {{ camera = "video path", ... }}, got {value!r}'
    for camera, video in value.items():
        problem = name_problem(camera)
        if problem:
            return f"camera {camera!r} {problem}"
        if _text(video):
            return f"{camera} must be a video path, got {video!r}"
    return None


UNITS = Rule("choice", choices=tuple(METRES_PER_UNIT), optional=True).problem

# What `roofing-pipeline init` writes for a subject whose files give no mass: a value no run
# accepts, so that the session is not scaled with the model's generic mass by oversight.
MASS_PLACEHOLDER = "FILL IN"
_MASS = Rule("number", above=0).problem


def _mass(value: Any) -> str | None:
    if value == MASS_PLACEHOLDER:
        return (
            f"is still init's placeholder {MASS_PLACEHOLDER!r}: write the subject's mass in kg "
            "(or delete the line to scale with the model's generic mass)"
        )
    return _MASS(value)


@dataclass(frozen=True)
class Key:
    """A key of a table: its check, what it must be (as docs/session_file.md says it) and
    what it means."""

    check: Check
    what: str
    means: str


_AXIS = Key(
    _axis,
    "'Z' or 'Y'",
    "up axis of the marker files (and calibration) below, "
    "the nearest table's winning (default: the file's declaration, else the markers)",
)
_UNITS = Key(UNITS, "'mm', 'cm' or 'm'", "length unit of marker files that do not say (a C3D "
             "without POINT:UNITS), the nearest table's winning")  # fmt: skip
NAME = "a name: letters, digits, '_', '-', '.' (not first, no '..'), at most 64 characters"

# fmt: off
SESSION_KEYS: dict[str, Key] = {
    "name": Key(_text, "text", "the session's name (default: the file's name)"),
    "model": Key(_text, "text", "a shipped model's name or a model folder (default pose2sim)"),
    "markerset": Key(_text, "text", "a shipped marker set's name or a file (default: the "
                     "model's own)"),
    "lab_up": _AXIS,
    "units": _UNITS,
}
SUBJECT_KEYS: dict[str, Key] = {
    "name": Key(name_problem, NAME, "the subject (its folder subjects/<name>/); required"),
    "static": Key(_text, "path", "its static trial (.c3d or .trc); required"),
    "mass_kg": Key(_mass, "a number > 0", "its mass (kg)"),
    "time_range_s": Key(_range, "[start, end], start <= end", "the static window (s, on "
                        "the static's clock; default: the stillest second)"),
    "lab_up": _AXIS,
    "units": _UNITS,
    # an array of tables, checked one by one (TRIAL_KEYS)
    "trials": Key(lambda v: None, "[[subjects.trials]] tables", "its task trials"),
}
TRIAL_KEYS: dict[str, Key] = {
    "name": Key(name_problem, NAME, "the trial (its folder trials/<subject>/<name>/); required"),
    "c3d": Key(_text, "path", "its marker file (.c3d or .trc); required"),
    "calibration": Key(_text, "path", "its cameras (.xcp, .toml, ...)"),
    "videos": Key(_videos, "{ camera = path, ... }, cameras named as names",
                  "one video per camera"),
    "sync_offset_s": Key(Rule("number").problem, "a number", "time of video frame 0 on the "
                         "mocap clock (s; default 0)"),
    "rate_ratio": Key(Rule("number", above=0).problem, "a number > 0", "mocap samples per "
                      "video frame (default 1)"),
    "lab_up": _AXIS,
    "units": _UNITS,
}
# fmt: on
SPLIT_KEYS: dict[str, Key] = {
    part: Key(_names, "a list of subject names", f"the subjects of the {part} part")
    for part in ("train", "val", "test")
}
REQUIRED = {"subjects": ("name", "static"), "trials": ("name", "c3d")}
TABLES = ("session", "split", "subjects", "settings")


def _unknown(path: Path, key: str, known, where: str) -> ConfigError:
    close = difflib.get_close_matches(key, list(known), n=1, cutoff=0.6)
    hint = f"did you mean {close[0]!r}?" if close else f"known: {', '.join(known)}"
    return ConfigError(f"{path}: unknown key {key!r} in {where}; {hint}")


def check_keys(raw: Any, keys: Mapping[str, Key], where: str, path: Path,
               required: tuple[str, ...] = ()) -> None:  # fmt: skip
    """ConfigError (one line naming the file, the table and the key) for a `raw` that is not
    a table, an unknown or missing key, or a value its check refuses."""
    if not isinstance(raw, dict):
        raise ConfigError(f"{path}: {where} must be a table, got {raw!r}")
    for key, value in raw.items():
        if key not in keys:
            raise _unknown(path, key, keys, where)
        problem = keys[key].check(value)
        if problem:
            raise ConfigError(f"{path}: {where} {key} {problem}")
    for key in required:
        if key not in raw:
            raise ConfigError(f"{path}: {where} has no {key!r} (required)")


def _tables(raw: dict, key: str, where: str, path: Path) -> list:
    """An array of tables ([[subjects]], [[subjects.trials]]), [] when absent."""
    value = raw.get(key, [])
    if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
        raise ConfigError(f"{path}: {where} must be [[{key}]] tables, got {value!r}")
    return value


def _label(raw: dict, index: int) -> str:
    """'S1' for a table named S1 (a valid name), #2 (1-based) otherwise."""
    name = raw.get("name")
    return repr(name) if not name_problem(name) else f"#{index + 1}"


def check_settings_tables(raw: Any, path: Path, owners: Mapping[str, type]) -> None:
    """[settings.<table>] tables: known tables, each key a field of its owner, each value
    following the field's rule."""
    tables = {t: Key(lambda v: None, "a table", "") for t in owners}
    check_keys(raw, tables, "[settings]", path)
    for table, values in raw.items():
        check_keys(values, settings_keys(owners[table]), f"[settings.{table}]", path)


def settings_keys(owner: type) -> dict[str, Key]:
    """The keys of a [settings.*] table: the fields of its dataclass, with their rules."""
    return {
        f.name: Key(rule_of(f).problem, rule_of(f).describe(), "")
        for f in dataclasses.fields(owner)
    }


def check_document(raw: dict, path: Path, owners: Mapping[str, type]) -> None:
    """The whole session document against the schema (file existence aside)."""
    for table in raw:
        if table not in TABLES:
            close = difflib.get_close_matches(table, TABLES, n=1, cutoff=0.6)
            hint = f"did you mean [{close[0]}]?" if close else f"known: {', '.join(TABLES)}"
            raise ConfigError(f"{path}: unknown table [{table}]; {hint}")
    check_keys(raw.get("session", {}), SESSION_KEYS, "[session]", path)
    for i, subject in enumerate(_tables(raw, "subjects", "subjects", path)):
        where = f"[[subjects]] {_label(subject, i)}"
        check_keys(subject, SUBJECT_KEYS, where, path, REQUIRED["subjects"])
        for k, trial in enumerate(_tables(subject, "trials", f"{where} trials", path)):
            inner = f"[[subjects.trials]] {_label(subject, i)}/{_label(trial, k)}"
            check_keys(trial, TRIAL_KEYS, inner, path, REQUIRED["trials"])
    check_keys(raw.get("split", {}), SPLIT_KEYS, "[split]", path)
    check_settings_tables(raw.get("settings", {}), path, owners)


def doc_rows(owners: Mapping[str, type]) -> list[str]:
    """The schema as the rows of docs/session_file.md's table ("| table | key | what must
    be | means |"), settings with their defaults."""
    tables = [("[session]", SESSION_KEYS), ("[split]", SPLIT_KEYS),
              ("[[subjects]]", SUBJECT_KEYS), ("[[subjects.trials]]", TRIAL_KEYS)]  # fmt: skip
    rows = [f"| `{t}` | `{k}` | {key.what} | {key.means} |" for t, keys in tables
            for k, key in keys.items()]  # fmt: skip
    for table, owner in owners.items():
        for f in dataclasses.fields(owner):
            default = getattr(owner(), f.name)
            shown = "unset" if default is None else f"`{default!r}`".replace("True", "true")
            shown = shown.replace("False", "false")
            rows.append(f"| `[settings.{table}]` | `{f.name}` | {rule_of(f).describe()} | "
                        f"default {shown} |")  # fmt: skip
    return rows
