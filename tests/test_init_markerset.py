"""init tells the marker set from the statics' labels: the set of the model's (or the shipped
ones) that holds the largest share of its markers among them, the model's own on a tie, said
in a note; a capture that fits none is said to, and --markerset overrides."""

from __future__ import annotations

from capture_folders import write_trial_c3d, write_xcp_rig

from roofing_pipeline.cli import main
from roofing_pipeline.model.markerset_io import load_markerset
from roofing_pipeline.resources import data_dir
from roofing_pipeline.toml_compat import loads

POSE2SIM_OWN = data_dir("models") / "pose2sim" / "markerset.toml"


def _names(name_or_path) -> tuple[str, ...]:
    return tuple(m.name for m in load_markerset(name_or_path).markers)


def _plain(folder, labels):
    """A plain capture folder: a static and a task trial with `labels`, one calibration."""
    write_xcp_rig(folder / "calibration.xcp")
    write_trial_c3d(folder / "static.c3d", labels=labels)
    write_trial_c3d(folder / "walk.c3d", labels=labels, sway_mm=100.0, seed=1)
    return folder


def _init(capsys, folder, *more):
    code = main(["init", str(folder), *more])
    out = capsys.readouterr().out
    written = loads((folder / "session.toml").read_text())["session"]
    return code, out, written


def test_plug_in_gait_labels_choose_plug_in_gait(tmp_path, capsys):
    labels = _names("plug_in_gait")
    code, out, session = _init(capsys, _plain(tmp_path / "lab", labels))
    assert code == 0 and session["markerset"] == "plug_in_gait"
    assert f"choice: marker set: set plug_in_gait: {len(labels)} of its {len(labels)}" in out


def test_the_models_own_labels_keep_the_default(tmp_path, capsys):
    labels = _names(POSE2SIM_OWN)
    code, out, session = _init(capsys, _plain(tmp_path / "lab", labels))
    assert code == 0 and "markerset" not in session  # the model's own: the default
    assert "choice: marker set: the model's own set pose2sim" in out


def test_labels_that_fit_no_set_are_said_and_nothing_is_written(tmp_path, capsys):
    code, out, session = _init(capsys, _plain(tmp_path / "lab", ("LASI", "RASI", "LKNE")))
    assert code == 0 and "markerset" not in session
    (line,) = [x for x in out.splitlines() if "no marker set of model pose2sim" in x]
    assert line.strip().startswith("missing:") and "give --markerset" in line


def test_markerset_flag_overrides_the_labels(tmp_path, capsys):
    folder = _plain(tmp_path / "lab", _names("plug_in_gait"))
    code, out, session = _init(capsys, folder, "--markerset", "hamner2010")
    assert code == 0 and session["markerset"] == "hamner2010"
    assert "marker set:" not in out


def test_a_urdf_model_chooses_among_the_shipped_sets(tmp_path, capsys):
    labels = _names("hamner2010")
    code, _, session = _init(capsys, _plain(tmp_path / "lab", labels), "--model", "human36")
    assert code == 0 and session["markerset"] == "hamner2010"


def test_the_real_plug_in_gait_static_chooses_plug_in_gait(real_data, tmp_path, capsys):
    out_file = tmp_path / "session.toml"
    code = main(["init", str(real_data / "pycgm"), "-o", str(out_file)])
    out = capsys.readouterr().out
    assert code == 0 and loads(out_file.read_text())["session"]["markerset"] == "plug_in_gait"
    assert "set plug_in_gait: 39 of its 39 markers in the statics" in out
