"""`init`'s rules, each on a small capture folder (tests/capture_folders.py): statics by type,
name, then stillness; videos matched by device ID, serial or name, never by order; a camera
without a video, a video without a camera, a trial without a static; masses from the subject
files, a placeholder that run refuses; ambiguity in one line; re-runs that keep edits."""

from __future__ import annotations

import shutil

import tomlkit
from capture_folders import (
    nexus_subject,
    nexus_trial,
    write_mp,
    write_trial_c3d,
    write_video,
    write_xcp_rig,
)

from roofing_pipeline.cli import main
from roofing_pipeline.config.session import load_session
from roofing_pipeline.toml_compat import loads


def _init(capsys, folder, *more) -> tuple[int, str, str]:
    code = main(["init", str(folder), *more])
    out = capsys.readouterr()
    return code, out.out, out.err


def _lines(out: str, kind: str) -> list[str]:
    return [line.strip() for line in out.splitlines() if line.strip().startswith(f"{kind}:")]


def _session(folder) -> dict:
    return loads((folder / "session.toml").read_text())


def test_a_nexus_session_is_written_and_loads(tmp_path, capsys):
    nexus_subject(tmp_path / "lab" / "S1")
    code, out, _ = _init(capsys, tmp_path / "lab")
    assert code == 0 and "Vicon Nexus" in out
    session = load_session(tmp_path / "lab" / "session.toml")
    (subject,) = session.subjects
    assert (subject.name, subject.mass_kg, subject.static.name) == ("S1", 72.5, "static.c3d")
    (trial,) = subject.trials
    assert trial.videos == {
        "cam_1": tmp_path / "lab/S1/walk_01.5001.avi",
        "cam_2": tmp_path / "lab/S1/walk_01.5002.avi",
        "cam_3": tmp_path / "lab/S1/walk_01.5003.avi",
    }
    assert (trial.sync_offset_s, trial.rate_ratio) == (0.05, 1.0)
    text = (tmp_path / "lab" / "session.toml").read_text()
    for line in _lines(out, "choice"):  # every choice a comment too (wrapped at 96)
        assert line[:60] in " ".join(text.replace("#", " ").split())


def test_the_session_file_holds_no_absolute_path_of_this_machine(tmp_path, capsys):
    """It travels to collaborators: its paths are relative to it, its header too."""
    nexus_subject(tmp_path / "lab" / "S1")
    elsewhere = tmp_path / "sessions" / "lab.toml"
    assert _init(capsys, tmp_path / "lab")[0] == 0
    assert _init(capsys, tmp_path / "lab", "-o", str(elsewhere))[0] == 0
    inside = (tmp_path / "lab" / "session.toml").read_text()
    assert str(tmp_path) not in inside and "from this folder (" in inside
    outside = elsewhere.read_text()
    assert str(tmp_path) not in outside and "from ../lab (" in outside
    assert load_session(elsewhere).subjects[0].static == tmp_path / "lab/S1/static.c3d"


def test_statics_by_trial_type_before_their_names(tmp_path, capsys):
    folder = tmp_path / "lab"
    nexus_trial(folder, "static_old", kind="Motion", sway_mm=1.0)  # named static, typed Motion
    nexus_trial(folder, "cal_upright", kind=None, sway_mm=1.0, seed=2, TrialType="Static")
    nexus_trial(folder, "walk_01", kind="Motion", seed=1)
    write_mp(folder / "S1.mp")
    code, out, _ = _init(capsys, folder, "--dry-run")
    assert code == 0
    assert any("static cal_upright.c3d (cal_upright.Trial.enf says TrialType=Static)" in x
               for x in _lines(out, "choice"))  # fmt: skip
    assert not (folder / "session.toml").exists()  # a dry run writes nothing
    rows = [r.split() for r in out.splitlines() if r.startswith("S1 ")]
    assert [r[1] for r in rows] == ["(static)", "static_old", "walk_01"]


def test_statics_by_name_as_a_word(tmp_path, capsys):
    folder = tmp_path / "plain"
    write_xcp_rig(folder / "calibration.xcp")
    for name in ("calibration_check", "Cal01", "walk"):
        write_trial_c3d(folder / f"{name}.c3d", sway_mm=50.0, seed=len(name))
    code, out, _ = _init(capsys, folder, "--dry-run")
    assert code == 0 and "plain folder" in out
    assert "choice: S1: static Cal01.c3d (by its name)" in out  # "calibration" is no word "cal"


def test_the_stillest_trial_is_a_guess_said_so(tmp_path, capsys):
    folder = tmp_path / "plain"
    write_xcp_rig(folder / "calibration.xcp")
    write_trial_c3d(folder / "trial_a.c3d", sway_mm=40.0)
    write_trial_c3d(folder / "trial_b.c3d", sway_mm=1.0, seed=1)
    code, out, _ = _init(capsys, folder)
    guesses = _lines(out, "guess")
    assert code == 0 and len(guesses) == 1
    assert guesses[0].startswith("guess: S1: static trial_b.c3d, the stillest of its 2 trials")
    assert _session(folder)["subjects"][0]["static"] == "trial_b.c3d"
    assert "# guess: S1: static trial_b.c3d" in (folder / "session.toml").read_text()


def test_two_equally_still_statics_are_one_ambiguous_line(tmp_path, capsys):
    folder = tmp_path / "plain"
    write_xcp_rig(folder / "calibration.xcp")
    write_trial_c3d(folder / "static_1.c3d", sway_mm=2.0)
    shutil.copy(folder / "static_1.c3d", folder / "static_2.c3d")
    write_trial_c3d(folder / "walk.c3d", sway_mm=80.0, seed=3)
    code, out, _ = _init(capsys, folder, "--dry-run")
    (line,) = _lines(out, "ambiguous")
    assert code == 0
    assert "2 statics equally still" in line and "took static_1" in line
    assert line.endswith("the other choices are static_2")
    assert "left out static_2: statics, not task trials" in out


def test_a_trial_without_a_static_is_listed(tmp_path, capsys):
    nexus_subject(tmp_path / "lab" / "S1")
    nexus_trial(tmp_path / "lab" / "S2", "walk_02", subject="S2", kind="Motion")
    code, out, _ = _init(capsys, tmp_path / "lab")
    (missing,) = [x for x in _lines(out, "missing") if x.startswith("missing: S2: no static")]
    assert code == 0 and "no static trial" in missing and "(walk_02)" in missing
    text = (tmp_path / "lab" / "session.toml").read_text()
    assert '# name = "S2"' in text and "# task trial walk_02: S2/walk_02.c3d" in text
    assert [s.name for s in load_session(tmp_path / "lab" / "session.toml").subjects] == ["S1"]


def test_a_missing_mass_is_a_placeholder_run_refuses(tmp_path, capsys):
    nexus_subject(tmp_path / "lab" / "S1", mass_kg=None)
    code, out, _ = _init(capsys, tmp_path / "lab")
    assert code == 0 and any("S1: no mass (none in S1/S1.mp," in x for x in _lines(out, "missing"))
    session_toml = tmp_path / "lab" / "session.toml"
    assert _session(tmp_path / "lab")["subjects"][0]["mass_kg"] == "FILL IN"
    code = main(["run", str(session_toml), "-o", str(tmp_path / "run")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and "\n" not in err
    assert f"{session_toml.resolve()}: [[subjects]] 'S1' mass_kg is still init's placeholder" in err
    assert not (tmp_path / "run" / "subjects").exists()  # refused before any work
    session_toml.write_text(session_toml.read_text().replace('"FILL IN"', "70.5"))
    assert load_session(session_toml).subjects[0].mass_kg == 70.5


def test_a_camera_without_video_and_a_video_without_camera(tmp_path, capsys):
    folder = tmp_path / "lab" / "S1"
    nexus_subject(folder)
    (folder / "walk_01.5003.avi").unlink()
    write_video(folder / "walk_01.7777.avi")
    code, out, _ = _init(capsys, tmp_path / "lab")
    missing = _lines(out, "missing")
    assert code == 0
    assert "missing: S1/walk_01: camera cam_3 has no video" in missing
    assert (
        "missing: S1/walk_01: video S1/walk_01.7777.avi has no camera in S1/walk_01.xcp" in missing
    )
    videos = _session(tmp_path / "lab")["subjects"][0]["trials"][0]["videos"]
    assert videos == {"cam_1": "S1/walk_01.5001.avi", "cam_2": "S1/walk_01.5002.avi"}
    assert "# missing: S1/walk_01: camera cam_3 has no video" in (
        tmp_path / "lab" / "session.toml").read_text()  # fmt: skip


def test_videos_are_never_matched_by_their_order(tmp_path, capsys):
    folder = tmp_path / "plain"
    write_xcp_rig(folder / "calibration.xcp")
    write_trial_c3d(folder / "static.c3d", sway_mm=1.0)
    write_trial_c3d(folder / "walk.c3d", sway_mm=80.0)
    for name in ("left", "right", "back"):  # three videos for three cameras, no names
        write_video(folder / f"walk_{name}.avi")
    code, out, _ = _init(capsys, folder, "--dry-run")
    missing = [x for x in _lines(out, "missing") if "S1/walk:" in x]
    assert code == 0 and len(missing) == 6  # 3 cameras without, 3 videos without
    assert ["S1", "walk", "walk.c3d", "calibration.xcp", "0/3", "-"] in [
        r.split() for r in out.splitlines()
    ]


def test_a_rerun_adds_new_trials_and_keeps_the_users_edits(tmp_path, capsys):
    lab = tmp_path / "lab"
    nexus_subject(lab / "S1")
    assert _init(capsys, lab)[0] == 0
    session_toml = lab / "session.toml"
    doc = tomlkit.parse(session_toml.read_text())
    doc["subjects"][0]["mass_kg"] = 68.25  # the user's edits: values and comments
    doc["subjects"][0]["mass_kg"].comment("weighed again on the day")
    doc["subjects"][0]["trials"][0]["sync_offset_s"] = 0.125
    doc["split"]["train"] = []
    doc["split"]["test"] = ["S1"]
    edited = tomlkit.dumps(doc) + "# my note at the end\n"
    session_toml.write_text(edited)

    nexus_trial(lab / "S1", "walk_02", seed=4, SYNC_OFFSET_S="0.02")  # new trials
    nexus_subject(lab / "S2", "S2", mass_kg=80.0)
    code, out, _ = _init(capsys, lab)
    text = session_toml.read_text()
    assert code == 0
    lines = iter(text.splitlines())  # every line of the user's file, in its order
    kept = [line.replace("train = []", 'train = ["S2"]') for line in edited.splitlines()]
    assert all(any(line == mine for mine in lines) for line in kept)
    assert "mass_kg = 68.25 # weighed again on the day" in text
    assert text.endswith("# my note at the end\n")
    session = load_session(session_toml)
    s1, s2 = session.subjects
    assert [t.name for t in s1.trials] == ["walk_01", "walk_02"]
    assert (s1.mass_kg, s1.trials[0].sync_offset_s, s1.trials[1].sync_offset_s) == (
        68.25,
        0.125,
        0.02,
    )
    assert (s2.name, s2.mass_kg, session.split["test"], session.split["train"]) == (
        "S2",
        80.0,
        ("S1",),
        ("S2",),
    )
    assert "added: trial S1/walk_02" in out and "added: subject S2 to [split] train" in out
    assert "# choice: S1/walk_02: sync_offset_s 0.02 s from S1/walk_02.Trial.enf" in text
    code, out, _ = _init(capsys, lab)
    assert code == 0 and "nothing new, left as it was" in out
    assert session_toml.read_text() == text
