"""The KinematicNet repository's own constructor on our export, and check-kinematicnet on
copies of that export with one fault planted each (issue 26).

The constructor is the repository's code, vendored verbatim (kinematicnet_repo/roofing.py,
MIT, its LICENSE beside it; only torch's base class replaced), run on the shared synthetic
session's export, a small version of the demo's: 2 subjects on a roof, the last one held out
(`[split] test`).
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from kinematicnet_repo.roofing import RoofingMultiViewDataset

from roofing_pipeline.cli import main
from roofing_pipeline.dataset.kinematicnet import to_kinematicnet
from roofing_pipeline.dataset.kinematicnet_check import check_kinematicnet

TRAIN = ["S04", "S05", "S06", "S07", "S09"]  # its dataset/roofing.py:63, read there by hand


@pytest.fixture(scope="module")
def export(synthetic_run, tmp_path_factory):
    out = tmp_path_factory.mktemp("kn_repo") / "kn"
    summary = to_kinematicnet(synthetic_run.dataset, out, progress=False)
    return out, summary, np.load(out / "annotations.npy", allow_pickle=True).item()


def _subjects(dataset: RoofingMultiViewDataset) -> list[str]:
    names = dataset.labels["subject_names"]
    return sorted({names[s] for s in dataset.labels["table"]["subject_idx"]})


def test_the_repositorys_constructor_loads_it_and_trains_on_our_split(export):
    out, summary, labels = export
    path = str(out / "annotations.npy")
    # As train_roofing.py:52-56 and 81-88 build its two sets (retain_every_n_frames_in_test 1
    # in every config).
    train = RoofingMultiViewDataset(labels_path=path, train=True, test=False)
    val = RoofingMultiViewDataset(labels_path=path, train=False, test=True)
    assert summary.subjects.mapping == {"S1": "S04", "S2": "S08"}
    assert labels["split"] == {"test": ["S08"], "train": ["S04"]}
    assert _subjects(train) == ["S04"] and _subjects(val) == ["S04", "S08"]
    counts = np.bincount(labels["table"]["subject_idx"])
    assert len(train) == counts[0] > 32 and len(val) == len(labels["table"]) == counts.sum()
    # The placeholders it looks up hold no sample and no camera.
    assert labels["subject_names"][2:] == ["S05", "S06", "S07", "S09", "S10"]
    assert counts.size == 2 and np.isnan(labels["cameras"]["K"][2:]).all()
    assert np.isfinite(labels["cameras"]["K"][:2]).all()
    written = json.loads((out / "subject_map.json").read_text())
    assert written["subject_map"] == {"S1": "S04", "S2": "S08"}
    assert written["held_out"] == ["S08"] and written["repository_train_subjects"] == TRAIN


def test_uncertainty_npy_holds_the_tables_error_bars_row_for_row(export, synthetic_run):
    """uncertainty.npy beside annotations.npy: the dataset's samples/uncertainty/ in mm,
    one row per table row; seed rotations (ankles, wrists identity) have sd 0."""
    import h5py

    from roofing_pipeline.dataset.kinematicnet_labels import SEED_IDENTITY_KEYPOINTS

    out, summary, labels = export
    bars = np.load(out / "uncertainty.npy")
    assert len(bars) == len(labels["table"]) and summary.samples_dropped == 0
    with h5py.File(synthetic_run.dataset) as h5:
        sd_m = h5["samples/uncertainty/keypoints_sd_m"][()]
        cov_m2 = h5["samples/uncertainty/keypoints_cov_m2"][()]
    assert np.isfinite(sd_m).all() and (sd_m > 0).all()  # every sample a solved frame
    np.testing.assert_allclose(bars["keypoints_sd_mm"], sd_m * 1000, rtol=1e-6)
    np.testing.assert_allclose(bars["keypoints_cov_mm2"], cov_m2 * 1e6, rtol=1e-6)
    seed = [labels["keypoint_names"].index(n) for n in SEED_IDENTITY_KEYPOINTS]
    assert (bars["rotations_zxy_sd_deg"][:, seed] == 0).all()
    others = np.delete(bars["rotations_zxy_sd_deg"], seed, axis=1)
    assert np.isfinite(others).all() and others[..., 0].min() > 0


def test_the_check_agrees_and_says_ok(export):
    out, _, labels = export
    check = check_kinematicnet(out)
    assert check.text.endswith("verdict: OK"), check.text
    assert "train=True [dataset/roofing.py:63, 66, 70-72]: " in check.text
    assert f"{np.bincount(labels['table']['subject_idx'])[0]} samples of S04\n" in check.text
    # The session stands on a roof: around the lab's origin, where the local/ configs put
    # their cuboid, most samples have a joint outside; around the written origin, none.
    assert check.outside_cuboid_fraction == {"global": 0.0, "local": 0.0}
    lab_mm = labels["table"]["keypoints"] + labels["conversion"]["origin_lab_mm"]
    assert (np.abs(lab_mm).max(axis=2) > 1250).any(axis=1).mean() > 0.5
    assert labels["conversion"]["origin_lab_mm"][2] > 900


def _plant(source, target, edit, *, folders=None):
    """A copy of the export at `target` with `edit(labels)` applied; images are linked, under
    the subject folders `folders` names ({written name: source folder}, default the same)."""
    target.mkdir()
    labels = np.load(source / "annotations.npy", allow_pickle=True).item()
    edit(labels)
    np.save(target / "annotations.npy", np.array(labels, dtype=object), allow_pickle=True)
    (target / "images").mkdir()
    for name, folder in (folders or {"S04": "S04", "S08": "S08"}).items():
        (target / "images" / name).symlink_to(source / "images" / folder)
    return target


def _no_placeholders(labels):  # item 1: an export of our two names only
    labels["subject_names"] = labels["subject_names"][:2]
    labels["cameras"] = labels["cameras"][:2]


def _the_old_suggested_map(labels):  # item 3: S1=S04,S2=S05 trains on the held-out subject
    names = labels["subject_names"]
    names[1], names[2] = "S05", "S08"
    labels["split"]["test"] = ["S05"]


def _train_on_a_held_out_name(labels):
    names = labels["subject_names"]
    spare = names.index("S10")
    names[0], names[spare] = "S10", "S04"
    labels["split"]["train"] = ["S10"]


def _a_name_it_never_loads(labels):
    names = labels["subject_names"]
    names[1] = "P2"
    labels["subject_names"] = [*names, "S08"]
    labels["cameras"] = np.concatenate([labels["cameras"], labels["cameras"][2:3]])  # NaN
    labels["split"]["test"] = ["P2"]


def _origin_2_m_below(labels):  # item 4: the body above the local/ configs' cuboid
    shift = np.array([0.0, 0.0, 2000.0])
    labels["table"]["keypoints"] += shift.astype(np.float32)
    cams = labels["cameras"]
    cams["t"] = cams["t"] - cams["R"].astype(float) @ shift


def _a_sample_without_view(labels):
    labels["table"]["bbox_by_camera_tlbr"][5] = 0


def _fewer_training_samples_than_a_batch(labels):
    table = labels["table"]
    keep = np.flatnonzero(table["subject_idx"] == 0)[:20]
    labels["table"] = np.concatenate([table[keep], table[table["subject_idx"] == 1]])


FAULTS = {
    "no_placeholders": (
        _no_placeholders,
        "subject_names lacks S05, S06, S07, S09, S10: the constructor looks up every one of "
        "S04, S05, S06, S07, S08, S09, S10 and raises ValueError: 'S05' is not in list "
        "[dataset/roofing.py:66-67]",
        None,
    ),
    "old_suggested_map": (
        _the_old_suggested_map,
        "held-out subject S05 (split test) is trained on: the repository's own list trains "
        "on S04, S05, S06, S07, S09 and ignores annotations['split'] [dataset/roofing.py:63, "
        "66, 70-72]; name it S08 or S10",
        {"S04": "S04", "S05": "S08"},
    ),
    "train_on_held_out_name": (
        _train_on_a_held_out_name,
        "train subject S10 is never trained on: the repository trains only on S04, S05, S06, "
        "S07, S09 [dataset/roofing.py:63, 66, 70-72]",
        {"S10": "S04", "S08": "S08"},
    ),
    "never_loaded": (
        _a_name_it_never_loads,
        "subject P2 is never loaded: the repository loads only S04, S05, S06, S07, S08, S09, "
        "S10 [dataset/roofing.py:64, 67, 73-75]",
        {"S04": "S04", "P2": "S08"},
    ),
    "origin_below": (
        _origin_2_m_below,
        "samples have the pelvis outside the +-1250 mm cuboid around the origin of the "
        "local/ configs (root_mode local): the volume misses the body "
        "[models/kinematic_net_vol.py:249-250, 255-257; local/*.yaml]",
        None,
    ),
    "sample_without_view": (
        _a_sample_without_view,
        "samples have no visible view: the repository's collate_fn stacks no image for "
        "them and fails [dataset/roofing_utils.py:16, 25]",
        None,
    ),
    "fewer_than_a_batch": (
        _fewer_training_samples_than_a_batch,
        "the repository's training set has 20 samples, fewer than a batch (32): its loader "
        "drops the partial batch and one_epoch divides by zero batches [train_roofing.py:68, "
        "77, 96, 104, 208, 237, 239; l2/*/*.yaml opt]",
        None,
    ),
}


@pytest.mark.parametrize("fault", FAULTS)
def test_each_planted_fault_is_one_error_line_and_exit_2(export, tmp_path, capsys, fault):
    edit, message, folders = FAULTS[fault]
    copy = _plant(export[0], tmp_path / "kn", edit, folders=folders)
    check = check_kinematicnet(copy)
    assert len(check.errors) == 1, check.text
    assert check.errors[0].endswith(message), check.errors[0]
    assert main(["check-kinematicnet", str(copy)]) == 2
    out = capsys.readouterr().out
    assert [line for line in out.splitlines() if line.startswith("error: ")] == [
        f"error: {check.errors[0]}"
    ]
    assert "verdict: OK" not in out


def test_the_planted_faults_are_the_constructors_own_verdicts(export, tmp_path):
    """The vendored constructor on the same copies: it raises on the first, and on the
    others trains on a set other than our split's `train`."""
    source = export[0]
    for fault in ("no_placeholders", "old_suggested_map", "train_on_held_out_name"):
        edit, _, folders = FAULTS[fault]
        copy = _plant(source, tmp_path / fault, edit, folders=folders)
        path = str(copy / "annotations.npy")
        if fault == "no_placeholders":
            with pytest.raises(ValueError, match="'S05' is not in list"):
                RoofingMultiViewDataset(labels_path=path, train=True)
            continue
        train = RoofingMultiViewDataset(labels_path=path, train=True)
        split = np.load(path, allow_pickle=True).item()["split"]
        assert _subjects(train) != split["train"]


def test_to_kinematicnet_refuses_a_map_that_leaks(synthetic_run, tmp_path, capsys):
    argv = ["to-kinematicnet", str(synthetic_run.dataset), str(tmp_path / "kn"), "--no-progress"]
    assert main([*argv, "--subject-map", "S1=S04,S2=S05"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == (
        "roofing-pipeline: error: --subject-map S2=S05 would train on S2, which the split "
        "holds out: S05 is one of the repository's training names (S04, S05, S06, S07, S09); "
        "give it S08 or S10"
    )
    assert not (tmp_path / "kn").exists()
