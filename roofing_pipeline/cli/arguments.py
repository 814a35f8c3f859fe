"""Argument types shared by the command modules (argparse `type=` callables)."""

from __future__ import annotations

import argparse
import dataclasses
import math

from roofing_pipeline.errors import ConfigError
from roofing_pipeline.markers.units import METRES_PER_UNIT


def finite(text: str) -> float:
    """A finite number (nan, inf and 1e400 refused)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"not a finite number: {text!r}")
    return value


def positive(text: str) -> float:
    """A number > 0."""
    value = finite(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be positive, got {text}")
    return value


def non_negative(text: str) -> float:
    """A number >= 0."""
    value = finite(text)
    if not value >= 0:
        raise argparse.ArgumentTypeError(f"must be zero or positive, got {text}")
    return value


def _whole(text: str, least: int) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a whole number: {text!r}") from None
    if value < least:
        raise argparse.ArgumentTypeError(f"must be {least} or more, got {text}")
    return value


def positive_int(text: str) -> int:
    """A whole number >= 1 (counts such as --workers)."""
    return _whole(text, 1)


def non_negative_int(text: str) -> int:
    """A whole number >= 0 (counts such as --refine-factors)."""
    return _whole(text, 0)


def with_flag(settings, flag: str, **changes):
    """`settings` (a settings dataclass) with `changes` from a flag, checked by the
    dataclass's own rules; ConfigError naming the flag."""
    try:
        return dataclasses.replace(settings, **changes)
    except ConfigError as exc:
        raise ConfigError(f"{flag}: {exc}") from None


def clean_from_flags(clean, args: argparse.Namespace, origins: dict[str, str]):
    """(clean, origins): CleanSettings `clean` with --max-gap-s, --lowpass-hz and --no-lowpass
    applied when given (each checked, ConfigError naming the flag), and the origins of what
    they set (a new dict)."""
    origins = dict(origins)
    if args.max_gap_s is not None:
        clean = with_flag(clean, "--max-gap-s", max_gap_s=args.max_gap_s)
        origins["clean.max_gap_s"] = "--max-gap-s"
    if args.no_lowpass or args.lowpass_hz is not None:
        lowpass = None if args.no_lowpass else args.lowpass_hz
        # the flag decides, a session file's `lowpass = false` included
        clean = with_flag(clean, "--lowpass-hz", lowpass_hz=lowpass, lowpass=True)
        origins["clean.lowpass_hz"] = "--no-lowpass" if args.no_lowpass else "--lowpass-hz"
    return clean, origins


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
        choices=tuple(METRES_PER_UNIT),
        help="length unit of a C3D without POINT:UNITS (a file whose units say otherwise is "
        "refused)",
    )


CLOCK = "s, on the file's own clock: a TRC's Time column, 0 at a C3D's first frame"


def add_time_range(p: argparse.ArgumentParser, *, what: str, default: str) -> None:
    """--time-range A B (s, on the trial's own clock); `what` the frames it picks, `default`
    what is taken without it."""
    p.add_argument(
        "--time-range",
        type=finite,
        nargs=2,
        metavar=("A", "B"),
        help=f"{what} ({CLOCK}); default: {default}",
    )


def time_range(args: argparse.Namespace) -> tuple[float, float] | None:
    """--time-range A B as a tuple; ConfigError when reversed (B before A)."""
    if args.time_range is None:
        return None
    a, b = args.time_range
    if a > b:
        raise ConfigError(
            f"--time-range {a:g} {b:g} is reversed: the start must come before the end"
        )
    return (a, b)
