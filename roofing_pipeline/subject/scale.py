"""Scale a subject: static window, factors, scaled model, static fit and marker placement.

URDF models here; imported OpenSim models in subject/osim.py (OpenSim's ScaleTool).
"""

from __future__ import annotations

import dataclasses
import warnings
from pathlib import Path

import numpy as np
import pinocchio as pin

from roofing_pipeline.errors import MarkerError
from roofing_pipeline.markers.time_range import enclosing_rows
from roofing_pipeline.markers.trajectories import MarkerTrajectories
from roofing_pipeline.markers.up_axis import settle_up, up_evidence
from roofing_pipeline.model.apply_scale import scale_markerset, scale_urdf
from roofing_pipeline.model.build import build_human_model
from roofing_pipeline.model.definition import load_model_definition
from roofing_pipeline.model.human import HumanModel
from roofing_pipeline.model.markerset import MarkerSet
from roofing_pipeline.model.meshes import load_body_meshes
from roofing_pipeline.model.scaling import measure_scale_factors
from roofing_pipeline.subject.fit import fit_and_place, static_settings
from roofing_pipeline.subject.osim import scale_osim_subject
from roofing_pipeline.subject.records import MODEL_FILES, ScaledSubject, ScaleOptions
from roofing_pipeline.subject.static import check_still, choose_window, find_static_window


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
    generic: HumanModel | None = None,
    subject_dir: Path | None = None,
    cache_dir: Path | None = None,
) -> ScaledSubject:
    """Scale the generic model (default: the default definition's) to the static trial and
    place the marker set on it."""
    options = options or ScaleOptions()
    if not static.valid.any():
        raise MarkerError(f"{static.metadata.source_file}: every marker is missing in every frame")
    generic = generic or build_human_model(load_model_definition())
    static, lab_up = settled_static(static, options)
    if generic.definition.kind == "osim":
        _check_osim_options(options, generic)
        subject = scale_osim_subject(static, markerset, options, generic, cache_dir=cache_dir)
    else:
        subject = _scale_urdf_subject(static, markerset, options, generic, subject_dir, cache_dir)
    return dataclasses.replace(subject, lab_up=lab_up)


def _check_osim_options(options: ScaleOptions, generic: HumanModel) -> None:
    """A warning for the options an OpenSim model's scaling has no use for (it scales as its
    ScaleTool measurements say, sides apart when they are): they do nothing there. The CLI
    refuses them as flags (cli.scale); a session file's settings may serve several models."""
    unused = (
        ("[settings.scale] pooled = false", not options.pooled),
        ("[settings.scale] refine_iterations", options.refine_iterations),
    )
    for what, given in unused:
        if given:
            warnings.warn(
                f"{generic.definition.name}: {what} applies to the built-in URDF models and "
                "is not used: an OpenSim model scales as its ScaleTool measurements say",
                stacklevel=3,
            )


def settled_static(
    static: MarkerTrajectories, options: ScaleOptions
) -> tuple[MarkerTrajectories, dict]:
    """The static on the up axis its standing window tells (markers.up_axis), and the record
    of it for scale_report.json: axis, source (setting, file or data) and the evidence.
    LabUpError when the window contradicts the setting or declaration or cannot tell."""
    window = find_static_window(static, time_range_s=options.time_range_s)
    part = static.positions_m[window.start : window.stop]
    evidence = up_evidence(part, read_up=static.metadata.lab_up)
    static = settle_up(static, evidence, what="static window")
    meta = static.metadata
    return static, {"axis": meta.lab_up, "source": meta.lab_up_source, **evidence.to_dict()}


def _scale_urdf_subject(static, markerset, options, generic, subject_dir, cache_dir):
    """scale_subject for a URDF model: uniform factors per segment."""
    definition = generic.definition
    window = choose_window(
        static, time_range_s=options.time_range_s, setup=None, rule=enclosing_rows, tool=""
    )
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
    fit = fit_and_place(human, scaled_set, static, window, settings, cache_dir=cache_dir)
    height = standing_height_m(human, urdf_xml=xml)
    return ScaledSubject(
        human, xml, fit.markerset, factors, window, fit.before, fit.after, height, options
    )
