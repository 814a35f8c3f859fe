"""Scaling an imported OpenSim model against OpenSim 4.6's ScaleTool on an OpenSim-made static.

The subject is the shipped pose2sim model scaled by known factors with OpenSim's ScaleTool
(manual scales: an independent scaling of the generic model); its static trial comes from
OpenSim's forward kinematics (0.5 mm noise). Both tools then scale the generic model from that
trial with the same measurements and marker-placer tasks (the shared Pose2Sim setup).
Measured on this machine (seed 7): factors equal to 0.0005 %; scaled joint frames, bodies and
masses equal to 1e-12; OpenSim's IK started from our static pose stays there (placed markers
within 1 mm of where OpenSim's placement puts them); from its default pose OpenSim stops short in
the flat directions of humeral rotation and pronation (hand markers 1.3 mm off, the
MarkerPlacer's own 7 mm; all other markers within 0.8 mm).
"""

from __future__ import annotations

import importlib
import json
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
import tomllib
from conftest import REPO_ROOT

MODEL = REPO_ROOT / "models" / "pose2sim"
CLI = str(Path(sys.executable).with_name("roofing-pipeline"))
RATE_HZ, FRAMES, MASS_KG = 60.0, 60, 72.0


def _trials():
    sys.path.insert(0, str(REPO_ROOT / "scripts"))
    return importlib.import_module("osim_trials")


def _truth_factors() -> dict[str, tuple[float, float, float]]:
    """Per-body factors in [0.9, 1.12], grouped as the setup measures them; the pelvis and
    trunk get one factor per axis where the setup measures axes apart."""
    rng = np.random.default_rng(7)
    groups = {
        "pelvis": ["pelvis"], "femur_r": ["femur_r"], "femur_l": ["femur_l"],
        "tibia_r": ["tibia_r"], "tibia_l": ["tibia_l"], "humerus": ["humerus_r", "humerus_l"],
        "radius": ["ulna_r", "radius_r", "hand_r", "ulna_l", "radius_l", "hand_l"],
        "foot": ["talus_r", "calcn_r", "toes_r", "talus_l", "calcn_l", "toes_l"],
    }  # fmt: skip
    factors = {}
    for bodies in groups.values():
        s = float(rng.uniform(0.9, 1.12))
        factors.update({b: (s, s, s) for b in bodies})
    factors["pelvis"] = (1.05, 0.97, 1.10)
    for body in ("torso", "head", "sacrum"):
        factors[body] = (0.95, 0.95, 1.04)
    return factors


def _static_pose(info: dict) -> dict[str, np.ndarray]:
    """Defaults, with the elbows flexed 57 deg and the arms a little lower, as labs record a
    static (a straight elbow leaves humeral rotation and pronation apart undetermined)."""
    coords = {c["name"]: np.full(FRAMES, c["default"]) for c in info["coordinates"]}
    for side in "rl":
        coords[f"elbow_flex_{side}"][:] = 1.0
        coords[f"arm_add_{side}"][:] = -1.2
        coords[f"knee_angle_{side}"][:] = 0.05
    return coords


@pytest.fixture(scope="module")
def scaled(tmp_path_factory, opensim, opensim_data):
    ot = _trials()
    tmp = tmp_path_factory.mktemp("osim_scale")
    generic = MODEL / "model.osim"
    factors = _truth_factors()
    truth = ot.scale_truth_model(generic, tmp / "truth.osim", factors, mass_kg=MASS_KG)
    info = opensim([{"op": "info", "model": str(truth)}])[0]
    names = tuple(info["markers"])
    trial = ot.generate(truth, _static_pose(info), RATE_HZ, names)
    markers = ot.add_noise(trial.markers_m, sd_m=0.0005, seed=1)
    ot.write_trcs(names, markers, RATE_HZ, tmp / "static_lab.trc", tmp / "static_ground.trc")
    window = (0.0, (FRAMES - 1) / RATE_HZ)
    template = opensim_data / "Scaling_Setup_Pose2Sim_LSTM.xml"
    placed = ot.scale_setup(
        template, tmp / "osim_placed", generic=generic, static_trc=tmp / "static_ground.trc",
        time_range_s=window, mass_kg=MASS_KG,
    )  # fmt: skip
    unplaced = ot.scale_setup(
        template, tmp / "osim_scaled", generic=generic, static_trc=tmp / "static_ground.trc",
        time_range_s=window, mass_kg=MASS_KG, placer=False,
    )  # fmt: skip
    tree = ET.parse(unplaced)
    tree.getroot().find("ScaleTool/ModelScaler/output_model_file").text = "osim_scaled.osim"
    tree.write(unplaced)
    ot.mean_frame_trc(names, markers, RATE_HZ, tmp / "static_mean.trc")
    polish = ot.placer_ik_setup(
        template, tmp / "osim_static.mot", model=tmp / "osim_scaled.osim",
        trc=tmp / "static_mean.trc", time_range_s=(0.0, 1.0 / RATE_HZ),
    )  # fmt: skip
    opensim([{"op": "scale", "setup": str(placed)}, {"op": "scale", "setup": str(unplaced)},
             {"op": "ik", "setup": str(polish)}])  # fmt: skip
    subject = tmp / "ours"
    done = subprocess.run(
        [CLI, "scale", str(tmp / "static_lab.trc"), "--model", str(MODEL), "--mass",
         str(MASS_KG), "--time-range", "0", str(window[1]), "-o", str(subject)],
        capture_output=True, text=True, check=False,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    # OpenSim's IK again, started from our static pose: where OpenSim's objective settles.
    info = opensim([{"op": "info", "model": str(tmp / "osim_scaled.osim")}])[0]
    rotational = {c["name"]: c["motion_type"] != 2 for c in info["coordinates"]}
    _, ours = ot.read_mot(subject / "static_pose.mot", rotational)
    start = ot.with_defaults(
        tmp / "osim_scaled.osim", {k: float(v[0]) for k, v in ours.items()}, tmp / "start.osim"
    )
    again = ot.placer_ik_setup(
        template, tmp / "osim_static_from_ours.mot", model=start,
        trc=tmp / "static_mean.trc", time_range_s=(0.0, 1.0 / RATE_HZ),
    )  # fmt: skip
    opensim([{"op": "ik", "setup": str(again)}])
    mean_ground = np.nanmean(markers, axis=0)
    return {"tmp": tmp, "ot": ot, "names": names, "mean_ground": mean_ground, "subject": subject,
            "factors": factors, "rotational": rotational}  # fmt: skip


def test_factors_equal_opensim_scaletool(scaled):
    ours = json.loads((scaled["subject"] / "scale_report.json").read_text())["scale_factors"]
    theirs = scaled["ot"].read_scale_file(scaled["tmp"] / "osim_placed.scales.xml")
    worst = max(float(np.abs(np.array(ours[b]) / theirs[b] - 1).max()) for b in ours)
    assert worst < 0.005 * 0.01, worst  # measured 4.5e-6 (0.0005 %); the brief's bar is 0.5 %
    # Bodies measured along separate axes keep them apart (pelvis width apart from height).
    assert ours["pelvis"][2] != pytest.approx(ours["pelvis"][0], rel=1e-3)
    assert ours["torso"][2] != pytest.approx(ours["torso"][0], rel=1e-3)


def test_scaled_geometry_and_masses_equal_opensim(scaled, opensim):
    """Joint frames, bodies (translation functions included), masses and inertias."""
    tmp = scaled["tmp"]
    rng = np.random.default_rng(3)
    info = opensim([{"op": "info", "model": str(tmp / "osim_scaled.osim")}])[0]
    poses = {
        c["name"]: rng.uniform(*c["range"], size=20).tolist()
        if not c["name"].startswith("pelvis_t") else rng.uniform(-0.5, 0.5, size=20).tolist()
        for c in info["coordinates"]
    }  # fmt: skip
    requests = [
        {"op": "fk", "model": str(model), "coordinates": poses, "markers": False, "bodies": True}
        for model in (tmp / "osim_scaled.osim", scaled["subject"] / "model.osim")
    ]
    theirs, ours = opensim(
        [*requests, {"op": "info", "model": str(scaled["subject"] / "model.osim")}]
    )[:2]
    worst = 0.0
    for name, entry in theirs["joints"].items():
        for side in ("parent", "child"):
            worst = max(
                worst, float(np.abs(np.subtract(entry[side], ours["joints"][name][side])).max())
            )
    for name, entry in theirs["bodies"].items():
        worst = max(worst, float(np.abs(np.subtract(entry["p"], ours["bodies"][name]["p"])).max()))
    assert worst < 1e-9, worst  # measured 4.6e-13 m
    our_info = opensim([{"op": "info", "model": str(scaled["subject"] / "model.osim")}])[0]
    assert our_info["total_mass"] == pytest.approx(MASS_KG, rel=1e-12)
    for body, entry in info["bodies"].items():
        mine = our_info["bodies"][body]
        assert mine["mass"] == pytest.approx(entry["mass"], rel=1e-9, abs=1e-12), body
        np.testing.assert_allclose(mine["inertia"], entry["inertia"], rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(mine["mass_center"], entry["mass_center"], atol=1e-12)


def _our_markers(subject: Path) -> dict:
    raw = tomllib.loads((subject / "markerset.toml").read_text())
    return {m["name"]: m for m in raw["markers"]}


def _placed_by_opensim_at(scaled, opensim, mot: str) -> dict[str, float]:
    """Distance (m) of each of our placed markers to where OpenSim's placement puts it at the
    static pose in `mot` (OpenSim's bodies there, the static trial's mean marker)."""
    tmp, ot = scaled["tmp"], scaled["ot"]
    ours = _our_markers(scaled["subject"])
    _, pose = ot.read_mot(tmp / mot, scaled["rotational"])
    fk = opensim([{"op": "fk", "model": str(tmp / "osim_scaled.osim"), "markers": False,
                   "joints": False, "bodies": True,
                   "coordinates": {k: v[:1].tolist() for k, v in pose.items()}}])[0]  # fmt: skip
    mean = dict(zip(scaled["names"], scaled["mean_ground"], strict=True))
    out = {}
    for name, marker in ours.items():
        if marker["anatomical"]:  # fixed markers stay where scaling put them
            continue
        body = fk["bodies"][marker["body"]]
        R, p = np.array(body["R"][0]), np.array(body["p"][0])
        out[name] = float(np.linalg.norm(R.T @ (mean[name] - p) - marker["offset_m"]))
    return out


def test_placed_markers_within_a_millimetre_of_opensim(scaled, opensim):
    tmp = scaled["tmp"]
    ours = _our_markers(scaled["subject"])
    # OpenSim's IK from our static pose stays there: both tools agree on the optimum.
    settled = _placed_by_opensim_at(scaled, opensim, "osim_static_from_ours.mot")
    assert max(settled.values()) < 0.001, max(settled.values())
    # From its default pose OpenSim stops short in the flat directions of humeral rotation
    # and pronation: the hand markers (their wrists have no task) land up to 1.3 mm off.
    cold = _placed_by_opensim_at(scaled, opensim, "osim_static.mot")
    assert np.median(list(cold.values())) < 0.0005 and max(cold.values()) < 0.002, cold
    placer = opensim([{"op": "info", "model": str(tmp / "osim_placed.osim")}])[0]["markers"]
    to_placer = {
        n: float(np.linalg.norm(np.subtract(ours[n]["offset_m"], placer[n]["location"])))
        for n in ours
    }
    hands = {n: v for n, v in to_placer.items() if n[1:] in ("Thumb", "Index", "Pinky")}
    rest = [v for n, v in to_placer.items() if n not in hands]
    # The ScaleTool's own MarkerPlacer stops earlier still: 0.80 mm at most but for the hand
    # markers (7.0 mm), median 0.22 mm.
    assert max(rest) < 0.001 and np.median(rest) < 0.0005, (max(rest), np.median(rest))
    assert max(hands.values()) < 0.008, hands


def test_a_y_up_static_scales_as_with_lab_up_y_and_a_contradicting_setting_is_refused(scaled):
    """OpenSim's ground-frame TRC of the static (Y up, declaring nothing): its up axis found
    from the standing window, the subject equal to the one scaled from the lab-frame TRC."""
    tmp, window = scaled["tmp"], str((FRAMES - 1) / RATE_HZ)
    ground = tmp / "static_ground.trc"
    common = ["--model", str(MODEL), "--mass", str(MASS_KG), "--time-range", "0", window]
    found = tmp / "ours_from_ground"
    done = subprocess.run([CLI, "scale", str(ground), *common, "-o", str(found)],
                          capture_output=True, text=True, check=False)  # fmt: skip
    assert done.returncode == 0, done.stderr
    report = json.loads((found / "scale_report.json").read_text())
    lab = json.loads((scaled["subject"] / "scale_report.json").read_text())
    assert (report["lab_up"]["axis"], report["lab_up"]["source"]) == ("Y", "data")
    assert (lab["lab_up"]["axis"], lab["lab_up"]["source"]) == ("Z", "data")
    for body, factors in lab["scale_factors"].items():
        np.testing.assert_allclose(report["scale_factors"][body], factors, rtol=1e-9)
    ours, theirs = _our_markers(found), _our_markers(scaled["subject"])
    worst = max(np.abs(np.subtract(ours[n]["offset_m"], theirs[n]["offset_m"])).max()
                for n in ours)  # fmt: skip
    assert worst < 1e-6, worst  # the two TRCs differ by their 1e-9 m rounding
    wrong = tmp / "ours_from_ground_as_z"
    refused = subprocess.run([CLI, "scale", str(ground), *common, "--lab-up", "Z", "-o",
                              str(wrong)], capture_output=True, text=True, check=False)  # fmt: skip
    assert refused.returncode == 2 and not wrong.exists()
    line = refused.stderr.strip()
    assert "\n" not in line and str(ground) in line and "set --lab-up Y" in line, line
