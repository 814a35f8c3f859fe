"""`roofing-pipeline markers inspect|clean`, including bad input through the real console script."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from test_markers_helpers import make_c3d, smooth_xyz

from roofing_pipeline.cli import main
from roofing_pipeline.markers.io import read_markers

CONSOLE_SCRIPT = Path(sys.executable).parent / "roofing-pipeline"
KTK_NAN = Path("ktk") / "kinematics_tennis_serve_nan.c3d"


def test_inspect_prints_rate_frames_units_markers_gaps_and_dropped(real_data, capsys):
    assert main(["markers", "inspect", str(real_data / "pycgm" / "Static_trial.c3d")]) == 0
    out = capsys.readouterr().out
    frames = "frames: 498 (first frame 1, 4.150 s from 0 s)"
    for line in ("rate: 120 Hz", frames, "units as stored: mm"):
        assert line in out
    assert "markers (39):" in out
    assert "dropped points (140):" in out
    assert "unlabelled (38):" in out and "*115" in out
    assert "Plug-in Gait virtual point: the file lists model outputs in POINT:ANGLES" in out
    assert "POINT:ANGLES (76):" in out and "PELO" in out
    assert "model output (26):" in out and "LHipAngles" in out


def test_inspect_reports_missing_frames_and_longest_gap(real_data, capsys):
    assert main(["markers", "inspect", str(real_data / KTK_NAN)]) == 0
    out = capsys.readouterr().out
    (rsho,) = [line for line in out.splitlines() if line.startswith("RSHO")]
    assert rsho.split() == ["RSHO", "145", "10", "42", "frames", "(0.840", "s)"]
    assert "subject: Derrick" in out and "units as stored: m\n" in out


def test_clean_writes_output_and_json_report(real_data, tmp_path, capsys):
    out = tmp_path / "serve.trc"
    assert main(["markers", "clean", str(real_data / KTK_NAN), "-o", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "gaps: 10 (3 spline, 7 rigid body, 0 left missing)" in printed
    report = json.loads((tmp_path / "serve.clean.json").read_text())
    assert report["gap_summary"]["filled_samples"] == 145
    assert report["gap_summary"]["missing_samples_after"] == 0
    assert [g["method"] for g in report["gaps"]].count("spline") == 3
    assert {g["marker"] for g in report["gaps"]} == {"RSHO"}
    assert report["clusters"]["source"] == "built-in Plug-in Gait"
    assert report["lowpass"] is None
    assert all(w["kind"] == "jump" for w in report["warnings"])  # the serving hand is fast
    cleaned = read_markers(out)
    assert cleaned.valid.all()
    assert cleaned.metadata.original_units == "mm"
    truth = read_markers(real_data / "ktk" / "kinematics_tennis_serve.c3d")
    assert np.max(np.abs(cleaned.positions_m - truth.positions_m)) < 0.05


def test_clean_with_lowpass_report_path_and_c3d_output(real_data, tmp_path, capsys):
    out, rep = tmp_path / "walk.c3d", tmp_path / "r" / "walk.json"
    args = ["markers", "clean", str(real_data / "pycgm" / "Movement_trial.c3d"), "-o", str(out)]
    assert main([*args, "--lowpass-hz", "6", "--report", str(rep), "--subject-prefix"]) == 0
    report = json.loads(rep.read_text())
    assert report["lowpass"] == {"cutoff_hz": 6.0, "order": 4, "unfiltered_short_runs": 0}
    assert report["subject"] == "Test"
    back = read_markers(out)
    assert back.first_frame == 695 and back.metadata.subject == "Test"
    assert not (tmp_path / "walk.clean.json").exists()


def test_clean_with_markerset_clusters(real_data, tmp_path, capsys):
    out = tmp_path / "o.trc"
    cmd = ["markers", "clean", str(real_data / KTK_NAN), "-o", str(out)]
    assert main([*cmd, "--markerset", "plug_in_gait"]) == 0
    report = json.loads((tmp_path / "o.clean.json").read_text())
    assert report["clusters"]["source"] == "marker set plug_in_gait"
    shoulder = report["clusters"]["clusters"]["right_shoulder"]
    assert "RSHO" in shoulder and len(shoulder) >= 3
    rigid = {g["detail"] for g in report["gaps"] if g["method"] == "rigid_body"}
    assert rigid and rigid <= set(report["clusters"]["clusters"])


def test_unknown_markerset_is_a_one_line_error(real_data, tmp_path, capsys):
    out = tmp_path / "o.trc"
    cmd = ["markers", "clean", str(real_data / KTK_NAN), "-o", str(out), "--markerset", "pig"]
    assert main(cmd) == 2
    err = capsys.readouterr().err
    assert err.startswith("roofing-pipeline: error:") and "'pig'" in err
    assert len(err.strip().splitlines()) == 1
    assert list(tmp_path.iterdir()) == []


def _bad_inputs(tmp: Path, real_data: Path) -> dict[str, tuple[Path, str]]:
    blob = (real_data / "ktk" / "kinematics_tennis_serve.c3d").read_bytes()
    empty = tmp / "empty.c3d"
    empty.write_bytes(b"")
    text = tmp / "text.c3d"
    text.write_text("this is a text file, not a C3D\n" * 40)
    truncated = tmp / "truncated.c3d"
    truncated.write_bytes(blob[: len(blob) // 3])
    trc = tmp / "column.trc"
    trc.write_text(
        "PathFileType\t4\t(X/Y/Z)\tcolumn.trc\n"
        "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\n100\t100\t2\t2\tmm\n"
        "Frame#\tTime\tA\t\t\tB\t\t\n\t\tX1\tY1\tZ1\tX2\tY2\tZ2\n\n"
        "1\t0\t1\t2\t3\t4\t5\t6\n2\t0.01\t1\t2\t3\t4\t5\n"
    )
    none = make_c3d(tmp / "nomarkers.c3d", [], np.zeros((10, 0, 3)))
    units = make_c3d(tmp / "units.c3d", ["A"], smooth_xyz(5, 1), units="furlong")
    return {
        "empty": (empty, "empty file (0 bytes)"),
        "text": (text, "not a C3D file"),
        "truncated": (truncated, "truncated C3D"),
        "trc column": (trc, "line 8 has 7 fields, expected 8"),
        "no markers": (none, "no marker points"),
        "units": (units, "unknown length unit 'furlong'"),
    }


@pytest.mark.parametrize("command", ["inspect", "clean"])
def test_bad_input_one_line_error_exit_2_no_output(real_data, tmp_path, capsys, command):
    inputs = tmp_path / "in"
    inputs.mkdir()
    for name, (path, problem) in _bad_inputs(inputs, real_data).items():
        outdir = tmp_path / name.replace(" ", "_")
        args = ["markers", command, str(path)]
        if command == "clean":
            args += ["-o", str(outdir / "out.c3d")]
        assert main(args) == 2, name
        captured = capsys.readouterr()
        assert captured.out == ""
        assert captured.err.startswith(f"roofing-pipeline: error: {path}: {problem}"), name
        assert captured.err.count("\n") == 1 and "Traceback" not in captured.err
        assert not outdir.exists() or list(outdir.iterdir()) == [], name


def test_lowpass_above_nyquist_is_an_error_before_writing(real_data, tmp_path, capsys):
    out = tmp_path / "o.trc"
    cmd = ["markers", "clean", str(real_data / KTK_NAN), "-o", str(out), "--lowpass-hz", "30"]
    assert main(cmd) == 2
    assert "Nyquist frequency 25 Hz" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_duplicates_first_warns_through_the_cli(tmp_path, capsys):
    path = make_c3d(tmp_path / "d.c3d", ["A", "A"], smooth_xyz(5, 2))
    assert main(["markers", "inspect", str(path)]) == 2
    assert "duplicate marker labels: A" in capsys.readouterr().err
    with pytest.warns(UserWarning, match="kept the first"):
        assert main(["markers", "inspect", str(path), "--duplicates", "first"]) == 0


def test_console_script_bad_input_and_warning(real_data, tmp_path):
    assert CONSOLE_SCRIPT.exists(), "install the package: .venv/bin/pip install -e '.[test]'"
    truncated = tmp_path / "cut.c3d"
    truncated.write_bytes((real_data / "pycgm" / "Static_trial.c3d").read_bytes()[:1500])
    out = tmp_path / "out.trc"
    cmd = [str(CONSOLE_SCRIPT), "markers", "clean", str(truncated), "-o", str(out)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert proc.stderr.startswith(f"roofing-pipeline: error: {truncated}: truncated C3D")
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cut.c3d"]
    # Warnings come out as one line each, and the command still succeeds.
    dup = make_c3d(tmp_path / "dup.c3d", ["A", "A"], smooth_xyz(5, 2))
    cmd = [str(CONSOLE_SCRIPT), "markers", "inspect", str(dup), "--duplicates", "first"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0
    assert proc.stderr.startswith("roofing-pipeline: warning: ") and "kept the first" in proc.stderr
