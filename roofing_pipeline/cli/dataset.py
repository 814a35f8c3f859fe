"""`roofing-pipeline to-kinematicnet` and `check-kinematicnet`: a dataset HDF5 to KinematicNet's
annotations and images, and the check of such a folder before training.

(`export-h5`, which writes the dataset, is run by the session runner: it needs scale and ik.)
"""

from __future__ import annotations

import argparse
from pathlib import Path


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "to-kinematicnet",
        help="write annotations.npy and images/ for the KinematicNet training repository",
    )
    p.add_argument("dataset", type=Path, help="dataset HDF5 written by export-h5")
    p.add_argument("out_dir", type=Path, help="folder to write (replaced if a conversion)")
    p.add_argument(
        "--frames",
        choices=("full", "crops"),
        default="full",
        help="full: video frames, for the reader's default crop: true (default); "
        "crops: the stored crops, for crop: false (its K are then the full frame's)",
    )
    p.add_argument(
        "--undistort",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="write undistorted full frames, K kept and dist zero (default), as the reader "
        "projects with a pinhole model; --no-undistort keeps the recorded frames",
    )
    p.add_argument(
        "--rotations",
        choices=("seed", "full"),
        default="seed",
        help="seed: ankles and wrists identity, as the original training data (default); "
        "full: every solved rotation",
    )
    p.add_argument(
        "--subject-map",
        metavar="OLD=NEW,...",
        help="rename subjects on the way out, e.g. S1=S04,S2=S05 (the repository "
        "hard-codes S04..S10)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(run=run)
    c = subparsers.add_parser(
        "check-kinematicnet",
        help="check a to-kinematicnet folder before training (exit 2 on what trains wrong)",
    )
    c.add_argument("out_dir", type=Path, help="folder written by to-kinematicnet")
    _check_flags(c)
    c.set_defaults(run=run_check)


def _check_flags(p: argparse.ArgumentParser) -> None:
    from roofing_pipeline.config.export import KinematicNetCheckSettings

    d = KinematicNetCheckSettings()
    for flag, value, what in (
        ("--cuboid-half-side-mm", d.cuboid_half_side_mm, "half side of the cuboid (mm)"),
        ("--min-inside-fraction", d.min_inside_fraction, "least fraction of keypoints in boxes"),
        ("--max-distortion-px", d.max_distortion_px, "distortion at keypoints that is an error"),
    ):
        p.add_argument(flag, type=float, default=value, help=f"{what} (default {value:g})")


def run(args: argparse.Namespace) -> int:
    from roofing_pipeline.dataset.kinematicnet import to_kinematicnet
    from roofing_pipeline.dataset.kinematicnet_check import check_kinematicnet
    from roofing_pipeline.dataset.kinematicnet_labels import parse_subject_map

    summary = to_kinematicnet(
        args.dataset,
        args.out_dir,
        frames=args.frames,
        undistort=args.undistort,
        rotations=args.rotations,
        subject_map=parse_subject_map(args.subject_map) if args.subject_map else None,
        progress=not args.no_progress,
    )
    dropped = f"; {summary.views_dropped} views left the undistorted image" * bool(
        summary.views_dropped
    )
    print(
        f"wrote {summary.out_dir}/annotations.npy ({summary.n_samples} samples, rotations "
        f"{summary.rotations}) and {summary.n_images} {summary.frames} images "
        f"({'undistorted' if summary.undistorted else 'as recorded'}{dropped}) in "
        f"{summary.seconds:.1f} s"
    )
    check = check_kinematicnet(summary.out_dir)
    print(check.text)
    return check.exit_code


def run_check(args: argparse.Namespace) -> int:
    from roofing_pipeline.config.export import KinematicNetCheckSettings
    from roofing_pipeline.dataset.kinematicnet_check import check_kinematicnet

    settings = KinematicNetCheckSettings(
        cuboid_half_side_mm=args.cuboid_half_side_mm,
        min_inside_fraction=args.min_inside_fraction,
        max_distortion_px=args.max_distortion_px,
    )
    check = check_kinematicnet(args.out_dir, settings)
    print(check.text)
    return check.exit_code
