"""Rajagopal 2016 (the full-body model most labs use today) on a trial OpenSim generates.

Truth: Rajagopal2016.osim scaled by known factors with OpenSim's ScaleTool, moved by OpenSim
along a realistic motion (the pycgm movement solved on the pose2sim model, low-passed; the
names Rajagopal shares, its lumbar for pose2sim's L5_S1), its 66 markers read off by OpenSim's
forward kinematics, its two patella couplers assembled by OpenSim. Ours: `import-osim` of that
scaled model with an IK setup of unit weights, then `ik`, on the markers with 1 mm noise.
Also, with a finite constraint_weight, our IK against OpenSim's IK tool run to convergence
(accuracy 1e-8) with the same setup, patella markers pulling against the couplers: OpenSim 4.6
holds the couplers exactly whatever the weight (measured: weights 1e-5, 1e-3 and inf give
identical .mot files), and so do we.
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
import pytest
import tomllib
from conftest import REPO_ROOT, SHARED

RAJAGOPAL = SHARED / "opensim" / "rajagopal2016" / "Rajagopal2016.osim"
CLI = str(Path(sys.executable).with_name("roofing-pipeline"))
MASS_KG = 75.0
FACTORS = {
    "pelvis": (1.04, 0.97, 1.08), "femur_r": (1.06,) * 3, "femur_l": (1.06,) * 3,
    "tibia_r": (0.96,) * 3, "tibia_l": (0.96,) * 3, "torso": (1.02, 1.05, 1.02),
    "humerus_r": (1.08,) * 3, "humerus_l": (1.08,) * 3,
}  # fmt: skip
LUMBAR = {
    "L5_S1_Flex_Ext": "lumbar_extension",
    "L5_S1_Lat_Bending": "lumbar_bending",
    "L5_S1_axial_rotation": "lumbar_rotation",
}
SOFT_FRAMES = 60


def _trials():
    sys.path.insert(0, str(REPO_ROOT / "scripts"))
    return importlib.import_module("osim_trials")


def _wrap(angle: np.ndarray) -> np.ndarray:
    return (angle + np.pi) % (2 * np.pi) - np.pi


def _import(model: Path, setup: Path, out: Path) -> Path:
    run = [CLI, "import-osim", str(model), "--ik-setup", str(setup), "-o", str(out)]
    subprocess.run(run, check=True, capture_output=True)
    return out


def _ik(trc: Path, subject: Path, out: Path, *extra: str) -> Path:
    run = [CLI, "ik", str(trc), "--subject", str(subject), "-o", str(out), "--no-progress", *extra]
    subprocess.run(run, check=True, capture_output=True)
    return out


@pytest.fixture(scope="module")
def trial(tmp_path_factory, opensim, real_data):
    ot = _trials()
    tmp = tmp_path_factory.mktemp("rajagopal")
    motion, rate = ot.realistic_motion(tmp, real_data, cli=CLI)
    truth = ot.scale_truth_model(RAJAGOPAL, tmp / "truth.osim", FACTORS, mass_kg=MASS_KG)
    info = opensim([{"op": "info", "model": str(truth)}])[0]
    known = {c["name"] for c in info["coordinates"]}
    coordinates = {LUMBAR.get(k, k): v for k, v in motion.items() if LUMBAR.get(k, k) in known}
    # The pycgm subject walks at a heading near 180 deg; Rajagopal's pelvis_rotation is
    # clamped to +-90 deg, and OpenSim clamps what it is given: turn the subject round.
    coordinates["pelvis_rotation"] = _wrap(coordinates["pelvis_rotation"] + np.pi)
    assert np.abs(coordinates["pelvis_rotation"]).max() < np.pi / 2
    names = tuple(info["markers"])
    generated = ot.generate(truth, coordinates, rate, names, as_set=True)
    # OpenSim held what Rajagopal clamps or locks (ankles within 30 deg, pronation 90 deg,
    # subtalar and toes locked): the truth is what it set.
    assert not np.allclose(generated.coordinates["ankle_angle_r"], coordinates["ankle_angle_r"])
    markers = ot.add_noise(generated.markers_m, sd_m=0.001, seed=4)
    lab, ground = tmp / "noise1_lab.trc", tmp / "noise1_ground.trc"
    ot.write_trcs(names, markers, rate, lab, ground)
    # OpenSim writes Rotational coordinates (1) in degrees, Coupled (3) and Translational as
    # they are; both rotational and coupled ones are angles here.
    in_degrees = {c["name"]: c["motion_type"] == 1 for c in info["coordinates"]}
    rotational = {c["name"]: c["motion_type"] in (1, 3) for c in info["coordinates"]}
    return {"ot": ot, "tmp": tmp, "truth": truth, "names": names, "rate": rate, "lab": lab,
            "ground": ground, "generated": generated, "rotational": rotational,
            "in_degrees": in_degrees}  # fmt: skip


def _solved(h5_path: Path) -> dict[str, np.ndarray]:
    with h5py.File(h5_path) as h5:
        names = [str(n) for n in h5["coordinates"].attrs["names"]]
        return {n: h5["coordinates"][:, k] for k, n in enumerate(names)} | {
            "_keypoints": h5["keypoints_lab_m"][:],
            "_undetermined": json.loads(h5.attrs["undetermined_coordinates"]),
        }


def test_ik_within_half_a_degree_and_two_millimetres_of_the_truth(trial):
    ot, tmp = trial["ot"], trial["tmp"]
    window = (0.0, (len(trial["generated"].markers_m) - 1) / trial["rate"])
    setup = ot.ik_setup_with_weights(
        dict.fromkeys(trial["names"], 1.0), tmp / "unused.mot", model=trial["truth"],
        trc=trial["ground"], time_range_s=window,
    )  # fmt: skip
    subject = _import(trial["truth"], setup, tmp / "subject")
    ours = _solved(_ik(trial["lab"], subject, tmp / "ours") / "ik.h5")
    truth = trial["generated"].coordinates
    angles = [
        n
        for n in truth
        if trial["rotational"][n] and n not in ours["_undetermined"] and not n.endswith("_beta")
    ]
    assert len(angles) >= 25, angles  # the wrists and toes carry no marker
    errors = {n: np.rad2deg(np.mean(np.abs(_wrap(ours[n] - truth[n])))) for n in angles}
    mean_deg = float(np.mean(list(errors.values())))
    raw = tomllib.loads((subject / "model.toml").read_text())
    joints = [k["joint"] for k in raw["keypoints"]]
    keypoints_ground = ours["_keypoints"] @ ot.R_MODEL_LAB.T
    mm = [
        1000 * np.linalg.norm(keypoints_ground[:, k] - trial["generated"].joints[j], axis=1).mean()
        for k, j in enumerate(joints)
    ]
    assert mean_deg < 0.5, (mean_deg, errors)
    assert float(np.mean(mm)) < 2.0, mm
    # The patella follows the knee exactly (the couplers are rules at constraint weight inf).
    for side in "rl":
        np.testing.assert_allclose(ours[f"knee_angle_{side}_beta"], ours[f"knee_angle_{side}"])


def _with_patella_markers(model: Path, out: Path) -> Path:
    """The model with a marker on each patella: something for the IK to trade the coupler's
    error against (without one, nothing pulls the patella off its knee)."""
    tree = ET.parse(model)
    objects = tree.getroot().find("Model/MarkerSet/objects")
    for side in "rl":
        marker = ET.SubElement(objects, "Marker", name=f"{side.upper()}_PAT")
        ET.SubElement(marker, "socket_parent_frame").text = f"/bodyset/patella_{side}"
        ET.SubElement(marker, "location").text = "0.03 -0.02 0"
        ET.SubElement(marker, "fixed").text = "false"
    tree.write(out, encoding="UTF-8", xml_declaration=True)
    return out


def test_finite_constraint_weight_solves_as_opensim_does(trial, opensim):
    """constraint_weight 0.001 with patella markers measured 20 mm off the patella (weight 5),
    which would pull a penalised patella off its knee by degrees: OpenSim's IK tool (converged,
    accuracy 1e-8) holds the couplers exactly, and our IK gives OpenSim's coordinates."""
    ot, tmp = trial["ot"], trial["tmp"]
    model = _with_patella_markers(trial["truth"], tmp / "truth_patella.osim")
    names = (*trial["names"], "R_PAT", "L_PAT")
    frames = {k: v[:SOFT_FRAMES] for k, v in trial["generated"].coordinates.items()}
    generated = ot.generate(model, frames, trial["rate"], names)
    markers = ot.add_noise(generated.markers_m, sd_m=0.001, seed=5)
    markers[:, -2:, 1] += 0.020  # the patella markers ride 20 mm higher
    lab, ground = tmp / "soft_lab.trc", tmp / "soft_ground.trc"
    ot.write_trcs(names, markers, trial["rate"], lab, ground)
    weights = dict.fromkeys(trial["names"], 1.0) | {"R_PAT": 5.0, "L_PAT": 5.0}
    mot = tmp / "opensim_soft.mot"
    window = (0.0, (SOFT_FRAMES - 1) / trial["rate"])
    setup = ot.ik_setup_with_weights(
        weights, mot, model=model, trc=ground, time_range_s=window, constraint_weight=0.001
    )
    opensim([{"op": "ik", "setup": str(setup)}])
    subject = _import(model, setup, tmp / "soft_subject")
    assert "constraint_weight = 0.001" in (subject / "model.toml").read_text()
    # Unfiltered, as OpenSim's IK tool reads its markers: both minimise the same objective.
    ours = _solved(_ik(lab, subject, tmp / "soft_ours", "--no-lowpass") / "ik.h5")
    _, theirs = ot.read_mot(mot, trial["in_degrees"])
    assert len(theirs["pelvis_tx"]) == SOFT_FRAMES
    for side in "rl":
        beta, knee = f"knee_angle_{side}_beta", f"knee_angle_{side}"
        assert np.rad2deg(np.abs(theirs[beta] - theirs[knee])).max() < 1e-5
        np.testing.assert_array_equal(ours[beta], ours[knee])
    angles = [n for n in theirs if trial["rotational"][n] and n not in ours["_undetermined"]]
    diff = {n: float(np.rad2deg(np.abs(_wrap(ours[n] - theirs[n]))).max()) for n in angles}
    # Measured: 0.34 deg at most in pronation, 0.08 deg in humeral rotation (the flat
    # directions, forearm markers only; OpenSim stops short there, tests/test_osim_scale.py),
    # 0.012 deg at most elsewhere.
    flat = ("pro_sup_", "arm_rot_")
    assert max(v for n, v in diff.items() if not n.startswith(flat)) < 0.05, diff
    assert max(diff.values()) < 0.5, diff
