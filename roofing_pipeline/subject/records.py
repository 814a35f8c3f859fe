"""The records of a subject's scaling: how to scale, and what the scaling made and measured."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from roofing_pipeline.ik.settings import IKSettings
from roofing_pipeline.model.human import HumanModel
from roofing_pipeline.model.markerset import MarkerSet
from roofing_pipeline.model.scaling import ScaleFactors
from roofing_pipeline.subject.placement import StaticFit
from roofing_pipeline.subject.static import StaticWindow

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
    window: the frames the factors were measured on; placement_window: those of the static
        pose markers were placed on (None: `window`'s).
    fit_before / fit_after: static fit errors before and after marker placement.
    standing_height_m: top of the head to the soles in the standing pose, from the meshes
        (None for models without meshes).
    lab_up: the static file's up axis and where it came from (subject.scale.settled_static).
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
    lab_up: dict = dataclasses.field(default_factory=dict)
    placement_window: StaticWindow | None = None

    @property
    def placement_frames(self) -> StaticWindow:
        return self.window if self.placement_window is None else self.placement_window
