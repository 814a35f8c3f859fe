"""A subject's static trial: by its trial type (a Nexus trial file), else by its name (a
static word), else the stillest of its trials of unknown type (a guess). Stillness is the
mean marker speed of a trial's stillest second (subject.static.find_static_window, what
`scale` takes as the static window)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from roofing_pipeline.markers.io import read_markers
from roofing_pipeline.session.capture.conventions import (
    STATIC_WORD,
    STATIC_WORDS,
    STILLNESS_TIE_FRACTION,
    has_word,
)
from roofing_pipeline.session.capture.files import relative
from roofing_pipeline.session.capture.records import (
    AMBIGUOUS,
    CHOICE,
    GUESS,
    MISSING,
    FoundTrial,
    Note,
)
from roofing_pipeline.subject.static import find_static_window

Stillness = Callable[[FoundTrial], float]  # mean marker speed of the stillest second, m/s


def static_word(name: str) -> bool:
    """A static word (conventions.STATIC_WORDS) is a word of `name` (StaticTrial too)."""
    return has_word(STATIC_WORD, name)


def stillness_of(subject: str | None) -> Stillness:
    """Stillness of a trial's markers (those of `subject` in a file of several subjects)."""

    def stillness(trial: FoundTrial) -> float:
        markers = read_markers(trial.c3d, subject=subject)
        return find_static_window(markers).mean_speed_m_s

    return stillness


@dataclass(frozen=True)
class StaticChoice:
    """The static trial (None: none), the subject's task trials, and what was said."""

    static: FoundTrial | None
    tasks: tuple[FoundTrial, ...]
    notes: tuple[Note, ...]


def _mm_s(speed_m_s: float) -> str:
    return f"{speed_m_s * 1000:.2f} mm/s"


def _stillest(candidates: Sequence[FoundTrial], stillness: Stillness, subject: str):
    """(the stillest candidate, its note if equally still as another, speeds by trial)."""
    speeds_m_s = {t.name: stillness(t) for t in candidates}
    ordered = sorted(candidates, key=lambda t: (speeds_m_s[t.name], t.name))
    best = speeds_m_s[ordered[0].name]
    ties = [t for t in ordered if speeds_m_s[t.name] <= best * (1 + STILLNESS_TIE_FRACTION)]
    note = None
    if len(ties) > 1:
        shown = ", ".join(f"{t.name} ({_mm_s(speeds_m_s[t.name])})" for t in ties)
        note = Note(
            AMBIGUOUS,
            f"{subject}: {len(ties)} statics equally still in their stillest "
            f"second: {shown}; took {ordered[0].name}: the other choices are "
            f"{', '.join(t.name for t in ties[1:])}",
            subject,
        )
    return ordered[0], note, speeds_m_s


def _declared(trial: FoundTrial, root: Path) -> str:
    info = trial.info
    return f"{relative(info.path, root)} says {info.type_key}={info.declared}" if info else ""


def _pick(level: str, candidates, stillness, subject, root) -> tuple[FoundTrial, list[Note]]:
    """The static among `candidates` of one level ("type", "name" or "stillness")."""
    if len(candidates) == 1:
        trial = candidates[0]
        why = _declared(trial, root) if level == "type" else "by its name"
        return trial, [
            Note(CHOICE, f"{subject}: static {relative(trial.c3d, root)} ({why})", subject)
        ]
    trial, tie, speeds_m_s = _stillest(candidates, stillness, subject)
    others = ", ".join(
        f"{t.name} {_mm_s(speeds_m_s[t.name])}" for t in candidates if t is not trial
    )
    what = {"type": "typed static", "name": "named static", "stillness": "trials of unknown type"}
    kind = CHOICE if level != "stillness" else GUESS
    text = (
        f"{subject}: static {relative(trial.c3d, root)}, the stillest of its {len(candidates)} "
        f"{what[level]} ({_mm_s(speeds_m_s[trial.name])} in its stillest second; {others})"
    )
    return trial, [Note(kind, text, subject), *([tie] if tie else [])]


def choose_static(
    subject: str, trials: Sequence[FoundTrial], *, root: Path, stillness: Stillness
) -> StaticChoice:
    """The static of `subject` and its task trials (see the module docstring): the other
    statics of the chosen level are left out of the tasks (and said so)."""
    typed = [t for t in trials if t.info and t.info.kind == "static"]
    named = [t for t in trials if not (t.info and t.info.kind) and static_word(t.name)]
    unknown = [t for t in trials if not (t.info and t.info.kind)]
    if typed or named or len(unknown) >= 2:
        level, pool = (
            ("type", typed) if typed else ("name", named) if named else ("stillness", unknown)
        )
        static, notes = _pick(level, pool, stillness, subject, root)
        dropped = [t for t in pool if t is not static] if level != "stillness" else []
        if dropped:
            names = ", ".join(t.name for t in dropped)
            notes.append(
                Note(CHOICE, f"{subject}: left out {names}: statics, not task trials", subject)
            )
        tasks = tuple(t for t in trials if t is not static and t not in dropped)
        return StaticChoice(static, tasks, tuple(notes))
    names = ", ".join(t.name for t in trials) or "none"
    why = (
        f"no trial typed Static, none named {'/'.join(STATIC_WORDS)}, nor two trials of "
        "unknown type to take the stillest of"
    )
    note = Note(
        MISSING,
        f"{subject}: no static trial ({why}): its trials ({names}) have no "
        "static; the subject is written commented out until one is given",
        subject,
    )
    return StaticChoice(None, tuple(trials), (note,))
