"""Marker offsets refined on the movement (as AddBiomechanics fits them): a lower marker RMS,
not better labels (issue 27's evidence; why `scale` places on the static only).

Refinement: the IK of the movement with the static's placement, then each placed (not
anatomical) marker moved to its mean position in its body's frame over the fitted frames,
then the IK again. Two figures:
- real pycgm movement (pose2sim, Plug-in Gait, scaled on its static): refined on the first
  half of the frames, the marker RMS of the fitted half and of the held-out half;
- an OpenSim-made trial with a known truth (calibrate_uncertainty's pose2sim trial, 2 mm noise
  and 8 mm soft tissue, seeded): the exact marker set, the same with every placed marker moved
  by a seeded 12 mm per axis (a biased static), and that set refined on the first half; the
  held-out half's marker RMS, joint-centre error (mm) and angle error (deg) against the truth.
Usage: .venv/bin/python scripts/refine_on_movement.py [--work DIR] (OpenSim in a child process)
"""

from __future__ import annotations

import argparse
import dataclasses
import shutil
import subprocess
import sys
from pathlib import Path

import calibrate_uncertainty as cu
import numpy as np
import osim_trials as ot
import pinocchio as pin
from work_folder import work_folder

from roofing_pipeline.ik.problem import build_ik_problem
from roofing_pipeline.ik.settings import IKSettings
from roofing_pipeline.ik.trial import solve_trial
from roofing_pipeline.markers.cleaning import CleanSettings, clean_markers
from roofing_pipeline.markers.io import read_markers
from roofing_pipeline.model.markerset_io import to_toml
from roofing_pipeline.subject.folder import load_subject

REAL = Path(__file__).resolve().parents[2] / "shared" / "data" / "real" / "pycgm"
CLI = str(Path(sys.executable).with_name("roofing-pipeline"))


def _solve(human, markerset, trajectories):
    problem = build_ik_problem(human, markerset, IKSettings(workers=1))
    result = solve_trial(problem, trajectories, workers=1).result
    weighted = np.array([m.weight > 0 for m in markerset.markers])
    rms = np.sqrt(np.nanmean(result.marker_errors_m[:, weighted] ** 2, axis=1))
    return result, rms


def refine(human, markerset, trajectories, frames: np.ndarray):
    """The marker set with each placed marker at its mean body-frame position over `frames`
    of the IK with `markerset`; and that IK's per-frame marker RMS (m)."""
    result, rms = _solve(human, markerset, trajectories)
    data, column = human.model.createData(), {n: i for i, n in enumerate(trajectories.labels)}
    seen: dict[str, list[np.ndarray]] = {m.name: [] for m in markerset.markers}
    for f in np.flatnonzero(frames & np.isfinite(result.coordinates[:, 0])):
        q = human.q_of(result.p_lab_root_m[f], result.R_lab_root[f], result.coordinates[f])
        pin.framesForwardKinematics(human.model, data, q)
        for m in markerset.markers:
            target = trajectories.positions_m[f, column[m.name]] if m.name in column else None
            if not m.anatomical and target is not None and np.all(np.isfinite(target)):
                local = data.oMf[human.body_frame_id(m.body)].actInv(target)
                seen[m.name].append(np.asarray(local))
    moved = tuple(
        dataclasses.replace(m, offset_m=tuple(map(float, np.mean(seen[m.name], axis=0))))
        if seen[m.name]
        else m
        for m in markerset.markers
    )
    return markerset.with_markers(moved), rms


def real_pycgm(work: Path) -> None:
    subject_dir = work / "pycgm_subject"
    subprocess.run(
        [
            CLI,
            "scale",
            str(REAL / "Static_trial.c3d"),
            "--markerset",
            "plug_in_gait",
            "--mass",
            "85",
            "-o",
            str(subject_dir),
        ],
        check=True,
        capture_output=True,
    )
    subject = load_subject(subject_dir)
    markerset = subject.markerset
    trajectories = clean_markers(
        read_markers(REAL / "Movement_trial.c3d"),
        settings=CleanSettings(),
        clusters=markerset.clusters,
    ).markers
    fit = np.arange(trajectories.n_frames) < trajectories.n_frames // 2
    refined, before = refine(subject.human, markerset, trajectories, fit)
    _, after = _solve(subject.human, refined, trajectories)
    print("real pycgm movement, marker RMS (mm), fitted half / held-out half:")
    for label, rms in (("static placement", before), ("refined on the first half", after)):
        print(f"  {label}: {1e3 * np.nanmean(rms[fit]):.1f} / {1e3 * np.nanmean(rms[~fit]):.1f}")


def opensim_made(work: Path) -> None:
    model = cu.make_model(work, "pose2sim", 1200)
    markers = ot.add_noise(model["trial"].markers_m, sd_m=0.002, seed=51)
    markers = ot.add_soft_tissue(markers, model["rate"], amplitude_m=0.008, seed=52)
    folder = model["folder"]
    ot.write_trcs(
        model["names"],
        markers,
        model["rate"],
        folder / "refine_lab.trc",
        folder / "refine_ground.trc",
    )
    subject = load_subject(model["subject"])
    exact = subject.markerset
    rng = np.random.default_rng(7)
    biased = exact.with_markers(
        tuple(
            m
            if m.anatomical
            else dataclasses.replace(
                m, offset_m=tuple(map(float, np.add(m.offset_m, rng.normal(0.0, 0.012, 3))))
            )
            for m in exact.markers
        )
    )
    trajectories = clean_markers(
        read_markers(folder / "refine_lab.trc"), settings=CleanSettings(), clusters=exact.clusters
    ).markers
    held = np.arange(len(markers)) >= len(markers) // 2
    refined, _ = refine(subject.human, biased, trajectories, ~held)
    print("\nOpenSim-made trial (truth known), held-out half: marker RMS, joint centres, angles")
    for label, markerset in (
        ("exact offsets", exact),
        ("biased by 12 mm per axis", biased),
        ("biased, refined on the first half", refined),
    ):
        _, rms = _solve(subject.human, markerset, trajectories)
        kp_mm, angle_deg = _truth_errors(model, markers, markerset, label)
        print(
            f"  {label}: {1e3 * np.nanmean(rms[held]):.2f} mm, "
            f"{np.nanmean(kp_mm[held]):.2f} mm, {np.nanmean(angle_deg[held]):.2f} deg"
        )


def _truth_errors(model: dict, markers: np.ndarray, markerset, label: str):
    """(F, K) joint-centre errors (mm) and (F, angles) angle errors (deg) of our IK with
    `markerset`, against the OpenSim-made truth."""
    subject_dir = model["folder"] / f"subject_{label.split()[0]}_{len(label)}"
    if subject_dir.exists():
        shutil.rmtree(subject_dir)
    shutil.copytree(model["subject"], subject_dir)
    (subject_dir / "markerset.toml").write_text(to_toml(markerset))
    case = dict(model, subject=subject_dir)
    ours = cu.solve(case, markers, subject_dir.name, lowpass=True)
    errors = cu.coverage(case, ours)
    kp_mm = 1000 * np.linalg.norm(errors["kp_error"], axis=2)
    return kp_mm, np.rad2deg(np.abs(errors["angle_error"]))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--work", type=Path)
    args = parser.parse_args(argv)
    with work_folder(args.work, prefix="refine_on_movement_") as work:
        real_pycgm(work)
        opensim_made(work)
    return 0


if __name__ == "__main__":
    sys.exit(main())
