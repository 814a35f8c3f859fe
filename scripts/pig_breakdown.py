"""Where the default model's marker error on real Plug-in Gait recordings comes from (issue 27).

On the shared recordings (pycgm static + stair-descent movement, Vicon Nexus; ktk tennis serve,
scaled on its stillest second), with the default model (pose2sim) and its Plug-in Gait set:
- per marker: class, IK and placement weights, fixed or placed, the static fit before and
  after placement, and the trial RMS; with --before OLD.toml the same for another set (the set
  before issue 27: `git show 16b87ab:models/pose2sim/markersets/plug_in_gait.toml`);
- the static pose the placer settled on against a plausible standing pose (coordinates
  outside it or on their clamped limit);
- the generic positions of the markers against the model's own bony landmarks (its *_study
  markers) and OpenSim's Rajagopal 2016 markers (the same body frames);
- model-free evidence: how rigid each marker cluster stays between the static and the trial
  (what any rigid segment could reach), the mean error direction of the trunk and arm markers
  (the trunk pulled down towards the arms), the shoulder centre the movement's elbows turn
  about against the model's;
- with --opensim: OpenSim 4.6's IK tool on the same subject model, markers and weights (the
  solver is not the cause: it gives the same marker RMS);
- with --verdicts: the verdict of the real trials, OpenSim's Gait2354 walk and planted faults
  (a marker swap, a wrong static, a trial of another subject).
Usage: .venv/bin/python scripts/pig_breakdown.py [--before OLD.toml] [--verdicts] [--opensim]
[--work DIR]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import pig_evidence as ev
from work_folder import work_folder

REPO = Path(__file__).resolve().parents[1]
REAL = REPO.parent / "shared" / "data" / "real"
CLI = str(Path(sys.executable).with_name("roofing-pipeline"))
PYCGM = (REAL / "pycgm" / "Static_trial.c3d", REAL / "pycgm" / "Movement_trial.c3d", "85")
KTK = (REAL / "ktk" / "kinematics_tennis_serve.c3d",) * 2 + (None,)


def run(*args: str) -> str:
    done = subprocess.run([CLI, *args], capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise RuntimeError(f"roofing-pipeline {args[0]} failed: {done.stderr.strip()}")
    return done.stdout


def scale_and_solve(markerset: str, recording: tuple, work: Path) -> tuple[Path, Path]:
    """Subject and trial folders of one recording with one marker set (made once)."""
    static, trial, mass = recording
    subject, out = work / "subject", work / "trial"
    if not (out / "ik.h5").is_file():
        extra = ("--mass", mass) if mass else ()
        run("scale", str(static), "--markerset", markerset, *extra, "-o", str(subject))
        run("ik", str(trial), "--subject", str(subject), "-o", str(out), "--no-progress")
    return subject, out


def per_marker_table(runs: dict[str, tuple[Path, Path]]) -> None:
    """Markdown table: one row per marker, the columns of each run (set x recording)."""
    first_subject = next(iter(runs.values()))[0]
    sets = {label: ev.markerset(subject) for label, (subject, _) in runs.items()}
    head = "| marker | " + " | ".join(
        f"{label}: class, weights IK/placement, static before/after, trial RMS" for label in runs
    )
    print(head + " |")
    print("|---" * (len(runs) + 1) + "|")
    for name in ev.markerset(first_subject).names:
        cells = [name]
        for label, (subject, trial) in runs.items():
            cells.append(ev.marker_cell(sets[label], subject, trial, name))
        print("| " + " | ".join(cells) + " |")
    print()
    for label, (subject, trial) in runs.items():
        print(f"{label}: {ev.trial_line(subject, trial)}")
    print()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--before", type=Path, help="another Plug-in Gait set to compare")
    parser.add_argument("--verdicts", action="store_true", help="real trials and faults")
    parser.add_argument("--opensim", action="store_true", help="OpenSim's IK of the same inputs")
    parser.add_argument("--work", type=Path, help="working folder (default: a temporary one)")
    args = parser.parse_args(argv)
    with work_folder(args.work, prefix="pig_breakdown_") as work:
        sets = {"now": "plug_in_gait"}
        if args.before:
            sets = {"before": str(args.before.resolve()), **sets}
        runs = {}
        for label, markerset in sets.items():
            for recording, data in (("pycgm", PYCGM), ("ktk", KTK)):
                runs[f"{recording} {label}"] = scale_and_solve(
                    markerset, data, work / label / recording
                )
        for recording in ("pycgm", "ktk"):
            print(f"## Per marker, {recording} (mm)\n")
            per_marker_table({k: v for k, v in runs.items() if k.startswith(recording)})
        for label, (subject, _) in runs.items():
            print(f"## Static pose the placer settled on, {label} (deg)\n")
            ev.print_static_pose(subject)
        print("## Generic positions against the model's bony landmarks (mm)\n")
        ev.print_generic_positions(REPO / "models" / "pose2sim")
        print("## Model-free evidence, pycgm\n")
        subject = runs["pycgm now"][0]
        ev.print_cluster_rigidity(PYCGM[0], PYCGM[1], subject)
        for label in sets:
            ev.print_error_directions(runs[f"pycgm {label}"][1], label)
        ev.print_shoulder_centres(PYCGM[1], subject)
        if args.opensim:
            print("## OpenSim 4.6's IK tool on the same model, markers and weights (pycgm)\n")
            for label in sets:
                subject, trial = runs[f"pycgm {label}"]
                theirs = ev.opensim_ik_rms(subject, PYCGM[1], work / label / "opensim")
                ours = json.loads((trial / "ik_report.json").read_text())["marker_rms_mean_m"]
                print(f"{label}: OpenSim {theirs * 1000:.1f} mm, ours {ours * 1000:.1f} mm")
            print()
        if args.verdicts:
            import pig_faults

            print("## Verdicts\n")
            pig_faults.print_verdicts(work / "faults", runs["pycgm now"], runs["ktk now"], run)
    return 0


if __name__ == "__main__":
    sys.exit(main())
