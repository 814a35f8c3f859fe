"""Argument types shared by the command modules (argparse `type=` callables)."""

from __future__ import annotations

import argparse


def _number(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None


def positive(text: str) -> float:
    """A number > 0."""
    value = _number(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be positive, got {text}")
    return value


def non_negative(text: str) -> float:
    """A number >= 0."""
    value = _number(text)
    if not value >= 0:
        raise argparse.ArgumentTypeError(f"must be zero or positive, got {text}")
    return value


def positive_int(text: str) -> int:
    """A whole number >= 1 (counts such as --workers)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a whole number: {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be 1 or more, got {text}")
    return value


def add_lab_up(p: argparse.ArgumentParser) -> None:
    """--lab-up Z|Y: the marker file's up axis (default: what the file declares, else Z)."""
    p.add_argument(
        "--lab-up",
        type=str.upper,
        choices=("Z", "Y"),
        help="up axis of the marker file's lab (default: the file's POINT:Y_SCREEN, else Z; "
        "OpenSim TRC files are usually Y up)",
    )


def add_units(p: argparse.ArgumentParser) -> None:
    """--units mm|cm|m: the length unit of a marker file that does not say."""
    p.add_argument(
        "--units",
        choices=("mm", "cm", "m"),
        help="length unit of a C3D without POINT:UNITS (a file whose units say otherwise is "
        "refused)",
    )


CLOCK = "s, on the file's own clock: a TRC's Time column, 0 at a C3D's first frame"


def add_time_range(p: argparse.ArgumentParser, *, what: str, default: str) -> None:
    """--time-range A B (s, on the trial's own clock); `what` the frames it picks, `default`
    what is taken without it."""
    p.add_argument(
        "--time-range",
        type=float,
        nargs=2,
        metavar=("A", "B"),
        help=f"{what} ({CLOCK}); default: {default}",
    )
