"""`roofing-pipeline run | export-h5 | demo`: whole sessions."""

from __future__ import annotations

import argparse
from pathlib import Path

from roofing_pipeline.atomic import prepare_output
from roofing_pipeline.cli.arguments import positive, positive_int
from roofing_pipeline.errors import ConfigError, OutputError


def register(subparsers) -> None:
    p = subparsers.add_parser("run", help="scale, IK and export a whole session (resumable)")
    p.add_argument("session", type=Path, help="session file (TOML)")
    p.add_argument("-o", "--output", type=Path, required=True, help="run folder")
    _add_common(p)
    p.add_argument("--no-export", action="store_true", help="stop after IK")
    p.set_defaults(run=run_run)

    p = subparsers.add_parser(
        "export-h5",
        help="training-set HDF5 of a session (runs scale and IK where stale); an existing "
        "file is replaced only with --overwrite",
    )
    p.add_argument("session", type=Path, help="session file (TOML)")
    p.add_argument("-o", "--output", type=Path, required=True, help="dataset .h5 to write")
    p.add_argument("--work-dir", type=Path, help="where subjects/ and trials/ go (default beside)")
    existing = p.add_mutually_exclusive_group()
    existing.add_argument("--append", action="store_true", help="add trials to an existing dataset")
    existing.add_argument(
        "--overwrite", action="store_true", help="replace the file at -o if there is one"
    )
    _add_common(p)
    p.set_defaults(run=run_export)

    p = subparsers.add_parser(
        "demo", help="generate a synthetic roofing session, run it, print the accuracy"
    )
    p.add_argument("-o", "--output", type=Path, required=True, help="demo folder")
    p.add_argument(
        "--subjects", type=positive_int, default=2, help="synthetic subjects (default 2)"
    )
    p.add_argument("--duration-s", type=positive, default=4.0, help="task trial length (s)")
    p.add_argument("--seed", type=int, default=0, help="random seed of the generator")
    _add_common(p)
    p.set_defaults(run=run_demo)
    register_settings(subparsers)


def register_settings(subparsers) -> None:
    p = subparsers.add_parser("settings", help="print every setting with its default (TOML)")
    p.set_defaults(run=run_settings)


def run_settings(args: argparse.Namespace) -> int:
    from roofing_pipeline.config.session import defaults_toml

    print(defaults_toml(), end="")
    return 0


def _add_common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--workers", type=positive_int, default=2, help="parallel processes (default 2)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="run steps on a Dask scheduler")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")


def run_run(args: argparse.Namespace) -> int:
    from roofing_pipeline.config.session import load_session
    from roofing_pipeline.session.runner import run_session, summary_table, worker_pool

    prepare_output(args.output, folder=True)  # a bad output path fails before the work
    session = load_session(args.session)
    # One pool of processes for the steps and the report pages.
    with worker_pool(args.workers, args.scheduler) as pool:
        summary = run_session(
            session,
            args.output,
            workers=args.workers,
            scheduler=args.scheduler,
            export=not args.no_export,
            progress=not args.no_progress,
            pool=pool,
        )
        print(summary_table(summary))
        _report(args.output, args.session, workers=args.workers, scheduler=args.scheduler,
                pool=pool)  # fmt: skip
    if summary.dataset is not None:
        print(f"dataset: {summary.dataset}")
    print(f"finished in {summary.seconds:.1f} s")
    return 0


def _report(run_dir: Path, session_file: Path, *, workers: int, scheduler: str | None,
            pool=None) -> None:  # fmt: skip
    from roofing_pipeline.report.session import write_run_report

    index = write_run_report(run_dir, session=session_file, workers=workers,
                             scheduler=scheduler, pool=pool)  # fmt: skip
    print(f"report: {index}")


def run_export(args: argparse.Namespace) -> int:
    from roofing_pipeline.config.session import load_session
    from roofing_pipeline.session.runner import run_session, summary_table

    prepare_output(args.output, folder=False)  # a bad output path fails before the work
    if args.output.exists() and not (args.append or args.overwrite):
        raise OutputError(
            args.output,
            "exists: give --overwrite to replace it, or --append to add trials to it",
        )
    session = load_session(args.session)
    if not any(t.videos for sub in session.subjects for t in sub.trials):
        raise ConfigError(
            f"{session.path}: no trial has videos (a [[subjects.trials]] `videos` table): "
            "export-h5 would write no training set"
        )
    work = args.work_dir or args.output.with_name(args.output.stem + "_work")
    prepare_output(work, folder=True)
    summary = run_session(
        session,
        work,
        workers=args.workers,
        scheduler=args.scheduler,
        dataset_path=args.output,
        append=args.append,
        progress=not args.no_progress,
    )
    print(summary_table(summary))
    if summary.dataset is None or not Path(summary.dataset).is_file():  # never said, not done
        raise OutputError(args.output, "no training set was written")
    print(f"dataset: {args.output}")
    return 0


def run_demo(args: argparse.Namespace) -> int:
    from roofing_pipeline.demo import run_demo as demo

    prepare_output(args.output, folder=True)
    result = demo(
        args.output,
        n_subjects=args.subjects,
        duration_s=args.duration_s,
        seed=args.seed,
        workers=args.workers,
        progress=not args.no_progress,
    )
    print(result.text)
    return 0
