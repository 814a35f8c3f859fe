"""The `roofing-pipeline` command line: one sub-module per command group.

Every command module exposes `register(subparsers)`, adding its parsers with
`set_defaults(run=callable)`; the callable takes the parsed namespace and returns an exit code.
User-facing errors (RoofingError) become one line on stderr and exit code 2.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import warnings

from roofing_pipeline import __version__
from roofing_pipeline.errors import RoofingError

# Order is the order of `--help`; each module registers its own sub-commands.
COMMAND_MODULES = (
    "roofing_pipeline.cli.info",
    "roofing_pipeline.cli.markers",
    "roofing_pipeline.cli.import_osim",
    "roofing_pipeline.cli.scale",
    "roofing_pipeline.cli.ik",
    "roofing_pipeline.cli.calibrate",
    "roofing_pipeline.cli.init",
    "roofing_pipeline.cli.session",
    "roofing_pipeline.cli.dataset",
    "roofing_pipeline.cli.synth",
    "roofing_pipeline.cli.report",
)


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser with every command group registered."""
    parser = argparse.ArgumentParser(
        prog="roofing-pipeline",
        description="Motion capture (C3D) to ground truth for markerless kinematics.",
    )
    parser.add_argument("--version", action="version", version=f"roofing-pipeline {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(subparsers)
    return parser


def _format_warning(message, category, filename, lineno, line=None) -> str:
    from roofing_pipeline.osim.xmldoc import DocumentNote

    kind = "note" if issubclass(category, DocumentNote) else "warning"
    return f"roofing-pipeline: {kind}: {message}\n"


def _os_problem(exc: OSError) -> str:
    problem = exc.strerror or str(exc) or type(exc).__name__
    return f"{exc.filename}: {problem}" if exc.filename else problem


def main(argv: list[str] | None = None) -> int:
    """Entry point of the console script; returns the process exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not hasattr(args, "run"):
        parser.print_help()
        return 0
    warnings.formatwarning = _format_warning
    try:
        return int(args.run(args) or 0)
    except RoofingError as exc:
        print(f"roofing-pipeline: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        # The file system refused (permissions, a full disk, a path that is no folder) where
        # no check named it first: still one line naming the file, not a traceback.
        print(f"roofing-pipeline: error: {_os_problem(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("roofing-pipeline: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
