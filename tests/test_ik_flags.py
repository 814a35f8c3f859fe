"""Every frame flag of ik.h5 (roofing_pipeline.ik.flags), produced end to end by `roofing-pipeline
ik` on a synthetic trial edited to provoke each one, on the shared run's scaled subject S1."""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest

from roofing_pipeline.cli import main
from roofing_pipeline.ik.flags import FrameFlag
from roofing_pipeline.markers.io import read_markers, write_markers

# Frame windows of the 150-frame trial S1/shingles_01 (100 Hz) and what is done there.
GAP = range(10, 20)  # R.Shank.Front missing 0.1 s: spline-filled (limit 0.2 s)
NO_PELVIS = range(30, 60)  # the three pelvis markers missing 0.3 s: too long to fill
NO_HEAD = range(75, 105)  # the three head markers missing 0.3 s: the head has none
OUTLIER = range(115, 140)  # R.Thigh.Upper 5 cm off along lab z
PELVIS = ("R.ASIS", "L.ASIS", "V.Sacral")
HEAD = ("R.Temple", "L.Temple", "Top.Head")


@pytest.fixture(scope="module")
def edited(synthetic_session, synthetic_run, tmp_path_factory):
    """The edited trial solved twice: default settings, and max_iterations = 1."""
    folder = tmp_path_factory.mktemp("flags")
    trial = read_markers(synthetic_session.trials[0].c3d)
    p = trial.positions_m.copy()
    p[GAP.start : GAP.stop, trial.index("R.Shank.Front")] = np.nan
    for name in PELVIS:
        p[NO_PELVIS.start : NO_PELVIS.stop, trial.index(name)] = np.nan
    for name in HEAD:
        p[NO_HEAD.start : NO_HEAD.stop, trial.index(name)] = np.nan
    p[OUTLIER.start : OUTLIER.stop, trial.index("R.Thigh.Upper")] += (0.0, 0.0, 0.05)
    c3d = write_markers(trial.replace(positions_m=p), folder / "edited.c3d", subject_prefix=True)
    config = folder / "one_iteration.toml"
    config.write_text("[settings.ik]\nmax_iterations = 1\n")
    subject = synthetic_run.dataset.parent / "subjects" / "S1"
    outputs = {}
    for name, extra in (("default", []), ("one_iteration", ["--config", str(config)])):
        out = folder / name
        args = ["ik", str(c3d), "--subject", str(subject), "-o", str(out), "--no-progress"]
        assert main(args + extra) == 0
        with h5py.File(out / "ik.h5", "r") as h5:
            outputs[name] = {k: h5[k][()] for k in ("flags", "iterations", "q", "marker_errors_m")}
            outputs[name]["filled"] = h5["markers/filled"][()]
        outputs[name]["report"] = json.loads((out / "ik_report.json").read_text())
    return outputs


def _frames(flags: np.ndarray, flag: FrameFlag) -> list[int]:
    return np.flatnonzero(flags & flag).tolist()


def test_not_solved_exactly_where_the_pelvis_has_no_marker(edited):
    out = edited["default"]
    assert _frames(out["flags"], FrameFlag.NOT_SOLVED) == list(NO_PELVIS)
    solved = np.ones(150, bool)
    solved[NO_PELVIS.start : NO_PELVIS.stop] = False
    assert np.isnan(out["q"][~solved]).all() and np.isfinite(out["q"][solved]).all()


def test_underdetermined_exactly_while_the_head_has_no_marker(edited):
    assert _frames(edited["default"]["flags"], FrameFlag.UNDERDETERMINED) == list(NO_HEAD)


def _high_error_frames(out) -> list[int]:
    errors = np.where(np.isnan(out["marker_errors_m"]), -1.0, out["marker_errors_m"])
    return np.flatnonzero(errors.max(axis=1) > 0.04).tolist()


def test_high_error_exactly_on_frames_with_a_marker_above_4_cm(edited):
    out = edited["default"]
    high = _frames(out["flags"], FrameFlag.HIGH_ERROR)
    assert high == _high_error_frames(out)
    # The outlier's error stays above the 4 cm line (measured 4.46-5.17 cm without the
    # low-pass filter; the default 20 Hz filter smooths the step's first frame below it);
    # every other frame's worst marker is far below (measured at most 11.9 mm).
    assert set(range(OUTLIER.start + 2, OUTLIER.stop - 2)) <= set(high) <= set(OUTLIER)


def test_resolved_every_tenth_frame_of_the_outlier(edited):
    """A worst marker above 4 cm triggers a cold re-solve, at most every 10th frame."""
    for out in edited.values():
        high = _high_error_frames(out)
        assert _frames(out["flags"], FrameFlag.RESOLVED) == high[::10]
        assert high == list(range(high[0], high[-1] + 1))  # one run: [::10] is every 10th


def test_filled_markers_exactly_where_a_filled_sample_took_part(edited):
    out = edited["default"]
    used = out["filled"] & np.isfinite(out["marker_errors_m"])
    expected = np.flatnonzero(used.any(axis=1)).tolist()
    assert set(GAP) <= set(expected)  # plus the generator's own occlusion gap
    assert _frames(out["flags"], FrameFlag.FILLED_MARKERS) == expected


def test_not_converged_when_the_iteration_limit_is_reached(edited):
    default, limited = edited["default"], edited["one_iteration"]
    # Default settings (25 iterations): measured no frame at the limit.
    assert _frames(default["flags"], FrameFlag.NOT_CONVERGED) == []
    # One iteration: every warm-started frame stops at the limit (measured 115 of the 120
    # solved frames; the others are the two cold starts and three re-solves, which add a
    # cold solve's iterations). Cold starts (frame 0, and 60 after the unsolved frames) have
    # 300 iterations and converge.
    solved = set(np.flatnonzero(np.isfinite(limited["q"][:, 0])).tolist())
    at_limit = set(np.flatnonzero(limited["iterations"] == 1).tolist()) & solved
    flagged = set(_frames(limited["flags"], FrameFlag.NOT_CONVERGED))
    assert len(at_limit) >= 110
    assert at_limit <= flagged <= solved - {0, NO_PELVIS.stop}


def test_report_counts_every_flag(edited):
    for out in edited.values():
        counts = {f.name: int(((out["flags"] & f) > 0).sum()) for f in FrameFlag if f}
        assert out["report"]["flag_counts"] == {k: v for k, v in counts.items() if v}
    assert set(edited["one_iteration"]["report"]["flag_counts"]) == {f.name for f in FrameFlag if f}
