"""Scale a subject: static window, factors, scaled model, static fit and marker placement."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from roofing_pipeline.ik.problem import build_ik_problem
from roofing_pipeline.ik.settings import IKSettings
from roofing_pipeline.markers.trajectories import MarkerTrajectories
from roofing_pipeline.model.apply_scale import scale_markerset, scale_urdf
from roofing_pipeline.model.definition import ModelDefinition, load_model_definition
from roofing_pipeline.model.human import HumanModel, build_human_model
from roofing_pipeline.model.markerset import MarkerSet
from roofing_pipeline.model.meshes import load_body_meshes
from roofing_pipeline.model.scaling import ScaleFactors, measure_scale_factors
from roofing_pipeline.subject.placement import (
    StaticFit,
    fit_static_pose,
    place_markers,
    targets_in_set_order,
)
from roofing_pipeline.subject.static import (
    StaticWindow,
    check_still,
    find_static_window,
    mean_pose,
)

MODEL_FILES = {"urdf": "model.urdf", "osim": "model.osim"}

# Static fits keep uncertain coordinates near the standing pose (OpenSim's MarkerPlacer starts
# from the default pose for the same reason): a firmer pull towards 0 than the trial IK's.
STATIC_REGULARIZATION_M2_PER_RAD2 = 1e-4


@dataclass(frozen=True)
class ScaleOptions:
    """How to scale: subject mass (kg, None keeps the generic masses), static time range (s),
    left/right pooled factors, manual factors per segment, fixed-point refinements of pairs
    spanning two segments (0 = OpenSim's single ratio; see model.scaling), IK settings of
    the static fit."""

    mass_kg: float | None = None
    time_range_s: tuple[float, float] | None = None
    pooled: bool = True
    manual_factors: dict[str, float] = dataclasses.field(default_factory=dict)
    refine_iterations: int = 0
    ik: IKSettings = dataclasses.field(default_factory=IKSettings)


@dataclass(frozen=True)
class ScaledSubject:
    """A subject's scaled model and placed marker set, with what the scaling measured.

    model_text: the scaled model file (URDF, or .osim with the placed markers), to be
        written as MODEL_FILES[kind] in the subject folder.
    factors: per segment (URDF models) or per body and axis (OpenSim models, BodyFactors).
    fit_before / fit_after: static fit errors before and after marker placement.
    standing_height_m: top of the head to the soles in the standing pose, from the meshes
        (None for models without meshes).
    """

    human: HumanModel
    model_text: str
    markerset: MarkerSet
    factors: ScaleFactors
    window: StaticWindow
    fit_before: StaticFit
    fit_after: StaticFit
    standing_height_m: float | None
    options: ScaleOptions


def standing_height_m(human: HumanModel, *, urdf_xml: str | None = None) -> float:
    """Vertical extent of the visual meshes in the standing pose (m)."""
    meshes = load_body_meshes(human.urdf_path, urdf_xml=urdf_xml)
    data = human.model.createData()
    pin.framesForwardKinematics(human.model, data, human.neutral_q())
    up = human.definition.R_model_lab[1]  # the model's up axis, in lab coordinates
    heights = []
    for link, parts in meshes.items():
        M = data.oMf[human.body_frame_id(link)]
        for part in parts:
            heights.append((part.vertices_m @ M.rotation.T + M.translation) @ up)
    stacked = np.concatenate(heights)
    return float(stacked.max() - stacked.min())


def scale_subject(
    static: MarkerTrajectories,
    markerset: MarkerSet,
    options: ScaleOptions | None = None,
    *,
    definition: ModelDefinition | None = None,
    subject_dir: Path | None = None,
    cache_dir: Path | None = None,
) -> ScaledSubject:
    """Scale the generic model to the static trial and place the marker set on it."""
    options = options or ScaleOptions()
    definition = definition or load_model_definition()
    if definition.kind == "osim":
        from roofing_pipeline.osim.subject import scale_osim_subject

        return scale_osim_subject(static, markerset, options, definition, cache_dir=cache_dir)
    generic = build_human_model(definition)
    window = find_static_window(static, time_range_s=options.time_range_s)
    check_still(static, window)
    in_window = static.slice_frames(window.start, window.stop)
    factors = measure_scale_factors(
        in_window,
        generic,
        markerset,
        pooled=options.pooled,
        manual=options.manual_factors,
        iterations=options.refine_iterations,
    )
    xml = scale_urdf(generic.urdf_path, definition, factors.factors, mass_kg=options.mass_kg)
    urdf_path = (subject_dir or Path(".")) / MODEL_FILES["urdf"]
    human = build_human_model(definition, urdf_path=urdf_path, urdf_xml=xml)
    scaled_set = scale_markerset(markerset, definition, factors.factors)
    settings = static_settings(options, definition)
    before, placed, after = fit_and_place(
        human, scaled_set, static, window, settings, cache_dir=cache_dir
    )
    height = standing_height_m(human, urdf_xml=xml)
    return ScaledSubject(human, xml, placed, factors, window, before, after, height, options)


def static_settings(options: ScaleOptions, definition: ModelDefinition) -> IKSettings:
    """The IK settings of the static fit: the trial's, with the static regularisation for URDF
    models; OpenSim models keep the trial's, since their placement coordinate tasks do that
    job and OpenSim's MarkerPlacer has no other pull."""
    if definition.kind == "osim":
        return options.ik
    return dataclasses.replace(
        options.ik, regularization_m2_per_rad2=STATIC_REGULARIZATION_M2_PER_RAD2
    )


def fit_and_place(
    human: HumanModel,
    markerset: MarkerSet,
    static: MarkerTrajectories,
    window: StaticWindow,
    settings: IKSettings,
    *,
    cache_dir: Path | None = None,
    place: bool = True,
) -> tuple[StaticFit, MarkerSet, StaticFit]:
    """Static fit on the window's mean pose, marker placement, and the fit after it."""
    problem = build_ik_problem(
        human, markerset, settings, cache_dir=cache_dir, placement_weights=True
    )
    targets = targets_in_set_order(problem, static.labels, mean_pose(static, window))
    source = static.metadata.source_file
    before = fit_static_pose(problem, targets, source=source)
    if not place:
        return before, markerset, before
    placed = place_markers(human, markerset, before, targets)
    problem = build_ik_problem(human, placed, settings, cache_dir=cache_dir, placement_weights=True)
    # From the placement pose: the placed markers fit it, a cold start could miss it.
    return before, placed, fit_static_pose(problem, targets, source=source, start=before.pose)
