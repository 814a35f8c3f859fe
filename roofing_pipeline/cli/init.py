"""`roofing-pipeline init`: a commented session file from a lab's capture folder."""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

from roofing_pipeline.errors import ConfigError, RoofingError
from roofing_pipeline.names import relative_posix


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "init",
        help="a commented session file from a capture folder (Vicon Nexus, Qualisys, "
        "Pose2Sim, or C3D files with videos); again, it adds new trials and keeps your edits",
    )
    p.add_argument("capture", type=Path, metavar="CAPTURE_FOLDER", help="the capture folder")
    p.add_argument(
        "-o",
        "--output",
        type=Path,
        help="session file (default CAPTURE_FOLDER/session.toml); one already there gets "
        "what is new, keeping its values and comments",
    )
    p.add_argument("--dry-run", action="store_true", help="print the table, write nothing")
    p.add_argument("--model", metavar="NAME|DIR", help="model to solve with (default pose2sim)")
    p.add_argument(
        "--markerset",
        metavar="NAME|PATH",
        help="marker set (default: the one of the model's sets whose markers the statics' "
        "labels hold best; the model's own on a tie)",
    )
    p.add_argument(
        "--config",
        type=Path,
        metavar="SETTINGS.toml",
        help="a settings file whose [settings.*] tables go into the session file",
    )
    p.set_defaults(run=run)


def _as_written(value: str | None, session: Path, *, folders: bool) -> str | None:
    """A model or marker set as the session file says it: a shipped name as it is, a file or
    folder given on the command line relative to the session file (which the loader reads
    them against)."""
    if value is None:
        return None
    given = Path(value)
    if "/" in value or value.endswith(".toml") or (folders and given.is_dir()):
        return relative_posix(given.resolve(), session.parent)
    return value


def _choices(args: argparse.Namespace, session: Path):
    """SessionChoices of the flags, each checked (ConfigError naming the flag), and the
    model's definition."""
    from roofing_pipeline.config.session import load_settings
    from roofing_pipeline.model.definition import DEFAULT_MODEL, load_model_definition
    from roofing_pipeline.model.markerset_io import markerset_path
    from roofing_pipeline.session.capture import SessionChoices

    try:
        definition = load_model_definition(args.model or DEFAULT_MODEL)
    except RoofingError as exc:
        raise ConfigError(f"--model: {exc}") from None
    if args.markerset is not None:  # else the statics' labels tell it (markerset_choice)
        try:
            markerset_path(args.markerset, definition)
        except RoofingError as exc:
            raise ConfigError(f"--markerset: {exc}") from None
    settings = None
    if args.config is not None:
        load_settings(args.config)  # its tables judged as a session file's would be
        settings = args.config.read_text(encoding="utf-8")
    choices = SessionChoices(
        _as_written(args.model, session, folders=True),
        _as_written(args.markerset, session, folders=False),
        settings,
    )
    return choices, definition


def _with_markerset(plan, choices, definition):
    """The plan and choices with the marker set its statics' labels tell (its note added)."""
    from roofing_pipeline.session.capture.markerset_choice import choose_markerset

    chosen = choose_markerset(definition, plan)
    plan = dataclasses.replace(plan, notes=(*plan.notes, *chosen.notes))
    return plan, dataclasses.replace(choices, markerset=chosen.name)


def run(args: argparse.Namespace) -> int:
    from roofing_pipeline.atomic import write_text
    from roofing_pipeline.session.capture import build_plan, session_text, summary_lines
    from roofing_pipeline.session.capture.conventions import SESSION_FILE

    output = args.output if args.output is not None else args.capture / SESSION_FILE
    session = output.resolve()
    choices, definition = _choices(args, session)
    plan = build_plan(args.capture)
    if args.markerset is None and not output.is_file():  # a re-run keeps the file's own
        plan, choices = _with_markerset(plan, choices, definition)
    text = session_text(plan, session, choices)
    for line in summary_lines(plan, text.notes):
        print(line)
    if text.notes and (args.model or args.markerset or args.config):
        print(
            "(--model, --markerset and --config shape a new session file: the one there "
            "keeps its own)"
        )
    if args.dry_run:
        print(f"dry run: {output} not written")
        return 0
    if text.unchanged:
        print(f"{output}: nothing new, left as it was")
        return 0
    write_text(output, text.text)  # the old file or the new, never half of one
    print(f"wrote {output}")
    return 0
