"""`roofing-pipeline ik`: weighted marker-tracking inverse kinematics of a trial."""

from __future__ import annotations

import argparse
from pathlib import Path

from roofing_pipeline.cli.arguments import (
    add_lab_up,
    add_time_range,
    add_units,
    clean_from_flags,
    non_negative,
    positive,
    positive_int,
    time_range,
    with_flag,
)


def register(subparsers) -> None:
    p = subparsers.add_parser("ik", help="inverse kinematics of a trial on a scaled subject")
    p.add_argument("trial", type=Path, help="trial (.c3d or .trc)")
    p.add_argument(
        "--subject",
        required=True,
        type=Path,
        help="subject folder from `scale`, or a model folder from `import-osim` of a model "
        "already scaled (in the OpenSim GUI, say), imported with its IK setup",
    )
    p.add_argument("-o", "--output", type=Path, required=True, help="trial folder to write")
    p.add_argument(
        "--config", type=Path, help="settings TOML ([settings.clean], [settings.ik] tables)"
    )
    add_time_range(
        p,
        what="solve the frames nearest A to B",
        default="the IK setup's time range when the trial is its marker file, else the whole trial",
    )
    p.add_argument("--workers", type=positive_int, help="processes solving chunks (default 2)")
    p.add_argument(
        "--max-gap-s", type=non_negative, help="longest spline-filled gap (s, default 0.2)"
    )
    p.add_argument(
        "--lowpass-hz",
        type=positive,
        help="Butterworth cut-off of the markers (Hz, default 20; skipped below 80 Hz)",
    )
    p.add_argument(
        "--no-lowpass",
        action="store_true",
        help="do not low-pass the markers (as OpenSim's IK tool, which filters nothing)",
    )
    p.add_argument(
        "--uncertainty",
        action="store_true",
        help="write every frame's error bars to ik.h5 uncertainty/ (settings.ik.uncertainty; "
        "off by default: 10-14 %% more time)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_lab_up(p)
    add_units(p)
    p.set_defaults(run=run)


def options_of(args: argparse.Namespace):
    """IKOptions of --config (its tables) and the flags given, which override it; each
    setting checked by its dataclass, errors naming the file or the flag."""
    from roofing_pipeline.config.session import PipelineSettings, load_settings
    from roofing_pipeline.trial.run_ik import IKOptions

    settings = PipelineSettings() if args.config is None else load_settings(args.config)
    clean, ik, origins = settings.clean, settings.ik, dict(settings.origins)
    if args.workers is not None:
        ik = with_flag(ik, "--workers", workers=args.workers)
    if args.uncertainty:
        ik = with_flag(ik, "--uncertainty", uncertainty=True)
    clean, origins = clean_from_flags(clean, args, origins)
    return IKOptions(clean=clean, ik=ik, time_range_s=time_range(args), origins=origins)


def run(args: argparse.Namespace) -> int:
    from roofing_pipeline.atomic import prepare_output

    prepare_output(args.output, folder=True)  # a bad output path fails before the work
    from roofing_pipeline.trial.run_ik import run_ik

    options = options_of(args)
    report = run_ik(
        args.trial,
        args.subject,
        args.output,
        options,
        progress=not args.no_progress,
        lab_up=args.lab_up,
        units=args.units,
    )
    print(format_ik_summary(report))
    print(f"wrote {args.output}/ (ik.h5, ik.mot, marker_errors.sto, ik_report.json)")
    return 0


def format_ik_summary(report: dict) -> str:
    """One paragraph: frames, marker RMS / max, worst marker, speed, flags."""
    rms, peak = report["marker_rms_mean_m"], report["marker_max_m"]
    flags = ", ".join(f"{k} {v}" for k, v in report["flag_counts"].items()) or "none"
    return (
        f"{report['frames_solved']}/{report['frames']} frames solved; marker RMS mean "
        f"{(rms or 0) * 1000:.1f} mm, max {(peak or 0) * 1000:.1f} mm ({report['worst_marker']}); "
        f"{report['frames_per_second']:.0f} frames/s; flags: {flags}"
    )
