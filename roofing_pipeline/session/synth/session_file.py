"""The session.toml of a synthetic session, in the format the session runner reads.

Paths are relative to the session file; see roofing_pipeline/config/session.py.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from roofing_pipeline.atomic import write_text
from roofing_pipeline.model.definition import GENERATOR_MODEL, load_model_definition

SESSION_NAME = "synthetic_roofing"
MARKERSET = "hamner2010"


@dataclass(frozen=True)
class TrialEntry:
    """One [[subjects.trials]] table; paths relative to the session folder (POSIX)."""

    name: str
    c3d: str
    calibration: str
    videos: dict[str, str]
    sync_offset_s: float
    rate_ratio: float


@dataclass(frozen=True)
class SubjectEntry:
    """One [[subjects]] table."""

    name: str
    static: str
    mass_kg: float
    trials: tuple[TrialEntry, ...]


def _string(text: str) -> str:
    return json.dumps(text)  # a JSON string is a valid TOML basic string


def _names(names: Sequence[str]) -> str:
    return "[" + ", ".join(_string(n) for n in names) + "]"


def split_subjects(names: Sequence[str]) -> dict[str, tuple[str, ...]]:
    """Train / test split: the last subject is the test subject (none with a single one)."""
    names = tuple(names)
    if len(names) <= 1:
        return {"train": names, "test": ()}
    return {"train": names[:-1], "test": names[-1:]}


def _trial_lines(trial: TrialEntry) -> list[str]:
    lines = [
        "[[subjects.trials]]",
        f"name = {_string(trial.name)}",
        f"c3d = {_string(trial.c3d)}",
        f"calibration = {_string(trial.calibration)}",
    ]
    if trial.videos:
        videos = ", ".join(f"{cam} = {_string(path)}" for cam, path in trial.videos.items())
        lines += [
            f"videos = {{ {videos} }}",
            f"sync_offset_s = {trial.sync_offset_s!r}     "
            "# time of video frame 0 on the mocap clock (s)",
            f"rate_ratio = {trial.rate_ratio!r}         # mocap samples per video frame",
        ]
    return lines


def session_toml(subjects: Sequence[SubjectEntry], *, solve_model: str = GENERATOR_MODEL) -> str:
    """The text of session.toml (see the module docstring); `solve_model` is the model the
    session solves with (the truth always comes from the generator's model, human36)."""
    split = split_subjects([s.name for s in subjects])
    if solve_model == GENERATOR_MODEL:
        note = "# The truth was generated with this same model: an optimistic figure."
    else:
        note = (
            f"# The truth was generated with {GENERATOR_MODEL}; this session solves with another "
            "model:\n"
            "# its keypoints are other joints' centres: its figures include the models' difference."
        )
    lines = [
        "# roofing-pipeline session: subjects, their static and task trials, cameras and split.",
        note,
        "[session]",
        f"name = {_string(SESSION_NAME)}",
        f"model = {_string(solve_model)}          # a models/ name or a model folder",
        f"markerset = {_string(MARKERSET)}   # the model's own set, markersets/ or a path",
        "",
        "[split]",
        f"train = {_names(split['train'])}",
        f"test = {_names(split['test'])}",
    ]
    if load_model_definition(solve_model).kind == "urdf":  # an OpenSim model has no use for it
        lines += [
            "",
            "# Synthetic subjects are the model scaled segment by segment, exactly: iterate the",
            "# ratios of marker pairs spanning two segments (ASIS-knee) to their fixed point.",
            "[settings.scale]",
            "refine_iterations = 6",
        ]
    for subject in subjects:
        lines += [
            "",
            "[[subjects]]",
            f"name = {_string(subject.name)}",
            f"static = {_string(subject.static)}",
            f"mass_kg = {subject.mass_kg!r}",
        ]
        for trial in subject.trials:
            lines += ["", *_trial_lines(trial)]
    return "\n".join(lines) + "\n"


def write_session_toml(
    path: Path, subjects: Sequence[SubjectEntry], *, solve_model: str = GENERATOR_MODEL
) -> Path:
    """Write session.toml atomically; returns the path."""
    write_text(path, session_toml(subjects, solve_model=solve_model))
    return path
