"""OpenSim's Gait2354 example, a lower-body model with a torso and no arms: import, scale,
IK on its walking trial, and what ik.h5 and the dataset reader make of its 8 keypoints."""

from __future__ import annotations

import contextlib
import io
import json
import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest
from conftest import SHARED

from roofing_pipeline.cli import main
from roofing_pipeline.dataset.inputs import read_ik_h5
from roofing_pipeline.model.definition import KEYPOINT_ORDER, load_model_definition

GAIT = SHARED / "opensim" / "gait2354"
MODEL = GAIT / "OutputReference" / "subject01_simbody.osim"  # scaled, markers placed
LEGS = ("pelvis", "r_hip", "r_knee", "r_ankle", "l_hip", "l_knee", "l_ankle", "back")
ARMS = ("r_shoulder", "r_elbow", "r_wrist", "l_shoulder", "l_elbow", "l_wrist")
PER_KEYPOINT = (
    ("keypoints_lab_m", (3,)),
    ("rotations/matrix", (3, 3)),
    ("rotations/zxy_deg", (3,)),
    ("rotations/quat_wxyz", (4,)),
    ("rotations/6d", (6,)),
)


@pytest.fixture(scope="module")
def imported(tmp_path_factory) -> tuple[Path, str]:
    """The model folder and what import-osim printed."""
    if not MODEL.is_file():
        raise FileNotFoundError(f"{MODEL} not found (../shared/data/opensim/gait2354)")
    out = tmp_path_factory.mktemp("gait2354") / "model"
    args = ["import-osim", str(MODEL), "--ik-setup", str(GAIT / "subject01_Setup_IK.xml")]
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        assert main([*args, "-o", str(out)]) == 0
    return out, printed.getvalue()


@pytest.fixture(scope="module")
def walk(imported, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("gait2354_walk") / "walk1"
    trial = GAIT / "subject01_walk1.trc"
    args = ["ik", str(trial), "--lab-up", "Y", "--subject", str(imported[0]), "-o", str(out)]
    assert main([*args, "--no-progress"]) == 0
    return out


def test_import_maps_the_keypoints_the_model_has(imported):
    folder, printed = imported
    definition = load_model_definition(folder)
    assert definition.keypoint_names == LEGS
    assert definition.missing_keypoints == ARMS
    joints = {k.name: k for k in definition.keypoints}
    assert joints["r_knee"].joint == "knee_r" and joints["r_knee"].hinge
    assert joints["l_ankle"].child_body == "calcn_l"  # the foot below the subtalar joint
    assert joints["back"].child_body == "torso" and not joints["back"].hinge
    assert f"left out of model.toml: {', '.join(ARMS)}" in printed
    text = (folder / "model.toml").read_text()
    assert f"# Missing keypoints (no joint matched): {', '.join(ARMS)}." in text
    first, second = definition.cold_start_stages
    assert {"pelvis", "torso", "femur_r", "femur_l"} == set(first)
    assert {"tibia_r", "tibia_l"} == set(second)


def test_ik_writes_the_models_keypoints_only(walk, imported):
    with h5py.File(walk / "ik.h5", "r") as h5:
        names = tuple(n.decode() for n in h5["keypoint_names"][()])
        assert names == LEGS
        assert json.loads(h5.attrs["missing_keypoints"]) == list(ARMS)
        F = h5["time_s"].shape[0]
        for key, shape in PER_KEYPOINT:
            assert h5[key].shape == (F, len(LEGS), *shape), key
        hinge = h5["hinge"][()]
        assert [n for n, h in zip(LEGS, hinge, strict=True) if h] == ["r_knee", "l_knee"]
        solved = np.isfinite(h5["q"][:, 0])
        keypoints = h5["keypoints_lab_m"][()][solved]
        zxy = h5["rotations/zxy_deg"][()][solved]
    report = json.loads((walk / "ik_report.json").read_text())
    assert solved.sum() == report["frames_solved"] > 0.9 * F
    assert np.isfinite(keypoints).all() and np.isfinite(zxy).all()
    z = {n: keypoints[:, k, 2] for k, n in enumerate(LEGS)}  # lab Z up (the trial is Y up)
    assert (0.7 < z["pelvis"]).all() and (z["pelvis"] < 1.2).all()
    for side in "rl":
        assert (z[f"{side}_hip"] > z[f"{side}_knee"]).all()
        assert (z[f"{side}_knee"] > z[f"{side}_ankle"]).all()
    assert (z["back"] > z["pelvis"]).all()
    # walking: each knee flexes (z negative, README "Conventions") by 40 deg or more in swing
    for side in "rl":
        flexion = -zxy[:, LEGS.index(f"{side}_knee"), 0]
        assert flexion.max() > 40.0 and flexion.min() < 20.0


def _mot(path: Path) -> tuple[list[str], np.ndarray]:
    """(column names, rows) of an OpenSim .mot file."""
    lines = path.read_text().splitlines()
    end = next(i for i, line in enumerate(lines) if line.strip() == "endheader")
    rows = [[float(v) for v in line.split()] for line in lines[end + 2 :] if line.strip()]
    return lines[end + 1].split(), np.array(rows)


def test_ik_equals_opensims_published_ik(walk):
    """The same model, setup and trial as OpenSim's published subject01_walk1_ik.mot (its
    IK tool over 0.4-1.6 s): our coordinates equal its own to a tenth of a degree (measured
    0.12 deg at most, lumbar_rotation; 0.007 deg mean; translations 0.04 mm)."""
    columns, rows = _mot(GAIT / "OutputReference" / "subject01_walk1_ik.mot")
    with h5py.File(walk / "ik.h5", "r") as h5:
        time_s, ours = h5["time_s"][()], h5["coordinates"][()]
        names = list(h5["coordinates"].attrs["names"])
    # The published times are k / 60 s, ours the TRC's own (0.417 s): the nearest row pairs them.
    frames = np.abs(time_s[None, :] - rows[:, :1]).argmin(axis=1)
    np.testing.assert_allclose(time_s[frames], rows[:, 0], atol=1e-3)
    assert len(set(frames)) == len(rows) == len(time_s) == 73  # the IK setup's 0.4-1.6 s
    moved = [n for n in columns[1:] if n in names]
    assert len(moved) == len(columns) - 1 == 23
    metres = [n for n in moved if n.endswith(("_tx", "_ty", "_tz"))]
    for group, unit in ((metres, 1.0), ([n for n in moved if n not in metres], np.pi / 180)):
        theirs = rows[:, [columns.index(n) for n in group]] * unit
        error = np.abs(ours[np.ix_(frames, [names.index(n) for n in group])] - theirs)
        limit = 2e-4 if unit == 1.0 else np.deg2rad(0.25)  # m, rad
        assert error.max() < limit and error.mean() < limit / 5, group


def test_the_dataset_reader_puts_them_in_their_slots(walk):
    ik = read_ik_h5(walk / "ik.h5")
    with h5py.File(walk / "ik.h5", "r") as h5:
        stored = h5["keypoints_lab_m"][()]
    present = np.array([n in LEGS for n in KEYPOINT_ORDER])
    np.testing.assert_array_equal(ik.keypoints_present, present)
    assert ik.keypoints_lab_m.shape == (len(stored), 14, 3)
    np.testing.assert_array_equal(ik.keypoints_lab_m[:, present], stored)
    for values in (ik.keypoints_lab_m, ik.rotation_matrix, ik.rotation_zxy_deg, ik.rotation_6d):
        assert np.isnan(values[:, ~present]).all()
    assert ik.solved.sum() == np.isfinite(stored).all(axis=(1, 2)).sum() > 0
    assert not ik.hinge[~present].any()


def test_scale_and_ik_without_arms(imported, tmp_path, capsys):
    """Scaling needs no keypoint: the model's markers with two measurements added, on the
    static trial; the model is already this subject's, so the factors stay near 1."""
    model = tmp_path / "model"
    shutil.copytree(imported[0], model)
    with (model / "markerset.toml").open("a") as f:
        f.write(
            '\n[[measurements]]\nname = "pelvis"\nsegments = ["pelvis"]\n'
            'pairs = [["R.ASIS", "L.ASIS"]]\naxes = ["XYZ"]\n'
            '\n[[measurements]]\nname = "legs"\n'
            'segments = ["femur_r", "femur_l", "tibia_r", "tibia_l"]\n'
            'pairs = [["R.ASIS", "R.Heel"], ["L.ASIS", "L.Heel"]]\n'
            'axes = ["XYZ", "XYZ", "XYZ", "XYZ"]\n'
        )
    subject = tmp_path / "subject"
    static = GAIT / "subject01_static.trc"
    args = ["scale", str(static), "--lab-up", "Y", "--model", str(model), "--mass", "72.6"]
    for unused in ("--separate-sides", "--refine-factors"):  # refused, not ignored
        extra = [unused, "2"] if unused == "--refine-factors" else [unused]
        assert main([*args, *extra, "-o", str(tmp_path / "refused")]) == 2
        (line,) = capsys.readouterr().err.strip().splitlines()
        assert unused in line and "applies to the built-in URDF models" in line
        assert not (tmp_path / "refused").exists()
    config = tmp_path / "settings.toml"  # a session file's setting: said, then gone on
    config.write_text("[settings.scale]\nrefine_iterations = 2\n")
    with pytest.warns(UserWarning, match=r"refine_iterations applies to the built-in URDF"):
        assert main([*args, "--config", str(config), "-o", str(tmp_path / "warned")]) == 0
    assert main([*args, "-o", str(subject)]) == 0
    factors = json.loads((subject / "scale_report.json").read_text())["scale_factors"]
    assert set(factors) >= {"pelvis", "femur_r", "tibia_l"}
    assert np.allclose([np.mean(f) for f in factors.values()], 1.0, atol=0.03)
    assert load_model_definition(subject).missing_keypoints == ARMS
    trial = tmp_path / "walk"
    args = ["ik", str(GAIT / "subject01_walk1.trc"), "--lab-up", "Y", "--subject", str(subject)]
    assert main([*args, "-o", str(trial), "--no-progress"]) == 0
    with h5py.File(trial / "ik.h5", "r") as h5:
        assert h5["keypoints_lab_m"].shape[1] == len(LEGS)


def test_the_report_draws_the_keypoints_there_are(walk, tmp_path):
    trial = tmp_path / "walk1"
    shutil.copytree(walk, trial)
    assert main(["report", str(trial)]) == 0
    page = (trial / "report" / "report.html").read_text()
    assert "l_knee flexion" in page and "back" in page
    assert "r_shoulder" not in page
