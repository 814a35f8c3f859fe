"""OpenSim's Gait2354 example pipeline, as shipped, by OpenSim 4.6 and by us: prints the figures.

    python scripts/bench_gait2354.py [--work DIR]

Both pipelines (scripts/gait2354.py): OpenSim's ScaleTool on subject01_Setup_Scale.xml, its IK
tool converged (1e-8) on the model it made and on its converged placement; ours import-osim,
scale, ik from the shared files in place. Prints scale factors, placed markers and coordinates
against OpenSim, both against the published OutputReference, the static fit before and after
placement, and the seconds of each step (ours through the CLI, process start included).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import gait2354 as g


def _angles(errors: dict, rotational: dict) -> str:
    values = [v for n, v in errors["per_coordinate"].items() if rotational.get(n)]
    metres = [v[0] for n, v in errors["per_coordinate"].items() if not rotational.get(n)]
    worst = max(values, key=lambda v: v[0])[0]
    mean = float(np.mean([v[1] for v in values]))
    return (
        f"{mean:.3f} deg mean, {worst:.3f} deg max, translations {max(metres):.3f} mm max "
        f"({errors['rows']} frames)"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--work", type=Path, help="folder to run in (default: a temporary one)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        work = args.work or Path(tmp)
        runs = g.run_both(work, cli=str(Path(sys.executable).with_name("roofing-pipeline")))
        rot = g.rotational_columns(runs.opensim_model)
        factors = g.factor_errors(runs.ours_subject / "scale_report.json", runs.opensim_scales)
        placed = g.placement_errors(runs, rot)
        worst = max(placed, key=placed.get)
        print(f"scale factors vs OpenSim's ScaleTool: {100 * max(factors.values()):.5f} % max")
        print(
            f"placed markers vs OpenSim's converged placement: {1000 * placed[worst]:.3f} mm "
            f"max ({worst}), median {1000 * float(np.median(list(placed.values()))):.4f} mm"
        )
        ik = runs.ours_trial / "ik.mot"
        for label, ref in (
            ("OpenSim converged (its placement converged too)", runs.converged_ik_mot),
            ("OpenSim converged IK on its ScaleTool's model", runs.opensim_ik_mot),
        ):
            print(f"coordinates vs {label}: {_angles(g.coordinate_errors(ik, ref, rot), rot)}")
        published = g.PUBLISHED / "subject01_walk1_ik.mot"
        for label, mot in (("ours", ik), ("OpenSim 4.6", runs.opensim_ik_mot)):
            errors = g.coordinate_errors(mot, published, rot, tolerance_s=0.008)
            print(f"{label} vs the published OutputReference IK: {_angles(errors, rot)}")
        report = json.loads((runs.ours_subject / "scale_report.json").read_text())
        for key in ("static_fit_before_placement", "static_fit_after_placement"):
            fit = report[key]
            print(
                f"{key}: RMS {1000 * fit['rms_m']:.1f} mm, max {1000 * fit['max_m']:.1f} mm "
                f"({fit['worst_marker']})"
            )
        print("seconds: " + ", ".join(f"{k} {v:.2f}" for k, v in runs.seconds.items()))


if __name__ == "__main__":
    main()
