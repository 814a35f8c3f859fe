"""The README's main command, `roofing-pipeline demo`, on a short session, and the accuracy
comparison it prints (same frames required; unsolved frames reported)."""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np
import pytest

from roofing_pipeline.cli import main
from roofing_pipeline.errors import InputFileError
from roofing_pipeline.session.accuracy import accuracy_table, trial_accuracy

# Measured on this configuration (2 subjects, 2 s, seed 0): table-joint MPJAE 0.60-0.65
# deg, MPJPE 2.91-3.00 mm per trial (with and without the cleaning's low-pass filter).
# Estimates lagging the truth by one frame (10 ms) measure 1.04-1.07 deg and 7.2-7.9 mm:
# the limits below (about +0.1 deg, +0.5 mm) fail them.
MPJAE_MAX_DEG = 0.75
MPJPE_MAX_MM = 3.5


def test_demo_prints_the_accuracy_table_and_writes_the_report(tmp_path, capsys):
    out = tmp_path / "demo"
    args = ["demo", "-o", str(out), "--subjects", "2", "--duration-s", "2", "--no-progress"]
    assert main(args) == 0
    text = capsys.readouterr().out
    for piece in ("MPJAE", "r_hip", "l_elbow", "MPJPE mm", "unsolved", "scale factors"):
        assert piece in text
    assert "quality verdicts" in text
    _check_verdicts_and_model_fills(out, text)
    accuracy = json.loads((out / "accuracy.json").read_text())
    assert len(accuracy["trials"]) == 2
    for trial in accuracy["trials"]:
        assert trial["frames"] == 200 and trial["frames_not_solved"] == 0
        assert trial["table_mean_mpjae_deg"] < MPJAE_MAX_DEG
        assert trial["mpjpe_mm"] < MPJPE_MAX_MM
    assert (out / "run" / "report" / "index.html").is_file()
    assert (out / "run" / "dataset.h5").is_file()
    # The second table solves with the default model (pose2sim), whose joint centres are not
    # the generator's: measured MPJPE 44.8-53.7 mm, MPJAE 4.8-5.3 deg. Solving with the
    # truth's model again would give ~3 mm; a broken offset removal tens of degrees.
    assert "another model than the truth's: solved with pose2sim" in text
    cross = accuracy["cross_model"]
    assert cross["model"] == "pose2sim" and len(cross["trials"]) == 2
    for trial in cross["trials"]:
        assert trial["frames"] == 200 and trial["frames_not_solved"] == 0
        assert 20 < trial["mpjpe_mm"] < 80
        assert trial["table_mean_mpjae_deg"] < 8
    assert not (out / "run_pose2sim" / "dataset.h5").exists()


# Measured (2 subjects, 2 s, seed 0): S1's R.ASIS is missing for 75 samples while crouching;
# filled from the solved pose, 7.7 mm (mean) from the true rigid marker, 12.4 mm at most (the
# pelvis then rests on two markers and the hips). Where recorded, R.ASIS fits to 1.8 mm.
MODEL_FILL_MEAN_MM = 12.0


def _check_verdicts_and_model_fills(out: Path, text: str) -> None:
    """The demo's trials pass their verdict once the ASIS gaps (occluded while crouching,
    too long for the spline, the pelvis cluster short of a marker) are filled from the
    solved pose, and the model fills lie near the truth's markers."""
    verdicts = json.loads((out / "run" / "report" / "verdicts.json").read_text())
    assert [v["verdict"] for v in verdicts] == ["pass", "pass"]
    assert sum(v["model_filled_samples"] for v in verdicts) > 0
    errors = []
    for v in verdicts:
        assert (
            f"{v['subject']}/{v['trial']}: pass ({v['model_filled_samples']} model-filled" in text
        )
        folder = out / "run" / "trials" / v["subject"] / v["trial"]
        clean = json.loads((folder / "markers.clean.json").read_text())
        assert clean["gap_summary"]["none"] == 0
        assert clean["gap_summary"]["model_filled_samples"] == v["model_filled_samples"]
        truth = out / "session" / "truth" / f"{v['subject']}_{v['trial']}.h5"
        with h5py.File(folder / "ik.h5", "r") as ik, h5py.File(truth, "r") as tr:
            names = [n.decode() for n in ik["marker_names"][()]]
            labels = [n.decode() if isinstance(n, bytes) else n for n in tr["markers/labels"][()]]
            frames, cols = np.nonzero(ik["markers/model_filled"][()])
            assert len(frames) == v["model_filled_samples"]
            # The occlusions are kept: model-filled samples were missing in the file.
            assert not ik["markers/present"][()][frames, cols].any()
            filled = ik["markers/measured_lab_m"][()][frames, cols]
            true = tr["markers/true_m"][()][frames, [labels.index(names[k]) for k in cols]]
        errors.append(np.linalg.norm(filled - true, axis=1))
    assert np.concatenate(errors).mean() * 1000 < MODEL_FILL_MEAN_MM


def _rewrite(source: Path, target: Path, edit) -> Path:
    """A copy of an HDF5 file with edit(name, array) -> array applied to every dataset."""
    with h5py.File(source, "r") as src, h5py.File(target, "w") as dst:

        def copy(name, obj) -> None:  # visititems stops at the first non-None return
            if isinstance(obj, h5py.Dataset):
                dst.create_dataset(name, data=edit(name, obj[()]))

        src.visititems(copy)
    return target


@pytest.fixture
def trial_files(synthetic_session, synthetic_run):
    """(ik.h5, truth .h5) of the shared run's first trial."""
    run = synthetic_run.ik[0]
    truth = synthetic_session.out_dir / "truth" / f"{run.key[0]}_{run.key[1]}.h5"
    return run.folder / "ik.h5", truth


def test_accuracy_refuses_files_that_do_not_hold_the_same_frames(trial_files, tmp_path):
    ik_h5, truth = trial_files
    assert trial_accuracy(ik_h5, truth, subject="S1", trial="t").frames == 150
    frame_axis = ("time_s", "rotations/zxy_deg", "keypoints_lab_m")
    short = _rewrite(ik_h5, tmp_path / "short.h5", lambda n, a: a[:-1] if n in frame_axis else a)
    with pytest.raises(InputFileError, match=r"short\.h5: 149 frames, but the truth .* has 150"):
        trial_accuracy(short, truth, subject="S1", trial="t")
    late = _rewrite(ik_h5, tmp_path / "late.h5", lambda n, a: a + 0.01 if n == "time_s" else a)
    with pytest.raises(InputFileError, match=r"late\.h5: time_s differs .* by up to 0\.01 s") as e:
        trial_accuracy(late, truth, subject="S1", trial="t")
    assert "\n" not in str(e.value)


def test_offset_removal_takes_out_a_constant_frame_rotation_only(trial_files, tmp_path):
    from roofing_pipeline.rotations import matrix_to_zxy_deg, zxy_deg_to_matrix

    ik_h5, truth = trial_files
    rng = np.random.default_rng(3)
    offsets = zxy_deg_to_matrix(rng.uniform(-40, 40, size=(14, 3)))

    def rotate(name, a):
        if name != "rotations/zxy_deg":
            return a
        return matrix_to_zxy_deg(np.einsum("fkij,kjl->fkil", zxy_deg_to_matrix(a), offsets))

    turned = _rewrite(ik_h5, tmp_path / "turned.h5", rotate)
    plain = trial_accuracy(ik_h5, truth, subject="S1", trial="t")
    raw = trial_accuracy(turned, truth, subject="S1", trial="t")
    fixed = trial_accuracy(turned, truth, subject="S1", trial="t", remove_offsets=True)
    assert raw.table_mean_deg > 10
    # What remains is the estimate's own error, at most what it was with its offsets (zero).
    assert fixed.table_mean_deg <= plain.table_mean_deg + 0.05
    assert fixed.mpjpe_mm == plain.mpjpe_mm


def test_accuracy_reports_unsolved_frames_and_scores_the_others(trial_files, tmp_path):
    ik_h5, truth = trial_files
    unsolved = slice(20, 32)

    def blank(name, a):
        if name in ("rotations/zxy_deg", "keypoints_lab_m"):
            a = a.copy()
            a[unsolved] = np.nan
        return a

    holes = _rewrite(ik_h5, tmp_path / "holes.h5", blank)
    full = trial_accuracy(ik_h5, truth, subject="S1", trial="t")
    part = trial_accuracy(holes, truth, subject="S1", trial="t")
    assert (full.frames, full.frames_not_solved) == (150, 0)
    assert (part.frames, part.frames_not_solved) == (138, 12)
    # The remaining frames are scored as before: the same errors, averaged over fewer frames.
    with h5py.File(ik_h5, "r") as est, h5py.File(truth, "r") as true:
        keep = np.ones(150, bool)
        keep[unsolved] = False
        err = est["keypoints_lab_m"][()][keep] - true["keypoints_lab_m"][()][keep]
    assert part.mpjpe_mm == pytest.approx(np.linalg.norm(err, axis=2).mean() * 1000, rel=1e-12)
    table = accuracy_table([full, part], {"S1": {"pelvis": 0.0}})
    rows = [line.split() for line in table.splitlines() if line.startswith(("S1/t", "all"))]
    assert [r[-1] for r in rows] == ["0", "12", "12"]
