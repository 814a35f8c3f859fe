"""The demo: a synthetic two-subject roofing session through the whole pipeline, scored.

Prints Table 1 of the roofing paper for the run: MPJAE per joint (deg) and on average, keypoint
MPJPE (mm) and the scale-factor errors against the generator's truth. The generator's model is
human36, and so is the model the session solves with: that table is optimistic (a wrong joint
centre or marker offset would cancel out). A second table solves the same trials with another
model (the default, pose2sim: an imported OpenSim model), whose figures include the two models'
difference: its rotations are compared after removing each joint's constant frame offset.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

from roofing_pipeline.config.session import load_session
from roofing_pipeline.model.definition import DEFAULT_MODEL
from roofing_pipeline.session.accuracy import (
    TrialAccuracy,
    accuracy_table,
    factor_errors_pct,
    trial_accuracy,
)
from roofing_pipeline.session.runner import RunSummary, run_session, summary_table


@dataclass(frozen=True)
class DemoResult:
    """What the demo measured, and the text it prints."""

    run: RunSummary
    accuracy: tuple[TrialAccuracy, ...]
    cross_model_accuracy: tuple[TrialAccuracy, ...]
    factor_errors_pct: dict[str, dict[str, float]]
    report_index: Path | None
    seconds: float
    text: str


def run_demo(
    out_dir: str | Path,
    *,
    n_subjects: int = 2,
    duration_s: float = 4.0,
    seed: int = 0,
    workers: int = 2,
    progress: bool = True,
) -> DemoResult:
    """Generate the session in out_dir/session, run it into out_dir/run, score it."""
    from roofing_pipeline.report.session import write_run_report
    from roofing_pipeline.session.synth import generate_session

    t0 = time.perf_counter()
    out_dir = Path(out_dir)
    synthetic = generate_session(
        out_dir / "session",
        n_subjects=n_subjects,
        duration_s=duration_s,
        seed=seed,
        progress=progress,
        workers=workers,
    )
    session = load_session(synthetic.session_toml)
    run = run_session(session, out_dir / "run", workers=workers, progress=progress)
    truth_h5 = {(t.subject, t.name): t.truth_h5 for t in synthetic.trials}
    scores = tuple(
        trial_accuracy(r.folder / "ik.h5", truth_h5[r.key], subject=r.key[0], trial=r.key[1])
        for r in run.ik
    )
    factor_errors = {
        r.key[0]: factor_errors_pct(
            r.report["scale_factors"], synthetic.subject(r.key[0]).truth.factors
        )
        for r in run.scale
    }
    index = write_run_report(out_dir / "run", session=synthetic.session_toml, workers=workers)
    cross = _cross_model(session, out_dir, truth_h5, workers=workers, progress=progress)
    seconds = time.perf_counter() - t0
    text = "\n\n".join(
        [
            summary_table(run),
            accuracy_table(
                list(scores),
                factor_errors,
                title=f"same model as the truth ({session.model}): optimistic, a check of the "
                "pipeline\nMPJAE (deg, ZXY wrapped, hinges on flexion; unsolved frames not "
                "scored)",
            ),
            accuracy_table(
                list(cross),
                {},
                title=f"another model than the truth's: solved with {DEFAULT_MODEL}, truth "
                f"from {session.model}\nMPJAE (deg) after removing each joint's constant "
                "frame offset; MPJPE between the two models' joint centres",
            ),
            verdict_lines(index.parent / "verdicts.json"),
            f"report: {index}\nfinished in {seconds:.1f} s",
        ]
    )
    _write_json(out_dir / "accuracy.json", scores, cross, factor_errors, seconds)
    return DemoResult(run, scores, cross, factor_errors, index, seconds, text)


def _cross_model(session, out_dir: Path, truth_h5: dict, *, workers: int, progress: bool):
    """Scale and IK of the session's trials with the default model (no export, no report)."""
    import dataclasses

    # the session's refine_iterations are the URDF generator model's: an OpenSim model
    # scales as its ScaleTool measurements say and has no use for them
    scale = dataclasses.replace(session.settings.scale, refine_iterations=0)
    settings = dataclasses.replace(session.settings, scale=scale)
    other = dataclasses.replace(session, model=DEFAULT_MODEL, settings=settings)
    run = run_session(
        other, out_dir / f"run_{DEFAULT_MODEL}", workers=workers, progress=progress, export=False
    )
    return tuple(
        trial_accuracy(
            r.folder / "ik.h5",
            truth_h5[r.key],
            subject=r.key[0],
            trial=r.key[1],
            remove_offsets=True,
        )
        for r in run.ik
    )


def verdict_lines(verdicts_json: Path) -> str:
    """One line per trial: the report's verdict, failed checks, the markers named and the
    samples filled from the solved pose."""
    lines = ["quality verdicts (thresholds: docs/report.md)"]
    for v in json.loads(verdicts_json.read_text()):
        why = ""
        if v["failed_checks"]:
            why = f": {', '.join(v['failed_checks'])} ({', '.join(v['markers']) or '-'})"
        model = f" ({v.get('model_filled_samples', 0)} model-filled samples)"
        lines.append(f"  {v['subject']}/{v['trial']}: {v['verdict']}{why}{model}")
    return "\n".join(lines)


def _trial_rows(scores) -> list[dict]:
    return [
        {
            "subject": s.subject,
            "trial": s.trial,
            "frames": s.frames,
            "frames_not_solved": s.frames_not_solved,
            "mpjae_deg": s.mpjae_deg,
            "table_mean_mpjae_deg": s.table_mean_deg,
            "mpjpe_mm": s.mpjpe_mm,
        }
        for s in scores
    ]


def _write_json(path: Path, scores, cross, factor_errors, seconds: float) -> None:
    from roofing_pipeline.session.accuracy import TABLE_JOINTS

    data = {
        "units": {"mpjae": "deg", "mpjpe": "mm", "factor_error": "percent"},
        "convention": "MPJAE: |wrapped ZXY difference| averaged over 3 angles, hinges flexion; "
        "over the solved frames (frames), frames_not_solved left out",
        "trials": _trial_rows(scores),
        "cross_model": {
            "model": DEFAULT_MODEL,
            "convention": "MPJAE after removing each keypoint's constant frame offset "
            "between the two models; MPJPE between their joint centres",
            "trials": _trial_rows(cross),
        },
        "table_joints": list(TABLE_JOINTS),
        "scale_factor_error_pct": factor_errors,
        "seconds": seconds,
    }
    path.write_text(json.dumps(data, indent=2) + "\n")
