"""The session file of a plan, commented (tomlkit: a re-run keeps the user's values and
comments, and adds only what is new: trials, subjects). Paths are written relative to the
session file. Nothing is written until the whole text is built; then atomically.
"""

from __future__ import annotations

import textwrap
from dataclasses import dataclass
from pathlib import Path

import tomlkit
from tomlkit.items import AoT, Comment, Table, Whitespace

from roofing_pipeline.config.schema import MASS_PLACEHOLDER
from roofing_pipeline.errors import ConfigError
from roofing_pipeline.model.definition import DEFAULT_MODEL
from roofing_pipeline.names import relative_posix
from roofing_pipeline.session.capture.records import (
    ADDED,
    KEPT,
    CapturePlan,
    CaptureSubject,
    CaptureTrial,
    Note,
)

COMMENT_WIDTH = 96


@dataclass(frozen=True)
class SessionChoices:
    """What the user says on init's command line: the model and marker set the session
    solves with (None: the defaults), and the [settings.*] tables of a settings file."""

    model: str | None = None
    markerset: str | None = None
    settings_text: str | None = None


@dataclass(frozen=True)
class SessionText:
    """The session file's text, and the notes of a re-run (what it added, what it kept);
    unchanged: the file is there already with this very text."""

    text: str
    notes: tuple[Note, ...]
    unchanged: bool = False


def _comments(container, notes) -> None:
    for note in notes:
        lines = textwrap.wrap(note.line(), COMMENT_WIDTH, subsequent_indent="  ")
        for line in lines:
            container.add(tomlkit.comment(line))


def _trial_table(trial: CaptureTrial, plan: CapturePlan, subject: str, base: Path) -> Table:
    table = tomlkit.table()
    _comments(table, plan.notes_of(subject, trial.name))
    table.add("name", trial.name)
    table.add("c3d", relative_posix(trial.c3d, base))
    if trial.calibration is not None:
        table.add("calibration", relative_posix(trial.calibration, base))
    if trial.videos:
        videos = tomlkit.inline_table()
        videos.update({c: relative_posix(v, base) for c, v in trial.videos.items()})
        table.add("videos", videos)
        table.add("sync_offset_s", trial.sync_offset_s)
        table["sync_offset_s"].comment("time of video frame 0 on the mocap clock (s)")
        table.add("rate_ratio", trial.rate_ratio)
        table["rate_ratio"].comment("mocap samples per video frame")
    return table


def _subject_table(subject: CaptureSubject, plan: CapturePlan, base: Path) -> Table:
    table = tomlkit.table()
    _comments(table, plan.notes_of(subject.name))
    table.add("name", subject.name)
    table.add("static", relative_posix(subject.static, base))
    if subject.mass_kg is None:
        table.add("mass_kg", MASS_PLACEHOLDER)
        table["mass_kg"].comment("kg: fill in (run refuses the placeholder)")
    else:
        table.add("mass_kg", subject.mass_kg)
        table["mass_kg"].comment("kg")
    trials = tomlkit.aot()
    for trial in subject.trials:
        trials.append(_trial_table(trial, plan, subject.name, base))
    if subject.trials:
        table.add("trials", trials)
    return table


def _without_static(doc, subject: CaptureSubject, base: Path) -> None:
    """A subject without a static, commented out: what to uncomment once one is given."""
    doc.add(tomlkit.nl())
    doc.add(tomlkit.comment(f"{subject.name}: no static trial; give one and uncomment:"))
    doc.add(tomlkit.comment("[[subjects]]"))
    doc.add(tomlkit.comment(f'name = "{subject.name}"'))
    doc.add(tomlkit.comment('static = "..."'))
    for trial in subject.trials:
        doc.add(tomlkit.comment(f"task trial {trial.name}: {relative_posix(trial.c3d, base)}"))


def _header(doc, plan: CapturePlan, choices: SessionChoices, base: Path) -> None:
    # the capture folder as the file's own paths name it: no absolute path of this machine
    # in a file that travels to collaborators
    where = relative_posix(plan.folder, base)
    where = "this folder" if where == "." else where
    text = (
        f"roofing-pipeline session written by `roofing-pipeline init` from {where} "
        f"({plan.layout}). Every choice init made is a comment in the table it concerns; init "
        "again adds new trials and subjects and keeps your edits. The format: "
        "docs/session_file.md; what init reads and assumes: docs/init.md."
    )
    for line in textwrap.wrap(text, COMMENT_WIDTH):
        doc.add(tomlkit.comment(line))
    session = tomlkit.table()
    session.add("name", plan.folder.name)
    session.add("model", choices.model or DEFAULT_MODEL)
    session["model"].comment("a models/ name or a model folder")
    if choices.markerset:
        session.add("markerset", choices.markerset)
    doc.add("session", session)


def new_document(plan: CapturePlan, session_path: Path, choices: SessionChoices):
    """The whole session document of `plan` (tomlkit), written to be at `session_path`."""
    base = session_path.parent
    doc = tomlkit.document()
    _header(doc, plan, choices, base)
    with_static = [s for s in plan.subjects if s.static is not None]
    split = tomlkit.table()
    split.add("train", [s.name for s in with_static])
    split["train"].comment("every subject: move the held-out ones to test (or val)")
    split.add("test", [])
    doc.add(tomlkit.nl())
    doc.add("split", split)
    if choices.settings_text:
        doc.add(tomlkit.nl())
        doc.add("settings", tomlkit.parse(choices.settings_text)["settings"])
    general = plan.notes_of(None)
    if general:
        doc.add(tomlkit.nl())
        _comments(doc, general)
    subjects = tomlkit.aot()
    for subject in with_static:
        subjects.append(_subject_table(subject, plan, base))
    if with_static:
        doc.add(tomlkit.nl())
        doc.add("subjects", subjects)
    for subject in plan.subjects:
        if subject.static is None:
            _without_static(doc, subject, base)
    return doc


def _last_table(table: Table) -> Table:
    """The table printed last within `table` (its last trial's, else itself)."""
    trials = table.get("trials")
    return trials[-1] if isinstance(trials, AoT) and len(trials) else table


def _append(aot: AoT, new: Table, previous: Table | None) -> None:
    """Append `new` to `aot` where `previous` was printed last: the comments and blank lines
    that ended `previous` (above the next header, where a user writes them) follow `new`."""
    if previous is not None:
        body = previous.value.body
        tail = []
        while body and body[-1][0] is None and isinstance(body[-1][1], Comment | Whitespace):
            tail.insert(0, body.pop())
        previous.add(tomlkit.nl())
        for _, item in tail:
            new.add(item)
    aot.append(new)


def merged_document(existing: str, plan: CapturePlan, session_path: Path, path_shown: Path):
    """The existing session document with the plan's new subjects and trials added
    (nothing of it changed else); (document, notes of what was added and kept)."""
    try:
        doc = tomlkit.parse(existing)
    except tomlkit.exceptions.TOMLKitError as exc:
        raise ConfigError(
            f"{path_shown}: invalid TOML ({exc}): init adds to a session file "
            "it can read; fix it or give another -o"
        ) from None
    base = session_path.parent
    subjects = doc.get("subjects")
    if subjects is None:
        subjects = tomlkit.aot()
        doc.add("subjects", subjects)
    tables = [subjects, *(s.get("trials") for s in subjects if isinstance(s, Table))]
    if not all(t is None or isinstance(t, AoT) for t in tables):
        raise ConfigError(
            f"{path_shown}: init adds to [[subjects]] and [[subjects.trials]] "
            "tables; this file writes them another way (inline arrays)"
        )
    have = {str(s.get("name")): s for s in subjects}
    notes = []
    for subject in plan.subjects:
        if subject.static is None:
            continue
        table = have.get(subject.name)
        if table is None:
            previous = _last_table(subjects[-1]) if len(subjects) else None
            _append(subjects, _subject_table(subject, plan, base), previous)
            notes.append(Note(ADDED, f"subject {subject.name} ({len(subject.trials)} trials)"))
            _add_to_split(doc, subject.name, notes)
            continue
        notes += _add_trials(table, subject, plan, base)
    found = {s.name for s in plan.subjects}
    for name in have:
        if name not in found:
            notes.append(Note(KEPT, f"subject {name}: in the session file, not in the folder"))
    kept = sum(len(s.get("trials", [])) for s in have.values())
    notes.append(Note(KEPT, f"{len(have)} subjects and {kept} trials of {path_shown} as they were"))
    return doc, tuple(notes)


def _add_trials(table: Table, subject: CaptureSubject, plan: CapturePlan, base: Path) -> list[Note]:
    """The subject's trials that its table lacks (by name), appended to it."""
    trials = table.get("trials")
    if trials is None:
        trials = tomlkit.aot()
        table.add("trials", trials)
    names = {str(t.get("name")) for t in trials}
    notes = []
    for trial in subject.trials:
        if trial.name not in names:
            _append(trials, _trial_table(trial, plan, subject.name, base), _last_table(table))
            notes.append(Note(ADDED, f"trial {subject.name}/{trial.name}"))
    return notes


def _add_to_split(doc, name: str, notes: list[Note]) -> None:
    split = doc.get("split")
    if split is None or not isinstance(split.get("train"), list):
        notes.append(Note(ADDED, f"subject {name} is in no [split] part: add it to one"))
        return
    split["train"].append(name)
    notes.append(Note(ADDED, f"subject {name} to [split] train"))


def session_text(plan: CapturePlan, session_path: Path, choices: SessionChoices) -> SessionText:
    """The text of the session file at `session_path`: new, or the existing one with what
    is new added (SessionText.notes say what)."""
    if session_path.is_file():
        try:
            existing = session_path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise ConfigError(f"{session_path}: cannot be read ({exc})") from None
        doc, notes = merged_document(existing, plan, session_path, session_path)
        text = tomlkit.dumps(doc)
        return SessionText(text, notes, unchanged=text == existing)
    return SessionText(tomlkit.dumps(new_document(plan, session_path, choices)), ())
