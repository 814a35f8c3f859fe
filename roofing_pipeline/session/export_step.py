"""The export step of a session run: a shard per trial in the worker pool, then one merge.

Each trial's shard (<trial folder>/shard.h5, see dataset.shards) is a step of its own,
resumable like the others: it is rebuilt only when its inputs changed (its IK, videos,
calibration, sync, export settings, and the camera order and hinges of the dataset). The
merge, in the client, runs unless the dataset was written from exactly these shards.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import h5py

from roofing_pipeline.atomic import remove_temporaries_of
from roofing_pipeline.config.session import SessionConfig
from roofing_pipeline.dataset.export import ExportPlan, merge_export, plan_export
from roofing_pipeline.dataset.shards import ShardJob, export_shard
from roofing_pipeline.dataset.summary import ExportSummary, TrialExport
from roofing_pipeline.session.steps import StepResult, content_hash

STEP_ATTR = "step_hash"
SHARD_FILE = "shard.h5"


@dataclass(frozen=True)
class ShardStep:
    """A trial's shard job and the hash of the IK step it reads."""

    job: ShardJob
    ik_hash: str

    def input_hash(self) -> str:
        job, trial = self.job, self.job.trial
        files = [trial.calibration] if trial.calibration else []
        files += [trial.videos[c] for c in sorted(trial.videos)]
        common = dataclasses.asdict(job.common)
        fields = {"ik": self.ik_hash, "sync": [trial.sync_offset_s, trial.rate_ratio]}
        return content_hash("shard", fields, common, dataclasses.asdict(job.settings), *files)


def _stored(path: Path, attr: str) -> str | None:
    try:
        with h5py.File(path, "r") as h5:
            return str(h5.attrs.get(attr, ""))
    except (OSError, FileNotFoundError):
        return None


def run_shard_step(step: ShardStep) -> StepResult:
    """Export one trial's shard unless the shard there was written from the same inputs."""
    job = step.job
    key = (job.subject, job.trial.name)
    job_hash = step.input_hash()
    if _stored(job.path, STEP_ATTR) == job_hash:
        return StepResult("export", key, job.path.parent, job_hash, 0.0, True, {})
    remove_temporaries_of(job.path)  # a killed export's
    t0 = time.perf_counter()
    result = export_shard(job, attrs={STEP_ATTR: job_hash})
    report = dataclasses.asdict(result)
    return StepResult("export", key, job.path.parent, job_hash, time.perf_counter() - t0,
                      False, report)  # fmt: skip


def shard_steps(session: SessionConfig, solved: Sequence[StepResult], dataset: Path, *,
                append: bool) -> tuple[ExportPlan, list[ShardStep]]:  # fmt: skip
    """The export's plan (shards in the trial folders) and one step per shard to write."""
    trial_dirs = {r.key: r.folder for r in solved}
    plan = plan_export(session, trial_dirs, dataset, append=append,
                       shard_path=lambda key: Path(trial_dirs[key]) / SHARD_FILE)  # fmt: skip
    ik_hash = {r.key: r.hash for r in solved}
    return plan, [ShardStep(job, ik_hash[(job.subject, job.trial.name)]) for job in plan.jobs]


def dataset_hash(session: SessionConfig, plan: ExportPlan, shard_hashes: Sequence[str]) -> str:
    """Hash of the merged file's inputs: its shards in order, the trials left, the split."""
    return content_hash(
        "export",
        list(shard_hashes),
        [list(k) for k in plan.present],
        {k: list(v) for k, v in session.split.items()},
    )


def export_hash(session: SessionConfig, solved: Sequence[StepResult], dataset: Path) -> str:
    """The hash a run would store in `dataset` (a new file) now; hashes every video here."""
    plan, steps = shard_steps(session, solved, dataset, append=False)
    return dataset_hash(session, plan, [s.input_hash() for s in steps])


def run_export_step(
    session: SessionConfig,
    solved: Sequence[StepResult],
    dataset: Path,
    *,
    run_jobs: Callable[[Callable, list], list],
    append: bool = False,
) -> tuple[tuple[StepResult, ...], ExportSummary | None, float]:
    """Shards through run_jobs (the runner's pool), then the merge unless `dataset` was
    written from exactly these shards. Returns (shard steps, summary or None when the file
    was up to date, seconds of the merge). append: add trials to an existing dataset."""
    remove_temporaries_of(dataset)  # a killed merge's, beside the dataset
    plan, steps = shard_steps(session, solved, dataset, append=append and dataset.is_file())
    built = tuple(run_jobs(run_shard_step, steps))
    expected = dataset_hash(session, plan, [r.hash for r in built])
    if dataset.is_file() and _stored(dataset, STEP_ATTR) == expected:
        return built, None, 0.0
    t0 = time.perf_counter()
    merge_export(plan, dataset, split=session.split, attrs={STEP_ATTR: expected})
    seconds = time.perf_counter() - t0
    summary = ExportSummary(
        path=dataset,
        appended=plan.append,
        trials=tuple(TrialExport(**r.report) for r in built if not r.skipped),
        already_present=plan.present,
        seconds=sum(r.seconds for r in built) + seconds,
        reused=tuple(r.key for r in built if r.skipped),
    )
    return built, summary, seconds
