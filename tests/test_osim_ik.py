"""IK on trials OpenSim generates, side by side with OpenSim 4.6's IK tool on the same markers.

Truth: the shipped pose2sim model scaled by known factors with OpenSim's ScaleTool, moved by
OpenSim along a realistic motion (the pycgm Plug-in Gait movement trial, solved on the
pose2sim model and low-passed), its 56 LSTM markers read off by OpenSim's forward kinematics.
Both tools solve with that scaled model (ours imported with `import-osim`) on the same markers
with the same marker weights (the shared IK setup's, its coordinate task left out): this tests
IK alone (tests/test_osim_scale.py tests scaling).
Figures measured on this machine (seeds 2, 3), mean over the frames and the 33 angles the
markers determine (neck and toes have no weighted marker), and over the 14 keypoint joints:
- 1 mm noise: ours 0.19 deg, 0.44 mm; OpenSim 0.52 deg, 0.91 mm.
- 2 mm noise + 8 mm soft tissue: ours 0.99 deg, 2.50 mm; OpenSim 1.04 deg, 2.76 mm. Our
  objective is below OpenSim's in every frame (OpenSim stops 0-3 % above the minimum, which
  smooths its path); our default 20 Hz low-pass of the markers is what makes ours closer.
"""

from __future__ import annotations

import importlib
import json
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import h5py
import numpy as np
import pinocchio as pin
import pytest
import tomllib
from conftest import REPO_ROOT
from test_osim_scale import MASS_KG, _truth_factors

MODEL = REPO_ROOT / "models" / "pose2sim"
CLI = str(Path(sys.executable).with_name("roofing-pipeline"))
UNDETERMINED = ("neck_", "mtp_")  # no marker of weight > 0 on the head or the toes


def _trials():
    sys.path.insert(0, str(REPO_ROOT / "scripts"))
    return importlib.import_module("osim_trials")


def _without_coordinate_tasks(setup: Path, out: Path) -> Path:
    """The IK setup with its marker weights only. Its L5_S1 task (0.1 against the mean
    weighted marker error) holds the lumbar near neutral in both tools, which the realistic
    motion is not: with it, both are 15 mm off the truth, which tests the prior, not the IK."""
    tree = ET.parse(setup)
    for holder in tree.getroot().iter("objects"):
        for task in holder.findall("IKCoordinateTask"):
            holder.remove(task)
    tree.write(out, encoding="UTF-8", xml_declaration=True)
    return out


def _wrap(angle: np.ndarray) -> np.ndarray:
    return (angle + np.pi) % (2 * np.pi) - np.pi


@pytest.fixture(scope="module")
def solved(tmp_path_factory, opensim, opensim_data, real_data):
    ot = _trials()
    tmp = tmp_path_factory.mktemp("osim_ik")
    motion, rate = ot.realistic_motion(tmp, real_data, cli=CLI)
    truth = ot.scale_truth_model(
        MODEL / "model.osim", tmp / "truth.osim", _truth_factors(), mass_kg=MASS_KG
    )
    ik_template = _without_coordinate_tasks(
        opensim_data / "IK_Setup_Pose2Sim_withHands_LSTM.xml", tmp / "ik_setup.xml"
    )
    subject = tmp / "subject"
    run = [CLI, "import-osim", str(truth), "--ik-setup", str(ik_template), "-o", str(subject)]
    subprocess.run(run, check=True, capture_output=True)
    info = opensim([{"op": "info", "model": str(truth)}])[0]
    names = tuple(info["markers"])
    rotational = {c["name"]: c["motion_type"] != 2 for c in info["coordinates"]}
    trial = ot.generate(truth, motion, rate, names)
    window = (0.0, (len(trial.markers_m) - 1) / rate)
    out = {"tmp": tmp, "motion": motion, "trial": trial, "rotational": rotational,
           "truth": truth, "subject": subject, "ik_template": ik_template}  # fmt: skip
    for label, noise_m, tissue_m in (("noise1", 0.001, 0.0), ("tissue", 0.002, 0.008)):
        markers = ot.add_noise(trial.markers_m, sd_m=noise_m, seed=2)
        if tissue_m:
            markers = ot.add_soft_tissue(markers, rate, amplitude_m=tissue_m, seed=3)
        lab, ground = tmp / f"{label}_lab.trc", tmp / f"{label}_ground.trc"
        ot.write_trcs(names, markers, rate, lab, ground)
        mot = tmp / f"opensim_{label}.mot"
        setup = ot.ik_setup(ik_template, mot, model=truth, trc=ground, time_range_s=window)
        opensim([{"op": "ik", "setup": str(setup)}])
        ours = tmp / f"ours_{label}"
        run = [CLI, "ik", str(lab), "--subject", str(subject), "-o", str(ours), "--no-progress"]
        subprocess.run(run, check=True, capture_output=True)
        path = {k: v.tolist() for k, v in ot.read_mot(mot, rotational)[1].items()}
        request = {"op": "fk", "model": str(truth), "markers": False, "coordinates": path}
        joints = opensim([request])[0]
        out[label] = {"ours": ours, "opensim": mot, "opensim_joints": joints["joints"]}
    return out


def _keypoint_joints() -> list[str]:
    raw = tomllib.loads((MODEL / "model.toml").read_text())
    return [k["joint"] for k in raw["keypoints"]]


def _errors(solved: dict, label: str) -> dict[str, float]:
    """Mean errors against the truth: coordinates (deg) and keypoint joint centres (mm)."""
    ot = _trials()
    motion, trial, rotational = solved["motion"], solved["trial"], solved["rotational"]
    with h5py.File(solved[label]["ours"] / "ik.h5") as h5:
        names = [str(n) for n in h5["coordinates"].attrs["names"]]
        ours = {n: h5["coordinates"][:, k] for k, n in enumerate(names)}
        keypoints_ground = h5["keypoints_lab_m"][:] @ ot.R_MODEL_LAB.T
    _, theirs = ot.read_mot(solved[label]["opensim"], rotational)
    angles = [
        n for n in names if rotational[n] and not n.startswith(UNDETERMINED)
    ]  # the root's included: its angles are read off the free flyer
    out = {}
    for who, values in (("ours", ours), ("opensim", theirs)):
        errors = [np.mean(np.abs(_wrap(values[n] - motion[n]))) for n in angles]
        out[f"{who}_deg"] = float(np.rad2deg(np.mean(errors)))
    joints = _keypoint_joints()
    out["ours_mm"] = 1000 * float(np.mean([
        np.linalg.norm(keypoints_ground[:, k] - trial.joints[j], axis=1).mean()
        for k, j in enumerate(joints)
    ]))  # fmt: skip
    theirs_joints = solved[label]["opensim_joints"]
    out["opensim_mm"] = 1000 * float(np.mean([
        np.linalg.norm(np.array(theirs_joints[j]["child"]) - trial.joints[j], axis=1).mean()
        for j in joints
    ]))  # fmt: skip
    return out


def test_one_millimetre_noise_within_half_a_degree_and_two_millimetres(solved):
    e = _errors(solved, "noise1")
    # measured: ours 0.19 deg, 0.44 mm; OpenSim's IK tool 0.52 deg, 0.91 mm
    assert e["ours_deg"] < 0.5, e
    assert e["ours_mm"] < 2.0, e
    assert e["ours_deg"] <= e["opensim_deg"] and e["ours_mm"] <= e["opensim_mm"], e


def test_soft_tissue_at_least_as_close_to_the_truth_as_opensim(solved):
    e = _errors(solved, "tissue")
    # measured: ours 0.99 deg, 2.50 mm; OpenSim's IK tool 1.04 deg, 2.76 mm
    assert e["ours_deg"] <= e["opensim_deg"], e
    assert e["ours_mm"] <= e["opensim_mm"], e
    assert e["ours_deg"] < 1.1 and e["ours_mm"] < 2.7, e


def test_opensim_reads_our_mot_and_scaled_model(solved, opensim):
    """Our scaled .osim (from `scale`, markers placed) and ik.mot open in OpenSim, whose
    markers at the .mot poses are ours (the pycgm movement trial on the pose2sim model)."""
    from roofing_pipeline.subject.folder import load_subject

    subject_dir, trial_dir = solved["tmp"] / "motion_subject", solved["tmp"] / "motion_trial"
    subject = load_subject(subject_dir)
    names = list(subject.markerset.names)
    theirs = opensim([{"op": "mot_markers", "model": str(subject_dir / "model.osim"),
                       "mot": str(trial_dir / "ik.mot"), "markers": names}])[0]  # fmt: skip
    human, data = subject.human, subject.human.model.createData()
    R = human.definition.R_model_lab
    with h5py.File(trial_dir / "ik.h5") as h5:
        q = h5["q"][:]
    worst = 0.0
    for f in range(0, len(q), 7):
        pin.framesForwardKinematics(human.model, data, q[f])
        for name in names:
            marker = subject.markerset.marker(name)
            ours = R @ data.oMf[human.body_frame_id(marker.body)].act(np.array(marker.offset_m))
            worst = max(worst, float(np.linalg.norm(ours - theirs[name][f])))
    assert worst < 0.0005, worst  # measured 6e-8 m (the .mot's 8 significant digits)


LATE_FRAMES, LATE_START_S = 60, 2.0


def _late_trial_by_both(solved: dict, opensim) -> tuple[dict, Path, Path]:
    """Half a second of the motion (noise-free, clipped to the coordinates' ranges, which
    OpenSim clamps) as TRCs whose Time column starts at 2.0 s, solved by OpenSim's IK tool
    (accuracy 1e-8) and by our `ik`: (the motion, OpenSim's .mot, our trial folder)."""
    ot, tmp, truth = _trials(), solved["tmp"], solved["truth"]
    rate = solved["trial"].rate_hz
    info = opensim([{"op": "info", "model": str(truth)}])[0]
    ranges = {c["name"]: c["range"] for c in info["coordinates"]}
    motion = {n: np.clip(v[:LATE_FRAMES], *ranges[n]) for n, v in solved["motion"].items()}
    trial = ot.generate(truth, motion, rate, solved["trial"].names)
    lab, ground = tmp / "late_lab.trc", tmp / "late_ground.trc"
    ot.write_trcs(trial.names, trial.markers_m, rate, lab, ground, start_time_s=LATE_START_S)
    # OpenSim assembles its first frame from the model's default pose, where the forearms'
    # flat directions leave it up to 16 deg off: started from the first frame's pose.
    first = ot.with_defaults(truth, {n: float(v[0]) for n, v in motion.items()},
                             tmp / "truth_late_start.osim")  # fmt: skip
    window = (LATE_START_S, LATE_START_S + (LATE_FRAMES - 1) / rate)
    mot = tmp / "opensim_late.mot"
    setup = ot.ik_setup(solved["ik_template"], mot, model=first, trc=ground,
                        time_range_s=window, accuracy=1e-8)  # fmt: skip
    opensim([{"op": "ik", "setup": str(setup)}])
    ours = tmp / "ours_late"
    run = [CLI, "ik", str(lab), "--subject", str(solved["subject"]), "-o", str(ours),
           "--no-progress"]  # fmt: skip
    subprocess.run(run, check=True, capture_output=True)
    return motion, mot, ours


def test_a_trial_starting_at_two_seconds_keeps_its_clock_as_opensim_s_ik_tool(solved, opensim):
    """Our ik.mot, marker_errors.sto and ik.h5 times are OpenSim's IK tool's on a TRC whose
    Time column starts at 2.0 s, and so are the angles, row by row."""
    motion, mot, ours = _late_trial_by_both(solved, opensim)
    ot, rotational = _trials(), solved["rotational"]
    their_t, theirs = ot.read_mot(mot, rotational)
    our_t, mine = ot.read_mot(ours / "ik.mot", rotational)
    expected = LATE_START_S + np.arange(LATE_FRAMES) / solved["trial"].rate_hz
    # OpenSim prints 8 decimals, we 8 significant digits (5e-8 s at 2 s).
    np.testing.assert_allclose(their_t, expected, rtol=0, atol=1e-8)
    np.testing.assert_allclose(our_t, their_t, rtol=0, atol=1e-7)
    errors = (ours / "marker_errors.sto").read_text().split("endheader\n")[1].splitlines()
    np.testing.assert_allclose(np.loadtxt(errors[1:], ndmin=2)[:, 0], expected, atol=1e-7)
    with h5py.File(ours / "ik.h5") as h5:
        np.testing.assert_allclose(h5["time_s"][()], expected, rtol=0, atol=1e-12)
    angles = [n for n in mine if rotational[n] and not n.startswith(UNDETERMINED)]
    ours_to_truth = max(float(np.abs(_wrap(mine[n] - motion[n])).max()) for n in angles)
    assert np.rad2deg(ours_to_truth) < 0.1, np.rad2deg(ours_to_truth)  # measured 0.065 deg

    def apart_deg(shift: int) -> float:  # our row k + shift against OpenSim's row k
        a = slice(max(shift, 0), LATE_FRAMES + min(shift, 0))
        b = slice(max(-shift, 0), LATE_FRAMES - max(shift, 0))
        return float(np.rad2deg(np.mean([np.abs(_wrap(mine[n][a] - theirs[n][b])).mean()
                                          for n in angles])))  # fmt: skip

    # OpenSim's tracking lags the noise-free optimum (up to 1.1 deg on the legs, 5.6 on the
    # forearms' flat directions): row for row it is nearest ours, not a frame either side
    # (measured 0.53 deg mean, 0.80 and 0.71 a frame apart).
    assert apart_deg(0) < 0.6 and apart_deg(0) < min(apart_deg(1), apart_deg(-1)), apart_deg(0)
    for name in ("pelvis_tx", "pelvis_ty", "pelvis_tz"):
        assert np.abs(mine[name] - theirs[name]).max() < 0.0005, name


def test_a_y_up_trial_is_solved_as_with_lab_up_y_and_a_contradicting_setting_is_refused(solved):
    """OpenSim's ground-frame TRC of the 1 mm trial (Y up, declaring nothing) on an imported
    subject (no static to compare with): the trial's own markers tell Y, and the solution is
    the lab-frame TRC's."""
    tmp, ground = solved["tmp"], solved["tmp"] / "noise1_ground.trc"
    found = tmp / "ours_noise1_ground"
    run = [CLI, "ik", str(ground), "--subject", str(solved["subject"]), "--no-progress"]
    subprocess.run([*run, "-o", str(found)], check=True, capture_output=True)
    with h5py.File(found / "ik.h5") as h5, h5py.File(solved["noise1"]["ours"] / "ik.h5") as lab:
        assert h5.attrs["lab_up"] == "Y (data)" and lab.attrs["lab_up"] == "Z (data)"
        np.testing.assert_allclose(h5["coordinates"][()], lab["coordinates"][()], atol=1e-6)
    report = json.loads((found / "ik_report.json").read_text())["lab_up"]
    assert report["near_y"] == report["frames"] == len(solved["trial"].markers_m)
    wrong = tmp / "ours_noise1_ground_as_z"
    refused = subprocess.run([*run, "--lab-up", "Z", "-o", str(wrong)], capture_output=True,
                             text=True, check=False)  # fmt: skip
    assert refused.returncode == 2 and not wrong.exists()
    line = refused.stderr.strip()
    assert "\n" not in line and str(ground) in line and "set --lab-up Y" in line, line
