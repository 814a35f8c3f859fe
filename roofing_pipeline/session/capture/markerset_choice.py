"""Which marker set a capture was recorded with, told from its statics' labels.

A lab's folder says which markers it placed (Plug-in Gait, Hamner's, the model's own set) only
through the labels of its C3D files. init compares them with every marker set the session's
model can use: its own, the sets of its folder (an imported OpenSim model) or the shipped ones
(a URDF model). The set with the largest share of its markers among the statics' labels is
written; the model's own set wins ties and is written as nothing (the default).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from roofing_pipeline.model.markerset_io import load_markerset, markerset_path
from roofing_pipeline.resources import data_dir
from roofing_pipeline.session.capture.records import (
    AMBIGUOUS,
    CHOICE,
    MISSING,
    CapturePlan,
    Note,
)

# A set with fewer of its markers in the statics cannot be scaled or placed reliably.
MIN_SHARE = 0.5


@dataclass(frozen=True)
class SetFit:
    """How many of a marker set's markers the statics' labels hold. name: None for the
    model's own set (written as nothing), else the name a session file gives it."""

    name: str | None
    shown: str
    present: int
    total: int

    @property
    def share(self) -> float:
        return self.present / self.total if self.total else 0.0

    def said(self) -> str:
        return f"{self.shown}: {self.present} of its {self.total} markers"


@dataclass(frozen=True)
class MarkersetChoice:
    """The marker set to write (None: the model's own, the default) and what was said."""

    name: str | None
    notes: tuple[Note, ...]


def candidate_sets(definition) -> dict[str | None, Path]:
    """The marker sets `definition` can solve with: None -> its own default set, then name
    -> file (its folder's sets for an imported OpenSim model, else the shipped ones)."""
    sets: dict[str | None, Path] = {}
    if definition.default_markerset is not None:
        sets[None] = markerset_path(None, definition)
    osim = definition.kind == "osim"
    folder = definition.folder / "markersets" if osim else data_dir("markersets")
    known = {p.resolve() for p in sets.values()}
    for path in sorted(folder.glob("*.toml")) if folder.is_dir() else ():
        if path.resolve() not in known:
            sets[path.stem] = path
    return sets


def static_labels(plan: CapturePlan) -> tuple[list[str], str]:
    """The labels of the plan's statics (of its task trials when it has none), and which."""
    statics = [s.static for s in plan.subjects if s.static is not None]
    files, which = (statics, "statics") if statics else (_tasks(plan), "trials")
    return [label for path in files for label in plan.labels[path]], which


def _tasks(plan: CapturePlan) -> list[Path]:
    return [t.c3d for s in plan.subjects for t in s.trials]


def fits_of(sets: dict[str | None, Path], labels: Iterable[str]) -> list[SetFit]:
    """Each set's markers found among `labels`, best share first (the model's own first
    among equals)."""
    present = set(labels)
    fits = []
    for name, path in sets.items():
        markerset = load_markerset(path)
        names = [m.name for m in markerset.markers]
        shown = f"the model's own set {markerset.name}" if name is None else f"set {name}"
        fits.append(SetFit(name, shown, sum(n in present for n in names), len(names)))
    return sorted(fits, key=lambda f: (-f.share, -f.present, f.name is not None))


def choose_markerset(definition, plan: CapturePlan) -> MarkersetChoice:
    """The marker set whose markers the capture's statics hold best, with a note saying so."""
    labels, which = static_labels(plan)
    fits = fits_of(candidate_sets(definition), labels)
    if not fits:
        return MarkersetChoice(None, ())
    best, others = fits[0], fits[1:]
    rest = "; ".join(f.said() for f in others)
    rest = f" (against {rest})" if rest else ""
    if best.share < MIN_SHARE:
        text = (
            f"no marker set of model {definition.name} fits the {which}' labels: best "
            f"{best.said()}{rest}; give --markerset, or write one (docs/markersets.md)"
        )
        return MarkersetChoice(None, (Note(MISSING, text),))
    notes = [Note(CHOICE, f"marker set: {best.said()} in the {which}{rest}")]
    tied = [f for f in others if (f.share, f.present) == (best.share, best.present)]
    if tied and best.name is not None:
        names = ", ".join(f.shown for f in [best, *tied])
        notes.append(Note(AMBIGUOUS, f"marker sets fit the {which} equally: {names}"))
    return MarkersetChoice(best.name, tuple(notes))
