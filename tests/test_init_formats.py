"""What `init` reads and refuses: Vicon trial and subject files in the forms labs have, a
Qualisys and a Pose2Sim folder, bad input (one line naming the file, exit 2, nothing
written), the real Vicon recordings in ../shared, and the shared synthetic session."""

from __future__ import annotations

import shutil

import pytest
from capture_folders import (
    RIG,
    nexus_subject,
    nexus_trial,
    write_trial_c3d,
    write_video,
)
from conftest import SHARED

from roofing_pipeline.cameras.io import camera_keys
from roofing_pipeline.cameras.pose2sim import write_pose2sim
from roofing_pipeline.cli import main
from roofing_pipeline.config.session import load_session
from roofing_pipeline.errors import InputFileError, RoofingError
from roofing_pipeline.markers.peek import peek_c3d
from roofing_pipeline.session.capture import build_plan
from roofing_pipeline.session.capture.vicon_files import read_enf, read_mp, read_vsk


def test_trial_files_as_nexus_and_eclipse_write_them(tmp_path):
    enf = tmp_path / "walk.Trial.enf"
    enf.write_text("[Node Information]\nTYPE=TRIAL\n\n[TRIAL_INFO]\nDESCRIPTION=\n")
    assert read_enf(enf).kind is None  # the node's TYPE=TRIAL is no trial type
    enf.write_text("[TRIAL_INFO]\n=stray line Eclipse leaves\nTrialType = static\n")
    assert (read_enf(enf).kind, read_enf(enf).declared) == ("static", "static")
    enf.write_text("[trial_info]\r\nType=Dynamic\r\nVideo_Offset_s=-0.25\r\nRATE_RATIO=2\r\n")
    info = read_enf(enf)
    assert (info.kind, info.sync_offset_s, info.rate_ratio) == ("motion", -0.25, 2.0)
    enf.write_bytes("[TRIAL_INFO]\nTYPE=Static Trial\n".encode("utf-16"))
    assert read_enf(enf).kind == "static"
    enf.write_text("")  # pyCGM2 writes empty ones
    assert read_enf(enf).kind is None


def test_subject_files_mass_in_kg_height_in_mm(tmp_path):
    mp = tmp_path / "S1.mp"
    mp.write_text("{* Nexus *}\n$BodyMass = 72.5 {* kg *}\n$Height = 1780\n$LeftLegLength = 0\n")
    assert (read_mp(mp).mass_kg, read_mp(mp).height_m) == (72.5, 1.78)
    mp.write_text("$Bodymass = 0\n$Height = 0\n")  # Nexus's blank values
    assert (read_mp(mp).mass_kg, read_mp(mp).height_m) == (None, None)
    vsk = SHARED / "real" / "pycgm" / "Test.vsk"  # a real Nexus skeleton, read in place
    assert (read_vsk(vsk).mass_kg, read_vsk(vsk).height_m) == (85.0, 1.679)


@pytest.mark.parametrize(
    ("name", "content", "problem"),
    [
        ("walk_01.Trial.enf", b"\x00\x01\x02binary", "not a text file"),
        ("walk_01.Trial.enf", b"just words, no section\n", "no [SECTION] header"),
        ("walk_01.Trial.enf", b"[TRIAL_INFO]\nSYNC_OFFSET_S=soon\n", "SYNC_OFFSET_S is not a"),
        ("S1.mp", b"Bodymass 72\n", "no `$Name = value` line"),
        ("S1.mp", b"$Bodymass = heavy\n", "Bodymass is not a number"),
        ("S1.vsk", b"<KinematicModel><Parameters>", "not a readable Vicon skeleton"),
    ],
)  # fmt: skip
def test_an_unreadable_trial_or_subject_file_is_one_line(tmp_path, capsys, name, content, problem):
    lab = tmp_path / "lab"
    nexus_subject(lab / "S1")
    (lab / "S1" / name).write_bytes(content)
    code = main(["init", str(lab)])
    err = capsys.readouterr().err.strip()
    assert code == 2 and "\n" not in err and "Traceback" not in err
    assert err.startswith(f"roofing-pipeline: error: {lab / 'S1' / name}: ") and problem in err
    assert not (lab / "session.toml").exists()  # nothing written, not half of it


def test_nothing_recognisable_is_one_line(tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    (tmp_path / "empty" / "notes.txt").write_text("no capture here")
    for folder, problem in ((tmp_path / "empty", "nothing recognisable: no .c3d file"),
                            (tmp_path / "absent", "no such folder")):  # fmt: skip
        code = main(["init", str(folder)])
        err = capsys.readouterr().err.strip()
        assert code == 2 and "\n" not in err
        assert err.startswith(f"roofing-pipeline: error: {folder}: {problem}")
    assert not list(tmp_path.rglob("session.toml"))


def test_a_broken_c3d_or_calibration_names_the_file(tmp_path, capsys):
    lab = tmp_path / "lab"
    nexus_subject(lab / "S1")
    (lab / "S1" / "walk_01.xcp").write_text("<Cameras><Camera")
    assert main(["init", str(lab)]) == 2
    assert f"{lab / 'S1' / 'walk_01.xcp'}: not a readable XML" in capsys.readouterr().err
    (lab / "S1" / "walk_01.c3d").write_bytes(b"not a c3d at all" * 64)
    assert main(["init", str(lab)]) == 2
    assert f"{lab / 'S1' / 'walk_01.c3d'}: not a C3D file" in capsys.readouterr().err


def test_a_qualisys_folder_matches_videos_by_serial_number(tmp_path, capsys):
    qtm = tmp_path / "qtm"
    (qtm / "Calibrations").mkdir(parents=True)
    shutil.copy(SHARED / "real" / "pose2sim_demo" / "Calib.qca.txt", qtm / "Calibrations")
    write_trial_c3d(qtm / "Data" / "Static1.c3d", "P1", sway_mm=1.0)
    write_trial_c3d(qtm / "Data" / "Walk1.c3d", "P1", sway_mm=90.0)
    for number, serial in enumerate(("cam01", "cam02", "cam03"), start=1):
        write_video(qtm / "Data" / f"Walk1_Miqus_{number}_{serial}.avi")
    code = main(["init", str(qtm), "--dry-run"])
    out = capsys.readouterr().out
    assert code == 0 and out.startswith("Qualisys Track Manager in")
    assert "Walk1_Miqus_1_cam01.avi -> cam01 (by serial number)" in out
    assert "missing: P1/Walk1: camera cam04 has no video" in out


def test_a_pose2sim_project_by_participant_and_trial(tmp_path):
    project = tmp_path / "project"
    rig = RIG.subset(RIG.names)
    write_pose2sim(project / "calibration" / "Calib_board.toml", rig)
    (project / "P1").mkdir(parents=True)
    (project / "P1" / "Config.toml").write_text("[project]\nparticipant_mass = [66.0]\n")
    write_trial_c3d(project / "P1" / "neutral" / "neutral.c3d", "P1", sway_mm=1.0)
    write_trial_c3d(project / "P1" / "jump" / "jump.c3d", "P1", sway_mm=90.0)
    for camera in ("cam1", "cam_2", "CAM-3"):  # Pose2Sim users name them loosely
        write_video(project / "P1" / "jump" / "videos" / f"{camera}.mp4")
    plan = build_plan(project)
    (subject,) = plan.subjects
    assert (plan.layout, subject.name, subject.static.name, subject.mass_kg) == (
        "Pose2Sim project", "P1", "neutral.c3d", 66.0)  # fmt: skip
    (trial,) = subject.trials
    assert {c: v.name for c, v in trial.videos.items()} == {
        "cam_1": "cam1.mp4", "cam_2": "cam_2.mp4", "cam_3": "CAM-3.mp4"}  # fmt: skip


def test_a_pose2sim_calibration_folder_of_two_takes_the_last_by_name(tmp_path):
    """Its calibration/ holds calibrations only: the last by name, said as ambiguous; one
    there that cannot be read is an error naming it, not a file passed over."""
    project = tmp_path / "project"
    rig = RIG.subset(RIG.names)
    for name in ("Calib_a.toml", "Calib_b.toml"):
        write_pose2sim(project / "calibration" / name, rig)
    write_trial_c3d(project / "P1" / "jump" / "jump.c3d", "P1", sway_mm=90.0)
    write_video(project / "P1" / "jump" / "videos" / "cam1.mp4")
    plan = build_plan(project)
    (trial,) = plan.subjects[0].trials
    assert trial.calibration.name == "Calib_b.toml"
    said = [n.line() for n in plan.notes if "2 calibrations" in n.line()]
    assert said and "calibration/Calib_b.toml, the last by name" in said[0]
    (project / "calibration" / "Calib_b.toml").write_text("[not_a_camera]\nx = 1\n")
    with pytest.raises(RoofingError, match=r"Calib_b\.toml"):
        build_plan(project)


def test_device_ids_from_the_xcp_name_its_cameras(tmp_path):
    nexus_trial(tmp_path, "walk", subject="S1")
    keys = camera_keys(tmp_path / "walk.xcp", RIG)
    assert keys["cam_2"] == {"5002": "device ID", "cam_2": "name"}
    peek = peek_c3d(tmp_path / "walk.c3d")
    assert (peek.rate_hz, peek.subjects) == (100.0, ("S1",))


def test_the_real_vicon_recordings(real_data, capsys):
    """pycgm/: a Nexus 2.6 static and motion trial with the subject's .vsk (no calibration,
    no video): read in place, nothing written."""
    code = main(["init", str(real_data / "pycgm"), "--dry-run"])
    out = capsys.readouterr().out
    assert code == 0 and out.startswith("Vicon Nexus in")
    assert "choice: Test: static Static_trial.c3d (by its name)" in out
    assert "choice: Test: mass 85 kg from Test.vsk Bodymass" in out
    assert "missing: Test/Movement_trial: no calibration: no camera and no video" in out
    assert not (real_data / "pycgm" / "session.toml").exists()


def test_init_on_the_shared_synthetic_session(synthetic_session, tmp_path, capsys):
    """Our own layout: statics by name, videos by camera name; sync assumed (our session
    file, not the capture, holds it), masses missing (no subject file)."""
    out_toml = tmp_path / "session.toml"
    assert main(["init", str(synthetic_session.out_dir), "-o", str(out_toml)]) == 0
    out = capsys.readouterr().out
    assert out.count("(by its name)") == 2 and out.count("-> cam_1 (by name)") == 4
    assert out.count("assumed: S") == 4 and out.count("placeholder") == 2
    text = out_toml.read_text().replace('"FILL IN"', "70.0")
    out_toml.write_text(text)
    session = load_session(out_toml)
    theirs = load_session(synthetic_session.session_toml)
    for mine, own in zip(session.subjects, theirs.subjects, strict=True):
        assert (mine.name, mine.static) == (own.name, own.static)
        assert [(t.name, t.c3d, t.calibration, t.videos) for t in mine.trials] == [
            (t.name, t.c3d, t.calibration, t.videos) for t in own.trials]  # fmt: skip


def test_subject_files_are_found_by_the_subjects_name(tmp_path, capsys):
    """One Nexus session folder, two subjects: each C3D names its subject (S1:LASI)."""
    lab = tmp_path / "lab"
    nexus_subject(lab, "S1", mass_kg=61.0)
    (lab / "static.c3d").rename(lab / "S1_static.c3d")
    for suffix in (".xcp", ".Trial.enf"):
        (lab / f"static{suffix}").rename(lab / f"S1_static{suffix}")
    nexus_trial(lab, "S2_static", subject="S2", kind="Static", sway_mm=1.0, videos=())
    (lab / "S2.mp").write_text("$Bodymass = 93\n")
    plan = build_plan(lab)
    assert [(s.name, s.mass_kg, s.static.name) for s in plan.subjects] == [
        ("S1", 61.0, "S1_static.c3d"), ("S2", 93.0, "S2_static.c3d")]  # fmt: skip
    with pytest.raises(InputFileError, match="no such folder"):
        build_plan(tmp_path / "nowhere")
