"""`scale` and `ik` on the real pycgm recordings, their outputs, and bad input (issues 3, 4)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest
from ik_outputs import check_mot_against_coordinates

from roofing_pipeline.cli import main
from roofing_pipeline.markers.io import read_markers, write_markers

# These tests measure the URDF model's path: its figures, factor sources and segment names.
HUMAN36_PIG = ("--model", "human36", "--markerset", "plug_in_gait")


def _run(args: list[str], capsys) -> tuple[int, str, str]:
    code = main(args)
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.fixture(scope="module")
def pycgm_subject(real_data, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("pycgm") / "subject"
    static = real_data / "pycgm" / "Static_trial.c3d"
    code = main(
        [
            "scale",
            str(static),
            *HUMAN36_PIG,
            "--mass",
            "85",
            "-o",
            str(out),
        ]
    )
    assert code == 0
    return out


@pytest.fixture(scope="module")
def pycgm_trial(real_data, pycgm_subject, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("pycgm_ik") / "movement"
    trial = real_data / "pycgm" / "Movement_trial.c3d"
    code = main(
        ["ik", str(trial), "--subject", str(pycgm_subject), "-o", str(out), "--no-progress"]
    )
    assert code == 0
    return out


def test_real_static_scaling_meets_opensim_best_practice(pycgm_subject):
    report = json.loads((pycgm_subject / "scale_report.json").read_text())
    # Measured after placement: static marker RMS 5.49 mm, max 17.1-17.2 mm (OpenSim's best
    # practice: below 10 and 20 mm); limits are those figures plus about 10 %.
    after = report["static_fit_after_placement"]
    assert after["rms_m"] <= 0.0060
    assert after["max_m"] <= 0.0185
    # Before placement the generic markers are further off: the figure a static is judged by.
    assert report["static_fit_before_placement"]["rms_m"] > after["rms_m"]
    # The file's PROCESSING group records a standing height of 1679 mm; measured 1654 mm
    # (-1.49 %). A 1 % scale error anywhere (units, factors) leaves [-2.0, -1.0] %.
    error_pct = 100 * (report["standing_height_m"] - 1.679) / 1.679
    assert -2.0 <= error_pct <= -1.0
    assert set(report["scale_factors"]) >= {"pelvis", "r_thigh", "l_forearm", "head"}
    assert report["factor_sources"]["head"] == "fallback:torso"
    assert (pycgm_subject / "model.urdf").read_text().count("<joint") == 36


def test_real_movement_ik_meets_the_marker_error_targets(pycgm_trial):
    report = json.loads((pycgm_trial / "ik_report.json").read_text())
    assert report["frames"] == report["frames_solved"] == 323
    # Measured: mean per-frame RMS 14.60 mm, max 36.6-36.9 mm (LHEE).
    assert report["marker_rms_mean_m"] <= 0.0150
    assert report["marker_max_m"] <= 0.0385
    assert report["worst_marker"] in report["per_marker_rms_m"]
    # one process (a short trial): its CPU seconds are the solve's, busy all along
    (cpu_s,) = report["cpu_seconds_by_process"]
    assert 0 < cpu_s <= 1.05 * report["solve_seconds"]
    assert 0.5 < report["processes_busy"] <= 1.05


def test_ik_outputs_state_units_and_conventions(pycgm_trial):
    with h5py.File(pycgm_trial / "ik.h5", "r") as h5:
        F = h5["time_s"].shape[0]
        assert h5["keypoints_lab_m"].shape == (F, 14, 3)
        assert h5["rotations/zxy_deg"].attrs["convention"] == "intrinsic ZXY, stored (z, x, y)"
        assert h5["rotations/quat_wxyz"].shape == (F, 14, 4)
        quat = h5["rotations/quat_wxyz"][()]
        np.testing.assert_allclose(np.linalg.norm(quat, axis=2), 1.0, atol=1e-5)
        assert (quat[..., 0] >= 0).all()
        R = h5["rotations/matrix"][()]
        six = h5["rotations/6d"][()]
        np.testing.assert_allclose(six[..., :3], R[..., :, 0], atol=1e-6)
        hinge = h5["hinge"][()]
        assert hinge.sum() == 4
        assert np.all(h5["rotations/zxy_deg"][()][:, hinge, 1:] == 0)
        assert len(h5.attrs["input_sha256"]) == 64
        assert "settings" in h5.attrs and "versions" in h5.attrs
        names = list(h5["coordinates"].attrs["names"])
        coords = h5["coordinates"][()]
        time_s = h5["time_s"][()]
    check_mot_against_coordinates(pycgm_trial / "ik.mot", names, time_s, coords)
    sto = (pycgm_trial / "marker_errors.sto").read_text().splitlines()
    cols = sto[sto.index("endheader") + 1].split("\t")
    assert cols == ["time", "total_squared_error", "marker_error_RMS", "marker_error_max"]


def test_markerset_with_unknown_body_is_a_clear_error(real_data, tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    text = (Path(__file__).parents[1] / "markersets" / "plug_in_gait.toml").read_text()
    bad.write_text(text.replace('body = "right_lowerleg"', 'body = "right_tibia"', 1))
    static = real_data / "pycgm" / "Static_trial.c3d"
    code, _, err = _run(
        [
            "scale",
            str(static),
            "--model",
            "human36",
            "--markerset",
            str(bad),
            "-o",
            str(tmp_path / "s"),
        ],
        capsys,
    )
    assert code == 2 and "right_tibia" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "s").exists()


def test_static_missing_every_pair_of_a_segment_is_reported(real_data, tmp_path, capsys):
    static = read_markers(real_data / "pycgm" / "Static_trial.c3d")
    keep = [n for n in static.labels if n not in ("RHEE", "LHEE")]
    path = write_markers(static.select(keep), tmp_path / "static.c3d")
    with pytest.warns(UserWarning, match="_foot has no usable measurement"):
        code, out, _ = _run(
            [
                "scale",
                str(path),
                *HUMAN36_PIG,
                "-o",
                str(tmp_path / "s"),
            ],
            capsys,
        )
    assert code == 0
    report = json.loads((tmp_path / "s" / "scale_report.json").read_text())
    assert report["factor_sources"]["r_foot"] == "mean_of_measured"
    assert ["foot", "RHEE", "RTOE"] in report["missing_pairs"]
    assert "missing pair (foot): RHEE - RTOE" in out


def test_moving_static_trial_warns(real_data, tmp_path, capsys):
    moving = real_data / "pycgm" / "Movement_trial.c3d"
    with pytest.warns(UserWarning, match="static trial moves"):
        main(
            [
                "scale",
                str(moving),
                *HUMAN36_PIG,
                "-o",
                str(tmp_path / "s"),
            ]
        )


def test_trial_sharing_no_marker_names_is_a_clear_error(real_data, pycgm_subject, tmp_path, capsys):
    static = read_markers(real_data / "pycgm" / "Static_trial.c3d")
    renamed = static.replace(labels=tuple(f"X{n}" for n in static.labels))
    path = write_markers(renamed, tmp_path / "renamed.c3d")
    code, _, err = _run(
        ["ik", str(path), "--subject", str(pycgm_subject), "-o", str(tmp_path / "t")], capsys
    )
    assert code == 2 and "no marker shares a name" in err
    assert not (tmp_path / "t").exists()


def test_subject_folder_without_model_is_a_clear_error(real_data, pycgm_subject, tmp_path, capsys):
    broken = tmp_path / "subject"
    shutil.copytree(pycgm_subject, broken)
    (broken / "model.urdf").unlink()
    trial = real_data / "pycgm" / "Movement_trial.c3d"
    code, _, err = _run(
        ["ik", str(trial), "--subject", str(broken), "-o", str(tmp_path / "t")], capsys
    )
    assert code == 2 and "model.urdf" in err and "run roofing-pipeline scale" in err
    assert not (tmp_path / "t").exists()


def test_frames_with_every_marker_missing_are_flagged(real_data, pycgm_subject, tmp_path, capsys):
    trial = read_markers(real_data / "pycgm" / "Movement_trial.c3d")
    positions = trial.positions_m.copy()
    positions[100:140] = np.nan  # 0.33 s at 120 Hz: longer than any gap cleaning fills
    path = write_markers(trial.replace(positions_m=positions), tmp_path / "holes.c3d")
    code, _, _ = _run(
        [
            "ik",
            str(path),
            "--subject",
            str(pycgm_subject),
            "-o",
            str(tmp_path / "t"),
            "--no-progress",
        ],
        capsys,
    )
    assert code == 0
    with h5py.File(tmp_path / "t" / "ik.h5", "r") as h5:
        flags = h5["flags"][()]
        assert np.all(flags[100:140] & 1)
        assert np.isnan(h5["q"][100:140]).all()
        assert not np.isnan(h5["q"][150]).any()
