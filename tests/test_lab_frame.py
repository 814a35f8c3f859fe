"""The lab's up axis: Y-up marker files (OpenSim TRC) read into the Z-up lab frame, from the
setting, the file's POINT:Y_SCREEN or the markers (tests/test_up_axis.py for the last)."""

from __future__ import annotations

import json

import ezc3d
import h5py
import numpy as np
import pytest

from roofing_pipeline.cameras.projection import project_points
from roofing_pipeline.cameras.synthetic import look_at_camera
from roofing_pipeline.cli import main
from roofing_pipeline.config.session import load_session
from roofing_pipeline.dataset.inputs import cameras_in_lab
from roofing_pipeline.errors import ConfigError
from roofing_pipeline.markers.io import in_file_axes, read_markers, write_markers
from roofing_pipeline.markers.lab_frame import R_LAB_FILE
from roofing_pipeline.markers.trajectories import MarkerTrajectories
from roofing_pipeline.markers.up_axis import up_evidence

Y_UP = R_LAB_FILE["Y"]


def _y_up_copy(markers: MarkerTrajectories) -> MarkerTrajectories:
    """The same trajectories in an OpenSim-style Y-up lab (X forward, Y up, Z right)."""
    return markers.replace(positions_m=markers.positions_m @ Y_UP)


@pytest.fixture(scope="module")
def static_trials(synthetic_session, tmp_path_factory):
    """(Z-up static C3D of the shared session's first subject, its Y-up TRC copy)."""
    static = load_session(synthetic_session.session_toml).subjects[0].static
    folder = tmp_path_factory.mktemp("lab_frame")
    y_up = write_markers(_y_up_copy(read_markers(static)), folder / "static_yup.trc")
    return static, y_up


def test_a_y_up_trc_read_with_lab_up_y_equals_the_z_up_original(static_trials):
    z_file, y_file = static_trials
    original = read_markers(z_file)
    read = read_markers(y_file, lab_up="y")
    assert read.metadata.lab_up == "Y" and read.metadata.lab_up_source == "setting"
    assert np.nanmax(np.abs(read.positions_m - original.positions_m)) < 1e-8
    # The subject stands along the lab's Z once read, along the file's Y before.
    assert up_evidence(read.positions_m, read_up="Y").tilt_y_deg < 10
    as_z = read_markers(y_file)
    assert as_z.metadata.lab_up_source == "default"
    assert up_evidence(as_z.positions_m, read_up="Z").tilt_z_deg > 80
    back = in_file_axes(read)
    assert np.nanmax(np.abs(back.positions_m - as_z.positions_m)) < 1e-12


def test_a_c3d_declaring_y_up_is_rotated_and_a_contradicting_setting_warns(tmp_path):
    c3d = ezc3d.c3d()
    c3d["parameters"]["POINT"]["RATE"]["value"] = [100.0]
    c3d["parameters"]["POINT"]["LABELS"]["value"] = ["HEAD", "TOE"]
    c3d["parameters"]["POINT"]["UNITS"]["value"] = ["mm"]
    c3d.add_parameter("POINT", "X_SCREEN", ["+X"])
    c3d.add_parameter("POINT", "Y_SCREEN", ["+Y"])
    points = np.ones((4, 2, 3))
    points[:3, 0, :] = np.array([100.0, 1700.0, -50.0])[:, None]  # a head 1.7 m up Y
    points[:3, 1, :] = np.array([200.0, 20.0, -50.0])[:, None]
    c3d["data"]["points"] = points
    path = tmp_path / "yup.c3d"
    c3d.write(str(path))
    markers = read_markers(path)
    assert markers.metadata.declared_up == "Y" and markers.metadata.lab_up_source == "file"
    np.testing.assert_allclose(markers.marker("HEAD")[0], [0.1, 0.05, 1.7], atol=1e-6)
    with pytest.warns(UserWarning, match="declares Y up .* lab_up is Z"):
        kept = read_markers(path, lab_up="Z")
    np.testing.assert_allclose(kept.marker("HEAD")[0], [0.1, 1.7, -0.05], atol=1e-6)


def test_session_lab_up_is_inherited_and_overridden(synthetic_session, tmp_path):
    base = synthetic_session.session_toml.parent
    text = synthetic_session.session_toml.read_text()
    # Absolute paths: the shared session folder is not edited.
    for relative in ('"S1/', '"S2/', '"calibration.xcp"'):
        text = text.replace(relative, f'"{base}/{relative[1:]}')
    text = text.replace("[session]", '[session]\nlab_up = "y"', 1)
    # The second subject's first trial says Z: only that trial.
    head, sep, tail = text.partition('name = "S2"')
    tail = tail.replace("[[subjects.trials]]", '[[subjects.trials]]\nlab_up = "Z"', 1)
    path = tmp_path / "session_lab_up.toml"
    path.write_text(head + sep + tail)
    session = load_session(path)
    assert [s.lab_up for s in session.subjects] == ["Y", "Y"]
    assert [t.lab_up for t in session.subjects[0].trials] == ["Y", "Y"]
    assert [t.lab_up for t in session.subjects[1].trials] == ["Z", "Y"]
    path.write_text(text.replace('lab_up = "y"', 'lab_up = "up"'))
    with pytest.raises(ConfigError, match=r"\[session\] lab_up must be 'Z' or 'Y' .*, got 'up'"):
        load_session(path)


def _pelvis_rotation_deg(trial_dir) -> np.ndarray:
    with h5py.File(trial_dir / "ik.h5", "r") as h5:
        names = list(h5["coordinates"].attrs["names"])
        cols = [names.index(n) for n in ("pelvis_rz", "pelvis_rx", "pelvis_ry")]
        attrs = json.loads(h5.attrs["R_lab_file"]), h5.attrs["lab_up"]
        return np.rad2deg(h5["coordinates"][()][:, cols]), attrs


def test_a_y_up_trc_of_a_standing_subject_gives_a_pelvis_near_zero(static_trials, tmp_path):
    _, y_file = static_trials
    subject, trial = tmp_path / "subject", tmp_path / "trial"
    common = ["--markerset", "hamner2010", "--model", "human36"]
    # Read as Z up it would be a subject lying on the floor: refused, nothing written.
    wrong = ["scale", str(y_file), *common, "--lab-up", "Z", "-o", str(tmp_path / "lying")]
    assert main(wrong) == 2 and not (tmp_path / "lying").exists()
    assert main(["scale", str(y_file), *common, "-o", str(subject)]) == 0  # Y from the data
    up = json.loads((subject / "scale_report.json").read_text())["lab_up"]
    assert (up["axis"], up["source"], up["near_y"]) == ("Y", "data", up["frames"])
    assert main(["ik", str(y_file), "--subject", str(subject), "-o", str(trial),
                 "--no-progress"]) == 0  # fmt: skip
    pelvis, (R_lab_file, lab_up) = _pelvis_rotation_deg(trial)
    assert lab_up == "Y (data)"
    np.testing.assert_allclose(R_lab_file, Y_UP)
    # The generator sways the root by 0.3 deg about upright, facing lab X: measured 1.3 deg
    # at most (the same as the Z-up C3D it was made from); read as Z up, -177, -89, -177 deg.
    assert np.abs(pelvis).max() < 3, np.abs(pelvis).max(axis=0)


def test_cameras_of_a_y_up_lab_see_the_rotated_markers_where_they_saw_the_file_s():
    rng = np.random.default_rng(7)
    # A camera calibrated in the Y-up file's axes: 4 m in front at head height, looking at
    # the subject's chest.
    camera = look_at_camera(
        "c",
        center_world_m=np.array([4.0, 1.5, 0.5]),
        up_world=(0.0, 1.0, 0.0),
        target_world_m=np.array([0.0, 1.2, 0.0]),
        image_size_px=(1280, 720),
        f_px=1000.0,
        distortion=np.array([-0.1, 0.02, 0.0, 0.0, 0.0]),
    )
    points_file = rng.uniform([-0.3, 0.0, -0.3], [0.3, 1.8, 0.3], (20, 3))
    (lab_camera,) = cameras_in_lab((camera,), Y_UP)
    seen = project_points(lab_camera, points_file @ Y_UP.T).points_px
    np.testing.assert_allclose(seen, project_points(camera, points_file).points_px, atol=1e-9)
    assert cameras_in_lab((camera,), np.eye(3))[0] is camera


def test_markers_clean_writes_a_y_up_trc_back_in_its_own_axes(static_trials, tmp_path, capsys):
    _, y_file = static_trials
    out = tmp_path / "clean.trc"
    assert main(["markers", "clean", str(y_file), "-o", str(out), "--lab-up", "Y",
                 "--no-lowpass"]) == 0  # fmt: skip
    assert main(["markers", "inspect", str(y_file), "--lab-up", "Y"]) == 0
    assert "lab up axis: Y (setting" in capsys.readouterr().out
    before, after = read_markers(y_file), read_markers(out)  # both as the file's own axes
    both = before.valid & after.valid
    assert both.mean() > 0.9
    np.testing.assert_allclose(after.positions_m[both], before.positions_m[both], atol=1e-8)
