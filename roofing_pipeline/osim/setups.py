"""Read OpenSim tool setups: the IK tool's and the Scale tool's, as OpenSim 4.6 reads them.

IK setup (InverseKinematicsTool, or an OpenSim 2.x IKTool): IKMarkerTask weights (a marker
without an applied task weighs 0, as OpenSim ignores it), IKCoordinateTasks, the model and
marker files, the time range and the constraint weight. Scale setup (ScaleTool): the subject
mass, the generic model and marker set files (GenericModelMaker), the ModelScaler's
MeasurementSet (marker pairs and the bodies and axes each scales), its manual ScaleSet and
scaling order, preserve_mass_distribution, its marker file and time range, and the
MarkerPlacer's task set, marker file and time range. File names are resolved against the
setup's folder, as OpenSim resolves them. Times are in seconds on the trial's own time base.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

from roofing_pipeline.errors import ModelError
from roofing_pipeline.osim.xmldoc import file_name, parse_document, resolve_file

AXES = "XYZ"


@dataclass(frozen=True)
class IKCoordinateTask:
    """An applied IKCoordinateTask: weight (per rad^2 or m^2), value (None: the default)."""

    coordinate: str
    weight: float
    value: float | None = None


@dataclass(frozen=True)
class TaskSet:
    """Marker weights (applied tasks only) and coordinate tasks of one IKTaskSet."""

    marker_weights: dict[str, float]
    coordinate_tasks: tuple[IKCoordinateTask, ...]


@dataclass(frozen=True)
class BodyScale:
    """A body a measurement scales, along `axes` (a subset of "XYZ")."""

    body: str
    axes: str


@dataclass(frozen=True)
class Measurement:
    name: str
    pairs: tuple[tuple[str, str], ...]
    bodies: tuple[BodyScale, ...]


@dataclass(frozen=True)
class TrialWindow:
    """A tool's time range (s, on its trial's time base) and the marker file it is for.

    marker_file: the file as the setup resolves it (None: unassigned); name: its bare name,
    by which a trial is recognised as the setup's own.
    """

    marker_file: Path | None
    name: str | None
    time_range_s: tuple[float, float] | None


@dataclass(frozen=True)
class IKSetup:
    """What an InverseKinematicsTool setup says.

    constraint_weight: OpenSim's weight of the model's constraints against the marker goal
        (math.inf: enforced exactly, OpenSim's default). accuracy: the solver's (None:
        unstated). model_file: resolved against the setup's folder (None: unassigned).
    """

    path: Path
    tasks: TaskSet
    model_file: Path | None
    window: TrialWindow
    constraint_weight: float
    accuracy: float | None


@dataclass(frozen=True)
class ScaleSetup:
    """What a ScaleTool setup says (lengths in m, mass in kg, times in s).

    manual_scales: body -> (sx, sy, sz) of the ScaleSet; scaling_order: "measurements"
    and/or "manualScale", in order. placer_apply: the setup's MarkerPlacer <apply>.
    model_file, marker_set_file: the GenericModelMaker's, resolved (None: unassigned).
    scaler_window, placer_window: the ModelScaler's and the MarkerPlacer's marker file and
    time range, each its own.
    """

    path: Path
    mass_kg: float | None
    model_file: Path | None
    marker_set_file: Path | None
    measurements: tuple[Measurement, ...]
    manual_scales: dict[str, tuple[float, float, float]]
    scaling_order: tuple[str, ...]
    preserve_mass_distribution: bool
    scaler_window: TrialWindow
    placer_apply: bool
    placer: TaskSet
    placer_window: TrialWindow


def _text(element: ET.Element | None) -> str:
    return "" if element is None or element.text is None else element.text.strip()


def _on(element: ET.Element, *, where: str) -> bool:
    text = _text(element.find("apply")).lower() or "true"
    if text not in ("true", "false"):
        raise ModelError(f"{where}: <apply> must be true or false, got {text!r}")
    return text == "true"


def _number(element: ET.Element, tag: str, default: float, *, where: str) -> float:
    text = _text(element.find(tag))
    try:
        return float(text) if text else default
    except ValueError:
        raise ModelError(f"{where}: <{tag}> must be a number, got {text!r}") from None


def _range(element: ET.Element | None, *, where: str) -> tuple[float, float] | None:
    text = _text(None if element is None else element.find("time_range"))
    if not text:
        return None
    try:
        a, b = (float(v) for v in text.split())
    except ValueError:
        raise ModelError(f"{where}: <time_range> must be two numbers, got {text!r}") from None
    return (a, b)


def _task_set(holder: ET.Element | None, *, where: str) -> TaskSet:
    weights: dict[str, float] = {}
    tasks = []
    if holder is None:
        return TaskSet(weights, ())
    for task in holder.findall("IKTaskSet/objects/*"):
        name = task.get("name", "")
        label = f"{where}: task {name}"
        weight = _number(task, "weight", 0.0, where=label)
        if task.tag == "IKMarkerTask":
            if _on(task, where=label):
                weights[name] = weight
        elif task.tag == "IKCoordinateTask":
            if not _on(task, where=label) or weight <= 0:
                continue
            kind = _text(task.find("value_type")) or "default_value"
            if kind not in ("default_value", "manual_value"):
                raise ModelError(
                    f"{label}: value_type {kind} is not supported (no coordinate file)"
                )
            value = _number(task, "value", 0.0, where=label) if kind == "manual_value" else None
            tasks.append(IKCoordinateTask(name, weight, value))
        else:
            raise ModelError(f"{label}: task type {task.tag} is not supported")
    return TaskSet(weights, tuple(tasks))


def _window(holder: ET.Element | None, folder: Path, *, where: str) -> TrialWindow:
    """The marker file and time range of a tool part (None values where it has none)."""
    if holder is None:
        return TrialWindow(None, None, None)
    text = _text(holder.find("marker_file"))
    return TrialWindow(resolve_file(text, folder), file_name(text), _range(holder, where=where))


def _constraint_weight(tool: ET.Element, *, where: str) -> float:
    """OpenSim's constraint_weight: Infinity (the default, or written inf/Inf/Infinity) or a
    positive number."""
    text = _text(tool.find("constraint_weight")).lower()
    if text in ("", "inf", "infinity", "+inf"):
        return math.inf
    try:
        value = float(text)
    except ValueError:
        raise ModelError(f"{where}: <constraint_weight> must be a number, got {text!r}") from None
    if not value > 0:
        raise ModelError(f"{where}: <constraint_weight> must be positive, got {value!r}")
    return value


def read_ik_setup(path: str | Path, *, note: bool = False) -> IKSetup:
    """An InverseKinematicsTool setup (OpenSimDocument-wrapped or bare, versions 2.x-4.x)."""
    path = Path(path)
    tool = parse_document(path, expect=("InverseKinematicsTool",), note=note).object
    where = str(path)
    accuracy = _text(tool.find("accuracy"))
    return IKSetup(
        path=path,
        tasks=_task_set(tool, where=where),
        model_file=resolve_file(_text(tool.find("model_file")), path.parent),
        window=_window(tool, path.parent, where=where),
        constraint_weight=_constraint_weight(tool, where=where),
        accuracy=_number(tool, "accuracy", 0.0, where=where) if accuracy else None,
    )


def _measurement(element: ET.Element, *, where: str) -> Measurement:
    name = element.get("name", "")
    label = f"{where}: measurement {name}"
    pairs = []
    for pair in element.findall("MarkerPairSet/objects/MarkerPair"):
        markers = _text(pair.find("markers")).split()
        if len(markers) != 2:
            raise ModelError(f"{label}: a marker pair must name two markers, got {markers}")
        pairs.append((markers[0], markers[1]))
    bodies = []
    for scale in element.findall("BodyScaleSet/objects/BodyScale"):
        axes = "".join(_text(scale.find("axes")).upper().split()) or AXES
        if any(a not in AXES for a in axes) or len(set(axes)) != len(axes):
            raise ModelError(f"{label}: body {scale.get('name')}: axes {axes!r} not in X Y Z")
        bodies.append(BodyScale(scale.get("name", ""), "".join(a for a in AXES if a in axes)))
    if not pairs or not bodies:
        raise ModelError(f"{label}: needs at least one marker pair and one body")
    return Measurement(name, tuple(pairs), tuple(bodies))


def _manual(scaler: ET.Element, *, where: str) -> dict[str, tuple[float, float, float]]:
    out = {}
    for scale in scaler.findall("ScaleSet/objects/Scale"):
        body = _text(scale.find("segment")) or scale.get("name", "")
        label = f"{where}: manual scale {body}"
        if not _on(scale, where=label):
            continue
        try:
            sx, sy, sz = (float(v) for v in _text(scale.find("scales")).split())
        except ValueError:
            raise ModelError(f"{label}: <scales> must be three numbers") from None
        out[body] = (sx, sy, sz)
    return out


def read_scale_setup(path: str | Path, *, note: bool = False) -> ScaleSetup:
    """A ScaleTool setup's measurements, manual scales, files and marker placer settings
    (OpenSimDocument-wrapped or bare, versions 2.x-4.x)."""
    path = Path(path)
    tool = parse_document(path, expect=("ScaleTool",), note=note).object
    where, folder = str(path), path.parent
    maker, scaler, placer = (
        tool.find(t) for t in ("GenericModelMaker", "ModelScaler", "MarkerPlacer")
    )
    measurements, manual, order, preserve = (), {}, ("measurements",), True
    if scaler is not None and _on(scaler, where=f"{where}: ModelScaler"):
        measurements = tuple(
            _measurement(m, where=where)
            for m in scaler.findall("MeasurementSet/objects/Measurement")
            if _on(m, where=f"{where}: measurement {m.get('name')}")
        )
        manual = _manual(scaler, where=where)
        order = tuple(_text(scaler.find("scaling_order")).split()) or order
        preserve = _text(scaler.find("preserve_mass_distribution")).lower() != "false"
    mass = _number(tool, "mass", -1.0, where=where)
    return ScaleSetup(
        path=path,
        mass_kg=mass if mass > 0 else None,
        model_file=None if maker is None else resolve_file(_text(maker.find("model_file")), folder),
        marker_set_file=(
            None if maker is None else resolve_file(_text(maker.find("marker_set_file")), folder)
        ),
        measurements=measurements,
        manual_scales=manual,
        scaling_order=order,
        preserve_mass_distribution=preserve,
        scaler_window=_window(scaler, folder, where=f"{where}: ModelScaler"),
        placer_apply=placer is not None and _on(placer, where=f"{where}: MarkerPlacer"),
        placer=_task_set(placer, where=where),
        placer_window=_window(placer, folder, where=f"{where}: MarkerPlacer"),
    )
