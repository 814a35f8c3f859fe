"""Compare the shipped models side by side: the figures behind the default model (README).

For each model (human36, pose2sim), with its Plug-in Gait marker set:
- real recordings: static marker RMS after scaling on pycgm's static, mean per-frame marker
  RMS of the IK of pycgm's movement and of ktk's tennis serve (scaled on its stillest second);
- an OpenSim-generated trial: the pose2sim model scaled by known factors by OpenSim's
  ScaleTool, its Plug-in Gait markers (our pose2sim placement) moved by OpenSim along the
  pycgm movement (120 Hz, 646 frames forth and back) with 1 mm noise; a standing static from
  it. Each model is scaled on that static and solves the trial; its 14 keypoints are compared
  with OpenSim's joint centres (mm), and, where the model has OpenSim's coordinates, its
  coordinates with the truth (deg).
Usage: .venv/bin/python scripts/compare_models.py [--work DIR]. OpenSim runs in a child process.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import osim_trials as ot
import tomllib
from opensim_oracle import call
from work_folder import work_folder

REPO = Path(__file__).resolve().parents[1]
REAL = REPO.parent / "shared" / "data" / "real"
CLI = str(Path(sys.executable).with_name("roofing-pipeline"))
MODELS = ("human36", "pose2sim")
FACTORS = {  # a subject 4 % taller than the model, wider in the pelvis
    **{b: (1.04, 1.04, 1.04) for b in ("femur_r", "femur_l", "tibia_r", "tibia_l", "torso", "head",
       "humerus_r", "humerus_l", "ulna_r", "ulna_l", "radius_r", "radius_l")},
    "pelvis": (1.02, 1.0, 1.10),
}  # fmt: skip


def _run(*args: str) -> None:
    done = subprocess.run([CLI, *args], capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise RuntimeError(f"roofing-pipeline {args[0]} failed: {done.stderr.strip()}")


def _scale_ik(model: str, static: Path, trial: Path, work: Path, *extra: str) -> dict:
    subject, out = work / "subject", work / "trial"
    _run("scale", str(static), "--model", model, "--markerset", "plug_in_gait", "-o",
         str(subject), *extra)  # fmt: skip
    _run("ik", str(trial), "--subject", str(subject), "-o", str(out), "--no-progress")
    scale = json.loads((subject / "scale_report.json").read_text())
    ik = json.loads((out / "ik_report.json").read_text())
    after = scale["static_fit_after_placement"]
    return {"static_rms_mm": 1000 * after["rms_m"],
            "ik_rms_mm": 1000 * ik["marker_rms_mean_m"], "ik_h5": out / "ik.h5"}  # fmt: skip


def real_figures(model: str, work: Path) -> dict:
    static, movement = REAL / "pycgm" / "Static_trial.c3d", REAL / "pycgm" / "Movement_trial.c3d"
    pycgm = _scale_ik(model, static, movement, work / "pycgm", "--mass", "85")
    serve = REAL / "ktk" / "kinematics_tennis_serve.c3d"
    ktk = _scale_ik(model, serve, serve, work / "ktk")
    return {
        "pycgm_static_rms_mm": pycgm["static_rms_mm"],
        "pycgm_movement_rms_mm": pycgm["ik_rms_mm"],
        "ktk_serve_rms_mm": ktk["ik_rms_mm"],
    }


def generated(work: Path) -> dict:
    """The OpenSim-made static and trial (lab-frame TRCs) and the truth behind them."""
    work.mkdir(parents=True, exist_ok=True)
    pose2sim = REPO / "models" / "pose2sim"
    generic = ot.model_with_markers(pose2sim, pose2sim / "markersets" / "plug_in_gait.toml",
                                    work / "generic_pig.osim")  # fmt: skip
    truth = ot.scale_truth_model(generic, work / "truth.osim", FACTORS, mass_kg=80.0)
    info = call([{"op": "info", "model": str(truth)}])[0]
    names = tuple(info["markers"])
    motion, rate = ot.realistic_motion(work, REAL, frames=646, cli=CLI)
    trial = ot.generate(truth, motion, rate, names)
    static_pose = {c["name"]: np.full(120, c["default"]) for c in info["coordinates"]}
    for side in "rl":
        static_pose[f"elbow_flex_{side}"][:] = 0.5
        static_pose[f"arm_add_{side}"][:] = -1.2
    static = ot.generate(truth, static_pose, rate, names)
    ot.write_trcs(names, ot.add_noise(static.markers_m, sd_m=0.001, seed=4), rate,
                  work / "static_lab.trc", work / "static_ground.trc")  # fmt: skip
    ot.write_trcs(names, ot.add_noise(trial.markers_m, sd_m=0.001, seed=5), rate,
                  work / "trial_lab.trc", work / "trial_ground.trc")  # fmt: skip
    return {"trial": trial, "motion": motion, "info": info}


def generated_figures(model: str, data: dict, work: Path) -> dict:
    run = _scale_ik(model, work.parent / "static_lab.trc", work.parent / "trial_lab.trc", work,
                    "--mass", "80")  # fmt: skip
    keypoint_joints = [k["joint"] for k in tomllib.loads(
        (REPO / "models" / "pose2sim" / "model.toml").read_text())["keypoints"]]  # fmt: skip
    with h5py.File(run["ik_h5"]) as h5:
        keypoints = h5["keypoints_lab_m"][:] @ ot.R_MODEL_LAB.T
        names = [str(n) for n in h5["coordinates"].attrs["names"]]
        coords = h5["coordinates"][:]
    truth = data["trial"]
    distances = {j: 1000 * float(np.linalg.norm(keypoints[:, k] - truth.joints[j], axis=1).mean())
                 for k, j in enumerate(keypoint_joints)}  # fmt: skip
    out = {"keypoint_mm": float(np.mean(list(distances.values()))), "per_joint_mm": distances}
    rotational = {c["name"]: c["motion_type"] != 2 for c in data["info"]["coordinates"]}
    shared = [n for n in names if rotational.get(n) and not n.startswith(("neck", "mtp"))]
    if shared:
        wrap = lambda a: (a + np.pi) % (2 * np.pi) - np.pi  # noqa: E731
        errors = [
            np.abs(wrap(coords[:, names.index(n)] - data["motion"][n])).mean() for n in shared
        ]
        out["coordinate_deg"] = float(np.rad2deg(np.mean(errors)))
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--work", type=Path, help="working folder (default: a temporary one)")
    args = parser.parse_args(argv)
    with work_folder(args.work, prefix="compare_models_") as work:
        data = generated(work / "generated")
        rows = {}
        for model in MODELS:
            rows[model] = real_figures(model, work / model / "real")
            rows[model].update(generated_figures(model, data, work / "generated" / model))
        print(
            "| model | pycgm static RMS | pycgm movement RMS | ktk serve RMS | keypoints to "
            "OpenSim's joint centres | coordinates to the truth |"
        )
        print("|---|---|---|---|---|---|")
        for model, r in rows.items():
            coord = f"{r['coordinate_deg']:.2f} deg" if "coordinate_deg" in r else "n/a"
            print(
                f"| {model} | {r['pycgm_static_rms_mm']:.1f} mm | {r['pycgm_movement_rms_mm']:.1f} "
                f"mm | {r['ktk_serve_rms_mm']:.1f} mm | {r['keypoint_mm']:.1f} mm | {coord} |"
            )
        for model, r in rows.items():
            joints = ", ".join(f"{j} {v:.0f}" for j, v in r["per_joint_mm"].items())
            print(f"{model} per joint (mm): {joints}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
