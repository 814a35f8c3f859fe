"""The demo: a synthetic two-subject roofing session through the whole pipeline, scored.

Prints Table 1 of the roofing paper for the run: MPJAE per joint (deg) and on average, keypoint
MPJPE (mm) and the scale-factor errors against the generator's truth.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

from roofing_pipeline.session.accuracy import (
    TrialAccuracy,
    accuracy_table,
    factor_errors_pct,
    trial_accuracy,
)
from roofing_pipeline.session.config import load_session
from roofing_pipeline.session.runner import RunSummary, run_session, summary_table


@dataclass(frozen=True)
class DemoResult:
    """What the demo measured, and the text it prints."""

    run: RunSummary
    accuracy: tuple[TrialAccuracy, ...]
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
    index = write_run_report(out_dir / "run", session=synthetic.session_toml)
    seconds = time.perf_counter() - t0
    text = "\n\n".join(
        [
            summary_table(run),
            accuracy_table(list(scores), factor_errors),
            verdict_lines(index.parent / "verdicts.json"),
            f"report: {index}\nfinished in {seconds:.1f} s",
        ]
    )
    _write_json(out_dir / "accuracy.json", scores, factor_errors, seconds)
    return DemoResult(run, scores, factor_errors, index, seconds, text)


def verdict_lines(verdicts_json: Path) -> str:
    """One line per trial: the report's verdict, failed checks and the markers named."""
    lines = ["quality verdicts (thresholds: docs/report.md)"]
    for v in json.loads(verdicts_json.read_text()):
        why = ""
        if v["failed_checks"]:
            why = f": {', '.join(v['failed_checks'])} ({', '.join(v['markers']) or '-'})"
        lines.append(f"  {v['subject']}/{v['trial']}: {v['verdict']}{why}")
    return "\n".join(lines)


def _write_json(path: Path, scores, factor_errors, seconds: float) -> None:
    from roofing_pipeline.session.accuracy import TABLE_JOINTS

    data = {
        "units": {"mpjae": "deg", "mpjpe": "mm", "factor_error": "percent"},
        "convention": "MPJAE: |wrapped ZXY difference| averaged over 3 angles, hinges flexion; "
        "over the solved frames (frames), frames_not_solved left out",
        "trials": [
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
        ],
        "table_joints": list(TABLE_JOINTS),
        "scale_factor_error_pct": factor_errors,
        "seconds": seconds,
    }
    path.write_text(json.dumps(data, indent=2) + "\n")
