"""Our IK and OpenSim 4.6's InverseKinematicsTool side by side, on the same trial and model.

The trial: the shipped pose2sim model scaled by known factors with OpenSim's ScaleTool, moved by
OpenSim along a realistic motion (the pycgm movement, solved on the pose2sim model, played forth
and back to --frames at 120 Hz), its 56 LSTM markers read off by OpenSim, with 2 mm noise,
8 mm soft-tissue artefact and 40 occlusion gaps of up to 0.5 s. Both tools solve with that
scaled model (ours imported with `import-osim`) and the same marker weights (the shared Pose2Sim
IK setup's; its L5_S1 coordinate task is left out, see tests/test_osim_ik.py).
Prints both tools' frames/s (solve only, models loaded) and their ratio, our figure on 1 and 2
processes, both tools' error against the truth (coordinates in degrees, keypoint joint centres
in mm), and our frames/s on the real recordings (pycgm movement, ktk serve; Plug-in Gait set).
Then 1 against 2 processes, on the trial and on a long trial (the trial --repeats times
over), in --scaling-rounds rounds each: the ratio of the fastest runs, the median of the
rounds' ratios, and what two processes can reach on this machine at all
(scripts/parallel_ceiling.py: two copies of one solve at once, the fastest of 5). The
machine's two cores slow down by up to a half, one or both, in spells of seconds, which a
0.3 s run of the 6000-frame trial on 2 processes meets or misses: the fastest runs are the
code's figure, the medians the machine's.
Usage: .venv/bin/python scripts/bench_vs_opensim.py [--frames 6000] [--repeats 8] [--runs 3]
[--scaling-rounds 7] [--work DIR]
OpenSim runs in a child process (scripts/opensim_oracle.py).
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import h5py
import numpy as np
import osim_trials as ot
import parallel_ceiling
import tomllib
from opensim_oracle import call
from work_folder import work_folder

from roofing_pipeline.markers.io import read_markers
from roofing_pipeline.markers.trajectories import MarkerTrajectories
from roofing_pipeline.markers.trc_io import write_trc

REPO = Path(__file__).resolve().parents[1]
REAL = REPO.parent / "shared" / "data" / "real"
SETUPS = REPO.parent / "shared" / "data" / "opensim" / "pose2sim"
CLI = str(Path(sys.executable).with_name("roofing-pipeline"))
MODEL = REPO / "models" / "pose2sim"
FACTORS = {
    **{b: (1.05, 1.05, 1.05) for b in ("femur_r", "femur_l", "tibia_r", "tibia_l")},
    **{b: (0.96, 0.96, 1.03) for b in ("torso", "head", "sacrum")},
    "pelvis": (1.03, 0.98, 1.08),
}


def _cli(*args: str) -> float:
    t0 = time.perf_counter()
    done = subprocess.run([CLI, *args], capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise RuntimeError(f"roofing-pipeline {args[0]}: {done.stderr.strip()}")
    return time.perf_counter() - t0


def _setup_without_tasks(out: Path) -> Path:
    tree = ET.parse(SETUPS / "IK_Setup_Pose2Sim_withHands_LSTM.xml")
    for holder in tree.getroot().iter("objects"):
        for task in holder.findall("IKCoordinateTask"):
            holder.remove(task)
    tree.write(out, encoding="UTF-8", xml_declaration=True)
    return out


def make_trial(work: Path, frames: int) -> dict:
    truth = ot.scale_truth_model(MODEL / "model.osim", work / "truth.osim", FACTORS, mass_kg=75.0)
    motion, rate = ot.realistic_motion(work, REAL, frames=frames, cli=CLI)
    info = call([{"op": "info", "model": str(truth)}])[0]
    names = tuple(info["markers"])
    trial = ot.generate(truth, motion, rate, names)
    markers = ot.add_noise(trial.markers_m, sd_m=0.002, seed=11)
    markers = ot.add_soft_tissue(markers, rate, amplitude_m=0.008, seed=12)
    markers = ot.add_gaps(markers, rate, n_gaps=40, max_s=0.5, seed=13)
    ot.write_trcs(names, markers, rate, work / "trial_lab.trc", work / "trial_ground.trc")
    setup = _setup_without_tasks(work / "ik_setup.xml")
    subject = work / "subject"
    if subject.exists():
        shutil.rmtree(subject)
    _cli("import-osim", str(truth), "--ik-setup", str(setup), "-o", str(subject))
    rotational = {c["name"]: c["motion_type"] != 2 for c in info["coordinates"]}
    return {"truth": truth, "trial": trial, "motion": motion, "rate": rate, "setup": setup,
            "subject": subject, "rotational": rotational}  # fmt: skip


def _errors(coords: dict, keypoints_ground: dict, data: dict) -> tuple[float, float]:
    motion, rotational = data["motion"], data["rotational"]
    angles = [n for n in coords if rotational.get(n) and not n.startswith(("neck", "mtp"))]
    wrap = lambda a: (a + np.pi) % (2 * np.pi) - np.pi  # noqa: E731
    deg = np.rad2deg(np.mean([np.nanmean(np.abs(wrap(coords[n] - motion[n]))) for n in angles]))
    truth = data["trial"].joints
    mm = 1000 * np.mean(
        [
            np.nanmean(np.linalg.norm(keypoints_ground[j] - truth[j], axis=1))
            for j in keypoints_ground
        ]
    )
    return float(deg), float(mm)


def run_opensim(work: Path, data: dict) -> dict:
    frames = len(data["trial"].markers_m)
    mot = work / "opensim.mot"
    setup = ot.ik_setup(data["setup"], mot, model=data["truth"], trc=work / "trial_ground.trc",
                        time_range_s=(0.0, (frames - 1) / data["rate"]))  # fmt: skip
    result = call([{"op": "ik", "setup": str(setup)}])[0]
    _, coords = ot.read_mot(mot, data["rotational"])
    joints = [k["joint"] for k in tomllib.loads((MODEL / "model.toml").read_text())["keypoints"]]
    fk = call([{"op": "fk", "model": str(data["truth"]), "markers": False,
                "coordinates": {k: v.tolist() for k, v in coords.items()}}])[0]  # fmt: skip
    keypoints = {j: np.array(fk["joints"][j]["child"]) for j in joints}
    deg, mm = _errors(coords, keypoints, data)
    return {"fps": frames / result["seconds"], "deg": deg, "mm": mm}


def run_ours(work: Path, data: dict, workers: int) -> dict:
    out = work / f"ours_{workers}"
    if out.exists():
        shutil.rmtree(out)
    config = work / f"workers_{workers}.toml"
    # every chunk in the pool when there are workers (the default keeps short trials in process)
    config.write_text(f"[settings.ik]\nworkers = {workers}\nmin_parallel_frames = 0\n")
    seconds = _cli("ik", str(work / "trial_lab.trc"), "--subject", str(data["subject"]), "-o",
                   str(out), "--no-progress", "--config", str(config))  # fmt: skip
    report = json.loads((out / "ik_report.json").read_text())
    joints = [k["joint"] for k in tomllib.loads((MODEL / "model.toml").read_text())["keypoints"]]
    with h5py.File(out / "ik.h5") as h5:
        names = [str(n) for n in h5["coordinates"].attrs["names"]]
        coords = {n: h5["coordinates"][:, k] for k, n in enumerate(names)}
        kp = h5["keypoints_lab_m"][:] @ ot.R_MODEL_LAB.T
        q = h5["coordinates"][:]
    deg, mm = _errors(coords, {j: kp[:, k] for k, j in enumerate(joints)}, data)
    return {
        "fps": report["frames_per_second"],
        "seconds_command": seconds,
        "deg": deg,
        "mm": mm,
        "restarts": report["random_restarts"],
        "flags": report["flag_counts"],
        "q": q,
        "by_workers": report["chunks_by_workers"],
        "chunks": report["chunks"],
    }


def _long_trial(work: Path, repeats: int) -> Path:
    """The trial played `repeats` times over (the motion goes forth and back, so its
    copies join)."""
    trial = read_markers(work / "trial_lab.trc")
    positions = np.concatenate([trial.positions_m] * repeats)
    long = MarkerTrajectories(trial.labels, positions, rate_hz=trial.rate_hz)
    write_trc(long, work / "long_lab.trc")
    return work / "long_lab.trc"


def scaling(work: Path, trc: Path, data: dict, rounds: int) -> dict:
    """Our frames/s on 1 and 2 processes, `rounds` rounds of both, one after the other and
    in turn first (this machine's speed drifts: the order must not favour either), and the
    largest difference between their coordinates."""
    fps, coords, busy = {1: [], 2: []}, {}, []
    for r in range(rounds):
        for workers in (1, 2) if r % 2 == 0 else (2, 1):
            target = work / f"scaling_{workers}"
            if target.exists():
                shutil.rmtree(target)
            config = work / f"workers_{workers}.toml"
            _cli("ik", str(trc), "--subject", str(data["subject"]), "-o", str(target),
                 "--no-progress", "--config", str(config))  # fmt: skip
            report = json.loads((target / "ik_report.json").read_text())
            fps[workers].append(report["frames_per_second"])
            if workers == 2:
                busy.append(report["processes_busy"])
            with h5py.File(target / "ik.h5") as h5:
                coords[workers] = h5["coordinates"][:]
    same = float(np.nanmax(np.abs(coords[1] - coords[2])))
    return {"frames": len(coords[1]), "fps": fps, "same": same, "busy": busy}


def _print_scaling(label: str, found: dict, ceiling: float) -> None:
    """Both readings of 2 vs 1 process: the fastest run of each (what the code does when the
    machine lets it: best-of, as timeit takes), and the median of the rounds' ratios."""
    one, two = (np.asarray(found["fps"][w], dtype=float) for w in (1, 2))
    best = two.max() / one.max()
    print(f"{label} ({found['frames']} frames), {len(one)} rounds: 1 process {_spread(one)} "
          f"frames/s, 2 processes {_spread(two)}; 2 vs 1: fastest runs {best:.2f}x "
          f"({100 * best / ceiling:.0f} % of the machine's ceiling), rounds "
          f"{_ratios(two, one)}; 2 processes busy {100 * np.median(found['busy']):.1f} % "
          f"(median; ik_report.json processes_busy); coordinates equal to "
          f"{found['same']:.1e}")  # fmt: skip


def real_speed(work: Path, runs: int) -> dict:
    """(frames/s of each of `runs` runs, marker RMS mm) per (model, recording), 1 process."""
    out = {}
    for model in ("pose2sim", "human36"):
        pycgm = work / f"real_{model}"
        _cli("scale", str(REAL / "pycgm" / "Static_trial.c3d"), "--model", model, "--markerset",
             "plug_in_gait", "--mass", "85", "-o", str(pycgm / "subject"))  # fmt: skip
        serve = REAL / "ktk" / "kinematics_tennis_serve.c3d"
        _cli("scale", str(serve), "--model", model, "--markerset", "plug_in_gait", "-o",
             str(pycgm / "ktk_subject"))  # fmt: skip
        for label, trial, subject in (
            ("pycgm movement", REAL / "pycgm" / "Movement_trial.c3d", pycgm / "subject"),
            ("ktk serve", serve, pycgm / "ktk_subject"),
        ):
            target = pycgm / label.replace(" ", "_")
            fps = []
            for _ in range(runs):
                _cli("ik", str(trial), "--subject", str(subject), "-o", str(target),
                     "--no-progress", "--workers", "1")  # fmt: skip
                report = json.loads((target / "ik_report.json").read_text())
                fps.append(report["frames_per_second"])
            out[(model, label)] = (fps, 1000 * report["marker_rms_mean_m"])
    return out


def _spread(values) -> str:
    """'median (min-max)' of a few figures."""
    v = np.asarray(values, dtype=float)
    return f"{np.median(v):.0f} ({v.min():.0f}-{v.max():.0f})"


def _ratios(a, b) -> str:
    """'median (min-max)' of the paired ratios a_i / b_i."""
    r = np.asarray(a, dtype=float) / np.asarray(b, dtype=float)
    return f"{np.median(r):.2f}x ({r.min():.2f}-{r.max():.2f})"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=6000)
    parser.add_argument("--repeats", type=int, default=8, help="copies in the long trial")
    parser.add_argument("--work", type=Path, help="working folder (default: a temporary one)")
    parser.add_argument("--runs", type=int, default=3, help="rounds of OpenSim against ours")
    parser.add_argument("--scaling-rounds", type=int, default=7, help="rounds of 1 vs 2 processes")
    args = parser.parse_args(argv)
    with work_folder(args.work, prefix="bench_vs_opensim_") as work:
        data = make_trial(work, args.frames)
        # Rounds of OpenSim, ours on 1 and ours on 2 processes, one after the other: this
        # machine's speed drifts by a third over minutes, so each round's ratios are paired.
        theirs, ours = [], {1: [], 2: []}
        for _ in range(args.runs):
            theirs.append(run_opensim(work, data))
            for w in (1, 2):
                ours[w].append(run_ours(work, data, w))
        _print_trial(data, theirs, ours)
        ceiling = parallel_ceiling.measure(work / "trial_lab.trc", data["subject"])
        alone, together = ceiling["alone_s"], max(ceiling["together_s"])
        print(f"machine ceiling: one solve alone {alone:.3f} s, two copies at once "
              f"{together:.3f} s each (fastest of 5): 2 processes reach "
              f"{ceiling['ceiling']:.2f}x one")  # fmt: skip
        trial = scaling(work, work / "trial_lab.trc", data, args.scaling_rounds)
        _print_scaling("the trial", trial, ceiling["ceiling"])
        long = scaling(work, _long_trial(work, args.repeats), data, args.scaling_rounds)
        _print_scaling(f"long trial (the trial {args.repeats} times)", long, ceiling["ceiling"])
        for (model, label), (fps, rms) in real_speed(work, args.runs).items():
            print(f"real {label} ({model}, Plug-in Gait): {_spread(fps)} frames/s, "
                  f"marker RMS {rms:.1f} mm")  # fmt: skip
    return 0


def _print_trial(data: dict, theirs: list[dict], ours: dict[int, list[dict]]) -> None:
    frames = len(data["trial"].markers_m)
    print(f"trial: {frames} frames at {data['rate']:.0f} Hz, 56 markers (49 weighted), 2 mm "
          f"noise, 8 mm soft tissue, 40 gaps; {len(theirs)} rounds, frames/s as median "
          "(min-max), ratios paired within a round")  # fmt: skip
    print("| tool | frames/s | vs OpenSim | coordinates to truth | joint centres to truth |")
    print("|---|---|---|---|---|")
    their_fps = [t["fps"] for t in theirs]
    print(f"| OpenSim 4.6 IK tool | {_spread(their_fps)} | 1.0x | {theirs[0]['deg']:.2f} deg "
          f"| {theirs[0]['mm']:.2f} mm |")  # fmt: skip
    for w, runs in ours.items():
        fps = [r["fps"] for r in runs]
        label = f"ours, {w} process{'es' if w > 1 else ''}"
        print(f"| {label} | {_spread(fps)} | {_ratios(fps, their_fps)} | "
              f"{runs[0]['deg']:.2f} deg | {runs[0]['mm']:.2f} mm |")  # fmt: skip
    same = float(np.nanmax(np.abs(ours[1][0]["q"] - ours[2][0]["q"])))
    two = [r["fps"] for r in ours[2]]
    print(f"1 and 2 processes: coordinates equal to {same:.1e}; random restarts "
          f"{ours[1][0]['restarts']}; flags {ours[1][0]['flags']}")  # fmt: skip
    print(f"`ik` command, 1 process: {ours[1][0]['seconds_command']:.1f} s end to end")
    shares = ", ".join(f"{r['by_workers']} of {r['chunks']}" for r in ours[2])
    print(f"chunks solved by the worker, per 2-process round (frames/s {two}): {shares}")


if __name__ == "__main__":
    sys.exit(main())
