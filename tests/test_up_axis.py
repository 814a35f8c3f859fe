"""The up axis told by the markers (markers.up_axis): the real recordings and the synthetic
roofing sessions pass as they are, OpenSim's Y-up trials are found Y up, and a setting, a
declaration or a subject's static that the markers contradict is refused in one line."""

from __future__ import annotations

import ezc3d
import numpy as np
import pytest
from conftest import SHARED

from roofing_pipeline.config.session import load_session
from roofing_pipeline.errors import LabUpError
from roofing_pipeline.markers.io import read_markers
from roofing_pipeline.markers.lab_frame import R_LAB_FILE
from roofing_pipeline.markers.trajectories import MarkerTrajectories
from roofing_pipeline.markers.up_axis import PriorUp, settle_up, up_evidence

GAIT = SHARED / "opensim" / "gait2354"


def _settled(markers: MarkerTrajectories, prior: PriorUp | None = None) -> MarkerTrajectories:
    evidence = up_evidence(markers.positions_m, read_up=markers.metadata.lab_up)
    return settle_up(markers, evidence, prior=prior)


@pytest.mark.parametrize(
    "relative",
    [
        "pycgm/Static_trial.c3d",  # declares +Z
        "pycgm/Movement_trial.c3d",
        "ktk/kinematics_tennis_serve.c3d",  # declares nothing: found from the markers
        "ktk/kinematics_tennis_serve_nan.c3d",
    ],
)
def test_every_real_z_up_recording_is_told_z_up(real_data, relative):
    markers = read_markers(real_data / relative)
    evidence = up_evidence(markers.positions_m, read_up=markers.metadata.lab_up)
    # measured: every frame votes Z (long axes 2-7 deg from it, median), none Y
    assert evidence.near_z == evidence.frames > 300 and evidence.near_y == 0
    settled = settle_up(markers, evidence)
    assert settled.metadata.lab_up == "Z"
    assert settled.metadata.lab_up_source == ("file" if "pycgm" in relative else "data")
    np.testing.assert_array_equal(settled.positions_m, markers.positions_m)  # nothing turned


@pytest.mark.parametrize("name", ["subject01_static.trc", "subject01_walk1.trc"])
def test_opensim_s_y_up_trials_are_found_y_up_as_lab_up_y_reads_them(name):
    path = GAIT / name
    found = _settled(read_markers(path))
    assert (found.metadata.lab_up, found.metadata.lab_up_source) == ("Y", "data")
    given = read_markers(path, lab_up="Y")
    np.testing.assert_array_equal(found.positions_m, given.positions_m)
    evidence = up_evidence(found.positions_m, read_up="Y")
    assert evidence.near_y == evidence.frames and evidence.tilt_y_deg < 3  # measured 2.4, 2.8


def test_a_setting_the_markers_contradict_is_one_line_naming_the_file_and_the_fix():
    path = GAIT / "subject01_walk1.trc"
    with pytest.raises(LabUpError) as caught:
        _settled(read_markers(path, lab_up="Z"))
    message = str(caught.value)
    assert "\n" not in message and message.startswith(str(path))
    assert "markers are Y up" in message and "lab_up is Z" in message
    assert '--lab-up Y (lab_up = "Y" in the session file)' in message
    assert "of its Y in 151" in message  # the evidence: every frame's long axis near Y


def test_a_c3d_declaring_z_up_for_a_y_up_subject_is_refused(tmp_path):
    walk = read_markers(GAIT / "subject01_walk1.trc")  # the file's own axes (read Z up)
    c3d = ezc3d.c3d()
    c3d["parameters"]["POINT"]["RATE"]["value"] = [60.0]
    c3d["parameters"]["POINT"]["LABELS"]["value"] = list(walk.labels)
    c3d["parameters"]["POINT"]["UNITS"]["value"] = ["mm"]
    c3d.add_parameter("POINT", "Y_SCREEN", ["+Z"])
    points = np.ones((4, walk.n_markers, walk.n_frames))
    points[:3] = np.nan_to_num(walk.positions_m * 1000.0).transpose(2, 1, 0)
    c3d["data"]["points"] = points
    path = tmp_path / "declared_z.c3d"
    c3d.write(str(path))
    markers = read_markers(path)
    assert markers.metadata.lab_up_source == "file"
    with pytest.raises(LabUpError, match=r"declares \(POINT:Y_SCREEN\) Z; .* --lab-up Y"):
        _settled(markers)
    with pytest.warns(UserWarning, match="declares Z up .* lab_up is Y; using Y"):
        overridden = read_markers(path, lab_up="Y")
    assert _settled(overridden).metadata.lab_up == "Y"  # the fix the message names


def _shapeless(*, seed: int) -> MarkerTrajectories:
    """A round cloud of markers (no long axis), undeclared."""
    rng = np.random.default_rng(seed)
    xyz = rng.normal(scale=0.3, size=(50, 20, 3))
    return MarkerTrajectories(tuple(f"M{k}" for k in range(20)), xyz, 100.0)


def test_markers_that_cannot_tell_take_the_subject_s_axis_else_are_refused():
    cloud = _shapeless(seed=2)
    evidence = up_evidence(cloud.positions_m, read_up="Z")
    assert evidence.says() is None and evidence.frames == 50
    with pytest.raises(LabUpError, match=r"cannot tell .* set --lab-up Z or --lab-up Y"):
        settle_up(cloud, evidence)
    prior = PriorUp("Y", "the subject's static (data; S1/scale_report.json)")
    took = settle_up(cloud, evidence, prior=prior)
    assert (took.metadata.lab_up, took.metadata.lab_up_source) == ("Y", "subject")
    np.testing.assert_allclose(took.positions_m, cloud.positions_m @ R_LAB_FILE["Y"].T)


def test_a_trial_contradicting_the_subject_s_static_is_refused_unless_set():
    walk = read_markers(GAIT / "subject01_walk1.trc")  # markers say Y
    prior = PriorUp("Z", "the subject's static (file; S1/scale_report.json)")
    with pytest.raises(LabUpError, match=r"static \(file; S1/scale_report.json\) was Z up"):
        _settled(walk, prior)
    assert _settled(walk, PriorUp("Y", "the static")).metadata.lab_up_source == "data"
    set_y = read_markers(GAIT / "subject01_walk1.trc", lab_up="Y")
    assert _settled(set_y, prior).metadata.lab_up_source == "setting"  # the file's own axes


def _headings(positions_m: np.ndarray):
    for deg in range(0, 360, 15):
        c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
        yield positions_m @ np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]).T


def test_kneeling_and_crouching_roofers_never_look_y_up_whichever_way_they_face(
    synthetic_session,
):
    session = load_session(synthetic_session.session_toml)
    for subject in session.subjects:
        static = read_markers(subject.static)
        assert up_evidence(static.positions_m, read_up="Z").says() == "Z"
        for trial in subject.trials:
            markers = read_markers(trial.c3d)
            for turned in _headings(markers.positions_m):
                evidence = up_evidence(turned, read_up="Z")
                # no long axis 60 deg or more from upright: never a vote for Y, so never a
                # refusal; a trial too short to kneel upright may not tell (then the static)
                assert evidence.near_y == 0 and evidence.says() in ("Z", None)
            y_file = markers.positions_m @ R_LAB_FILE["Y"]  # the same trial from a Y-up lab
            assert up_evidence(y_file, read_up="Z").says() in ("Y", None)
