"""The report of a session run: one page per trial and an index page linking them all.

Layout under <run>/report/: index.html, verdicts.json, trials/<subject>/<trial>/report.html
and verdict.json. Videos, calibration and truth come from the session file: given, named by
<run>/session.json ({"session_file": path}), or found as a session.toml up to three folders
above a trial's input file that lists that file.
"""

from __future__ import annotations

import json
import warnings
from dataclasses import dataclass
from pathlib import Path

from roofing_pipeline.atomic import write_text
from roofing_pipeline.config.session import SessionConfig, TrialConfig, load_session
from roofing_pipeline.errors import ConfigError, InputFileError
from roofing_pipeline.report.index_page import TrialRow, index_html
from roofing_pipeline.report.plotly_js import plotly_file_name, write_plotly
from roofing_pipeline.report.references import read_truth
from roofing_pipeline.report.reprojection import TrialVideos
from roofing_pipeline.report.trial_data import read_trial
from roofing_pipeline.report.trial_page import (
    PAGE_FILE,
    build_trial_page,
    find_subject_dir,
    write_page,
    write_trial_report,
)
from roofing_pipeline.report.verdict import Thresholds, Verdict, verdict_dict
from roofing_pipeline.session.synth.layouts import TRUTH_DIR

REPORT_DIR = "report"
INDEX_FILE = "index.html"
VERDICTS_FILE = "verdicts.json"
SESSION_POINTER = "session.json"


def _pointer(run_dir: Path) -> Path | None:
    path = run_dir / SESSION_POINTER
    if not path.is_file():
        return None
    try:
        target = Path(json.loads(path.read_text(encoding="utf-8"))["session_file"])
    except (json.JSONDecodeError, KeyError, TypeError) as exc:
        raise InputFileError(path, f"needs a 'session_file' entry ({exc})") from None
    return target if target.is_absolute() else run_dir / target


def _lists(session_file: Path, c3d: Path) -> bool:
    try:
        session = load_session(session_file)
    except ConfigError:
        return False
    return any(t.c3d == c3d for s in session.subjects for t in s.trials)


def find_session_file(run_dir: Path, inputs: list[Path]) -> Path | None:
    """The session file of a run (see the module docstring); None when none is found."""
    pointed = _pointer(run_dir)
    if pointed is not None:
        return pointed
    for c3d in inputs:
        for folder in list(c3d.resolve().parents)[:3]:
            candidate = folder / "session.toml"
            if candidate.is_file() and _lists(candidate, c3d.resolve()):
                return candidate
    return None


def trial_config(session: SessionConfig, subject: str, trial: str) -> TrialConfig | None:
    """The session's entry for subject/trial, None if it has none."""
    for s in session.subjects:
        if s.name == subject:
            return next((t for t in s.trials if t.name == trial), None)
    return None


def trial_videos(config: TrialConfig | None) -> TrialVideos | None:
    """The reprojection inputs of a session trial (None without calibration or videos)."""
    if config is None or config.calibration is None or not config.videos:
        return None
    return TrialVideos(config.calibration, dict(config.videos), config.sync_offset_s,
                       config.rate_ratio)  # fmt: skip


def truth_file(session: SessionConfig, subject: str, trial: str) -> Path | None:
    """truth/<subject>_<trial>.h5 of a synthetic session, if it exists: beside its session
    file, or beside it in truth/ (the generator's own file of a capture layout, synth
    --layout, is truth/session.toml)."""
    folder = session.path.parent
    truth = folder if folder.name == TRUTH_DIR else folder / TRUTH_DIR
    path = truth / f"{subject}_{trial}.h5"
    return path if path.is_file() else None


def _input_file(trial_dir: Path) -> Path | None:
    """The marker file a trial folder was solved from (ik_report.json), None if unknown."""
    try:
        stored = json.loads((Path(trial_dir) / "ik_report.json").read_text()).get("input_file")
    except (OSError, json.JSONDecodeError, AttributeError):
        return None
    return Path(stored) if stored else None


def session_trial(session: SessionConfig, trial_dir: Path) -> tuple[str, TrialConfig] | None:
    """(subject, entry) of a trial folder in a session: by its input file, else by folder names."""
    trial_dir = Path(trial_dir)
    stored = _input_file(trial_dir)
    for s in session.subjects:
        for t in s.trials:
            if stored is not None and t.c3d == stored.resolve():
                return s.name, t
    subject, name = trial_dir.resolve().parent.name, trial_dir.resolve().name
    entry = trial_config(session, subject, name)
    return (subject, entry) if entry is not None else None


def run_trials(run_dir: Path) -> list[Path]:
    """Trial folders of a run (<run>/trials/<subject>/<trial>/ with an ik.h5), sorted."""
    folders = sorted(p.parent for p in (run_dir / "trials").glob("*/*/ik.h5"))
    if not folders:
        raise InputFileError(run_dir / "trials", "no trial folders with ik.h5 (not a run folder)")
    return folders


def _session(run_dir: Path, session: str | Path | None, folders: list[Path]):
    if session is not None:
        return load_session(session)
    inputs = [p for p in map(_input_file, folders) if p is not None]
    found = find_session_file(run_dir, inputs)
    if found is None:
        return None
    try:
        return load_session(found)
    except ConfigError as exc:
        warnings.warn(f"session file not used: {exc}", stacklevel=3)
        return None


@dataclass(frozen=True)
class PageJob:
    """One trial page to render (picklable: runs in a worker of the session's pool)."""

    folder: Path
    subject: str
    trial: str
    entry: TrialConfig | None
    truth: Path | None
    thresholds: Thresholds | None
    out_dir: Path


@dataclass(frozen=True)
class PageResult:
    """A written trial page: its path under the report folder, worst marker, verdict."""

    href: str
    worst_marker: str
    verdict: Verdict


def render_page(job: PageJob) -> PageResult:
    """Build and write one trial page (figures, reprojection from its videos)."""
    trial = read_trial(job.folder)
    built = build_trial_page(
        trial,
        thresholds=job.thresholds,
        truth=read_truth(job.truth) if job.truth else None,
        subject_dir=find_subject_dir(trial),
        video=trial_videos(job.entry),
        index_href=f"../../../{INDEX_FILE}",
        plotly_src=f"../../../{plotly_file_name()}",
    )
    page_path = write_page(built, job.out_dir / "trials" / job.subject / job.trial)
    href = page_path.relative_to(job.out_dir).as_posix()
    return PageResult(href, str(trial.report.get("worst_marker") or ""), built.verdict)


def write_run_report(
    run_dir: str | Path,
    *,
    session: str | Path | None = None,
    out_dir: str | Path | None = None,
    thresholds: Thresholds | None = None,
    workers: int = 1,
    scheduler: str | None = None,
    progress: bool = False,
    pool=None,
) -> Path:
    """Write every trial page, verdicts.json and the index of a run; returns index.html.

    The pages are rendered one per job in the session runner's pool: `workers` local
    processes (1: in this process; pool: a session.runner.worker_pool to reuse) or the Dask
    scheduler at `scheduler`; verdicts.json and the index are written here, in trial order,
    once every page is done.
    """
    from roofing_pipeline.session.runner import run_jobs

    run_dir = Path(run_dir)
    out = Path(out_dir) if out_dir is not None else run_dir / REPORT_DIR
    folders = run_trials(run_dir)
    config = _session(run_dir, session, folders)
    write_plotly(out)  # once for every page of the folder, before any page names it
    jobs = []
    for folder in folders:
        subject, name = folder.parent.name, folder.name
        entry = trial_config(config, subject, name) if config else None
        truth = truth_file(config, subject, name) if config else None
        jobs.append(PageJob(folder, subject, name, entry, truth, thresholds, out))
    pages = run_jobs(render_page, jobs, workers=workers, scheduler=scheduler, desc="report",
                     progress=progress, pool=pool)  # fmt: skip
    rows = [
        TrialRow(j.subject, j.trial, p.href, p.worst_marker, p.verdict)
        for j, p in zip(jobs, pages, strict=True)
    ]
    verdicts = [{"page": r.href, **verdict_dict(r.verdict)} for r in rows]
    write_text(out / VERDICTS_FILE, json.dumps(verdicts, indent=2, allow_nan=False) + "\n")
    write_text(out / INDEX_FILE, index_html(run_dir, rows, config))
    return out / INDEX_FILE


__all__ = ["PAGE_FILE", "write_run_report", "write_trial_report"]
