"""Outputs and exits on real users' machines (issue 16): bad output paths, an unwritable
cache, `ik` solving nothing, leftovers of killed runs, refused flags and TRC frames, and
progress bar labels. Every bad case is one line on stderr and exit code 2."""

from __future__ import annotations

import ctypes
import tempfile
from pathlib import Path

import numpy as np
import pytest
from test_markers_helpers import make_c3d, smooth_xyz

from roofing_pipeline.cli import main
from roofing_pipeline.errors import InputFileError
from roofing_pipeline.markers.io import read_markers, write_markers

PELVIS = ("LASI", "RASI", "LPSI", "RPSI")


def _run(args: list, capsys) -> tuple[int, str, str]:
    code = main([str(a) for a in args])
    out = capsys.readouterr()
    return code, out.out, out.err


def _one_error_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("roofing-pipeline: error: "), err
    assert "Traceback" not in err
    return lines[0]


@pytest.fixture
def trial_c3d(tmp_path) -> Path:
    return make_c3d(tmp_path / "walk.c3d", ["A", "B", "C"], smooth_xyz(30, 3, scale=1000))


def test_output_file_path_that_is_a_folder(tmp_path, trial_c3d, capsys):
    (tmp_path / "out.trc").mkdir()
    code, _, err = _run(["markers", "clean", trial_c3d, "-o", tmp_path / "out.trc"], capsys)
    assert code == 2
    assert "out.trc: is a folder; the output is a file" in _one_error_line(err)
    report = tmp_path / "r.json"
    report.mkdir()
    args = ["markers", "clean", trial_c3d, "-o", tmp_path / "ok.trc", "--report", report]
    code, _, err = _run(args, capsys)
    assert code == 2 and "r.json: is a folder" in _one_error_line(err)
    assert not (tmp_path / "ok.trc").exists()


def test_output_folder_path_that_is_a_file(tmp_path, trial_c3d, capsys):
    afile = tmp_path / "afile"
    afile.write_text("x")
    # A folder output given a file's path (ik), and a file output inside a file (clean).
    code, _, err = _run(["ik", trial_c3d, "--subject", tmp_path, "-o", afile], capsys)
    assert code == 2 and "afile: is a file; the output is a folder" in _one_error_line(err)
    code, _, err = _run(["markers", "clean", trial_c3d, "-o", afile / "sub" / "x.trc"], capsys)
    assert code == 2 and "afile: is a file, not a folder" in _one_error_line(err)
    assert afile.read_text() == "x"


def test_read_only_output_folder(tmp_path, trial_c3d, capsys, monkeypatch):
    # The tests may run as root, for whom chmod 555 changes nothing: the refusal a
    # read-only folder gives is made by hand, where the temporary file is created.
    def refuse(*args, dir=None, **kwargs):
        raise PermissionError(13, "Permission denied", dir)

    monkeypatch.setattr(tempfile, "mkstemp", refuse)
    monkeypatch.setattr(tempfile, "mkdtemp", refuse)
    out = tmp_path / "ro"
    out.mkdir()
    code, _, err = _run(["markers", "clean", trial_c3d, "-o", out / "x.trc"], capsys)
    line = _one_error_line(err)
    assert code == 2 and "ro: cannot write in this folder: Permission denied" in line
    assert list(out.iterdir()) == []


def test_os_error_without_a_check_is_still_one_line(tmp_path, trial_c3d, capsys, monkeypatch):
    from roofing_pipeline.markers import io

    def full_disk(*args, **kwargs):
        raise OSError(28, "No space left on device", str(tmp_path / "x.trc"))

    monkeypatch.setattr(io, "write_trc", full_disk)
    code, _, err = _run(["markers", "clean", trial_c3d, "-o", tmp_path / "x.trc"], capsys)
    assert code == 2 and "x.trc: No space left on device" in _one_error_line(err)


def test_unwritable_cache_falls_back_to_a_temporary_cache(tmp_path, monkeypatch):
    from roofing_pipeline.ik.c_build import build_library

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path / "tmp"))
    (tmp_path / "tmp").mkdir()
    blocked = tmp_path / "home_cache"
    blocked.write_text("a file where the cache folder should be")
    source = "double twice(double x) { return 2.0 * x; }\n"
    with pytest.warns(UserWarning, match="home_cache/ik is not writable.*temporary cache"):
        library = build_library("twice", source, blocked / "ik")
    assert library.parent.parent == tmp_path / "tmp"
    twice = ctypes.CDLL(str(library)).twice
    twice.restype, twice.argtypes = ctypes.c_double, [ctypes.c_double]
    assert twice(21.0) == 42.0


@pytest.fixture(scope="module")
def pycgm_subject(real_data, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("subject") / "S"
    static = real_data / "pycgm" / "Static_trial.c3d"
    args = ["scale", static, "--model", "human36", "--markerset", "plug_in_gait", "-o", out]
    assert main([str(a) for a in args]) == 0
    return out


def test_ik_solving_no_frame_is_an_error_naming_why(real_data, pycgm_subject, tmp_path, capsys):
    trial = read_markers(real_data / "pycgm" / "Movement_trial.c3d").slice_frames(0, 30)
    positions = trial.positions_m.copy()
    positions[:, [trial.index(n) for n in PELVIS]] = np.nan  # every frame misses the root
    path = write_markers(trial.replace(positions_m=positions), tmp_path / "no_pelvis.c3d")
    out = tmp_path / "t"
    args = ["ik", path, "--subject", pycgm_subject, "-o", out, "--no-progress"]
    code, stdout, err = _run(args, capsys)
    line = _one_error_line(err)
    assert code == 2 and "IK solved no frame: every frame misses root markers" in line
    assert "at most 0 of" in line and "LASI" in line
    assert "marker RMS" not in stdout and not out.exists()


def test_all_missing_static_is_one_error_line_without_numpy_warnings(tmp_path, capsys):
    xyz = np.full((20, 3, 3), np.nan)
    path = make_c3d(tmp_path / "empty.c3d", list(PELVIS[:3]), xyz, residuals=np.full((20, 3), -1.0))
    args = ["scale", path, "--model", "human36", "--markerset", "plug_in_gait"]
    code, _, err = _run([*args, "-o", tmp_path / "S"], capsys)
    assert code == 2
    assert _one_error_line(err).endswith("every marker is missing in every frame")
    assert "warning" not in err


def test_static_window_avoids_frames_without_markers_silently():
    from roofing_pipeline.markers.trajectories import MarkerTrajectories
    from roofing_pipeline.subject.static import find_static_window

    xyz = smooth_xyz(300, 3, seed=2)
    xyz[150:] = xyz[150]  # still from frame 150 on
    xyz[10:20] = np.nan  # no marker at all in these frames
    markers = MarkerTrajectories(("A", "B", "C"), xyz, 100.0)
    window = find_static_window(markers, window_s=1.0)  # warnings are errors here
    assert window.start >= 150 and window.stop == window.start + 100


@pytest.mark.parametrize("workers", ["0", "-3", "two"])
def test_workers_must_be_a_whole_number_of_at_least_one(tmp_path, capsys, workers):
    for command in (["ik", "t.c3d", "--subject", "s", "-o", "o"], ["run", "s.toml", "-o", "o"]):
        with pytest.raises(SystemExit) as exit_:
            main([*command, "--workers", workers])
        assert exit_.value.code == 2
        err = capsys.readouterr().err
        assert "--workers" in err and ("must be 1 or more" in err or "not a whole number" in err)


@pytest.mark.parametrize(
    ("line", "named"),
    [
        ("workers = 0", "[settings.ik] workers must be a whole number >= 1, got 0"),
        ("workers = -3", "[settings.ik] workers must be a whole number >= 1, got -3"),
        ('workers = "two"', "[settings.ik] workers must be a whole number >= 1, got 'two'"),
        ("chunk_frames = 2.5", "[settings.ik] chunk_frames must be a whole number"),
        ("model_fill = 1", "[settings.ik] model_fill must be true or false, got 1"),
        ("high_error_m = nan", "[settings.ik] high_error_m must be a number > 0, got nan"),
    ],
)
def test_settings_files_are_checked_like_flags(tmp_path, trial_c3d, capsys, line, named):
    config = tmp_path / "settings.toml"
    config.write_text(f"[settings.ik]\n{line}\n")
    code, _, err = _run(
        ["ik", str(trial_c3d), "--subject", str(tmp_path), "-o", str(tmp_path / "o"),
         "--config", str(config)], capsys,
    )  # fmt: skip
    assert code == 2
    message = _one_error_line(err)
    assert str(config) in message and named in message, message
    assert not (tmp_path / "o").exists()


def test_trc_with_a_repeated_frame_is_refused(tmp_path, trial_c3d):
    path = write_markers(read_markers(trial_c3d), tmp_path / "walk.trc")
    lines = path.read_text().splitlines()
    assert lines[11].split("\t")[0] == "6"  # six header lines: line 12 is frame 6
    repeated = [*lines[:12], lines[11], *lines[12:]]  # frame 6 written twice
    bad = tmp_path / "repeated.trc"
    bad.write_text("\n".join(repeated) + "\n")
    with pytest.raises(InputFileError, match="line 13: Frame# 6 repeats frame 6 of line 12"):
        read_markers(bad)
    backwards = [*lines[:12], lines[13], lines[12], *lines[14:]]
    bad.write_text("\n".join(backwards) + "\n")
    with pytest.raises(InputFileError, match="line 14: Frame# 7 goes back from frame 8 of line 13"):
        read_markers(bad)


def test_clean_removes_what_a_killed_clean_left(tmp_path, trial_c3d, capsys):
    out = tmp_path / "out"
    out.mkdir()
    leftovers = [
        out / ".walk.clean.k3j_x1.tmp.json",  # a killed atomic_path of the report
        out / ".walk.a8d9q0.tmp.trc",  # ... of the markers
        out / ".walk.trc.commit.tmp.json.part",  # a journal cut while written
    ]
    for path in leftovers:
        path.write_text("partial")
    (out / ".walk.trc.zz81ka.tmp").mkdir()  # an atomic_files temporary folder
    code, _, _ = _run(["markers", "clean", trial_c3d, "-o", out / "walk.trc"], capsys)
    assert code == 0
    assert sorted(p.name for p in out.iterdir()) == ["walk.clean.json", "walk.trc"]


def test_export_progress_bars_name_subject_and_trial_only(tmp_path, capsys):
    from roofing_pipeline.cameras.synthetic import ring_rig
    from roofing_pipeline.dataset.export import export_session_dataset
    from roofing_pipeline.dataset.synthetic import TrialSpec, synthetic_session

    rig = ring_rig(2, image_size_px=(320, 240), f_px=200)
    session, made = synthetic_session(
        tmp_path, rig, subjects=("S1",), trials=("shingles_01",), spec=TrialSpec(8)
    )
    folders = {k: t.folder for k, t in made.items()}
    export_session_dataset(session, folders, tmp_path / "d.h5", progress=True)
    err = capsys.readouterr().err
    assert "S1 shingles_01:" in err
    assert str(session.path) not in err and "subject S1" not in err
