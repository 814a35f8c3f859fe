"""Resuming a session run by content hash: which steps an edited, touched or moved input reruns.

Every test starts from a private copy of the shared synthetic session and of its finished run
(2 subjects x 2 trials), edits one input and runs again in process (workers=1). A copy is
itself a moved session: the same contents under another folder. Where the edit shapes a
subject or a trial, the dataset's fate is read from the export step's hash (stale or not)
rather than paid for by decoding every video again; edited videos and calibrations rebuild
it for real.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import h5py
import numpy as np
import pytest

from roofing_pipeline.cameras.io import read_rig, write_rig
from roofing_pipeline.config.session import load_session
from roofing_pipeline.dataset.layout import validate_h5
from roofing_pipeline.markers.io import read_markers, write_markers
from roofing_pipeline.provenance import sha256_file
from roofing_pipeline.session.export_step import SHARD_FILE, STEP_ATTR, export_hash
from roofing_pipeline.session.runner import run_session

TRIALS = [(s, t) for s in ("S1", "S2") for t in ("shingles_01", "shingles_02")]


def _rerun(session_dir: Path, run_dir: Path, *, export: bool):
    """Run again; (subjects rescaled, trials re-solved, dataset stale or rebuilt, summary)."""
    session = load_session(session_dir / "session.toml")
    summary = run_session(session, run_dir, workers=1, export=export, progress=False)
    scaled = sorted(r.key[0] for r in summary.scale if not r.skipped)
    solved = sorted(r.key for r in summary.ik if not r.skipped)
    if export:
        dataset = summary.export is not None
    else:  # the export step's own decision, without paying for the video decoding
        with h5py.File(run_dir / "dataset.h5", "r") as h5:
            dataset = h5.attrs[STEP_ATTR] != export_hash(session, summary.ik, run_dir / "x.h5")
    return scaled, solved, dataset, summary


@pytest.fixture
def settled(session_copy):
    """The private copy, run once more so that it is up to date whatever the runner thinks
    of a moved session (a no-op when it reuses everything, as it should): the edit tests
    then see the effect of their edit alone."""
    _rerun(*session_copy, export=True)
    return session_copy


def _shift_markers(c3d: Path, *, dx_m: float) -> None:
    """Rewrite a C3D with every marker moved by dx_m along lab x (labels kept as written)."""
    markers = read_markers(c3d)
    moved = markers.positions_m + np.array([dx_m, 0.0, 0.0])
    write_markers(markers.replace(positions_m=moved), c3d, subject_prefix=True)


def test_moved_session_reruns_nothing(session_copy):
    session_dir, run_dir = session_copy
    moved = session_dir.rename(session_dir.with_name("moved_session"))
    before = sha256_file(run_dir / "dataset.h5")
    scaled, solved, dataset, _ = _rerun(moved, run_dir, export=True)
    assert (scaled, solved, dataset) == ([], [], False)
    assert sha256_file(run_dir / "dataset.h5") == before


def test_touched_inputs_rerun_nothing(settled):
    session_dir, run_dir = settled
    future = os.stat(session_dir / "session.toml").st_mtime + 3600
    for path in session_dir.rglob("*"):
        os.utime(path, (future, future))
    scaled, solved, dataset, _ = _rerun(session_dir, run_dir, export=True)
    assert (scaled, solved, dataset) == ([], [], False)


def test_edited_static_trial_rescales_its_subject_and_resolves_its_trials(settled):
    session_dir, run_dir = settled
    _shift_markers(session_dir / "S1" / "static.c3d", dx_m=0.0005)
    scaled, solved, dataset, _ = _rerun(session_dir, run_dir, export=False)
    assert (scaled, solved, dataset) == (["S1"], TRIALS[:2], True)


def test_edited_trial_resolves_that_trial_only(settled):
    session_dir, run_dir = settled
    _shift_markers(session_dir / "S2" / "shingles_01.c3d", dx_m=0.0005)
    scaled, solved, dataset, _ = _rerun(session_dir, run_dir, export=False)
    assert (scaled, solved, dataset) == ([], [("S2", "shingles_01")], True)


@pytest.mark.parametrize(
    ("edit", "expected"),
    [
        # [settings.scale] and [settings.ik] shape the subjects (marker placement runs the IK
        # engine), hence every trial; [settings.clean] the trials; [settings.export] the file.
        ("refine_iterations = 6", (["S1", "S2"], TRIALS, True)),
        ("[settings.ik]\nhigh_error_m = 0.05", (["S1", "S2"], TRIALS, True)),
        ("[settings.clean]\nmax_gap_s = 0.1", ([], TRIALS, True)),
        ("[settings.export]\njpeg_quality = 80", ([], [], True)),
    ],
    ids=["scale", "ik", "clean", "export"],
)
def test_settings_rerun_the_steps_they_shape(settled, edit, expected):
    session_dir, run_dir = settled
    toml = session_dir / "session.toml"
    text = toml.read_text()
    if edit.startswith("refine"):
        assert edit in text
        text = text.replace(edit, "refine_iterations = 5")
    elif edit.split("\n")[0] in text:  # the table is there (the shared session's [settings.ik])
        header, line = edit.split("\n", 1)
        text = text.replace(header + "\n", f"{header}\n{line}\n", 1)
    else:
        text += "\n" + edit + "\n"
    toml.write_text(text)
    scaled, solved, dataset, _ = _rerun(session_dir, run_dir, export=False)
    assert (scaled, solved, dataset) == expected


def test_edited_video_rebuilds_that_trials_shard_only(settled):
    session_dir, run_dir = settled
    videos = [session_dir / "S1" / f"shingles_02_cam_{c}.avi" for c in (0, 1)]
    swap = videos[0].with_suffix(".swap")
    videos[0].rename(swap)
    videos[1].rename(videos[0])
    swap.rename(videos[1])
    shards = {k: run_dir / "trials" / k[0] / k[1] / SHARD_FILE for k in TRIALS}
    before = {k: sha256_file(p) for k, p in shards.items()}
    scaled, solved, dataset, summary = _rerun(session_dir, run_dir, export=True)
    assert (scaled, solved, dataset) == ([], [], True)
    assert [(t.subject, t.trial) for t in summary.export.trials] == [("S1", "shingles_02")]
    assert summary.export.reused == tuple(k for k in TRIALS if k != ("S1", "shingles_02"))
    assert [r.key for r in summary.shards if not r.skipped] == [("S1", "shingles_02")]
    changed = sorted(k for k, p in shards.items() if sha256_file(p) != before[k])
    assert changed == [("S1", "shingles_02")]
    assert all(validate_h5(p) == () for p in shards.values())  # a shard is a dataset file
    with h5py.File(run_dir / "dataset.h5", "r") as h5:
        provenance = json.loads(h5["recordings/provenance_json"][1])
    assert provenance["trial"] == "shingles_02"
    assert provenance["videos"]["cam_0"]["sha256"] == sha256_file(videos[0])


def test_edited_calibration_rebuilds_the_dataset_only(settled, synthetic_run):
    session_dir, run_dir = settled
    calibration = session_dir / "calibration.xcp"
    rig = read_rig(calibration)
    cam = rig["cam_1"]
    write_rig(calibration, rig.replace_camera(cam.replace(t_cam_world_m=cam.t_cam_world_m + 0.01)))
    scaled, solved, dataset, _ = _rerun(session_dir, run_dir, export=True)
    assert (scaled, solved, dataset) == ([], [], True)
    with (
        h5py.File(run_dir / "dataset.h5", "r") as new,
        h5py.File(synthetic_run.dataset, "r") as old,
    ):
        t_new = new["recordings/cameras/t_cam_world_m"][()]
        t_old = old["recordings/cameras/t_cam_world_m"][()]
    # Rewriting the .xcp round-trips every camera: measured 1.1e-15 m on the moved one and
    # 8.9e-16 m on the others; 1e-12 m tells 1 cm from nothing.
    np.testing.assert_allclose(t_new[:, 1] - t_old[:, 1], 0.01, rtol=0, atol=1e-12)
    np.testing.assert_allclose(t_new[:, [0, 2]], t_old[:, [0, 2]], rtol=0, atol=1e-12)
