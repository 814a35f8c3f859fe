"""OpenSim documents read as OpenSim 4.6 reads them: the shared files as they are (Gait2354's
version-20302 marker set and scale setup, its version-30000 IK setup), bare roots, an OpenSim
2.x IKTool, tasks in a file of their own. Each is checked against what OpenSim itself reads
in the same file (scripts/opensim_oracle.py, op "read")."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from conftest import SHARED

from roofing_pipeline.errors import ModelError
from roofing_pipeline.osim.document import read_marker_file, read_osim
from roofing_pipeline.osim.setups import read_ik_setup, read_scale_setup
from roofing_pipeline.osim.xmldoc import DocumentNote, parse_document

GAIT = SHARED / "opensim" / "gait2354"
SCALE, IK, MARKERS = (
    GAIT / "subject01_Setup_Scale.xml",
    GAIT / "subject01_Setup_IK.xml",
    GAIT / "gait2354_Scale_MarkerSet.xml",
)
MODEL = GAIT / "gait2354_simbody.osim"


def _bare(source: Path, out: Path) -> Path:
    """`source` without its <OpenSimDocument> wrapper, as older OpenSim GUIs save setups."""
    ET.ElementTree(ET.parse(source).getroot()[0]).write(out, encoding="UTF-8", xml_declaration=True)
    return out


def _marker_tasks(theirs: dict) -> dict[str, float]:
    return {n: t[2] for n, t in theirs.items() if t[0] == "IKMarkerTask" and t[1]}


def _check_scale(ours, theirs: dict, folder: Path) -> None:
    assert ours.mass_kg == theirs["mass"]
    assert ours.model_file == (folder / theirs["model_file"]).resolve()
    assert ours.marker_set_file == (folder / theirs["marker_set_file"]).resolve()
    scaler, placer = theirs["scaler"], theirs["placer"]
    assert ours.scaler_window.name == scaler["marker_file"]
    assert ours.scaler_window.time_range_s == tuple(scaler["time_range"])
    assert ours.placer_window.name == placer["marker_file"]
    assert ours.placer_window.time_range_s == tuple(placer["time_range"])
    assert list(ours.scaling_order) == scaler["order"]
    assert ours.preserve_mass_distribution == scaler["preserve_mass"]
    applied = {k: v for k, v in scaler["measurements"].items() if v["apply"]}
    assert [m.name for m in ours.measurements] == list(applied)
    for m in ours.measurements:
        assert [list(p) for p in m.pairs] == applied[m.name]["pairs"]
        assert {b.body: b.axes for b in m.bodies} == applied[m.name]["bodies"]
    manual = {k: tuple(v[1:]) for k, v in scaler["manual"].items() if v[0]}
    assert ours.manual_scales == manual
    assert ours.placer.marker_weights == _marker_tasks(placer["tasks"])
    coordinates = {n: t for n, t in placer["tasks"].items() if t[0] == "IKCoordinateTask" and t[1]}
    assert {t.coordinate: t.weight for t in ours.placer.coordinate_tasks} == {
        n: t[2] for n, t in coordinates.items()
    }


def _check_ik(ours, theirs: dict, folder: Path) -> None:
    assert ours.model_file == (folder / theirs["model_file"]).resolve()
    assert ours.window.name == theirs["marker_file"]
    assert ours.window.marker_file == (folder / theirs["marker_file"]).resolve()
    assert ours.window.time_range_s == tuple(theirs["time_range"])
    assert ours.constraint_weight == theirs["constraint_weight"]
    assert ours.accuracy == theirs["accuracy"]
    assert ours.tasks.marker_weights == _marker_tasks(theirs["tasks"])
    coordinates = {
        n: (t[2], t[4] if t[3] == 1 else None)  # value_type 1: manual_value
        for n, t in theirs["tasks"].items()
        if t[0] == "IKCoordinateTask" and t[1] and t[2] > 0
    }
    assert {t.coordinate: (t.weight, t.value) for t in ours.tasks.coordinate_tasks} == coordinates


def _check_markers(ours, theirs: dict) -> None:
    assert [m.name for m in ours] == list(theirs)
    for m in ours:
        assert theirs[m.name]["frame"] in (m.body, f"/bodyset/{m.body}")
        np.testing.assert_allclose(m.location_m, theirs[m.name]["location"], atol=1e-12)
        assert m.fixed == theirs[m.name]["fixed"]


def test_gait2354_files_as_shipped_read_as_opensim_reads_them(opensim) -> None:
    """Version 20302 (marker set, scale setup) and 30000 (IK setup), each noted once."""
    requests = [
        {"op": "read", "kind": "scale", "file": str(SCALE)},
        {"op": "read", "kind": "ik", "file": str(IK)},
        {"op": "read", "kind": "markerset", "file": str(MARKERS)},
    ]
    scale, ik, markers = opensim(requests)
    with pytest.warns(DocumentNote, match="version 20302 \\(OpenSim 2.x layout\\)"):
        ours_scale = read_scale_setup(SCALE, note=True)
    with pytest.warns(DocumentNote, match="version 30000"):
        ours_ik = read_ik_setup(IK, note=True)
    _check_scale(ours_scale, scale, GAIT)
    _check_ik(ours_ik, ik, GAIT)
    assert ours_ik.constraint_weight == 20.0 and ours_ik.window.time_range_s == (0.4, 1.6)
    _check_markers(read_marker_file(MARKERS, read_osim(MODEL)), markers)


def test_bare_roots_read_alike_and_as_opensim_reads_them(tmp_path, opensim) -> None:
    """A bare <ScaleTool>, <InverseKinematicsTool> and <MarkerSet> (OpenSim reads them) and a
    bare <Model> (read here; OpenSim 4.6 itself fails on a bare version-4 Model)."""
    for source in (SCALE, IK, MARKERS, MODEL):
        (tmp_path / source.name).write_bytes(source.read_bytes())  # relative names resolve
    bare = {p.name: _bare(p, tmp_path / f"bare_{p.name}") for p in (SCALE, IK, MARKERS, MODEL)}
    scale, ik, markers = opensim([
        {"op": "read", "kind": "scale", "file": str(bare[SCALE.name])},
        {"op": "read", "kind": "ik", "file": str(bare[IK.name])},
        {"op": "read", "kind": "markerset", "file": str(bare[MARKERS.name])},
    ])  # fmt: skip
    with pytest.warns(DocumentNote, match="bare <ScaleTool> root"):
        ours_scale = read_scale_setup(bare[SCALE.name], note=True)
    _check_scale(ours_scale, scale, tmp_path)
    _check_ik(read_ik_setup(bare[IK.name]), ik, tmp_path)
    model = read_osim(bare[MODEL.name])
    wrapped = read_osim(MODEL)
    assert model.version == 40000 and [j.name for j in model.joints] == [
        j.name for j in wrapped.joints
    ]
    for a, b in zip(model.joints, wrapped.joints, strict=True):
        np.testing.assert_array_equal(a.parent.p, b.parent.p)
    _check_markers(read_marker_file(bare[MARKERS.name], model), markers)


def test_opensim_2_ik_tool_is_upgraded_as_opensim_upgrades_it(tmp_path, opensim) -> None:
    """An <IKTool> whose IKTrialSet holds the trial: its first trial's marker file, time range
    and output move up, with the constraint weight and accuracy OpenSim gives such files."""
    tool = ET.parse(IK).getroot().find("InverseKinematicsTool")
    old = ET.Element("OpenSimDocument", Version="20201")
    iktool = ET.SubElement(old, "IKTool", name="subject01")
    trial = None
    for child in tool:
        if child.tag in ("model_file", "IKTaskSet"):
            iktool.append(child)
    trials = ET.SubElement(ET.SubElement(iktool, "IKTrialSet"), "objects")
    trial = ET.SubElement(trials, "IKTrial", name="walk1")
    for tag in ("marker_file", "time_range", "output_motion_file"):
        trial.append(tool.find(tag))
    path = tmp_path / "old_ik_setup.xml"
    ET.ElementTree(old).write(path, encoding="UTF-8", xml_declaration=True)
    (theirs,) = opensim([{"op": "read", "kind": "ik", "file": str(path)}])
    ours = read_ik_setup(path)
    _check_ik(ours, theirs, tmp_path)
    assert ours.window.time_range_s == (0.4, 1.6) and ours.window.name == "subject01_walk1.trc"


def test_a_task_set_in_a_file_of_its_own(tmp_path, opensim) -> None:
    """<IKTaskSet file="tasks.xml"/>: OpenSim takes the object from that file, relative to
    the setup's folder."""
    root = ET.parse(IK).getroot()
    tool = root.find("InverseKinematicsTool")
    tasks = tool.find("IKTaskSet")
    tool.remove(tasks)
    (tmp_path / "tasks").mkdir()
    ET.ElementTree(tasks).write(tmp_path / "tasks" / "gait_tasks.xml", encoding="UTF-8")
    ET.SubElement(tool, "IKTaskSet", file="tasks/gait_tasks.xml")
    path = tmp_path / "ik_setup.xml"
    ET.ElementTree(root).write(path, encoding="UTF-8", xml_declaration=True)
    (theirs,) = opensim([{"op": "read", "kind": "ik", "file": str(path)}])
    ours = read_ik_setup(path)
    _check_ik(ours, theirs, tmp_path)
    assert len(ours.tasks.marker_weights) == 31


def test_unreadable_documents_name_the_file(tmp_path) -> None:
    old = tmp_path / "old.xml"
    old.write_text('<OpenSimDocument Version="10905"><ScaleTool/></OpenSimDocument>')
    with pytest.raises(ModelError, match=r"old\.xml: document version 10905 is not supported"):
        read_scale_setup(old)
    with pytest.raises(ModelError, match="holds a <ScaleTool>, not a <InverseKinematicsTool>"):
        read_ik_setup(SCALE)
    missing = tmp_path / "ik.xml"
    missing.write_text(
        '<InverseKinematicsTool><IKTaskSet file="none.xml"/></InverseKinematicsTool>'
    )
    with pytest.raises(ModelError, match=r"none\.xml"):
        parse_document(missing)


def test_constraint_weight_reads_as_opensim_writes_it(tmp_path) -> None:
    for text, value in (("Inf", math.inf), ("infinity", math.inf), ("", math.inf), ("20", 20.0)):
        path = tmp_path / "ik.xml"
        weight = f"<constraint_weight>{text}</constraint_weight>" if text else ""
        path.write_text(f"<InverseKinematicsTool>{weight}</InverseKinematicsTool>")
        assert read_ik_setup(path).constraint_weight == value
