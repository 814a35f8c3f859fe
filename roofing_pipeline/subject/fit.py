"""The static fit of a scaled model, with its markers placed (OpenSim's MarkerPlacer)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from roofing_pipeline.ik.problem import build_ik_problem
from roofing_pipeline.ik.settings import IKSettings
from roofing_pipeline.markers.trajectories import MarkerTrajectories
from roofing_pipeline.model.definition import ModelDefinition
from roofing_pipeline.model.human import HumanModel
from roofing_pipeline.model.markerset import MarkerSet
from roofing_pipeline.subject.placement import (
    StaticFit,
    fit_static_pose,
    place_markers,
    targets_in_set_order,
)
from roofing_pipeline.subject.records import STATIC_REGULARIZATION_M2_PER_RAD2, ScaleOptions
from roofing_pipeline.subject.static import StaticWindow, mean_pose


@dataclass(frozen=True)
class StaticPlacement:
    """The static fit before placement, the placed marker set, and the fit after it."""

    before: StaticFit
    markerset: MarkerSet
    after: StaticFit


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
) -> StaticPlacement:
    """Static fit on the window's mean pose, marker placement, and the fit after it."""
    problem = build_ik_problem(
        human, markerset, settings, cache_dir=cache_dir, placement_weights=True
    )
    targets = targets_in_set_order(problem, static.labels, mean_pose(static, window))
    source = static.metadata.source_file
    before = fit_static_pose(problem, targets, source=source)
    if not place:
        return StaticPlacement(before, markerset, before)
    placed = place_markers(human, markerset, before, targets)
    problem = build_ik_problem(human, placed, settings, cache_dir=cache_dir, placement_weights=True)
    # From the placement pose: the placed markers fit it, a cold start could miss it.
    after = fit_static_pose(problem, targets, source=source, start=before.pose)
    if markerset.place_unweighted_on_settled_pose:
        placed, after = _place_unweighted(
            human, placed, after, targets, settings, source=source, cache_dir=cache_dir
        )
    return StaticPlacement(before, placed, after)


def _place_unweighted(
    human: HumanModel,
    placed: MarkerSet,
    after: StaticFit,
    targets: np.ndarray,
    settings: IKSettings,
    *,
    source: str,
    cache_dir: Path | None,
) -> tuple[MarkerSet, StaticFit]:
    """The placed markers of placement weight 0 moved onto the settled pose `after`: the first
    solve still felt the other placed markers at their generic guesses, the settled pose does
    not, and these markers take no part in either (the pose stays; the fit is solved again
    from it for their errors)."""
    again = place_markers(human, placed, after, targets)
    moved = tuple(
        new if m.static_weight == 0.0 else m
        for m, new in zip(placed.markers, again.markers, strict=True)
    )
    placed = placed.with_markers(moved)
    problem = build_ik_problem(human, placed, settings, cache_dir=cache_dir, placement_weights=True)
    return placed, fit_static_pose(problem, targets, source=source, start=after.pose)
