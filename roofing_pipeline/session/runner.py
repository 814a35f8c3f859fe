"""Run a whole session: scale every subject, IK every trial, export one HDF5.

Subjects, then trials, run in parallel processes (or on a Dask cluster given its scheduler
address). Every step is resumable by content hash (see session.steps), so a run that was killed
redoes only what did not finish.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import dataclasses
import functools
import multiprocessing
import time
import uuid
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from tqdm import tqdm

from roofing_pipeline.atomic import remove_stale_temporaries
from roofing_pipeline.config.session import SessionConfig
from roofing_pipeline.names import inside
from roofing_pipeline.session.steps import IKJob, ScaleJob, StepResult, run_ik_job, run_scale_job
from roofing_pipeline.worker_warnings import recording_warnings, reraise


@dataclass(frozen=True)
class RunSummary:
    """Every step's result, the dataset written (None if not exported), and wall time (s).

    export: the ExportSummary (None when the dataset was up to date or not exported);
    shards: the per-trial export steps; step_seconds: wall time of each stage (scale, ik,
    export = the shards, merge).
    """

    scale: tuple[StepResult, ...]
    ik: tuple[StepResult, ...]
    dataset: Path | None
    export: object | None
    seconds: float
    shards: tuple[StepResult, ...] = ()
    step_seconds: Mapping[str, float] = field(default_factory=dict)


def subject_folder(out_dir: Path, subject: str) -> Path:
    """out_dir/subjects/<subject>, refused (OutputError) outside out_dir."""
    return inside(out_dir, "subjects", subject)


def trial_folder(out_dir: Path, subject: str, trial: str) -> Path:
    """out_dir/trials/<subject>/<trial>, refused (OutputError) outside out_dir."""
    return inside(out_dir, "trials", subject, trial)


def scale_jobs(session: SessionConfig, out_dir: Path) -> list[ScaleJob]:
    s = session.settings
    return [
        ScaleJob(
            subject=sub.name,
            static=sub.static,
            markerset=session.markerset,
            model=session.model,
            mass_kg=sub.mass_kg,
            time_range_s=sub.time_range_s,
            pooled=s.scale.pooled,
            refine_iterations=s.scale.refine_iterations,
            folder=subject_folder(out_dir, sub.name),
            ik_settings=dataclasses.asdict(s.ik),
            lab_up=sub.lab_up,
            units=sub.units,
        )
        for sub in session.subjects
    ]


def ik_jobs(session: SessionConfig, out_dir: Path, scaled: dict[str, str], *, ik_workers: int):
    s = session.settings
    ik = dataclasses.asdict(dataclasses.replace(s.ik, workers=ik_workers))
    return [
        IKJob(
            subject=sub.name,
            trial=trial.name,
            c3d=trial.c3d,
            subject_folder=subject_folder(out_dir, sub.name),
            subject_hash=scaled[sub.name],
            folder=trial_folder(out_dir, sub.name, trial.name),
            clean_settings=dataclasses.asdict(s.clean),
            ik_settings=ik,
            lab_up=trial.lab_up,
            units=trial.units,
            origins=dict(s.origins),
        )
        for sub in session.subjects
        for trial in sub.trials
    ]


@contextlib.contextmanager
def worker_pool(workers: int, scheduler: str | None = None) -> Iterator[cf.Executor | None]:
    """One pool of `workers` spawned processes for every step of a run, so that each step
    does not pay for starting processes and importing the package again (about 5 s each on
    2 busy cores). None when the jobs run in this process (workers <= 1) or on Dask."""
    if scheduler is not None or workers <= 1:
        yield None
        return
    ctx = multiprocessing.get_context("spawn")
    with cf.ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
        yield pool


def run_jobs(fn: Callable, jobs: Sequence, *, workers: int, scheduler: str | None, desc: str,
             progress: bool, pool: cf.Executor | None = None) -> list:  # fmt: skip
    """Run fn over jobs: serially, in spawned processes, or on a Dask scheduler; keep order.

    workers: local processes (1: in this process); scheduler: a Dask scheduler's address
    (then workers is unused); desc: the step's name (progress bar, Dask task keys);
    pool: a worker_pool to use instead of starting processes for these jobs alone.

    Warnings raised in worker processes are raised again here, in job order, once the jobs
    are done: without that they would only reach the worker's stderr (or be lost).
    """
    bar = tqdm(total=len(jobs), desc=desc, unit="step", disable=not progress)
    remote = functools.partial(recording_warnings, fn)
    try:
        if scheduler is not None:
            return [reraise(o) for o in _on_dask(remote, jobs, scheduler, desc, bar)]
        if workers <= 1 or len(jobs) <= 1:
            out = []
            for job in jobs:
                out.append(fn(job))
                bar.update(1)
            return out
        with contextlib.ExitStack() as stack:
            if pool is None:
                pool = stack.enter_context(worker_pool(min(workers, len(jobs))))
            futures = [pool.submit(remote, job) for job in jobs]
            for _ in cf.as_completed(futures):
                bar.update(1)
            outcomes = [f.result() for f in futures]
        return [reraise(o) for o in outcomes]
    finally:
        bar.close()


_map = run_jobs


def _on_dask(remote: Callable, jobs: Sequence, scheduler: str, desc: str, bar) -> list:
    """remote over jobs on the Dask scheduler at `scheduler`; the outcomes in job order."""
    from distributed import Client, as_completed

    # Keys named after the step ("scale-0-<uuid>") make the workers' logs readable.
    token = uuid.uuid4().hex
    with Client(scheduler) as client:
        keys = [f"{desc}-{k}-{token}" for k in range(len(jobs))]
        futures = client.map(remote, jobs, key=keys)
        for _ in as_completed(futures):
            bar.update(1)
        return client.gather(futures)


def run_session(
    session: SessionConfig,
    out_dir: str | Path,
    *,
    workers: int = 2,
    scheduler: str | None = None,
    export: bool = True,
    dataset_path: Path | None = None,
    append: bool = False,
    progress: bool = True,
    pool: cf.Executor | None = None,
) -> RunSummary:
    """Scale, IK and export a session into out_dir (subjects/, trials/, dataset.h5).

    pool: a worker_pool shared with the caller's next steps (the report); by default the
    run starts its own for its steps.
    """
    if pool is None and scheduler is None and workers > 1:
        with worker_pool(workers) as own:
            return run_session(session, out_dir, workers=workers, export=export,
                               dataset_path=dataset_path, append=append, progress=progress,
                               pool=own)  # fmt: skip
    t0 = time.perf_counter()
    out_dir = Path(out_dir)
    # A killed run leaves hidden temporaries of the steps it did not finish, never outputs.
    if out_dir.is_dir():
        remove_stale_temporaries(out_dir)
    _record_session(out_dir, session)
    kw = {"workers": workers, "scheduler": scheduler, "progress": progress, "pool": pool}
    clock = _Clock()
    scaled = run_jobs(run_scale_job, scale_jobs(session, out_dir), desc="scale", **kw)
    clock.lap("scale")
    hashes = {r.key[0]: r.hash for r in scaled}
    # One trial: let the IK split its chunks over the cores instead of the runner.
    single = sum(len(sub.trials) for sub in session.subjects) == 1 and scheduler is None
    trials = ik_jobs(session, out_dir, hashes, ik_workers=workers if single else 1)
    solved = run_jobs(run_ik_job, trials, desc="ik", **kw)
    clock.lap("ik")
    dataset, summary, shards = None, None, ()
    has_video = any(t.videos for sub in session.subjects for t in sub.trials)
    if export and not has_video:
        print(f"{session.path}: no trial has videos: no training set exported (scale and IK done)")
    if export and has_video:
        from roofing_pipeline.session.export_step import run_export_step

        dataset = dataset_path or out_dir / "dataset.h5"
        export_map = functools.partial(run_jobs, desc="export", **kw)
        shards, summary, merge_s = run_export_step(
            session, solved, dataset, run_jobs=export_map, append=append
        )
        clock.lap("export")
        clock.seconds["export"] -= merge_s
        clock.seconds["merge"] = merge_s
    return RunSummary(tuple(scaled), tuple(solved), dataset, summary,
                      time.perf_counter() - t0, tuple(shards), dict(clock.seconds))  # fmt: skip


class _Clock:
    """Wall time of consecutive stages (s)."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}
        self._t = time.perf_counter()

    def lap(self, name: str) -> None:
        now = time.perf_counter()
        self.seconds[name] = now - self._t
        self._t = now


def _record_session(out_dir: Path, session: SessionConfig) -> None:
    """Leave run/session.json naming the session file (the report finds videos through it)."""
    import json

    out_dir.mkdir(parents=True, exist_ok=True)
    record = {"session_file": str(session.path), "name": session.name}
    tmp = out_dir / "session.json.tmp"
    tmp.write_text(json.dumps(record, indent=2) + "\n")
    tmp.replace(out_dir / "session.json")


def summary_table(summary: RunSummary) -> str:
    """Per trial: frames, marker RMS mean and max (mm), worst marker, seconds, reused or not."""
    header = f"{'subject':<10} {'trial':<16} {'frames':>7} {'RMS mm':>7} {'max mm':>7} "
    header += f"{'worst marker':<16} {'seconds':>8}"
    lines = [header, "-" * len(header)]
    for r in summary.ik:
        rep = r.report
        rms, peak = (
            (rep.get("marker_rms_mean_m") or float("nan")),
            (rep.get("marker_max_m") or float("nan")),
        )
        note = " (reused)" if r.skipped else ""
        lines.append(
            f"{r.key[0]:<10} {r.key[1]:<16} {rep['frames']:>7} {rms * 1000:>7.1f} "
            f"{peak * 1000:>7.1f} {rep.get('worst_marker') or '-':<16} {r.seconds:>8.1f}{note}"
        )
    return "\n".join(lines)
