"""The model definition (models/NAME.toml or a model folder's model.toml).

It names the model file (a URDF, or an OpenSim .osim for a folder written by `import-osim`),
the lab-to-model rotation, the segments one scale factor covers, the dataset keypoints the model
has (any of the 14, in their order), and what the IK needs to know of the model (cold-start
stages, coupled coordinates). The format is described in docs/models.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from roofing_pipeline import toml_compat as tomllib
from roofing_pipeline.errors import ConfigError
from roofing_pipeline.resources import data_dir

ERD_PREFIX = "example-robot-data:"
# The model that sessions and commands naming none use, chosen by measurement: its keypoints
# are 5.5 mm from OpenSim's joint centres on OpenSim-made trials, human36's 49 mm
# (scripts/compare_models.py, README). The synthetic generator keeps human36.
DEFAULT_MODEL = "pose2sim"
# The URDF model the synthetic generator poses and the library functions' default (subject
# folders written before model.toml existed are human36 folders).
GENERATOR_MODEL = "human36"
DEFINITION_FILE = "model.toml"
KINDS = ("urdf", "osim")
KEYPOINT_ORDER = (
    "pelvis", "r_hip", "r_knee", "r_ankle", "l_hip", "l_knee", "l_ankle",
    "back", "r_shoulder", "r_elbow", "r_wrist", "l_shoulder", "l_elbow", "l_wrist",
)  # fmt: skip


def keypoint_order_problem(names: tuple[str, ...]) -> str | None:
    """Why `names` is not a subset of KEYPOINT_ORDER in that order, or None if it is.

    A model may lack keypoints (an arm-less model has no shoulders): each one it has keeps
    its place in the training repository's order, so consumers can map it to its slot.
    """
    unknown = [n for n in names if n not in KEYPOINT_ORDER]
    if unknown:
        return f"unknown keypoint {unknown[0]!r} (known: {', '.join(KEYPOINT_ORDER)})"
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        return f"keypoint {twice[0]!r} is listed twice"
    if list(names) != sorted(names, key=KEYPOINT_ORDER.index):
        return f"keypoints must follow the order {', '.join(KEYPOINT_ORDER)}"
    return None


def missing_keypoints(names: tuple[str, ...]) -> tuple[str, ...]:
    """The keypoints of KEYPOINT_ORDER that `names` lacks, in that order."""
    return tuple(n for n in KEYPOINT_ORDER if n not in names)


@dataclass(frozen=True)
class KeypointDef:
    """One dataset keypoint.

    joint: model joint whose centre is the 3D keypoint (an OpenSim joint: its child frame).
    parent_body, child_body: the local rotation is R_parent_child ("world" = model world, Y up).
    hinge: the dataset stores one angle (flexion) for it.
    """

    name: str
    joint: str
    parent_body: str
    child_body: str
    hinge: bool = False


@dataclass(frozen=True)
class SetupWindow:
    """An OpenSim tool setup's time range and the marker file it is for: the default time
    range of a trial of that file name (OpenSim applies a setup's range to its own file).

    marker_file: the bare file name; time_range_s: (start, end) in s on the trial's own time
    base (a TRC's Time column).
    """

    marker_file: str
    time_range_s: tuple[float, float]

    def applies_to(self, trial: str | Path) -> bool:
        return Path(trial).name == self.marker_file


@dataclass(frozen=True)
class ModelDefinition:
    """Everything the pipeline needs to know about the generic model beyond its file.

    kind: "urdf" or "osim". model_file: the URDF or .osim, relative to `source`'s folder (or
        "example-robot-data:<path>").
    R_model_lab: (3, 3) rotation, v_model = R_model_lab @ v_lab (lab Z-up, model Y-up).
    segments: segment name -> bodies it covers (one uniform factor per segment, URDF models;
        for OpenSim models, the bodies that move as one: welded together).
    cold_start_stages: segments solved first on a cold start (cumulative stages).
    coupled: pairs of coordinates pulled towards equal values (sum determined, split not).
    scale: defaults of the `scale` step read from an OpenSim scale setup (mass_kg,
        preserve_mass_distribution, manual factors).
    scaler_window, placer_window, ik_window: the time ranges of the ModelScaler, the
        MarkerPlacer and the IK tool setups, for their marker files (None: none given).
    constraint_weight: the IK setup's constraint_weight, for the record: OpenSim 4.6's IK
        holds coupler constraints exactly whatever its value (tests/test_osim_rajagopal.py),
        as the IK here does.
    """

    name: str
    kind: str
    model_file: str
    root_body: str
    R_model_lab: np.ndarray
    segments: dict[str, tuple[str, ...]]
    keypoints: tuple[KeypointDef, ...]
    source: Path
    cold_start_stages: tuple[tuple[str, ...], ...] = ()
    coupled: tuple[tuple[str, str], ...] = ()
    default_markerset: str | None = None
    scale: dict = field(default_factory=dict)
    scaler_window: SetupWindow | None = None
    placer_window: SetupWindow | None = None
    ik_window: SetupWindow | None = None
    constraint_weight: float = math.inf

    def segment_of_body(self, body: str) -> str:
        """Segment covering a body; ConfigError naming the body if none does."""
        for segment, bodies in self.segments.items():
            if body in bodies:
                return segment
        raise ConfigError(f"{self.source}: body {body!r} belongs to no segment")

    @property
    def folder(self) -> Path:
        return self.source.parent

    def urdf_path(self) -> Path:
        """The URDF file, resolved inside example-robot-data or relative to the definition."""
        if self.model_file.startswith(ERD_PREFIX):
            from roofing_pipeline.model.urdf_location import find_human_urdf

            generic = find_human_urdf()
            suffix = self.model_file[len(ERD_PREFIX) :]
            return generic.parents[2] / suffix
        return (self.folder / self.model_file).resolve()

    def osim_path(self) -> Path:
        """The .osim file of an imported OpenSim model."""
        return (self.folder / self.model_file).resolve()

    def markerset_path(self, name: str) -> Path | None:
        """A marker set of this model folder (markersets/NAME.toml), or None."""
        path = self.folder / "markersets" / f"{name}.toml"
        return path if self.kind == "osim" and path.is_file() else None

    @property
    def keypoint_names(self) -> tuple[str, ...]:
        """The model's keypoints, in KEYPOINT_ORDER (a subset of it)."""
        return tuple(k.name for k in self.keypoints)

    @property
    def missing_keypoints(self) -> tuple[str, ...]:
        """The keypoints of KEYPOINT_ORDER the model lacks (no joint of it is one)."""
        return missing_keypoints(self.keypoint_names)


def resolve_model(name_or_path: str | Path) -> Path:
    """The definition file of `--model`: a model folder, a .toml file, or a shipped name."""
    candidate = Path(name_or_path)
    if candidate.is_dir():
        path = candidate / DEFINITION_FILE
        if not path.is_file():
            raise ConfigError(f"{candidate}: not a model folder (no {DEFINITION_FILE})")
        return path
    if candidate.suffix == ".toml" or candidate.parent != Path("."):
        if not candidate.is_file():
            raise ConfigError(f"{candidate}: model not found")
        return candidate
    models = data_dir("models")
    for path in (models / f"{name_or_path}.toml", models / str(name_or_path) / DEFINITION_FILE):
        if path.is_file():
            return path
    known = sorted(
        {p.stem for p in models.glob("*.toml")}
        | {p.parent.name for p in models.glob(f"*/{DEFINITION_FILE}")}
    )
    raise ConfigError(f"no model named {name_or_path!r} (known: {', '.join(known)})")


def _rotation(value, source: Path) -> np.ndarray:
    R = np.asarray(value, dtype=float)
    if R.shape != (3, 3) or not np.allclose(R @ R.T, np.eye(3), atol=1e-9):
        raise ConfigError(f"{source}: lab_to_model.R_model_lab must be a 3x3 rotation matrix")
    if np.linalg.det(R) < 0:
        raise ConfigError(f"{source}: lab_to_model.R_model_lab is a reflection (det < 0)")
    return R


def _window(table: dict, prefix: str, source: Path) -> SetupWindow | None:
    """`<prefix>_marker_file` and `<prefix>_time_range_s` of a table, both or neither."""
    name, window = table.get(f"{prefix}_marker_file"), table.get(f"{prefix}_time_range_s")
    if name is None and window is None:
        return None
    try:
        a, b = (float(v) for v in window)
    except (TypeError, ValueError):
        raise ConfigError(
            f"{source}: {prefix}_time_range_s must be [start, end] in s, got {window!r}"
        ) from None
    if not isinstance(name, str) or not name or not a <= b:
        raise ConfigError(
            f"{source}: {prefix}_marker_file must name a file and {prefix}_time_range_s "
            f"must have start <= end, got {name!r}, {window!r}"
        )
    return SetupWindow(name, (a, b))


def _constraint_weight(ik: dict, source: Path) -> float:
    value = ik.get("constraint_weight", math.inf)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0:
        raise ConfigError(f"{source}: ik.constraint_weight must be > 0 (inf: exact), got {value!r}")
    return float(value)


def load_model_definition(name_or_path: str | Path = GENERATOR_MODEL) -> ModelDefinition:
    """Read a model definition by name (models/NAME.toml, models/NAME/), folder or path
    (commands and sessions that name no model use DEFAULT_MODEL)."""
    path = resolve_model(name_or_path)
    raw = tomllib.read_toml(path, ConfigError)
    try:
        model = raw["model"]
        kind = model.get("kind", "urdf")
        if kind not in KINDS:
            raise ConfigError(f"{path}: model.kind must be one of {', '.join(KINDS)}")
        keypoints = tuple(
            KeypointDef(
                name=k["name"],
                joint=k["joint"],
                parent_body=k["parent_body"],
                child_body=k["child_body"],
                hinge=bool(k.get("hinge", False)),
            )
            for k in raw["keypoints"]
        )
        ik = raw.get("ik", {})
        definition = ModelDefinition(
            name=model["name"],
            kind=kind,
            model_file=model["osim"] if kind == "osim" else model["urdf"],
            root_body=model["root_body"],
            R_model_lab=_rotation(raw["lab_to_model"]["R_model_lab"], path),
            segments={k: tuple(v) for k, v in raw["segments"].items()},
            keypoints=keypoints,
            source=path,
            cold_start_stages=tuple(tuple(s) for s in ik.get("cold_start_stages", ())),
            coupled=tuple((str(a), str(b)) for a, b in ik.get("coupled", ())),
            default_markerset=model.get("markerset"),
            scale=dict(raw.get("scale", {})),
            scaler_window=_window(raw.get("scale", {}), "scaler", path),
            placer_window=_window(raw.get("scale", {}), "placer", path),
            ik_window=_window(ik, "setup", path),
            constraint_weight=_constraint_weight(ik, path),
        )
    except KeyError as exc:
        raise ConfigError(f"{path}: missing field {exc.args[0]!r}") from None
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{path}: malformed field ({exc})") from None
    problem = keypoint_order_problem(definition.keypoint_names)
    if not keypoints:  # the IK outputs need one frame; import-osim always maps the root
        problem = "none given: a model needs one keypoint at least (the pelvis: its root joint)"
    if problem:
        raise ConfigError(f"{path}: [[keypoints]]: {problem}")
    return definition
