"""Model fill: a marker missing past what the spline and the rigid clusters fill is predicted
from the solved pose when its segment keeps two other markers, and left missing when not.
On a trial of the shared synthetic session with gaps cut into its ASIS markers."""

from __future__ import annotations

import json

import h5py
import numpy as np

from roofing_pipeline.markers.io import read_markers, write_markers
from roofing_pipeline.report.trial_data import read_trial
from roofing_pipeline.report.verdict import evaluate
from roofing_pipeline.trial.run_ik import run_ik

# Frames (0-based) where the gaps are cut: R.ASIS alone (the pelvis keeps L.ASIS and
# V.Sacral), then both ASIS (V.Sacral alone: the pelvis is not measured by its markers).
ALONE, BOTH = slice(30, 70), slice(90, 120)


def _cut(markers):
    positions = markers.positions_m.copy()
    positions[ALONE, markers.index("R.ASIS")] = np.nan
    positions[BOTH, markers.index("R.ASIS")] = np.nan
    positions[BOTH, markers.index("L.ASIS")] = np.nan
    return markers.replace(positions_m=positions)


def test_model_fills_what_the_segment_determines_and_the_verdict_judges_the_rest(
    synthetic_session, synthetic_run, tmp_path
):
    run = synthetic_run.ik[0]
    subject_dir = synthetic_run.dataset.parent / "subjects" / run.key[0]
    source = json.loads((run.folder / "ik_report.json").read_text())["input_file"]
    trial = write_markers(_cut(read_markers(source)), tmp_path / "cut.c3d")
    out = tmp_path / "trial"
    report = run_ik(trial, subject_dir, out, progress=False)

    clean = json.loads((out / "markers.clean.json").read_text())
    by_start = {(g["marker"], g["start_frame"] - clean["first_frame"]): g for g in clean["gaps"]}
    alone = by_start[("R.ASIS", ALONE.start)]
    assert alone["method"] == "model" and alone["filled"]
    for marker in ("R.ASIS", "L.ASIS"):
        both = by_start[(marker, BOTH.start)]
        assert both["method"] == "none" and not both["filled"]
    truth = synthetic_session.out_dir / "truth" / f"{run.key[0]}_{run.key[1]}.h5"
    with h5py.File(out / "ik.h5", "r") as ik, h5py.File(truth, "r") as tr:
        names = [n.decode() for n in ik["marker_names"][()]]
        labels = [n.decode() if isinstance(n, bytes) else n for n in tr["markers/labels"][()]]
        model = ik["markers/model_filled"][()]
        k = names.index("R.ASIS")
        assert model[ALONE, k].all() and not model[BOTH, k].any()
        assert report["model_filled_samples"] == int(model.sum()) >= ALONE.stop - ALONE.start
        filled = ik["markers/measured_lab_m"][()][ALONE, k]
        true = tr["markers/true_m"][()][ALONE, labels.index("R.ASIS")]
        assert np.isnan(ik["marker_errors_m"][()][ALONE, k]).all()  # not measured
    # The solved pose puts R.ASIS within a centimetre of the truth's rigid marker (measured:
    # 40 samples, 4.3 mm mean, 6.9 mm at most).
    assert np.linalg.norm(filled - true, axis=1).max() < 0.01

    verdict = evaluate(read_trial(out))
    gaps = next(c for c in verdict.checks if c.name == "unfilled_gaps")
    assert not gaps.passed and gaps.value == 2 and set(gaps.markers) == {"R.ASIS", "L.ASIS"}
    assert verdict.model_filled_samples == report["model_filled_samples"]
