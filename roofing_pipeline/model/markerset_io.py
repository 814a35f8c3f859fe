"""Marker-set files: find one by name, read it, write it as commented TOML that reads back
equal (docs/markersets.md)."""

from __future__ import annotations

import json
import re
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from roofing_pipeline import toml_compat as tomllib
from roofing_pipeline.atomic import write_text
from roofing_pipeline.errors import ConfigError, MarkerSetError
from roofing_pipeline.model.markerset import (
    CoordinateTask,
    MarkerDef,
    MarkerSet,
    ScaleMeasurement,
    check_against_model,
)
from roofing_pipeline.resources import resolve_named_file

if TYPE_CHECKING:
    from roofing_pipeline.model.human import HumanModel

_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")
_MARKER_KEYS = frozenset({"name", "body", "offset_m", "weight", "anatomical"})
_OPTIONAL_MARKER_KEYS = frozenset({"placement_weight", "kind", "note"})
_MEASUREMENT_KEYS = frozenset({"name", "segments", "pairs"})
_OPTIONAL_MEASUREMENT_KEYS = frozenset({"axes"})
_TOP_KEYS = frozenset(
    {
        "markerset",
        "markers",
        "measurements",
        "clusters",
        "fallbacks",
        "coordinate_tasks",
        "placement_coordinate_tasks",
    }
)
_TASK_KEYS = frozenset({"coordinate", "weight"})
_HEAD_KEYS = frozenset({"name", "place_unweighted_on_settled_pose"})
_MEASUREMENTS_NOTE = (
    "# Scale measurements: each factor is the mean over its pairs of (static-trial distance /\n"
    "# model distance in the neutral pose); it scales the listed segments (models/*.toml)."
)


def to_toml(
    markerset: MarkerSet, *, header: str = "", comments: Mapping[str, str] | None = None
) -> str:
    """TOML text of a marker set; `header` and `comments` (marker name -> text) become # lines."""
    comments = comments or {}
    out = [f"# {line}".rstrip() for line in header.splitlines()]
    if out:
        out.append("")
    out += ["[markerset]", f"name = {_str(markerset.name)}"]
    if markerset.place_unweighted_on_settled_pose:
        out.append("place_unweighted_on_settled_pose = true")
    out.append("")
    for m in markerset.markers:
        out += [f"# {line}".rstrip() for line in comments.get(m.name, "").splitlines()]
        out += [
            "[[markers]]",
            f"name = {_str(m.name)}",
            f"body = {_str(m.body)}",
            f"offset_m = [{', '.join(_float(v) for v in m.offset_m)}]",
            f"weight = {_float(m.weight)}",
            f"anatomical = {'true' if m.anatomical else 'false'}",
        ]
        if m.placement_weight is not None:
            out.append(f"placement_weight = {_float(m.placement_weight)}")
        out += [f"kind = {_str(m.kind)}"] if m.kind is not None else []
        out += [f"note = {_str(m.note)}"] if m.note else []
        out += [""]
    out += [_MEASUREMENTS_NOTE] if markerset.measurements else []
    for meas in markerset.measurements:
        pairs = ", ".join(f"[{_str(a)}, {_str(b)}]" for a, b in meas.pairs)
        out += [
            "[[measurements]]",
            f"name = {_str(meas.name)}",
            f"segments = [{', '.join(_str(s) for s in meas.segments)}]",
            f"pairs = [{pairs}]",
        ]
        if meas.axes:
            out.append(f"axes = [{', '.join(_str(a) for a in meas.axes)}]")
        out.append("")
    for table, tasks in (
        ("coordinate_tasks", markerset.ik_tasks),
        ("placement_coordinate_tasks", markerset.placement_tasks),
    ):
        if tasks:
            out.append(
                f"# {table}: OpenSim IKCoordinateTasks (weight per rad^2; no value = default)."
            )
        for task in tasks:
            out += [f"[[{table}]]", f"coordinate = {_str(task.coordinate)}"]
            out.append(f"weight = {_float(task.weight)}")
            out += [f"value = {_float(task.value)}"] if task.value is not None else []
            out.append("")
    out += ["# Rigid clusters (>= 3 markers each) for rigid-body gap filling.", "[clusters]"]
    out += [f"{_key(k)} = [{', '.join(_str(m) for m in v)}]" for k, v in markerset.clusters.items()]
    out += ["", "# segment = segment whose factor it takes without a usable measurement."]
    out += ["[fallbacks]", *(f"{_key(k)} = {_str(v)}" for k, v in markerset.fallbacks.items())]
    return "\n".join(out) + "\n"


def write_markerset(
    markerset: MarkerSet,
    path: str | Path,
    *,
    header: str = "",
    comments: Mapping[str, str] | None = None,
) -> None:
    """Write `markerset` as TOML that load_markerset reads back equal (atomic replace)."""
    text = to_toml(markerset, header=header, comments=comments)
    write_text(path, text)


def _str(value: str) -> str:
    # JSON string escapes are TOML basic-string escapes; TOML also forbids a raw DEL
    return json.dumps(value, ensure_ascii=False).replace("\x7f", "\\u007f")


def _key(value: str) -> str:
    return value if _BARE_KEY.fullmatch(value) else _str(value)


def _float(value: float) -> str:
    # repr round-trips every finite float exactly and is valid TOML ("1e-05", "0.1", "-0.0")
    return repr(float(value))


def parse_markerset(raw: dict[str, Any], path: Path) -> MarkerSet:
    """The MarkerSet of a parsed markerset TOML file (MarkerSetError naming the field)."""

    for key in sorted(set(raw) - _TOP_KEYS):
        raise MarkerSetError(f"{path}: unknown table {key!r}")
    head = raw.get("markerset")
    if not isinstance(head, dict) or "name" not in head or set(head) - _HEAD_KEYS:
        raise MarkerSetError(
            f"{path}: [markerset] must hold name and at most place_unweighted_on_settled_pose"
        )
    settled = head.get("place_unweighted_on_settled_pose", False)
    if not isinstance(settled, bool):
        raise MarkerSetError(
            f"{path}: markerset.place_unweighted_on_settled_pose must be true or false"
        )
    entries = _get(raw, "markers", list, path)
    if not entries:
        raise MarkerSetError(f"{path}: no [[markers]] entries")
    clusters = {
        key: tuple(_strings(members, path, f"clusters.{key}"))
        for key, members in _get(raw, "clusters", dict, path).items()
    }
    fallbacks = {
        key: _string(target, path, f"fallbacks.{key}")
        for key, target in _get(raw, "fallbacks", dict, path).items()
    }
    return MarkerSet(
        ik_tasks=_tasks(_get(raw, "coordinate_tasks", list, path), path, "coordinate_tasks"),
        placement_tasks=_tasks(
            _get(raw, "placement_coordinate_tasks", list, path), path, "placement_coordinate_tasks"
        ),
        name=_string(head["name"], path, "markerset.name"),
        markers=tuple(_marker(e, path, i) for i, e in enumerate(entries)),
        measurements=tuple(
            _measurement(e, path, i) for i, e in enumerate(_get(raw, "measurements", list, path))
        ),
        clusters=clusters,
        fallbacks=fallbacks,
        source=path,
        place_unweighted_on_settled_pose=settled,
    )


def _fields(
    entry: Any, keys: frozenset[str], path: Path, what: str, index: int, optional=frozenset()
) -> str:
    """Label of a [[markers]]/[[measurements]] entry after checking its field names."""
    if not isinstance(entry, dict):
        raise MarkerSetError(f"{path}: {what}s[{index}] is not a table")
    label = f"{what} {entry.get('name', f'#{index}')!r}"
    for key in sorted(set(entry) - keys - optional):
        raise MarkerSetError(f"{path}: {label}: unknown field {key!r}")
    for key in sorted(keys - set(entry)):
        raise MarkerSetError(f"{path}: {label}: missing field {key!r}")
    return label


def _marker(entry: Any, path: Path, index: int) -> MarkerDef:

    label = _fields(entry, _MARKER_KEYS, path, "marker", index, _OPTIONAL_MARKER_KEYS)
    offset = entry["offset_m"]
    if not isinstance(offset, list) or len(offset) != 3:
        raise MarkerSetError(f"{path}: {label}: offset_m must be [x, y, z] in metres")
    if not isinstance(entry["anatomical"], bool):
        raise MarkerSetError(f"{path}: {label}: anatomical must be true or false")
    x, y, z = (_number(v, path, f"{label}: offset_m") for v in offset)
    return MarkerDef(
        name=_string(entry["name"], path, f"markers[{index}].name"),
        body=_string(entry["body"], path, f"{label}: body"),
        offset_m=(x, y, z),
        weight=_number(entry["weight"], path, f"{label}: weight"),
        anatomical=entry["anatomical"],
        placement_weight=(
            _number(entry["placement_weight"], path, f"{label}: placement_weight")
            if "placement_weight" in entry
            else None
        ),
        kind=_string(entry["kind"], path, f"{label}: kind") if "kind" in entry else None,
        note=_string(entry["note"], path, f"{label}: note") if "note" in entry else "",
    )


def _tasks(entries: list, path: Path, what: str) -> tuple[CoordinateTask, ...]:

    out = []
    for index, entry in enumerate(entries):
        label = _fields(entry, _TASK_KEYS, path, what.rstrip("s"), index, frozenset({"value"}))
        out.append(
            CoordinateTask(
                coordinate=_string(entry["coordinate"], path, f"{label}: coordinate"),
                weight=_number(entry["weight"], path, f"{label}: weight"),
                value=_number(entry["value"], path, f"{label}: value")
                if "value" in entry
                else None,
            )
        )
    return tuple(out)


def _measurement(entry: Any, path: Path, index: int) -> ScaleMeasurement:

    label = _fields(
        entry, _MEASUREMENT_KEYS, path, "measurement", index, _OPTIONAL_MEASUREMENT_KEYS
    )
    if not isinstance(entry["pairs"], list):
        raise MarkerSetError(f"{path}: {label}: pairs must be a list of [marker, marker]")
    pairs = []
    for pair in entry["pairs"]:
        names = _strings(pair, path, f"{label}: pairs")
        if len(names) != 2:
            raise MarkerSetError(f"{path}: {label}: each pair must name exactly two markers")
        pairs.append((names[0], names[1]))
    return ScaleMeasurement(
        name=_string(entry["name"], path, f"measurements[{index}].name"),
        segments=tuple(_strings(entry["segments"], path, f"{label}: segments")),
        pairs=tuple(pairs),
        axes=tuple(_strings(entry["axes"], path, f"{label}: axes")) if "axes" in entry else (),
    )


def _get(raw: dict[str, Any], key: str, kind: type, path: Path) -> Any:
    value = raw.get(key, kind())
    if not isinstance(value, kind):
        form = f"[[{key}]] entries" if kind is list else f"a [{key}] table"
        raise MarkerSetError(f"{path}: {key} must be {form}")
    return value


def _string(value: Any, path: Path, what: str) -> str:
    if not isinstance(value, str) or not value:
        raise MarkerSetError(f"{path}: {what} must be a non-empty string")
    return value


def _strings(value: Any, path: Path, what: str) -> list[str]:
    if not isinstance(value, list):
        raise MarkerSetError(f"{path}: {what} must be a list of strings")
    return [_string(v, path, what) for v in value]


def _number(value: Any, path: Path, what: str) -> float:
    # bool is an int subclass in Python: `true` must not pass as 1.0
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise MarkerSetError(f"{path}: {what} must be a number")
    return float(value)


def load_markerset(name_or_path: str | Path, *, model: HumanModel | None = None) -> MarkerSet:
    """Read a marker set by name (markersets/NAME.toml) or path.

    With `model`, also check that every body exists in it and that measurement and fallback
    segments are segments of its definition (MarkerSetError naming the marker or segment).
    """
    try:
        path = resolve_named_file(name_or_path, folder="markersets")
    except ConfigError as exc:
        raise MarkerSetError(str(exc)) from None
    raw = tomllib.read_toml(path, MarkerSetError)
    markerset = parse_markerset(raw, path)
    if model is not None:
        check_against_model(markerset, model)
    return markerset


def markerset_path(name_or_path: str | Path | None, definition) -> Path:
    """The file of `--markerset` for a model definition: a path, a set of the model's folder
    (markersets/NAME.toml), a shipped set (markersets/NAME.toml), or (None) the model's own
    default set."""
    if name_or_path is None:
        if definition.default_markerset is None:
            raise MarkerSetError(
                f"model {definition.name} has no default marker set: give --markerset"
            )
        return definition.folder / definition.default_markerset
    own = definition.markerset_path(str(name_or_path))
    if own is not None:
        return own
    try:
        return resolve_named_file(name_or_path, folder="markersets")
    except ConfigError as exc:
        raise MarkerSetError(str(exc)) from None


def markerset_for(name_or_path: str | Path | None, model: HumanModel) -> MarkerSet:
    """The marker set of `--markerset` for `model` (see markerset_path), checked against it."""
    return load_markerset(markerset_path(name_or_path, model.definition), model=model)
