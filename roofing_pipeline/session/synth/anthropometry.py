"""Synthetic subjects with known anthropometry: segment scale factors, mass, marker placement.

Factors scale the generic model segment by segment (roofing_pipeline.model.apply_scale): a
whole-body factor shared by every segment times a per-segment variation, left and right
equal up to `asymmetry`, all within FACTOR_RANGE. Technical (cluster) markers are placed a
few millimetres away from their nominal spot, as a real marker placement would be; anatomical
landmarks sit where the marker set says. Lengths in metres, masses in kilograms.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from roofing_pipeline.model.apply_scale import scale_markerset, scale_urdf
from roofing_pipeline.model.build import build_human_model
from roofing_pipeline.model.definition import ModelDefinition, load_model_definition
from roofing_pipeline.model.human import HumanModel
from roofing_pipeline.model.markerset import MarkerSet

FACTOR_RANGE = (0.85, 1.15)
GLOBAL_RANGE = (0.92, 1.08)
SEGMENT_SD = 0.035  # relative spread of a segment around the whole-body factor
BMI_RANGE_KG_M2 = (21.0, 28.0)
GENERIC_STATURE_M = 1.79  # sole to top of the head of the generic model, standing
MAX_PLACEMENT_M = 0.010  # technical markers land up to this far from their nominal spot
MIN_PLACEMENT_M = 0.002


@dataclass(frozen=True)
class SubjectTruth:
    """What the generator knows about one subject.

    name: "S1", "S2", ...; seed: the seed it was drawn from.
    factors: segment -> true scale factor (dimensionless), every segment of the definition.
    mass_kg: body mass. stature_m: approximate standing height of the scaled model.
    placement_offsets_m: technical marker -> extra offset (3,) in its body frame (m), added
        after scaling the nominal offset; anatomical markers have none.
    """

    name: str
    seed: int
    factors: dict[str, float]
    mass_kg: float
    stature_m: float
    placement_offsets_m: dict[str, tuple[float, float, float]]


def _paired(segment: str) -> str | None:
    if segment[:2] in ("r_", "l_"):
        return ("l_" if segment.startswith("r_") else "r_") + segment[2:]
    return None


def draw_factors(
    rng: np.random.Generator, definition: ModelDefinition, *, asymmetry: float = 0.0
) -> dict[str, float]:
    """Segment factors (see module docstring), rounded to 4 decimals so files hold them exactly.

    asymmetry: largest relative left/right difference (0 = equal sides).
    """
    whole = rng.uniform(*GLOBAL_RANGE)
    factors: dict[str, float] = {}
    for segment in definition.segments:
        pair = _paired(segment)
        if pair in factors:
            value = factors[pair] * (1.0 + rng.uniform(-asymmetry, asymmetry))
        else:
            value = whole * (1.0 + SEGMENT_SD * np.clip(rng.standard_normal(), -2.0, 2.0))
        factors[segment] = float(np.round(np.clip(value, *FACTOR_RANGE), 4))
    return factors


def _placement_offsets(
    rng: np.random.Generator, markerset: MarkerSet
) -> dict[str, tuple[float, float, float]]:
    offsets = {}
    for marker in markerset.markers:
        if marker.anatomical:
            continue
        direction = rng.standard_normal(3)
        direction /= np.linalg.norm(direction)
        length = rng.uniform(MIN_PLACEMENT_M, MAX_PLACEMENT_M)
        offsets[marker.name] = tuple(float(v) for v in np.round(direction * length, 6))
    return offsets


def make_subject(
    seed: int,
    name: str,
    *,
    markerset: MarkerSet | None = None,
    definition: ModelDefinition | None = None,
    asymmetry: float = 0.0,
) -> SubjectTruth:
    """A subject drawn from `seed`: factors, mass from a BMI in BMI_RANGE_KG_M2, placements.

    markerset: the set whose technical markers get placement offsets (default hamner2010).
    """
    from roofing_pipeline.model.markerset_io import load_markerset

    definition = definition or load_model_definition()
    markerset = markerset or load_markerset("hamner2010")
    rng = np.random.default_rng(seed)
    factors = draw_factors(rng, definition, asymmetry=asymmetry)
    legs = np.mean([factors[s] for s in ("r_thigh", "r_shank", "l_thigh", "l_shank")])
    upper = np.mean([factors[s] for s in ("pelvis", "torso", "head")])
    stature_m = GENERIC_STATURE_M * float(0.5 * (legs + upper))
    mass_kg = float(np.round(rng.uniform(*BMI_RANGE_KG_M2) * stature_m**2, 1))
    return SubjectTruth(
        name=name,
        seed=int(seed),
        factors=factors,
        mass_kg=mass_kg,
        stature_m=float(np.round(stature_m, 4)),
        placement_offsets_m=_placement_offsets(rng, markerset),
    )


def true_urdf_xml(subject: SubjectTruth, definition: ModelDefinition | None = None) -> str:
    """The URDF text of the generic model scaled by the subject's factors and mass."""
    definition = definition or load_model_definition()
    return scale_urdf(definition.urdf_path(), definition, subject.factors, mass_kg=subject.mass_kg)


def true_model(
    subject: SubjectTruth,
    *,
    definition: ModelDefinition | None = None,
    urdf_path: str | Path | None = None,
) -> HumanModel:
    """The subject's true model; `urdf_path` names where its URDF is (or will be) written."""
    definition = definition or load_model_definition()
    path = Path(urdf_path) if urdf_path is not None else definition.urdf_path()
    xml = true_urdf_xml(subject, definition)
    return build_human_model(definition, urdf_path=path, urdf_xml=xml)


def true_markerset(
    subject: SubjectTruth, markerset: MarkerSet, definition: ModelDefinition | None = None
) -> MarkerSet:
    """The markers as placed on this subject: scaled nominal offsets + placement offsets."""
    definition = definition or load_model_definition()
    scaled = scale_markerset(markerset, definition, subject.factors)
    markers = []
    for marker in scaled.markers:
        extra = subject.placement_offsets_m.get(marker.name, (0.0, 0.0, 0.0))
        offset = tuple(float(a + b) for a, b in zip(marker.offset_m, extra, strict=True))
        markers.append(dataclasses.replace(marker, offset_m=offset))
    return scaled.with_markers(markers)
