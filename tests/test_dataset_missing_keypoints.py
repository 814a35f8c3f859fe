"""A model without arms through the dataset: ik.h5 holds its 8 keypoints, export-h5 keeps the
14 slots (NaN where missing, the keypoints_present mask), boxes use the keypoints there are,
and to-kinematicnet, which needs all 14, refuses the file before writing anything."""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest

from roofing_pipeline.cameras.synthetic import ring_rig
from roofing_pipeline.cli import main
from roofing_pipeline.config.export import ExportSettings
from roofing_pipeline.dataset.export import export_session_dataset
from roofing_pipeline.dataset.inputs import read_ik_h5
from roofing_pipeline.dataset.kinematicnet_check import check_kinematicnet
from roofing_pipeline.dataset.layout import validate_h5
from roofing_pipeline.dataset.samples import box_contains
from roofing_pipeline.dataset.synthetic import (
    TrialSpec,
    keypoints_at,
    rotations_at,
    synthetic_session,
    write_ik_h5,
)
from roofing_pipeline.errors import InputFileError
from roofing_pipeline.model.definition import KEYPOINT_ORDER
from roofing_pipeline.session.accuracy import accuracy_table, trial_accuracy

ARMS = ("r_shoulder", "r_elbow", "r_wrist", "l_shoulder", "l_elbow", "l_wrist")
LEGS = tuple(n for n in KEYPOINT_ORDER if n not in ARMS)
PRESENT = np.array([n in LEGS for n in KEYPOINT_ORDER])
SPEC = TrialSpec(n_mocap_samples=30, keypoints=LEGS, radius_px=3)
PER_KEYPOINT = ("keypoints_lab_m", "rotations/matrix", "rotations/zxy_deg",
                "rotations/quat_wxyz", "rotations/6d")  # fmt: skip


def _session(folder, *, trials=("T1", "T2")):
    rig = ring_rig(3, image_size_px=(480, 270), f_px=225)
    return synthetic_session(
        folder, rig, subjects=("S04",), trials=trials, spec=SPEC,
        settings=ExportSettings(bbox_margin_px=20),
    )  # fmt: skip


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    folder = tmp_path_factory.mktemp("legs")
    session, made = _session(folder)
    out = folder / "dataset.h5"
    export_session_dataset(session, {k: t.folder for k, t in made.items()}, out, progress=False)
    return out, made


def test_ik_h5_holds_the_models_keypoints_and_names_the_others(exported, tmp_path):
    _, made = exported
    with h5py.File(made["S04", "T1"].folder / "ik.h5", "r") as h5:
        assert tuple(n.decode() for n in h5["keypoint_names"][()]) == LEGS
        assert h5["keypoints_lab_m"].shape[1:] == (len(LEGS), 3)
        assert json.loads(h5.attrs["missing_keypoints"]) == list(ARMS)
    full = tmp_path / "full.h5"
    t = np.arange(5) / 100.0
    write_ik_h5(full, time_s=t, keypoints_lab_m=keypoints_at(t, seed=1),
                rotations=rotations_at(t, seed=1), not_solved=(), seed=1)  # fmt: skip
    with h5py.File(full, "r") as h5:
        assert json.loads(h5.attrs["missing_keypoints"]) == []
        assert h5["keypoints_lab_m"].shape[1] == 14


def test_the_dataset_keeps_14_slots_nan_where_missing(exported):
    out, made = exported
    assert validate_h5(out) == ()
    with h5py.File(out, "r") as h5:
        np.testing.assert_array_equal(h5.attrs["keypoints_present"], PRESENT)
        np.testing.assert_array_equal(h5["rotation_has_dof"][()], PRESENT)
        assert list(h5["keypoint_names"].asstr()[()]) == list(KEYPOINT_ORDER)
        assert not h5["hinge"][()][~PRESENT].any() and h5["hinge"][()][PRESENT].sum() == 2
        samples = h5["samples"]
        assert samples["frame_idx"].shape[0] > 0
        for key in PER_KEYPOINT:
            values = samples[key][()]
            assert values.shape[1] == 14, key
            assert np.isnan(values[:, ~PRESENT]).all(), key
            assert np.isfinite(values[:, PRESENT]).all(), key
        np.testing.assert_array_equal(samples["pelvis_translation_lab_m"][()],
                                      samples["keypoints_lab_m"][:, 0])  # fmt: skip
        rec, mocap = samples["recording_idx"][()], samples["mocap_idx"][()]
        truth = made["S04", "T1"].keypoints_lab_m[mocap[rec == 0]]
        np.testing.assert_allclose(
            samples["keypoints_lab_m"][()][rec == 0][:, PRESENT], truth[:, PRESENT], atol=1e-6
        )
        pixels = samples["keypoints_px"][()]
        boxes, visible = samples["bbox_tlbr_px"][()], samples["visible"][()]
    assert np.isnan(pixels[:, :, ~PRESENT]).all() and np.isfinite(pixels[:, :, PRESENT]).all()
    # the default (all 14 in the image) means all the model has: every view here sees them
    assert visible.all()
    assert box_contains(boxes, pixels[:, :, PRESENT]).all()
    # and the boxes are those of the 8 keypoints, not larger (20 px margin, clamped)
    lo = np.floor(np.nanmin(pixels, axis=2) - 20 + 0.5)
    np.testing.assert_array_equal(boxes[..., 1], np.clip(lo[..., 0], 0, None))


def test_append_keeps_the_mask(tmp_path):
    session, made = _session(tmp_path)
    out = tmp_path / "dataset.h5"
    first = {("S04", "T1"): made["S04", "T1"].folder}
    export_session_dataset(session, first, out, progress=False)
    summary = export_session_dataset(
        session, {k: t.folder for k, t in made.items()}, out, append=True, progress=False
    )
    assert [t.trial for t in summary.trials] == ["T2"]
    assert validate_h5(out) == ()
    with h5py.File(out, "r") as h5:
        np.testing.assert_array_equal(h5.attrs["keypoints_present"], PRESENT)
        assert np.isnan(h5["samples/keypoints_lab_m"][()][:, ~PRESENT]).all()


def test_a_trial_of_another_keypoint_set_is_refused(tmp_path):
    """One mask per file: a trial solved with a full model in an arm-less dataset is an
    error naming its ik.h5 and what differs."""
    session, made = _session(tmp_path)
    other = made["S04", "T2"].folder / "ik.h5"
    t = read_ik_h5(other).time_s
    write_ik_h5(other, time_s=t, keypoints_lab_m=keypoints_at(t, seed=5),
                rotations=rotations_at(t, seed=5), not_solved=(), seed=5)  # fmt: skip
    with pytest.raises(InputFileError, match="keypoints differ from the dataset's") as err:
        export_session_dataset(
            session, {k: v.folder for k, v in made.items()}, tmp_path / "ds.h5", progress=False
        )
    assert str(other) in str(err.value) and "has r_shoulder" in str(err.value)
    assert not (tmp_path / "ds.h5").exists()


def test_to_kinematicnet_refuses_naming_the_missing_keypoints(exported, tmp_path, capsys):
    out, _ = exported
    target = tmp_path / "kn"
    assert main(["to-kinematicnet", str(out), str(target), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and err.startswith("roofing-pipeline: error: ")
    assert str(out) in err and ", ".join(ARMS) in err and "all 14" in err
    assert not target.exists() and list(tmp_path.iterdir()) == []


def _labels(keypoints_mm: np.ndarray) -> dict:
    """A minimal annotations dict (one camera, no visible view) around these keypoints."""
    table = np.zeros(len(keypoints_mm), [("subject_idx", np.int32), ("action_idx", np.int32),
                                         ("frame_idx", np.int32),
                                         ("keypoints", np.float32, (14, 3)),
                                         ("bbox_by_camera_tlbr", np.int32, (1, 4))])  # fmt: skip
    table["keypoints"] = keypoints_mm
    cameras = np.zeros((1, 1), [("R", np.float32, (3, 3)), ("t", np.float32, (3,)),
                                ("K", np.float32, (3, 3)), ("dist", np.float32, 5)])  # fmt: skip
    return {"subject_names": ["S04"], "camera_names": ["c0"], "action_names": ["T1"],
            "cameras": cameras, "table": table, "keypoint_names": list(KEYPOINT_ORDER),
            "split": {"train": ["S04"]}}  # fmt: skip


def test_check_kinematicnet_names_keypoints_that_are_not_finite(tmp_path):
    keypoints = keypoints_at(np.arange(6) / 50.0, seed=2) * 1000.0
    for name, table in (
        ("full", keypoints),
        ("legs", np.where(PRESENT[:, None], keypoints, np.nan)),
    ):
        (tmp_path / name).mkdir()
        np.save(tmp_path / name / "annotations.npy", np.array(_labels(table), dtype=object))
    assert not [e for e in check_kinematicnet(tmp_path / "full").errors if "finite" in e]
    check = check_kinematicnet(tmp_path / "legs")
    (error,) = [e for e in check.errors if "finite" in e]
    assert f"keypoints {', '.join(ARMS)} are not finite in 6 of 6 samples" in error
    assert check.exit_code == 2 and np.isfinite(check.largest_offset_mm["global"])


def test_validate_checks_the_mask(exported, tmp_path):
    out, _ = exported
    for value, problem in (
        (PRESENT[:8], "is not 14 booleans"),
        (~np.ones(14, bool), "no keypoint"),
    ):
        copy = tmp_path / "copy.h5"
        copy.write_bytes(out.read_bytes())
        with h5py.File(copy, "a") as h5:
            h5.attrs["keypoints_present"] = value
        assert any(problem in p for p in validate_h5(copy)), problem


def test_accuracy_scores_the_keypoints_the_model_has(tmp_path):
    t = np.arange(10) / 100.0
    keypoints, rotations = keypoints_at(t, seed=3), rotations_at(t, seed=3)
    for name, names in (("truth", KEYPOINT_ORDER), ("legs", LEGS)):
        write_ik_h5(tmp_path / f"{name}.h5", time_s=t, keypoints_lab_m=keypoints,
                    rotations=rotations, not_solved=(), seed=3, keypoint_names=names)  # fmt: skip
    scores = trial_accuracy(tmp_path / "legs.h5", tmp_path / "truth.h5", subject="S", trial="T")
    assert set(scores.mpjae_deg) == set(LEGS)
    assert max(scores.mpjae_deg.values()) < 1e-3 and scores.mpjpe_mm < 1e-3
    assert np.isfinite(scores.table_mean_deg)
    row = accuracy_table([scores], {}).splitlines()[3]
    assert row.split()[1:].count("-") == 4  # shoulders and elbows of the table's 10 joints
    with pytest.raises(InputFileError, match="are not in"):
        trial_accuracy(tmp_path / "truth.h5", tmp_path / "legs.h5", subject="S", trial="T")
