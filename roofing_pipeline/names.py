"""Names that become folder and file names (subjects, trials, cameras), and output paths that
must stay inside the folder the user named.

A session file from a collaborator names folders: a trial named "../../../escaped_trial"
would otherwise write its ik.h5 three levels above the run folder. Names are checked where
they are read (the session file; the CLI), and every output path built from one is checked
again where it is built (`inside`).
"""

from __future__ import annotations

import os
from pathlib import Path

from roofing_pipeline.errors import OutputError

MAX_NAME_CHARS = 64
ALLOWED = "letters, digits, '_', '-' and '.' (not first, no '..'), at most 64 characters"
_PUNCTUATION = "_-."


def name_problem(value: object) -> str | None:
    """None when `value` is a plain name (ALLOWED), else what is wrong with it."""
    if not isinstance(value, str):
        return f"must be a name ({ALLOWED}), got {value!r}"
    bad = [c for c in value if not (c.isalnum() or c in _PUNCTUATION)]
    if (
        not value
        or len(value) > MAX_NAME_CHARS
        or bad
        or value[0] == "."
        or ".." in value
        or not value.isprintable()
    ):
        why = f" ({bad[0]!r} is not allowed)" if bad else ""
        return f"must be a plain name: {ALLOWED}; got {value!r}{why}"
    return None


def inside(root: str | Path, *parts: str) -> Path:
    """root / parts, refused (OutputError) unless it stays inside `root` once resolved:
    an output is never written outside the folder the user named."""
    root = Path(root)
    path = root.joinpath(*parts)
    if not path.resolve().is_relative_to(root.resolve()):
        raise OutputError(path, f"is outside the output folder {root}: refused")
    return path


def relative_posix(path: str | Path, base: str | Path) -> str:
    """`path` relative to the folder `base` (with '..' where it is outside), '/'-separated:
    how a session file names its files, the same on every system."""
    return Path(os.path.relpath(path, base)).as_posix()
