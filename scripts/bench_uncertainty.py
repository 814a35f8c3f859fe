"""What the error bars cost: `ik` with and without uncertainty on the OpenSim-made bench trial.

The trial is scripts/bench_vs_opensim.py's (the pose2sim model scaled by known factors,
moved by OpenSim along the pycgm movement played to --frames at 120 Hz, 56 markers, 2 mm
noise, 8 mm soft tissue, 40 gaps). Rounds of `ik` on one process with settings.ik.uncertainty
false and true, in turn first (this machine's speed drifts); prints ik_report.json's
frames/s (solve and outputs, the uncertainty's included) as median (min-max) and the paired
ratio of the rounds, and the error bars' own time within the runs with them (ik_report.json
uncertainty_seconds, against the rest of solve_seconds: free of the drift between runs);
then the same on the real pycgm movement (pose2sim, Plug-in Gait).
Usage: .venv/bin/python scripts/bench_uncertainty.py [--frames 6000] [--rounds 7] [--work DIR]
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path

import numpy as np
from bench_vs_opensim import REAL, _cli, _ratios, _spread, make_trial
from work_folder import work_folder


def _run(trc: Path, subject: Path, work: Path, uncertainty: bool) -> dict:
    """ik_report.json of one `ik` run (one process)."""
    out = work / f"ours_{uncertainty}"
    if out.exists():
        shutil.rmtree(out)
    config = work / f"uncertainty_{uncertainty}.toml"
    config.write_text(f"[settings.ik]\nworkers = 1\nuncertainty = {str(uncertainty).lower()}\n")
    _cli("ik", str(trc), "--subject", str(subject), "-o", str(out), "--no-progress",
         "--config", str(config))  # fmt: skip
    return json.loads((out / "ik_report.json").read_text())


def rounds(trc: Path, subject: Path, work: Path, n: int) -> dict[bool, list[dict]]:
    reports: dict[bool, list[dict]] = {False: [], True: []}
    for r in range(n):
        for flag in (False, True) if r % 2 == 0 else (True, False):
            reports[flag].append(_run(trc, subject, work, flag))
    return reports


def _print(label: str, reports: dict[bool, list[dict]]) -> None:
    off, on = (np.asarray([r["frames_per_second"] for r in reports[f]]) for f in (False, True))
    cost = 100 * (np.median(off / on) - 1)
    own = np.asarray([r["uncertainty_seconds"] for r in reports[True]])
    share = 100 * own / (np.asarray([r["solve_seconds"] for r in reports[True]]) - own)
    print(
        f"{label}: without {_spread(off)} frames/s, with {_spread(on)}; without / with "
        f"{_ratios(off, on)} paired by round: the error bars cost {cost:.1f} % of the IK "
        f"time (median); their own time in the runs with them {1000 * np.median(own):.1f} "
        f"ms, {np.median(share):.1f} % ({share.min():.1f}-{share.max():.1f}) of the rest"
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=6000)
    parser.add_argument("--rounds", type=int, default=7)
    parser.add_argument("--work", type=Path)
    args = parser.parse_args(argv)
    with work_folder(args.work, prefix="bench_uncertainty_") as work:
        data = make_trial(work, args.frames)
        _print(
            f"OpenSim-made bench trial ({args.frames} frames), 1 process, {args.rounds} rounds",
            rounds(work / "trial_lab.trc", data["subject"], work, args.rounds),
        )
        subject = work / "pycgm_subject"
        _cli("scale", str(REAL / "pycgm" / "Static_trial.c3d"), "--markerset", "plug_in_gait",
             "--mass", "85", "-o", str(subject))  # fmt: skip
        _print(
            f"real pycgm movement (323 frames), 1 process, {args.rounds} rounds",
            rounds(REAL / "pycgm" / "Movement_trial.c3d", subject, work, args.rounds),
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
