"""`import-osim`: turn an OpenSim model, its markers and setups into a model folder.

The folder holds:
- model.osim: the model (wrapped and upgraded as read), with the --markers MarkerSet merged
  in as OpenSim's GenericModelMaker merges it (OpenSim opens it as is);
- model.toml: the definition (keypoints, segments, lab-to-model rotation, IK coordinate tasks,
  the scale setup's defaults), commented, for a person to read and change;
- markerset.toml: the markers with their IK weights (IK setup) and placement weights (scale
  setup's MarkerPlacer), `anatomical` = OpenSim's `fixed`, and the scale measurements;
- the setups as given (scale_setup.xml, ik_setup.xml) and the licence found beside the model.
"""

from __future__ import annotations

import shutil
import warnings
from dataclasses import dataclass
from pathlib import Path

from roofing_pipeline.atomic import atomic_dir
from roofing_pipeline.errors import ModelError
from roofing_pipeline.model.definition import DEFINITION_FILE, load_model_definition
from roofing_pipeline.model.markerset import CoordinateTask, MarkerDef, MarkerSet, ScaleMeasurement
from roofing_pipeline.model.markerset_io import to_toml
from roofing_pipeline.model.osim_tree import build_osim_model, weld_segments
from roofing_pipeline.osim.document import (
    Document,
    MarkerRecord,
    OsimDocument,
    document_from_tree,
    parse_document,
    read_marker_file,
    read_osim,
)
from roofing_pipeline.osim.marker_xml import merged_markers, with_markers
from roofing_pipeline.osim.setups import IKSetup, ScaleSetup, read_ik_setup, read_scale_setup
from roofing_pipeline.osim_import.keypoints import map_keypoints
from roofing_pipeline.osim_import.model_toml import definition_toml

MODEL_OSIM, MARKERSET = "model.osim", "markerset.toml"
LICENCE_NAMES = ("LICENSE", "LICENSE.txt", "LICENCE", "COPYING")


@dataclass(frozen=True)
class ImportResult:
    """What `import_osim` wrote: the folder and a summary for the user."""

    folder: Path
    model: Path
    model_from: str
    markers: Path | None
    markers_from: str
    n_bodies: int
    n_coordinates: int
    n_free: int
    n_markers: int
    n_measurements: int
    missing_keypoints: tuple[str, ...] = ()  # of the 14, those no joint of the model is


def _measurements(
    setup: ScaleSetup | None, doc: OsimDocument, names: set[str]
) -> tuple[tuple[ScaleMeasurement, ...], list[str]]:
    """The setup's measurements on this model; bodies the model lacks are dropped (OpenSim
    ignores them too), markers it lacks are an error."""
    if setup is None:
        return (), []
    bodies = {b.name for b in doc.bodies}
    out, dropped = [], []
    for meas in setup.measurements:
        for a, b in meas.pairs:
            for marker in (a, b):
                if marker not in names:
                    raise ModelError(
                        f"{setup.path}: measurement {meas.name} names marker {marker!r}, "
                        "which the marker set lacks"
                    )
        kept = [bs for bs in meas.bodies if bs.body in bodies]
        dropped += [f"{meas.name}: body {bs.body}" for bs in meas.bodies if bs.body not in bodies]
        if kept:
            out.append(
                ScaleMeasurement(
                    meas.name,
                    tuple(bs.body for bs in kept),
                    meas.pairs,
                    tuple(bs.axes for bs in kept),
                )
            )
    return tuple(out), dropped


def _markerset(
    name: str,
    markers: tuple[MarkerRecord, ...],
    ik: IKSetup | None,
    setup: ScaleSetup | None,
    doc: OsimDocument,
) -> tuple[MarkerSet, list[str]]:
    defs = []
    for m in markers:
        weight = 1.0 if ik is None else ik.tasks.marker_weights.get(m.name, 0.0)
        placement = None if setup is None else setup.placer.marker_weights.get(m.name, 0.0)
        defs.append(
            MarkerDef(
                name=m.name,
                body=m.body,
                offset_m=tuple(float(v) for v in m.location_m),
                weight=weight,
                anatomical=m.fixed,
                placement_weight=placement,
            )
        )
    measurements, dropped = _measurements(setup, doc, {m.name for m in markers})
    ik_tasks = () if ik is None else _tasks(ik.tasks.coordinate_tasks)
    placement_tasks = () if setup is None else _tasks(setup.placer.coordinate_tasks)
    markerset = MarkerSet(name, tuple(defs), measurements, {}, {}, None, ik_tasks, placement_tasks)
    return markerset, dropped


def _tasks(tasks) -> tuple[CoordinateTask, ...]:
    return tuple(CoordinateTask(t.coordinate, t.weight, t.value) for t in tasks)


def _merged_osim(document: Document, records: tuple[MarkerRecord, ...], merged: bool):
    """The model `document` (wrapped and upgraded as read) with `records` as its MarkerSet
    when a marker file was merged in, in the layout of the model's version."""
    return with_markers(document.tree, document.version, records) if merged else document.tree


@dataclass(frozen=True)
class _Sources:
    """The files an import reads: the model and marker file, given or named by a setup."""

    model: Path
    markers: Path | None
    model_from: str
    markers_from: str


def _sources(model_path, markers, setup: ScaleSetup | None, ik: IKSetup | None) -> _Sources:
    """The model: given, else the scale setup's generic model, else the IK setup's (scaled)
    model. The markers: given, else the scale setup's marker set file, which belongs to the
    generic model (OpenSim's GenericModelMaker), not to an IK setup's scaled model."""
    scaled = False
    if model_path is not None:
        model, model_from = Path(model_path), "given"
    elif setup is not None and setup.model_file is not None:
        model, model_from = setup.model_file, f"the model_file of {setup.path.name}"
    elif ik is not None and ik.model_file is not None:
        model, model_from = ik.model_file, f"the model_file of {ik.path.name}"
        scaled = True
    else:
        raise ModelError("import-osim: give MODEL.osim (no setup given names a model_file)")
    if markers is not None:
        return _Sources(model, Path(markers), model_from, "given")
    if setup is not None and setup.marker_set_file is not None and not scaled:
        origin = f"the marker_set_file of {setup.path.name}"
        return _Sources(model, setup.marker_set_file, model_from, origin)
    return _Sources(model, None, model_from, "the model's own")


def import_osim(
    model_path: str | Path | None,
    out_dir: str | Path,
    *,
    markers: str | Path | None = None,
    scale_setup: str | Path | None = None,
    ik_setup: str | Path | None = None,
    name: str | None = None,
) -> ImportResult:
    """Write the model folder `out_dir` (atomically) from an .osim and its files; the model
    and the marker file may come from the setups (see `_sources`). Each file in an older
    layout than OpenSim 4's is named once (osim.xmldoc.DocumentNote)."""
    out_dir = Path(out_dir)
    setup = read_scale_setup(scale_setup, note=True) if scale_setup is not None else None
    ik = read_ik_setup(ik_setup, note=True) if ik_setup is not None else None
    sources = _sources(model_path, markers, setup, ik)
    # parsed once: its records, the marker file's frames and the written copy read it
    parsed = parse_document(sources.model, expect=("Model",), note=True)
    doc = document_from_tree(parsed.tree, parsed.version, sources.model)
    records = doc.markers
    if sources.markers is not None:
        given = read_marker_file(sources.markers, doc, note=True, model=parsed.object)
        records = merged_markers(doc.markers, given)
    if not records:
        raise ModelError(f"{sources.model}: the model has no markers; give --markers FILE")
    name = name or out_dir.name
    markerset, dropped = _markerset(name, records, ik, setup, doc)
    if dropped:
        warnings.warn(
            f"{scale_setup}: {len(dropped)} body scales name bodies the model lacks, ignored as "
            f"OpenSim ignores them ({'; '.join(dropped)})",
            stacklevel=2,
        )
    keypoints = map_keypoints(doc)
    segments = weld_segments(doc)
    text = definition_toml(
        name=name,
        doc=doc,
        keypoints=keypoints,
        segments=segments,
        setup=setup,
        ik=ik,
        sources={
            "model": sources.model, "markers": sources.markers, "scale": scale_setup,
            "ik": ik_setup,
        },
    )  # fmt: skip
    with atomic_dir(out_dir) as tmp:
        _merged_osim(parsed, records, sources.markers is not None).write(
            tmp / MODEL_OSIM, encoding="UTF-8", xml_declaration=True
        )
        (tmp / DEFINITION_FILE).write_text(text, encoding="utf-8")
        header = (
            f"Markers of {(sources.markers or sources.model).name} on {sources.model.name}: "
            "offsets in the body frames (m), weight = IK task weight, placement_weight = "
            "MarkerPlacer task weight, anatomical = OpenSim's fixed."
        )
        (tmp / MARKERSET).write_text(to_toml(markerset, header=header), encoding="utf-8")
        for source, target in ((scale_setup, "scale_setup.xml"), (ik_setup, "ik_setup.xml")):
            if source is not None:
                shutil.copyfile(source, tmp / target)
        for licence in LICENCE_NAMES:
            if (sources.model.parent / licence).is_file():
                shutil.copyfile(sources.model.parent / licence, tmp / licence)
                break
        # The folder must load as it will be used: a model that fails here is never written.
        # The source document first, so that an error names the user's file, not the copy.
        definition = load_model_definition(tmp)
        build_osim_model(definition, document=doc)
        written = build_osim_model(definition, document=read_osim(tmp / MODEL_OSIM))
    return ImportResult(
        folder=out_dir,
        model=sources.model,
        model_from=sources.model_from,
        markers=sources.markers,
        markers_from=sources.markers_from,
        n_bodies=len(doc.bodies),
        n_coordinates=sum(len(j.coordinates) for j in doc.joints),
        n_free=len(written.free_coordinates),
        n_markers=len(records),
        n_measurements=len(markerset.measurements),
        missing_keypoints=definition.missing_keypoints,
    )
