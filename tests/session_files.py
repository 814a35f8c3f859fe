"""Session files for tests: part of a session, written with absolute paths elsewhere."""

from __future__ import annotations

import json
from collections.abc import Iterable
from pathlib import Path

from roofing_pipeline.config.session import SessionConfig


def _s(value) -> str:
    return json.dumps(str(value))  # a JSON string is a TOML basic string


def write_session_subset(
    session: SessionConfig, keep: Iterable[tuple[str, str]], path: Path, *, extra: str = ""
) -> Path:
    """A session file at `path` holding only the (subject, trial) pairs of `keep`, with the
    settings the steps' hashes depend on (so a run of it reuses the full session's steps).
    extra: TOML text appended (more settings)."""
    keep = set(keep)
    subjects = [s for s in session.subjects if any((s.name, t.name) in keep for t in s.trials)]
    names = [s.name for s in subjects]
    lines = [
        "[session]",
        f"name = {_s(session.name)}",
        f"model = {_s(session.model)}",
        f"markerset = {_s(session.markerset)}",
        "[split]",
        *(f"{k} = [{', '.join(_s(n) for n in v if n in names)}]" for k, v in session.split.items()),
        "[settings.scale]",
        f"refine_iterations = {session.settings.scale.refine_iterations}",
        "[settings.ik]",
        f"uncertainty = {str(session.settings.ik.uncertainty).lower()}",
    ]
    for s in subjects:
        lines += ["[[subjects]]", f"name = {_s(s.name)}", f"static = {_s(s.static)}"]
        lines += [f"mass_kg = {s.mass_kg!r}"] if s.mass_kg is not None else []
        for t in s.trials:
            if (s.name, t.name) not in keep:
                continue
            videos = ", ".join(f"{c} = {_s(v)}" for c, v in t.videos.items())
            lines += [
                "[[subjects.trials]]",
                f"name = {_s(t.name)}",
                f"c3d = {_s(t.c3d)}",
                f"calibration = {_s(t.calibration)}",
                f"videos = {{ {videos} }}",
                f"sync_offset_s = {t.sync_offset_s!r}",
                f"rate_ratio = {t.rate_ratio!r}",
            ]
    path.write_text("\n".join(lines) + "\n" + extra)
    return path
