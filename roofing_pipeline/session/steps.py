"""The session's steps as picklable jobs, and their content hashes for resuming.

A step is skipped when its folder holds a `.step.json` whose hash equals the hash of the step's
inputs now: the bytes of its input files, the settings that shape its result, the hashes of the
steps it depends on and the package version. Timestamps play no part.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import time
from dataclasses import dataclass
from pathlib import Path

from roofing_pipeline import __version__
from roofing_pipeline.provenance import sha256_file

STEP_FILE = ".step.json"


def content_hash(*parts) -> str:
    """SHA-256 over JSON-serialised parts (paths are hashed by their file contents)."""
    digest = hashlib.sha256(__version__.encode())
    for part in parts:
        if isinstance(part, Path):
            part = sha256_file(part)
        digest.update(json.dumps(part, sort_keys=True, default=str).encode())
    return digest.hexdigest()


def step_done(folder: Path, expected_hash: str) -> bool:
    """True when `folder` holds a finished step with this input hash."""
    try:
        return json.loads((folder / STEP_FILE).read_text())["hash"] == expected_hash
    except (FileNotFoundError, json.JSONDecodeError, KeyError):
        return False


@dataclass(frozen=True)
class StepResult:
    """What a step reports back to the runner (seconds of wall time, skipped if reused)."""

    kind: str
    key: tuple[str, ...]
    folder: Path
    hash: str
    seconds: float
    skipped: bool
    report: dict


@dataclass(frozen=True)
class ScaleJob:
    subject: str
    static: Path
    markerset: str | None
    model: str
    mass_kg: float | None
    time_range_s: tuple[float, float] | None
    pooled: bool
    refine_iterations: int
    folder: Path
    ik_settings: dict
    lab_up: str | None = None
    units: str | None = None

    def input_hash(self) -> str:
        from roofing_pipeline.model.definition import load_model_definition
        from roofing_pipeline.model.markerset_io import markerset_path

        definition = load_model_definition(self.model)
        markerset_file = markerset_path(self.markerset, definition)
        model_files = [definition.source]
        if definition.kind == "osim":
            model_files.append(definition.osim_path())
        # Files count by their bytes only: a moved session folder (or marker set) with the
        # same contents reuses its subjects. The output folder is where, not what.
        by_content = ("folder", "static", "markerset", "model")
        fields = {k: v for k, v in dataclasses.asdict(self).items() if k not in by_content}
        if self.units is None:  # as before the field was added: the same steps are reused
            del fields["units"]
        return content_hash("scale", fields, self.static, markerset_file, *model_files)


@dataclass(frozen=True)
class IKJob:
    subject: str
    trial: str
    c3d: Path
    subject_folder: Path
    subject_hash: str
    folder: Path
    clean_settings: dict
    ik_settings: dict
    lab_up: str | None = None
    units: str | None = None
    origins: dict = dataclasses.field(default_factory=dict)  # errors name them; not hashed

    def input_hash(self) -> str:
        fields = {
            "subject_hash": self.subject_hash,
            "lab_up": self.lab_up,
            "clean": self.clean_settings,
            "ik": {k: v for k, v in self.ik_settings.items() if k != "workers"},
        }
        if self.units is not None:
            fields["units"] = self.units
        return content_hash("ik", fields, self.c3d)


def _write_step(folder: Path, job_hash: str, seconds: float) -> None:
    record = {"hash": job_hash, "seconds": seconds, "version": __version__}
    tmp = folder / (STEP_FILE + ".tmp")
    tmp.write_text(json.dumps(record) + "\n")
    tmp.replace(folder / STEP_FILE)


def run_scale_job(job: ScaleJob) -> StepResult:
    """Scale one subject unless its folder is up to date."""
    job_hash = job.input_hash()
    if step_done(job.folder, job_hash):
        report = json.loads((job.folder / "scale_report.json").read_text())
        return StepResult("scale", (job.subject,), job.folder, job_hash, 0.0, True, report)
    from roofing_pipeline.ik.settings import IKSettings
    from roofing_pipeline.markers.io import read_markers
    from roofing_pipeline.model.build import build_human_model
    from roofing_pipeline.model.definition import load_model_definition
    from roofing_pipeline.model.markerset_io import markerset_for
    from roofing_pipeline.subject.folder import scale_report, write_subject
    from roofing_pipeline.subject.records import ScaleOptions
    from roofing_pipeline.subject.scale import scale_subject

    t0 = time.perf_counter()
    generic = build_human_model(load_model_definition(job.model))
    markerset = markerset_for(job.markerset, generic)
    options = ScaleOptions(
        mass_kg=job.mass_kg,
        time_range_s=job.time_range_s,
        pooled=job.pooled,
        refine_iterations=job.refine_iterations,
        ik=IKSettings(**job.ik_settings),
    )
    subject = scale_subject(
        read_markers(job.static, lab_up=job.lab_up, units=job.units),
        markerset,
        options,
        generic=generic,
        subject_dir=job.folder,
    )
    report = scale_report(
        subject, static_file=str(job.static), static_sha256=sha256_file(job.static)
    )
    write_subject(subject, job.folder, report)
    seconds = time.perf_counter() - t0
    _write_step(job.folder, job_hash, seconds)
    return StepResult("scale", (job.subject,), job.folder, job_hash, seconds, False, report)


def run_ik_job(job: IKJob, progress: bool = False) -> StepResult:
    """Solve one trial unless its folder is up to date."""
    job_hash = job.input_hash()
    key = (job.subject, job.trial)
    if step_done(job.folder, job_hash):
        report = json.loads((job.folder / "ik_report.json").read_text())
        return StepResult("ik", key, job.folder, job_hash, 0.0, True, report)
    from roofing_pipeline.ik.settings import IKSettings
    from roofing_pipeline.markers.cleaning import CleanSettings
    from roofing_pipeline.trial.run_ik import IKOptions, run_ik

    t0 = time.perf_counter()
    options = IKOptions(
        clean=CleanSettings(**job.clean_settings),
        ik=IKSettings(**job.ik_settings),
        origins=job.origins,
    )
    report = run_ik(
        job.c3d, job.subject_folder, job.folder, options,
        progress=progress, lab_up=job.lab_up, units=job.units,
    )  # fmt: skip
    seconds = time.perf_counter() - t0
    _write_step(job.folder, job_hash, seconds)
    return StepResult("ik", key, job.folder, job_hash, seconds, False, report)
