"""`roofing-pipeline report`: HTML quality report of a trial folder or a whole run folder."""

from __future__ import annotations

import argparse
from pathlib import Path

from roofing_pipeline.cli.arguments import finite, positive, positive_int


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "report", help="HTML quality report (figures, verdict) of a trial or run folder"
    )
    p.add_argument("folder", type=Path, help="trial folder (with ik.h5) or run folder (trials/)")
    p.add_argument("-o", "--output", type=Path, help="report folder (default FOLDER/report)")
    p.add_argument("--session", type=Path, help="session file: videos, calibration, truth")
    p.add_argument("--truth", type=Path, help="truth HDF5 of a synthetic trial (trial only)")
    p.add_argument("--reference", type=Path, help="reference .mot to overlay (trial only)")
    p.add_argument("--subject", type=Path, help="subject folder (trial only; default: found)")
    p.add_argument("--calibration", type=Path, help="camera rig file (trial only)")
    p.add_argument(
        "--video", action="append", default=[], metavar="CAMERA=FILE", help="video per camera"
    )
    p.add_argument("--sync-offset-s", type=finite, default=0.0, help="video frame 0 time (s)")
    p.add_argument("--rate-ratio", type=positive, default=1.0, help="mocap samples per video frame")
    p.add_argument(
        "--workers",
        type=positive_int,
        default=2,
        help="processes rendering a run's pages (default 2)",
    )
    p.add_argument("--scheduler", metavar="ADDRESS", help="render a run's pages on Dask")
    p.set_defaults(run=run)


def _videos(args: argparse.Namespace):
    from roofing_pipeline.errors import ConfigError
    from roofing_pipeline.report.reprojection import TrialVideos

    videos = {}
    for item in args.video:
        camera, sep, path = item.partition("=")
        if not sep or not camera or not path:
            raise ConfigError(f"--video {item!r}: expected CAMERA=FILE")
        videos[camera] = Path(path)
    if args.calibration is None:
        if videos:
            raise ConfigError("--video needs --calibration")
        return None
    return TrialVideos(args.calibration, videos, args.sync_offset_s, args.rate_ratio)


def _trial(args: argparse.Namespace) -> Path:
    from roofing_pipeline.config.session import load_session
    from roofing_pipeline.report import session as rs

    video, truth = _videos(args), args.truth
    if args.session is not None:
        config = load_session(args.session)
        found = rs.session_trial(config, args.folder)
        if found is not None:
            subject, entry = found
            video = video or rs.trial_videos(entry)
            truth = truth or rs.truth_file(config, subject, entry.name)
    return rs.write_trial_report(
        args.folder,
        reference_mot=args.reference,
        truth_h5=truth,
        subject_dir=args.subject,
        video=video,
        out_dir=args.output,
    )


def run(args: argparse.Namespace) -> int:
    from roofing_pipeline.errors import InputFileError
    from roofing_pipeline.report.session import write_run_report

    folder = args.folder
    if (folder / "ik.h5").is_file():
        path = _trial(args)
    elif (folder / "trials").is_dir():
        trial_only = [args.truth, args.reference, args.subject, args.calibration, *args.video]
        if any(x for x in trial_only):
            raise InputFileError(folder, "a run folder takes only --session and --output")
        path = write_run_report(folder, session=args.session, out_dir=args.output,
                                workers=args.workers, scheduler=args.scheduler)  # fmt: skip
    else:
        raise InputFileError(folder, "neither a trial folder (ik.h5) nor a run folder (trials/)")
    print(f"report: {path}")
    return 0
