"""`import-osim` on bad input: exit code 2, one line naming the file and the element, no
traceback, and nothing written: no output folder, no hidden temporary beside it, an existing
output folder left as it was."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from pathlib import Path

import pytest
from osim_models import MODEL, V3, V4
from osim_xml import linear, model_xml

from roofing_pipeline.cli import main

SHARED_MODEL, MARKERS, SCALE = (
    "Model_Pose2Sim_simple.osim",
    "Markers_LSTM.xml",
    "Scaling_Setup_Pose2Sim_LSTM.xml",
)


def _edited(text: str, old: str, new: str) -> str:
    assert text.count(old) >= 1, old  # the edit must happen for the case to mean anything
    return text.replace(old, new, 1)


def _test_model(folder: Path, name: str, version: int, **joint_changes) -> Path:
    """The test model with joints replaced: joint name -> function(Joint) -> Joint."""
    joints = tuple(joint_changes.get(j.name, lambda j: j)(j) for j in MODEL.joints)
    path = folder / name
    path.write_text(model_xml(dataclasses.replace(MODEL, joints=joints), version, name="bad"))
    return path


def _two_coordinates(joint):
    axes = tuple(
        dataclasses.replace(a, coordinate="hip_adduction_r hip_flexion_r")
        if a.name == "translation3"
        else a
        for a in joint.axes
    )
    return dataclasses.replace(joint, axes=axes)


def _scaled_root(joint):
    axes = tuple(
        dataclasses.replace(a, function=linear(2.0, 0.0)) if a.name == "translation1" else a
        for a in joint.axes
    )
    return dataclasses.replace(joint, axes=axes)


def _case(name: str, inputs: Path, data: Path) -> tuple[list[str], list[str]]:
    """(command arguments before -o, what the message must name) of one bad input."""
    model = data / SHARED_MODEL
    if name == "truncated":
        text = model.read_text(encoding="utf-8")
        path = inputs / "truncated.osim"
        path.write_text(text[: len(text) // 2], encoding="utf-8")
        return [str(path)], [str(path), "line "]
    if name.startswith("version_"):
        version = name.split("_")[1]
        text = _edited(model.read_text(encoding="utf-8"), 'Version="40000"', f'Version="{version}"')
        path = inputs / f"version_{version}.osim"
        path.write_text(text, encoding="utf-8")
        return [str(path)], [str(path), f"document version {version}"]
    if name.startswith("ellipsoid_"):
        version = V4 if name.endswith("v4") else V3
        to_ellipsoid = {"ankle_r": lambda j: dataclasses.replace(j, type="EllipsoidJoint")}
        path = _test_model(inputs, f"{name}.osim", version, **to_ellipsoid)
        return [str(path)], [str(path), "joint ankle_r", "EllipsoidJoint"]
    if name.startswith("two_coordinates_"):
        version = V4 if name.endswith("v4") else V3
        path = _test_model(inputs, f"{name}.osim", version, hip_r=_two_coordinates)
        return [str(path)], [str(path), "joint hip_r translation3", "several coordinates"]
    if name == "marker_on_missing_body":
        text = _edited(
            (data / MARKERS).read_text(encoding="utf-8"),
            "<socket_parent_frame>/bodyset/pelvis</socket_parent_frame>",
            "<socket_parent_frame>/bodyset/no_such_body</socket_parent_frame>",
        )
        path = inputs / "markers.xml"
        path.write_text(text, encoding="utf-8")
        return [str(model), "--markers", str(path)], [
            str(path),
            "marker r.ASIS_study",
            "'no_such_body'",
        ]
    if name == "measurement_with_missing_marker":
        text = _edited(
            (data / SCALE).read_text(encoding="utf-8"),
            "<markers> r_calc_study r_toe_study</markers>",
            "<markers> r_calc_study NO_SUCH_MARKER</markers>",
        )
        path = inputs / "scale_setup.xml"
        path.write_text(text, encoding="utf-8")
        args = [str(model), "--markers", str(data / MARKERS), "--scale-setup", str(path)]
        return args, [str(path), "measurement foot", "'NO_SUCH_MARKER'"]
    if name == "root_not_free":  # found while the folder is being written (its last check)
        path = _test_model(inputs, "root.osim", V4, ground_pelvis=_scaled_root)
        return [str(path)], [str(path), "joint ground_pelvis", "pelvis_tx"]
    if name == "root_with_three_coordinates":  # the keypoint mapping asks for the root first
        path = _test_model(inputs, "pinned.osim", V4, ground_pelvis=_pinned_root)
        return [str(path)], [str(path), "one joint to ground with six coordinates", "ground_pelvis"]
    raise KeyError(name)


def _pinned_root(joint):
    """The root joint with its three translations gone (a pelvis pinned to ground)."""
    keep = {c.name for c in joint.coordinates if c.motion != "translational"}
    return dataclasses.replace(
        joint,
        coordinates=tuple(c for c in joint.coordinates if c.name in keep),
        axes=tuple(
            a if a.coordinate in keep else dataclasses.replace(a, coordinate=None, function=None)
            for a in joint.axes
        ),
    )


CASES = [
    "truncated",
    "version_19999",
    "version_40700",
    "ellipsoid_v4",
    "ellipsoid_v3",
    "two_coordinates_v4",
    "two_coordinates_v3",
    "marker_on_missing_body",
    "measurement_with_missing_marker",
    "root_not_free",
    "root_with_three_coordinates",
]


def _check_message(err: str, expected: list[str]) -> None:
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("roofing-pipeline: error: "), err
    for part in expected:
        assert part in lines[0], (part, lines[0])
    assert "Traceback" not in err and ".tmp" not in err  # never a temporary's name


@pytest.mark.parametrize("case", CASES)
def test_bad_input_is_one_line_and_writes_nothing(case, tmp_path, opensim_data, capsys) -> None:
    inputs = tmp_path / "inputs"
    inputs.mkdir()
    args, expected = _case(case, inputs, opensim_data)
    out = tmp_path / "out" / "model"
    assert main(["import-osim", *args, "-o", str(out)]) == 2
    captured = capsys.readouterr()
    _check_message(captured.err, expected)
    assert not out.exists()
    assert not out.parent.exists() or list(out.parent.iterdir()) == []  # no hidden temporary


@pytest.mark.parametrize("case", ["version_40700", "root_not_free"])
def test_existing_output_folder_is_left_untouched(case, tmp_path, opensim_data, capsys) -> None:
    inputs = tmp_path / "inputs"
    inputs.mkdir()
    args, expected = _case(case, inputs, opensim_data)
    out = tmp_path / "out" / "model"
    (out / "sub").mkdir(parents=True)
    (out / "model.toml").write_text("# the previous import\n")
    (out / "sub" / "notes.txt").write_text("kept\n")
    before = {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()}
    assert main(["import-osim", *args, "-o", str(out)]) == 2
    _check_message(capsys.readouterr().err, expected)
    after = {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file()}
    assert after == before
    assert [p.name for p in out.parent.iterdir()] == ["model"]  # nothing set aside, no temporary


def test_console_script_reports_one_line(tmp_path, opensim_data) -> None:
    """The installed command (a process of its own): exit code 2, one line on stderr."""
    inputs = tmp_path / "inputs"
    inputs.mkdir()
    args, expected = _case("truncated", inputs, opensim_data)
    command = Path(sys.executable).with_name("roofing-pipeline")
    out = tmp_path / "out" / "model"
    done = subprocess.run(
        [str(command), "import-osim", *args, "-o", str(out)],
        capture_output=True,
        text=True,
        check=False,
    )
    assert done.returncode == 2 and done.stdout == ""
    _check_message(done.stderr, expected)
    assert not out.exists()
