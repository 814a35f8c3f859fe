"""Are the error bars honest? ik.h5 uncertainty/ against OpenSim-made truth, and on real trials.

Truth (no inverse crime: OpenSim's forward kinematics of its own model, not ours): the shipped
pose2sim model and Rajagopal 2016 (../shared/data/opensim/), scaled by known factors with
OpenSim's ScaleTool, moved by OpenSim along a real motion (scripts/osim_trials.py
realistic_motion: the pycgm movement, played forth and back), their markers read off by
OpenSim, then noise (1, 2, 5 mm per axis), soft-tissue artefact and gaps added here, seeded.
Ours: `import-osim` of the scaled model (its IK setup's marker weights: pose2sim's shared
Pose2Sim LSTM setup without its coordinate task; Rajagopal unit weights), then `ik`, with the
default 20 Hz low-pass and with --no-lowpass.

Prints, per trial, the fraction of errors within 1 and 2 predicted standard deviations (a
Gaussian's: 68.3 % and 95.4 %): keypoints per lab axis (error of keypoints_lab_m against
OpenSim's joint centres over keypoints_sd_m) and joint angles (the coordinates the markers
determine, error over coordinates_sd); the noise level the residuals gave; a 0.5 s gap on a
wrist marker (the wrist's predicted sd in and out of the gap, errors within 2 sd in the gap);
the error of interpolating between anchors (against a covariance at every frame); and, on the
real recordings, the noise levels and the frames with the largest predicted uncertainty.
Usage: .venv/bin/python scripts/calibrate_uncertainty.py [--frames 1200] [--work DIR]
[--quick] [--real: the real recordings only] (OpenSim runs in a child process:
scripts/opensim_oracle.py.)
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import h5py
import numpy as np
import osim_trials as ot
import tomllib
from opensim_oracle import call
from scipy.stats import chi2
from work_folder import work_folder

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared" / "data"
CLI = str(Path(sys.executable).with_name("roofing-pipeline"))
POSE2SIM = REPO / "models" / "pose2sim"
RAJAGOPAL = SHARED / "opensim" / "rajagopal2016" / "Rajagopal2016.osim"
POSE2SIM_FACTORS = {
    **{b: (1.05, 1.05, 1.05) for b in ("femur_r", "femur_l", "tibia_r", "tibia_l")},
    **{b: (0.96, 0.96, 1.03) for b in ("torso", "head", "sacrum")},
    "pelvis": (1.03, 0.98, 1.08),
}
RAJAGOPAL_FACTORS = {
    "pelvis": (1.04, 0.97, 1.08), "femur_r": (1.06,) * 3, "femur_l": (1.06,) * 3,
    "tibia_r": (0.96,) * 3, "tibia_l": (0.96,) * 3, "torso": (1.02, 1.05, 1.02),
    "humerus_r": (1.08,) * 3, "humerus_l": (1.08,) * 3,
}  # fmt: skip
LUMBAR = {"L5_S1_Flex_Ext": "lumbar_extension", "L5_S1_Lat_Bending": "lumbar_bending",
          "L5_S1_axial_rotation": "lumbar_rotation"}  # fmt: skip
GAP_S = 0.5


def _wrap(angle):
    return (angle + np.pi) % (2 * np.pi) - np.pi


def _cli(*args: str) -> None:
    done = subprocess.run([CLI, *args], capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise RuntimeError(f"roofing-pipeline {args[0]}: {done.stderr.strip()[-400:]}")


def _setup_without_tasks(out: Path) -> Path:
    tree = ET.parse(SHARED / "opensim" / "pose2sim" / "IK_Setup_Pose2Sim_withHands_LSTM.xml")
    for holder in tree.getroot().iter("objects"):
        for task in holder.findall("IKCoordinateTask"):
            holder.remove(task)
    tree.write(out, encoding="UTF-8", xml_declaration=True)
    return out


def make_model(work: Path, which: str, frames: int) -> dict:
    """The scaled truth model, its subject folder (import-osim) and the clean trial."""
    folder = work / which
    folder.mkdir(parents=True, exist_ok=True)
    motion, rate = ot.realistic_motion(work, SHARED / "real", frames=frames, cli=CLI)
    generic, factors = (POSE2SIM / "model.osim", POSE2SIM_FACTORS) if which == "pose2sim" else (
        RAJAGOPAL, RAJAGOPAL_FACTORS)  # fmt: skip
    truth = ot.scale_truth_model(generic, folder / "truth.osim", factors, mass_kg=75.0)
    info = call([{"op": "info", "model": str(truth)}])[0]
    names = tuple(info["markers"])
    known = {c["name"] for c in info["coordinates"]}
    if which == "rajagopal":  # its names for the lumbar; pelvis_rotation clamped to +-90 deg
        motion = {LUMBAR.get(k, k): v for k, v in motion.items() if LUMBAR.get(k, k) in known}
        motion["pelvis_rotation"] = _wrap(motion["pelvis_rotation"] + np.pi)
        setup = ot.ik_setup_with_weights(dict.fromkeys(names, 1.0), folder / "unused.mot",
                                         model=truth, trc=folder / "unused.trc",
                                         time_range_s=(0.0, 1.0))  # fmt: skip
    else:
        setup = _setup_without_tasks(folder / "ik_setup.xml")
    trial = ot.generate(truth, motion, rate, names, as_set=True)
    subject = folder / "subject"
    if subject.exists():
        shutil.rmtree(subject)
    _cli("import-osim", str(truth), "--ik-setup", str(setup), "-o", str(subject))
    rotational = {c["name"]: c["motion_type"] in (1, 3) for c in info["coordinates"]}
    joints = [k["joint"] for k in tomllib.loads((subject / "model.toml").read_text())["keypoints"]]
    return {"which": which, "folder": folder, "trial": trial, "rate": rate, "names": names,
            "subject": subject, "rotational": rotational, "joints": joints}  # fmt: skip


def solve(model: dict, markers: np.ndarray, label: str, *, lowpass: bool, config: str = ""):
    """Our ik of `markers` (ground frame, m); returns the ik.h5's arrays."""
    folder = model["folder"]
    lab, ground = folder / f"{label}_lab.trc", folder / f"{label}_ground.trc"
    ot.write_trcs(model["names"], markers, model["rate"], lab, ground)
    out = folder / f"ours_{label}_{'lp' if lowpass else 'raw'}"
    if out.exists():
        shutil.rmtree(out)
    args = ["ik", str(lab), "--subject", str(model["subject"]), "-o", str(out), "--no-progress",
            "--uncertainty"]  # fmt: skip
    if not lowpass:
        args.append("--no-lowpass")
    if config:
        path = folder / f"{label}.toml"
        path.write_text(config)
        args += ["--config", str(path)]
    _cli(*args)
    with h5py.File(out / "ik.h5") as h5:
        g = h5["uncertainty"]
        return {
            "names": [str(n) for n in h5["coordinates"].attrs["names"]],
            "coordinates": h5["coordinates"][:],
            "keypoints": h5["keypoints_lab_m"][:].astype(float),
            "keypoint_names": [n.decode() for n in h5["keypoint_names"][:]],
            "kp_sd": g["keypoints_sd_m"][:].astype(float),
            "kp_cov": g["keypoints_cov_m2"][:].astype(float),
            "coord_sd": g["coordinates_sd"][:].astype(float),
            "levels": json.loads(g.attrs["noise_levels"]),
            "undetermined": json.loads(h5.attrs["undetermined_coordinates"]),
        }


def _fractions(z: np.ndarray) -> tuple[float, float]:
    z = np.abs(z[~np.isnan(z)])  # an error over a zero sd (inf) counts, as outside
    return 100 * float(np.mean(z <= 1)), 100 * float(np.mean(z <= 2))


def _z(error: np.ndarray, sd: np.ndarray) -> np.ndarray:
    """error / sd: inf (outside every band) for an error over a zero sd; NaN (not counted)
    where a frame is not solved or a coordinate is locked (its exact 0 over its 0 sd)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return error / sd


def coverage(model: dict, ours: dict) -> dict:
    """Fractions of keypoint (per lab axis) and determined-angle errors within 1 and 2 sd."""
    truth_lab = (
        np.stack([model["trial"].joints[j] for j in model["joints"]], axis=1) @ ot.R_MODEL_LAB
    )
    kp_error = ours["keypoints"] - truth_lab
    truth = model["trial"].coordinates
    angles = [n for n in ours["names"] if model["rotational"].get(n) and n in truth
              and n not in ours["undetermined"] and not n.endswith("_beta")]  # fmt: skip
    cols = [ours["names"].index(n) for n in angles]
    angle_error = np.stack([_wrap(ours["coordinates"][:, c] - truth[n]) for c, n in
                            zip(cols, angles, strict=True)], axis=1)  # fmt: skip
    angle_sd = ours["coord_sd"][:, cols]
    return {
        "kp": _fractions(_z(kp_error, ours["kp_sd"])),
        "angle": _fractions(_z(angle_error, angle_sd)),
        "kp_rms_mm": 1000 * float(np.sqrt(np.nanmean(kp_error**2))),
        "kp_sd_mm": 1000 * float(np.sqrt(np.nanmean(ours["kp_sd"] ** 2))),
        "angle_rms_deg": float(np.rad2deg(np.sqrt(np.nanmean(angle_error**2)))),
        "angle_sd_deg": float(np.rad2deg(np.sqrt(np.nanmean(angle_sd**2)))),
        "noise_mm": 1000 * ours["levels"]["measured"]["sd_m"],
        "filled_mm": 1000 * ours["levels"]["filled"]["sd_m"],
        "kp_error": kp_error,
        "angle_error": angle_error,
    }


def _row(label: str, c: dict) -> str:
    noise = f"{c['noise_mm']:.2f} / {c['filled_mm']:.2f}"
    kp = f"{c['kp'][0]:.1f} | {c['kp'][1]:.1f} | {c['kp_rms_mm']:.2f} / {c['kp_sd_mm']:.2f}"
    angle = f"{c['angle'][0]:.1f} | {c['angle'][1]:.1f}"
    angle += f" | {c['angle_rms_deg']:.2f} / {c['angle_sd_deg']:.2f}"
    return f"| {label} | {noise} | {kp} | {angle} |"


HEADER = ("| trial | noise estimated, measured / filled (mm) | keypoints within 1 sd (%) | within "
          "2 sd (%) | keypoint error RMS / predicted sd RMS (mm) | angles within 1 sd (%) | "
          "within 2 sd (%) | angle error RMS / predicted sd RMS (deg) |\n|---|---|---|---|---|---|"
          "---|---|")  # fmt: skip


def calibration_tables(model: dict, quick: bool) -> None:
    clean = model["trial"].markers_m
    rate = model["rate"]
    print(f"\n### {model['which']}: {len(clean)} frames at {rate:.0f} Hz, "
          f"{len(model['names'])} markers (target: 68.3 / 95.4 %)\n")  # fmt: skip
    print(HEADER)
    for lowpass in (True, False):
        tag = "20 Hz low-pass" if lowpass else "no low-pass"
        for sd_mm in (1, 2, 5):
            markers = ot.add_noise(clean, sd_m=sd_mm / 1000, seed=20 + sd_mm)
            ours = solve(model, markers, f"noise{sd_mm}", lowpass=lowpass)
            print(_row(f"{sd_mm} mm noise, {tag}", coverage(model, ours)))
        markers = ot.add_noise(clean, sd_m=0.002, seed=31)
        markers = ot.add_soft_tissue(markers, rate, amplitude_m=0.008, seed=32)
        markers = ot.add_gaps(markers, rate, n_gaps=40, max_s=0.5, seed=33)
        ours = solve(model, markers, "tissue", lowpass=lowpass)
        print(_row(f"2 mm noise + 8 mm soft tissue + 40 gaps, {tag}", coverage(model, ours)))
        if quick:
            break


def wrist_gap(model: dict) -> None:
    """A 0.5 s gap on a wrist marker in the 2 mm trial: the wrist's sd in and out of it."""
    names = model["names"]
    wrist = next(n for n in names if "wrist" in n.lower() and n.lower().startswith("r"))
    markers = ot.add_noise(model["trial"].markers_m, sd_m=0.002, seed=41)
    F, rate = len(markers), model["rate"]
    start, length = F // 3, round(GAP_S * rate)
    markers[start : start + length, names.index(wrist)] = np.nan
    ours = solve(model, markers, "wristgap", lowpass=True)
    c = coverage(model, ours)
    k = ours["keypoint_names"].index("r_wrist")
    sd = np.linalg.norm(ours["kp_sd"][:, k], axis=1) * 1000
    gap = np.zeros(F, bool)
    gap[start : start + length] = True
    around = np.zeros(F, bool)
    around[max(0, start - length) : start] = around[start + length : start + 2 * length] = True
    z = np.abs(c["kp_error"][:, k] / ours["kp_sd"][:, k])
    within_axes = 100 * float(np.mean(z[gap] <= 2))
    within_all = 100 * float(np.mean(np.all(z[gap] <= 2, axis=1)))
    # the 3D 2-sigma region: the ellipsoid of the covariance that holds what +-2 sd holds on
    # one axis (95.45 %); "all three axes within 2 sd" holds only 0.9545^3 = 87.0 % of
    # honest errors, so it is printed for comparison, not as the test
    level = chi2.ppf(chi2.cdf(4.0, 1), 3)
    e = c["kp_error"][:, k][gap]
    d2 = np.einsum("fi,fij,fj->f", e, np.linalg.inv(ours["kp_cov"][gap, k]), e)
    within_region = 100 * float(np.mean(d2 <= level))
    error_mm = 1000 * np.linalg.norm(c["kp_error"][:, k], axis=1)
    print(f"\n{model['which']}: a {GAP_S} s gap on {wrist} (frames {start}-{start + length - 1}, "
          f"2 mm noise): r_wrist predicted sd (3D) median {np.median(sd[around]):.2f} mm in "
          f"the {GAP_S} s either side, {np.median(sd[gap]):.2f} mm in the gap (max "
          f"{sd[gap].max():.2f}); error median {np.median(error_mm[around]):.2f} / "
          f"{np.median(error_mm[gap]):.2f} mm; in the gap, errors within 2 sd: "
          f"{within_axes:.1f} % of axes (honest bars: 95.4 %), {within_region:.1f} % of "
          f"frames inside the 3D 2-sigma ellipsoid (95.4 %), {within_all:.1f} % of frames on "
          "all three axes at once (87.0 %)")  # fmt: skip


def interpolation_error(model: dict) -> None:
    """Anchors (the default rule) against a covariance at every frame, on the tissue trial."""
    rate = model["rate"]
    markers = ot.add_noise(model["trial"].markers_m, sd_m=0.002, seed=31)
    markers = ot.add_soft_tissue(markers, rate, amplitude_m=0.008, seed=32)
    markers = ot.add_gaps(markers, rate, n_gaps=40, max_s=0.5, seed=33)
    every = solve(
        model,
        markers,
        "every",
        lowpass=True,
        config="[settings.ik]\nuncertainty_stride = 1\nuncertainty_anchor_deg = 0.0\n"
        "uncertainty_settle_frames = 1\n",
    )
    anchored = solve(model, markers, "tissue", lowpass=True)
    for label, key in (("keypoint sd", "kp_sd"), ("coordinate sd", "coord_sd")):
        a, b = anchored[key], every[key]
        rel = np.abs(a - b) / np.maximum(b, 1e-12)
        rel = rel[np.isfinite(rel) & (b > 1e-9)]
        print(
            f"{model['which']}: {label} interpolated between anchors vs computed at every "
            f"frame: relative difference median {100 * np.median(rel):.2f} %, 99th "
            f"percentile {100 * np.percentile(rel, 99):.2f} %, max {100 * rel.max():.2f} %"
        )


def real_trials(work: Path) -> None:
    real = SHARED / "real"
    subject = work / "real_pycgm_subject"
    _cli("scale", str(real / "pycgm" / "Static_trial.c3d"), "--markerset", "plug_in_gait",
         "--mass", "85", "-o", str(subject))  # fmt: skip
    serve = real / "ktk" / "kinematics_tennis_serve_nan.c3d"
    ktk = work / "real_ktk_subject"
    _cli("scale", str(real / "ktk" / "kinematics_tennis_serve.c3d"), "--markerset",
         "plug_in_gait", "-o", str(ktk))  # fmt: skip
    print("\n### real recordings (pose2sim, Plug-in Gait markers)\n")
    for label, trial, subj in (("pycgm static", real / "pycgm" / "Static_trial.c3d", subject),
                               ("pycgm movement", real / "pycgm" / "Movement_trial.c3d", subject),
                               ("ktk serve, RSHO gaps", serve, ktk)):  # fmt: skip
        out = work / ("real_" + label.split(",")[0].replace(" ", "_"))
        if out.exists():
            shutil.rmtree(out)
        _cli("ik", str(trial), "--subject", str(subj), "-o", str(out), "--no-progress",
             "--uncertainty")  # fmt: skip
        with h5py.File(out / "ik.h5") as h5:
            g = h5["uncertainty"]
            sd = np.linalg.norm(g["keypoints_sd_m"][:], axis=2) * 1000
            names = [n.decode() for n in h5["keypoint_names"][:]]
            levels = json.loads(g.attrs["noise_levels"])
            errors = h5["marker_errors_m"][:] * 1000
            present = h5["markers/present"][:]
            markers = [n.decode() for n in h5["marker_names"][:]]
        worst = np.nanmax(sd, axis=1)
        top = np.argsort(-np.nan_to_num(worst))[:5]
        p50, p95, p100 = np.nanpercentile(worst, [50, 95, 100])
        print(
            f"{label}: {len(worst)} frames; a frame's largest keypoint sd (3D): median "
            f"{p50:.1f} mm, 95th percentile {p95:.1f} mm, max {p100:.1f} mm; frames above "
            + ", ".join(f"{x} mm {np.mean(worst > x):.1%}" for x in (10, 20, 30, 50))
        )
        print(f"{label}: noise measured {1000 * levels['measured']['sd_m']:.1f} mm, filled "
              f"{1000 * levels['filled']['sd_m']:.1f} mm ({levels['filled']['samples']} "
              f"filled samples); keypoint sd (3D) median {np.nanmedian(sd):.1f} mm, per "
              f"keypoint median "
              + ", ".join(f"{n} {v:.1f}" for n, v in zip(names, np.nanmedian(sd, axis=0),
                                                        strict=True)))  # fmt: skip
        for f in top:
            k = int(np.nanargmax(sd[f]))
            missing = [m for m, p in zip(markers, present[f], strict=True) if not p]
            rms = np.sqrt(np.nanmean(errors[f] ** 2))
            print(f"  frame {f}: largest sd {sd[f, k]:.1f} mm ({names[k]}; its median "
                  f"{np.nanmedian(sd[:, k]):.1f}); marker RMS {rms:.1f} mm; missing in the "
                  f"file: {', '.join(missing) or 'none'}")  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=1200)
    parser.add_argument("--work", type=Path)
    parser.add_argument("--quick", action="store_true", help="pose2sim, low-pass on, only")
    parser.add_argument("--real", action="store_true", help="the real recordings only")
    args = parser.parse_args(argv)
    with work_folder(args.work, prefix="calibrate_uncertainty_") as work:
        models = () if args.real else ("pose2sim",) if args.quick else ("pose2sim", "rajagopal")
        for which in models:
            model = make_model(work, which, args.frames)
            calibration_tables(model, args.quick)
            if which == "pose2sim":
                wrist_gap(model)
                interpolation_error(model)
        if not args.quick:
            real_trials(work)
    return 0


if __name__ == "__main__":
    sys.exit(main())
