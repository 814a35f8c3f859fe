"""Trials that OpenSim generates, and OpenSim's own scaling and IK of them (tests, benchmarks).

A subject is a copy of a generic model scaled by known factors with OpenSim's ScaleTool
(manual scales); its markers move along a motion by OpenSim's forward kinematics; noise,
soft-tissue artefact and occlusion gaps are added here, seeded. The trials are written twice:
in a VICON lab frame (Z up, what our tools read; v_lab = R_model_lab^T v_ground) and in
OpenSim's ground frame (Y up, what OpenSim's tools read). OpenSim runs in a child process
(scripts/opensim_oracle.py): this module never imports opensim.
"""

from __future__ import annotations

import os
import subprocess
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from opensim_oracle import call

from roofing_pipeline.markers.trajectories import MarkerTrajectories, TrajectoryMetadata
from roofing_pipeline.markers.trc_io import write_trc

R_MODEL_LAB = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])


@dataclass(frozen=True)
class GeneratedTrial:
    """Markers OpenSim placed along a motion (ground frame, m) and the truth behind them.

    coordinates: name -> (F,) the motion (rad or m); joints: name -> (F, 3) child-frame
    origins in ground (joint centres); markers_m: (F, M, 3) in ground, NaN in gaps.
    """

    names: tuple[str, ...]
    markers_m: np.ndarray
    rate_hz: float
    coordinates: dict[str, np.ndarray]
    joints: dict[str, np.ndarray]


def _sub(parent: ET.Element, tag: str, text: str | None = None, **attrs) -> ET.Element:
    element = ET.SubElement(parent, tag, attrs)
    if text is not None:
        element.text = text
    return element


def scale_truth_model(
    generic: Path, out: Path, factors: dict[str, tuple[float, float, float]], *, mass_kg: float
) -> Path:
    """`out`: the generic model scaled by `factors` (body -> sx, sy, sz) by OpenSim's
    ScaleTool (manual scales, mass distribution preserved); markers scaled with their bodies."""
    doc = ET.Element("OpenSimDocument", Version="40000")
    tool = _sub(doc, "ScaleTool", name="truth")
    _sub(tool, "mass", repr(mass_kg))
    maker = _sub(tool, "GenericModelMaker")
    _sub(maker, "model_file", str(Path(generic).resolve()))
    scaler = _sub(tool, "ModelScaler")
    _sub(scaler, "apply", "true")
    _sub(scaler, "scaling_order", "manualScale")
    scale_set = _sub(_sub(scaler, "ScaleSet"), "objects")
    for body, values in factors.items():
        scale = _sub(scale_set, "Scale")
        _sub(scale, "scales", " ".join(repr(float(v)) for v in values))
        _sub(scale, "segment", body)
        _sub(scale, "apply", "true")
    _sub(scaler, "preserve_mass_distribution", "true")
    _sub(scaler, "output_model_file", str(Path(out).resolve()))
    _sub(_sub(tool, "MarkerPlacer"), "apply", "false")
    setup = Path(out).with_suffix(".scale_setup.xml")
    ET.ElementTree(doc).write(setup, encoding="UTF-8", xml_declaration=True)
    call([{"op": "scale", "setup": str(setup)}])
    if not Path(out).is_file():
        raise RuntimeError(f"OpenSim's ScaleTool wrote no {out}")
    return Path(out)


def forward(model: Path, coordinates: dict[str, np.ndarray], *, joints: bool = True) -> dict:
    """OpenSim's markers and joint centres (ground, m) along `coordinates` (name -> (F,)),
    and every coordinate as OpenSim set it ("values": locked, clamped, coupled ones)."""
    result = call(
        [
            {
                "op": "fk",
                "model": str(model),
                "coordinates": {k: np.asarray(v, float).tolist() for k, v in coordinates.items()},
                "markers": True,
                "joints": joints,
                "values": True,
            }
        ]
    )[0]
    markers = {k: np.array(v) for k, v in result["markers"].items()}
    centres = {k: np.array(v["child"]) for k, v in result["joints"].items()}
    values = {k: np.array(v) for k, v in result["values"].items()}
    return {"markers": markers, "joints": centres, "values": values}


def generate(
    model: Path,
    coordinates: dict[str, np.ndarray],
    rate_hz: float,
    names: tuple[str, ...],
    *,
    as_set: bool = False,
) -> GeneratedTrial:
    """The markers `names` of `model` moved along `coordinates` by OpenSim. as_set: the
    truth's coordinates are those OpenSim set (a locked coordinate at its default, a clamped
    one in its range), not those asked for."""
    fk = forward(model, coordinates)
    markers = np.stack([fk["markers"][n] for n in names], axis=1)
    truth = fk["values"] if as_set else dict(coordinates)
    return GeneratedTrial(tuple(names), markers, rate_hz, truth, fk["joints"])


def add_noise(markers_m: np.ndarray, *, sd_m: float, seed: int) -> np.ndarray:
    """Isotropic Gaussian noise, `sd_m` per axis (m)."""
    rng = np.random.default_rng(seed)
    return markers_m + rng.normal(scale=sd_m, size=markers_m.shape)


def add_soft_tissue(
    markers_m: np.ndarray, rate_hz: float, *, amplitude_m: float, seed: int
) -> np.ndarray:
    """Smooth skin-motion offsets: per marker and axis, a sum of two sinusoids of 0.3-2 Hz
    whose amplitudes add to up to `amplitude_m` (m)."""
    rng = np.random.default_rng(seed)
    F, M, _ = markers_m.shape
    t = np.arange(F)[:, None, None] / rate_hz
    out = markers_m.copy()
    for _ in range(2):
        amp = rng.uniform(0.2, 0.5, size=(1, M, 3)) * amplitude_m
        freq = rng.uniform(0.3, 2.0, size=(1, M, 3))
        phase = rng.uniform(0, 2 * np.pi, size=(1, M, 3))
        out = out + amp * np.sin(2 * np.pi * freq * t + phase)
    return out


def add_gaps(
    markers_m: np.ndarray, rate_hz: float, *, n_gaps: int, max_s: float, seed: int
) -> np.ndarray:
    """`n_gaps` occlusions of 0.05-max_s s at seeded markers and times (NaN)."""
    rng = np.random.default_rng(seed)
    out = markers_m.copy()
    F, M, _ = out.shape
    for _ in range(n_gaps):
        length = int(rng.uniform(0.05, max_s) * rate_hz)
        start = int(rng.integers(1, max(2, F - length - 1)))
        out[start : start + length, int(rng.integers(M))] = np.nan
    return out


def write_trcs(
    names: tuple[str, ...],
    markers_ground_m: np.ndarray,
    rate_hz: float,
    lab: Path,
    ground: Path,
    *,
    start_time_s: float = 0.0,
) -> None:
    """The markers as TRC files (mm): `lab` in the VICON frame, `ground` in OpenSim's; the
    first row at start_time_s (s, the Time column)."""
    lab_m = markers_ground_m @ R_MODEL_LAB  # rows: v_lab = R^T v_ground
    for path, values in ((lab, lab_m), (ground, markers_ground_m)):
        trajectories = MarkerTrajectories(
            labels=names,
            positions_m=values,
            rate_hz=rate_hz,
            metadata=TrajectoryMetadata(source_file=str(path)),
            start_time_s=start_time_s,
        )
        write_trc(trajectories, path, units="mm")


def _set_text(root: ET.Element, path: str, text: str) -> None:
    element = root.find(path)
    if element is None:
        parent_path, _, tag = path.rpartition("/")
        element = _sub(root.find(parent_path) if parent_path else root, tag)
    element.text = text


def scale_setup(
    template: Path,
    out: Path,
    *,
    generic: Path,
    static_trc: Path,
    time_range_s: tuple[float, float],
    mass_kg: float,
    placer: bool = True,
) -> Path:
    """`template` (a ScaleTool setup) pointed at these files: writes the scaled model with
    placed markers to out.osim and the scale set to out.scales.xml."""
    tree = ET.parse(template)
    tool = tree.getroot().find("ScaleTool")
    path = out.with_suffix(".scale_setup.xml")

    # ScaleTool reads and writes its files relative to the setup's folder.
    def rel(p: Path) -> str:
        return os.path.relpath(Path(p).resolve(), path.parent.resolve())

    window = f"{time_range_s[0]!r} {time_range_s[1]!r}"
    _set_text(tool, "mass", repr(mass_kg))
    _set_text(tool, "GenericModelMaker/model_file", str(generic.resolve()))
    _set_text(tool, "GenericModelMaker/marker_set_file", "Unassigned")
    for holder in ("ModelScaler", "MarkerPlacer"):
        _set_text(tool, f"{holder}/marker_file", rel(static_trc))
        _set_text(tool, f"{holder}/time_range", window)
    _set_text(tool, "ModelScaler/output_scale_file", rel(out.with_suffix(".scales.xml")))
    _set_text(tool, "ModelScaler/output_model_file", "Unassigned")
    _set_text(tool, "MarkerPlacer/apply", "true" if placer else "false")
    _set_text(tool, "MarkerPlacer/output_model_file", rel(out.with_suffix(".osim")))
    _set_text(tool, "MarkerPlacer/output_motion_file", rel(out.with_suffix(".static.mot")))
    tree.write(path, encoding="UTF-8", xml_declaration=True)
    return path


def ik_setup(
    template: Path,
    out_mot: Path,
    *,
    model: Path,
    trc: Path,
    time_range_s: tuple[float, float],
    accuracy: float | None = None,
) -> Path:
    """`template` (an InverseKinematicsTool setup) on these files; writes `out_mot`.
    accuracy: the solver's, instead of the template's."""
    tree = ET.parse(template)
    tool = tree.getroot().find("InverseKinematicsTool")
    if accuracy is not None:
        _set_text(tool, "accuracy", repr(float(accuracy)))
    _set_text(tool, "model_file", str(model.resolve()))
    _set_text(tool, "marker_file", str(trc.resolve()))
    _set_text(tool, "time_range", f"{time_range_s[0]!r} {time_range_s[1]!r}")
    _set_text(tool, "output_motion_file", str(out_mot.resolve()))
    _set_text(tool, "results_directory", str(out_mot.parent.resolve()))
    _set_text(tool, "report_errors", "false")
    path = out_mot.with_suffix(".ik_setup.xml")
    tree.write(path, encoding="UTF-8", xml_declaration=True)
    return path


def read_scale_file(path: Path) -> dict[str, np.ndarray]:
    """Body -> (sx, sy, sz) of an OpenSim ScaleSet file (ScaleTool's output_scale_file)."""
    root = ET.parse(path).getroot()
    out = {}
    for scale in root.iter("Scale"):
        body = (scale.findtext("segment") or "").strip()
        out[body] = np.array([float(v) for v in (scale.findtext("scales") or "").split()])
    return out


def read_mot(path: Path, rotational: dict[str, bool]) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """(time (F,), name -> (F,) in rad or m) of an OpenSim .mot; `rotational` says which
    columns are angles (converted from degrees when the header says inDegrees=yes)."""
    lines = Path(path).read_text().splitlines()
    end = next(i for i, line in enumerate(lines) if line.strip().lower() == "endheader")
    degrees = any(line.strip().lower() == "indegrees=yes" for line in lines[:end])
    names = lines[end + 1].split("\t")
    data = np.loadtxt(lines[end + 2 :], ndmin=2)
    columns = {n: data[:, k] for k, n in enumerate(names)}
    out = {
        n: np.deg2rad(v) if degrees and rotational.get(n, False) else v
        for n, v in columns.items()
        if n != "time"
    }
    return columns["time"], out


def _ik_tool_setup(
    name: str,
    tasks: ET.Element,
    out_mot: Path,
    *,
    model: Path,
    trc: Path,
    time_range_s: tuple[float, float],
    accuracy: float,
    constraint_weight: float = float("inf"),
) -> Path:
    """Write an InverseKinematicsTool setup with the IKTaskSet `tasks` beside `out_mot`."""
    doc = ET.Element("OpenSimDocument", Version="40000")
    tool = _sub(doc, "InverseKinematicsTool", name=name)
    _sub(tool, "results_directory", str(out_mot.parent.resolve()))
    _sub(tool, "model_file", str(model.resolve()))
    _sub(
        tool,
        "constraint_weight",
        "Inf" if constraint_weight == float("inf") else repr(constraint_weight),
    )
    _sub(tool, "accuracy", repr(accuracy))
    tool.append(tasks)
    _sub(tool, "marker_file", str(trc.resolve()))
    _sub(tool, "coordinate_file", "Unassigned")
    _sub(tool, "time_range", f"{time_range_s[0]!r} {time_range_s[1]!r}")
    _sub(tool, "output_motion_file", str(out_mot.resolve()))
    _sub(tool, "report_errors", "false")
    path = out_mot.with_suffix(".ik_setup.xml")
    ET.ElementTree(doc).write(path, encoding="UTF-8", xml_declaration=True)
    return path


def placer_ik_setup(
    scale_template: Path,
    out_mot: Path,
    *,
    model: Path,
    trc: Path,
    time_range_s: tuple[float, float],
    accuracy: float = 1e-8,
) -> Path:
    """An InverseKinematicsTool setup with the MarkerPlacer's task set of `scale_template`:
    OpenSim's static pose solved to `accuracy` (the MarkerPlacer stops at 1e-4)."""
    tasks = ET.parse(scale_template).getroot().find("ScaleTool/MarkerPlacer/IKTaskSet")
    return _ik_tool_setup(
        "static", tasks, out_mot, model=model, trc=trc, time_range_s=time_range_s,
        accuracy=accuracy,
    )  # fmt: skip


def mean_frame_trc(
    names: tuple[str, ...], markers_ground_m: np.ndarray, rate_hz: float, path: Path
):
    """A two-frame TRC (ground frame) holding the NaN-aware mean pose twice, as the
    MarkerPlacer averages the static frames before it solves."""
    mean = np.nanmean(markers_ground_m, axis=0)
    trajectories = MarkerTrajectories(
        labels=names, positions_m=np.stack([mean, mean]), rate_hz=rate_hz,
        metadata=TrajectoryMetadata(source_file=str(path)),
    )  # fmt: skip
    write_trc(trajectories, path, units="mm")


def with_defaults(model: Path, values: dict[str, float], out: Path) -> Path:
    """A copy of `model` whose coordinates' default values are `values` (rad or m): OpenSim's
    tools start from the default pose, so this starts them from a given pose."""
    tree = ET.parse(model)
    for coordinate in tree.getroot().iter("Coordinate"):
        name = coordinate.get("name")
        if name in values:
            element = coordinate.find("default_value")
            if element is None:
                element = _sub(coordinate, "default_value")
            element.text = repr(float(values[name]))
    tree.write(out, encoding="UTF-8", xml_declaration=True)
    return out


def realistic_motion(
    work: Path, real_data: Path, *, frames: int | None = None, cli: str = "roofing-pipeline"
) -> tuple[dict[str, np.ndarray], float]:
    """A motion of the pose2sim model's coordinates (rad, m) from a real recording: the pycgm
    Plug-in Gait movement trial (120 Hz, 323 frames) solved by our `scale` + `ik`, low-passed
    at 6 Hz. With `frames`, played forth and back until that many frames (continuous)."""
    from scipy.signal import butter, filtfilt

    model = Path(__file__).resolve().parents[1] / "models" / "pose2sim"
    pycgm = Path(real_data) / "pycgm"
    subject, trial = work / "motion_subject", work / "motion_trial"
    if not (trial / "ik.mot").is_file():
        run = [cli, "scale", str(pycgm / "Static_trial.c3d"), "--model", str(model)]
        subprocess.run([*run, "--markerset", "plug_in_gait", "--mass", "85", "-o", str(subject)],
                       check=True, capture_output=True)  # fmt: skip
        trial_run = [cli, "ik", str(pycgm / "Movement_trial.c3d"), "--subject", str(subject)]
        subprocess.run([*trial_run, "-o", str(trial), "--no-progress"], check=True,
                       capture_output=True)  # fmt: skip
    text = (trial / "ik.mot").read_text().splitlines()
    end = next(i for i, line in enumerate(text) if line.strip().lower() == "endheader")
    names = text[end + 1].split("\t")
    data = np.loadtxt(text[end + 2 :], ndmin=2)
    rate = 1.0 / float(np.median(np.diff(data[:, 0])))
    b, a = butter(2, 6.0 / (rate / 2))
    translational = {"pelvis_tx", "pelvis_ty", "pelvis_tz"}
    motion = {}
    for k, name in enumerate(names[1:], start=1):
        if name in translational:
            motion[name] = filtfilt(b, a, data[:, k])
        else:  # continuous first: a turn past 180 deg must not be filtered into a spin
            motion[name] = filtfilt(b, a, np.unwrap(np.deg2rad(data[:, k])))
    if frames is not None:
        length = len(data)
        index = np.arange(frames) % (2 * length - 2)
        index = np.where(index < length, index, 2 * length - 2 - index)
        motion = {k: v[index] for k, v in motion.items()}
    return motion, rate


def model_with_markers(folder: Path, markerset_toml: Path, out: Path) -> Path:
    """A copy of a model folder's .osim whose MarkerSet is one of our marker sets."""
    from roofing_pipeline.model.build import build_human_model
    from roofing_pipeline.model.definition import load_model_definition
    from roofing_pipeline.model.markerset_io import load_markerset
    from roofing_pipeline.osim.document import parse_document
    from roofing_pipeline.subject.osim import write_markers

    definition = load_model_definition(folder)
    markerset = load_markerset(markerset_toml, model=build_human_model(definition))
    document = parse_document(definition.osim_path())
    tree = write_markers(document.tree, document.version, markerset)
    tree.write(out, encoding="UTF-8", xml_declaration=True)
    return out


def ik_setup_with_weights(
    weights: dict[str, float],
    out_mot: Path,
    *,
    model: Path,
    trc: Path,
    time_range_s: tuple[float, float],
    accuracy: float = 1e-8,
    constraint_weight: float = float("inf"),
) -> Path:
    """An InverseKinematicsTool setup whose IKMarkerTasks are `weights` (marker -> weight)."""
    tasks = ET.Element("IKTaskSet")
    objects = _sub(tasks, "objects")
    for name, weight in weights.items():
        task = _sub(objects, "IKMarkerTask", name=name)
        _sub(task, "apply", "true")
        _sub(task, "weight", repr(float(weight)))
    return _ik_tool_setup(
        "ik", tasks, out_mot, model=model, trc=trc, time_range_s=time_range_s,
        accuracy=accuracy, constraint_weight=constraint_weight,
    )  # fmt: skip


def ik_setup_from_markerset(
    markerset_toml: Path,
    out_mot: Path,
    *,
    model: Path,
    trc: Path,
    time_range_s: tuple[float, float],
    accuracy: float = 1e-5,
) -> Path:
    """An InverseKinematicsTool setup whose task set is one of our marker sets' (marker
    weights and coordinate tasks): OpenSim solving with our weights."""
    import tomllib

    raw = tomllib.loads(Path(markerset_toml).read_text())
    tasks = ET.Element("IKTaskSet")
    objects = _sub(tasks, "objects")
    for marker in raw["markers"]:
        task = _sub(objects, "IKMarkerTask", name=marker["name"])
        _sub(task, "apply", "true" if marker["weight"] > 0 else "false")
        _sub(task, "weight", repr(float(marker["weight"])))
    for entry in raw.get("coordinate_tasks", []):
        task = _sub(objects, "IKCoordinateTask", name=entry["coordinate"])
        _sub(task, "apply", "true")
        _sub(task, "weight", repr(float(entry["weight"])))
        manual = "value" in entry
        _sub(task, "value_type", "manual_value" if manual else "default_value")
        _sub(task, "value", repr(float(entry.get("value", 0.0))))
    return _ik_tool_setup(
        "ik", tasks, out_mot, model=model, trc=trc, time_range_s=time_range_s, accuracy=accuracy
    )


def lab_to_ground_trc(source: Path, out: Path) -> tuple[tuple[str, ...], float, int]:
    """A C3D/TRC of ours (lab frame, Z up) as a TRC in OpenSim's ground frame (Y up)."""
    from roofing_pipeline.markers.io import read_markers

    markers = read_markers(source)
    ground = markers.positions_m @ R_MODEL_LAB.T
    trajectories = MarkerTrajectories(
        labels=markers.labels, positions_m=ground, rate_hz=markers.rate_hz,
        metadata=TrajectoryMetadata(source_file=str(out)),
    )  # fmt: skip
    write_trc(trajectories, out, units="mm")
    return markers.labels, markers.rate_hz, markers.n_frames
