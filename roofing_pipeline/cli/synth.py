"""`roofing-pipeline synth`: generate a synthetic roofing session with its ground truth."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from roofing_pipeline.cli.arguments import non_negative, positive
from roofing_pipeline.session.synth.layouts import LAYOUTS


def _count(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {text}")
    return value


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "synth",
        help="generate a synthetic roofing session (C3D, videos, calibration) and its truth",
    )
    p.add_argument("-o", "--output", type=Path, required=True, help="session folder to write")
    p.add_argument("--subjects", type=_count, default=2, help="number of subjects (2)")
    p.add_argument("--trials", type=_count, default=1, help="task trials per subject (1)")
    p.add_argument("--duration-s", type=positive, default=4.0, help="trial length, s (4)")
    p.add_argument("--seed", type=int, default=0, help="random seed (0)")
    p.add_argument("--no-video", action="store_true", help="skip rendering the videos")
    p.add_argument("--workers", type=_count, default=2, help="subjects generated in parallel (2)")
    p.add_argument(
        "--noise-mm", type=non_negative, default=1.0, help="marker noise SD per axis, mm (1)"
    )
    p.add_argument("--no-soft-tissue", action="store_true", help="no soft-tissue artefact")
    p.add_argument("--no-gaps", action="store_true", help="no occlusion gaps while crouching")
    p.add_argument(
        "--layout",
        choices=LAYOUTS,
        default="ours",
        help="files laid out as ours (session.toml beside them), or as a Vicon Nexus, Pose2Sim "
        "or plain capture folder for `init` (the generator's session file: truth/session.toml)",
    )
    p.add_argument(
        "--model",
        default=None,
        metavar="NAME|DIR",
        help="model the session solves with (default human36, the generator's own: the "
        "truth always comes from human36)",
    )
    p.set_defaults(run=run)


def _size(path: Path) -> str:
    size = path.stat().st_size
    return f"{size / 1e6:.1f} MB" if size >= 1e5 else f"{size / 1e3:.1f} kB"


def run(args: argparse.Namespace) -> int:
    from roofing_pipeline.model.definition import GENERATOR_MODEL
    from roofing_pipeline.session.synth import generate_session

    start = time.perf_counter()
    session = generate_session(
        args.output,
        n_subjects=args.subjects,
        trials_per_subject=args.trials,
        duration_s=args.duration_s,
        seed=args.seed,
        video=not args.no_video,
        noise_m=args.noise_mm / 1000.0,
        soft_tissue=not args.no_soft_tissue,
        gaps=not args.no_gaps,
        progress=True,
        solve_model=str(args.model or GENERATOR_MODEL),
        workers=args.workers,
        layout=args.layout,
    )
    for path in session.files():
        print(f"wrote {path} ({_size(path)})")
    pitch = session.roof.to_dict()["pitch_deg"]
    print(f"roof pitch {pitch:.1f} deg; cameras {', '.join(session.rig.names)}")
    for subject in session.subjects:
        truth = subject.truth
        trials = ", ".join(f"{t.name} (sync {t.sync_offset_s:g} s)" for t in subject.trials)
        print(
            f"subject {truth.name}: {truth.mass_kg:g} kg, stature {truth.stature_m:.2f} m; {trials}"
        )
    print(f"session {session.session_toml} in {time.perf_counter() - start:.1f} s")
    return 0
