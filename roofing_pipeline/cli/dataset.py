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
        help="names for some subjects, e.g. S1=S04; the others get names that honour the "
        "split (train: S04 S05 S06 S07 S09, held out: S08 S10, as the repository's lists); "
        "refused if it would not",
    )
    p.add_argument(
        "--origin",
        choices=("centre", "lab"),
        default="centre",
        help="centre: positions from the centre of the samples' extent, so that the "
        "repository's local/ configs, whose cuboid sits on the origin, see the body "
        "(default); lab: the lab's origin",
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
    from roofing_pipeline.cli.arguments import positive, positive_int
    from roofing_pipeline.config.export import KinematicNetCheckSettings

    d = KinematicNetCheckSettings()
    p.add_argument(
        "--root-mode",
        choices=("both", "global", "local"),
        default="both",
        help="the repository's configs to check the cuboid for (model.root_mode): global "
        "centres it on keypoint 6, local on the origin (default both)",
    )
    for flag, kind, value, what in (
        ("--batch-size", positive_int, d.batch_size, "the configs' opt.batch_size"),
        ("--val-batch-size", positive_int, d.val_batch_size, "the configs' opt.val_batch_size"),
        ("--cuboid-half-side-mm", positive, d.cuboid_half_side_mm, "half side of the cuboid (mm)"),
        ("--min-inside-fraction", float, d.min_inside_fraction, "least fraction in boxes"),
        ("--max-distortion-px", float, d.max_distortion_px, "distortion at keypoints: an error"),
    ):
        p.add_argument(flag, type=kind, default=value, help=f"{what} (default {value:g})")


def run(args: argparse.Namespace) -> int:
    from roofing_pipeline.dataset.kinematicnet import to_kinematicnet
    from roofing_pipeline.dataset.kinematicnet_check import check_kinematicnet
    from roofing_pipeline.dataset.kinematicnet_subjects import parse_subject_map

    summary = to_kinematicnet(
        args.dataset,
        args.out_dir,
        frames=args.frames,
        undistort=args.undistort,
        rotations=args.rotations,
        subject_map=parse_subject_map(args.subject_map) if args.subject_map else None,
        origin=args.origin,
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
    if summary.samples_dropped:
        print(f"{summary.samples_dropped} samples left out: no view left on the undistorted images")
    print(f"{summary.subjects.text} (written to {summary.out_dir}/subject_map.json)")
    print(f"positions from {list(summary.origin_lab_mm)} mm in the lab (origin {args.origin})")
    check = check_kinematicnet(summary.out_dir)
    print(check.text)
    return check.exit_code


def run_check(args: argparse.Namespace) -> int:
    from roofing_pipeline.config.export import KinematicNetCheckSettings
    from roofing_pipeline.dataset.kinematicnet_check import check_kinematicnet

    settings = KinematicNetCheckSettings(
        cuboid_half_side_mm=args.cuboid_half_side_mm,
        root_modes=("global", "local") if args.root_mode == "both" else (args.root_mode,),
        batch_size=args.batch_size,
        val_batch_size=args.val_batch_size,
        min_inside_fraction=args.min_inside_fraction,
        max_distortion_px=args.max_distortion_px,
    )
    check = check_kinematicnet(args.out_dir, settings)
    print(check.text)
    return check.exit_code
