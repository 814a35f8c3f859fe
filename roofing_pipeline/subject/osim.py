"""Scale an imported OpenSim model to a subject: ScaleTool factors, then MarkerPlacer.

The ModelScaler's frames give per-body, per-axis factors (model.osim_scaling), the
MarkerPlacer's frames the static pose, each from its own window (subject.static.choose_window:
--time-range, else the setup's time range on its own static, else the stillest second); the model
document is scaled and read back, so the written .osim and the model the IK uses are the same;
the static pose is solved with the marker set's placement weights and the definition's placement
coordinate tasks, unfixed markers are moved onto it, and the placed markers are written into
the scaled document's MarkerSet.
"""

from __future__ import annotations

import dataclasses
import io
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from roofing_pipeline.errors import ConfigError
from roofing_pipeline.markers.time_range import enclosing_rows, within_rows
from roofing_pipeline.markers.trajectories import MarkerTrajectories
from roofing_pipeline.model.apply_scale import scale_marker_offsets
from roofing_pipeline.model.definition import ModelDefinition
from roofing_pipeline.model.human import HumanModel
from roofing_pipeline.model.markerset import MarkerSet
from roofing_pipeline.model.osim_scaling import (
    BodyFactors,
    measure_body_factors,
    scale_osim_tree,
)
from roofing_pipeline.model.osim_tree import build_osim_model
from roofing_pipeline.osim.document import MarkerRecord, document_from_tree, parse_document
from roofing_pipeline.osim.marker_xml import with_markers
from roofing_pipeline.subject.fit import fit_and_place, static_settings
from roofing_pipeline.subject.records import ScaledSubject, ScaleOptions
from roofing_pipeline.subject.static import check_still, choose_window


def write_markers(tree: ET.ElementTree, version: int, markerset: MarkerSet) -> ET.ElementTree:
    """A copy of the tree with its MarkerSet replaced by `markerset` (OpenSim's layout of
    `version`)."""
    records = (
        MarkerRecord(m.name, m.body, np.asarray(m.offset_m, float), m.anatomical)
        for m in markerset.markers
    )
    return with_markers(tree, version, records)


def with_manual_factors(
    factors: BodyFactors, manual: dict[str, float], definition: ModelDefinition
) -> BodyFactors:
    """The factors with `scale --factor SEGMENT=S` applied: every body of the segment (a key
    of model.toml [segments], or a body) scaled by S on its three axes, source "manual"."""
    if not manual:
        return factors
    scaled, sources = dict(factors.factors), dict(factors.sources)
    for segment, value in manual.items():
        bodies = definition.segments.get(segment, (segment,) if segment in scaled else ())
        if not bodies:
            raise ConfigError(
                f"--factor {segment}={value}: model {definition.name} has no segment or body "
                f"{segment!r}"
            )
        for body in bodies:
            scaled[body], sources[body] = (float(value),) * 3, ("manual",) * 3
    return dataclasses.replace(factors, factors=scaled, sources=sources)


def _text(tree: ET.ElementTree) -> str:
    ET.indent(tree, space="\t")
    buffer = io.BytesIO()
    tree.write(buffer, encoding="UTF-8", xml_declaration=True)
    return buffer.getvalue().decode("utf-8")


def scale_osim_subject(
    static: MarkerTrajectories,
    markerset: MarkerSet,
    options: ScaleOptions,
    generic: HumanModel,
    *,
    cache_dir: Path | None = None,
) -> ScaledSubject:
    """Scale a generic imported OpenSim model to the static trial and place its markers."""
    definition = generic.definition
    path = definition.osim_path()
    document = parse_document(path, expect=("Model",))
    tree, version = document.tree, document.version
    window, placement = (
        choose_window(static, time_range_s=options.time_range_s, setup=s, rule=r, tool=t)
        for s, r, t in (
            (definition.scaler_window, enclosing_rows, "ModelScaler"),
            (definition.placer_window, within_rows, "MarkerPlacer"),
        )
    )
    check_still(static, window)
    in_window = static.slice_frames(window.start, window.stop)
    scale = definition.scale
    manual = {k: tuple(v) for k, v in scale.get("manual", {}).items()}
    factors = measure_body_factors(
        in_window,
        generic,
        markerset,
        manual=manual,
        scaling_order=tuple(scale.get("scaling_order", ("measurements",))),
    )
    factors = with_manual_factors(factors, options.manual_factors, definition)
    mass = options.mass_kg if options.mass_kg is not None else scale.get("mass_kg")
    options = dataclasses.replace(options, mass_kg=mass)
    scaled_tree = scale_osim_tree(
        tree,
        version,
        factors.factors,
        mass_kg=mass,
        preserve_mass_distribution=bool(scale.get("preserve_mass_distribution", True)),
    )
    human = build_osim_model(definition, document=document_from_tree(scaled_tree, version, path))
    settings = static_settings(options, definition)
    fit = fit_and_place(
        human,
        scale_marker_offsets(markerset, lambda body: factors.factors.get(body, 1.0)),
        static,
        placement,
        settings,
        cache_dir=cache_dir,
        place=bool(scale.get("marker_placement", True)),
    )
    text = _text(write_markers(scaled_tree, version, fit.markerset))
    return ScaledSubject(
        human, text, fit.markerset, factors, window, fit.before, fit.after, None, options,
        placement_window=placement,
    )  # fmt: skip
