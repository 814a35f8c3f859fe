"""kinematicnet_repository's mirror of the repository's constructor against the constructor
itself (vendored in kinematicnet_repo/, MIT), and the subject names to_kinematicnet chooses."""

from __future__ import annotations

import numpy as np
import pytest
from kinematicnet_repo.roofing import RoofingMultiViewDataset

from roofing_pipeline.dataset.kinematicnet_repository import (
    HELD_OUT_SUBJECTS,
    constructor_fault,
    training_rows,
    validation_rows,
    views_per_sample,
)
from roofing_pipeline.dataset.kinematicnet_subjects import plan_subjects
from roofing_pipeline.errors import ConfigError

ALL = ["S04", "S05", "S06", "S07", "S08", "S09", "S10"]


def _labels(names, subject_idx, n_keypoints=14):
    table = np.zeros(
        len(subject_idx),
        [("subject_idx", np.int32), ("keypoints", np.float32, (n_keypoints, 3)),
         ("bbox_by_camera_tlbr", np.int32, (2, 4))],
    )  # fmt: skip
    table["subject_idx"] = subject_idx
    return {"subject_names": names, "camera_names": ["c0", "c1"], "table": table}


def _theirs(tmp_path, labels, **kwargs):
    np.save(tmp_path / "a.npy", np.array(labels, dtype=object), allow_pickle=True)
    return RoofingMultiViewDataset(labels_path=str(tmp_path / "a.npy"), **kwargs)


def test_the_mirror_keeps_the_rows_the_constructor_keeps(tmp_path):
    rng = np.random.default_rng(26)
    loaded = 0
    for trial in range(30):
        names = list(rng.permutation([*ALL, "P1", "P2"])[: rng.integers(7, 10)])
        idx = rng.integers(0, len(names), size=int(rng.integers(1, 300)))
        labels = _labels(names, idx)
        fault = constructor_fault(labels)
        if fault:
            assert not set(ALL) <= set(names) and "is not in list" in fault
            with pytest.raises(ValueError, match="is not in list"):
                _theirs(tmp_path, labels, train=True)
            continue
        loaded += 1
        for ours, kwargs in ((training_rows, {"train": True}), (validation_rows, {"test": True})):
            theirs = _theirs(tmp_path, labels, **kwargs).labels["table"]
            np.testing.assert_array_equal(labels["table"][ours(labels)], theirs, err_msg=str(trial))
    assert loaded == 13  # of 30 random lists, the others lack a name (seeded)


def test_the_mirror_finds_what_else_makes_the_constructor_fail(tmp_path):
    array_names = _labels(np.array(ALL), [0, 1])
    assert "not a list" in constructor_fault(array_names)
    with pytest.raises(AttributeError):
        _theirs(tmp_path, array_names, train=True)
    thirteen = _labels(ALL, [0, 1], n_keypoints=13)
    assert "shape (13, 3)" in constructor_fault(thirteen)
    with pytest.raises(AssertionError, match="newer 'labels'"):
        _theirs(tmp_path, thirteen, train=True)


def test_a_view_is_a_box_of_non_zero_width():
    labels = _labels(ALL, [0, 0, 0])
    boxes = labels["table"]["bbox_by_camera_tlbr"]
    boxes[0] = [[1, 2, 50, 40], [0, 0, 0, 0]]
    boxes[1] = [[1, 2, 1, 40], [5, 3, 60, 3]]  # zero height counts, zero width does not
    assert views_per_sample(labels["table"]).tolist() == [1, 1, 0]


def test_names_honour_the_split_and_keep_those_that_fit():
    plan = plan_subjects(["S1", "S2"], {"train": ["S1"], "test": ["S2"]})
    assert plan.mapping == {"S1": "S04", "S2": "S08"} and plan.held_out == ("S2",)
    assert plan.subject_names == ["S04", "S08", "S05", "S06", "S07", "S09", "S10"]
    assert plan.text == (
        "subjects: S1=S04 (train), S2=S08 (held out); placeholders (no samples): S05, S06, "
        "S07, S09, S10"
    )
    # Names that already fit stay; a held-out subject on a training name moves off it.
    plan = plan_subjects(["S09", "S05", "S10"], {"train": ["S09"], "val": ["S05", "S10"]})
    assert plan.mapping == {"S09": "S09", "S05": "S08", "S10": "S10"}
    # A subject in no part is held out; explicit entries first, the rest around them.
    plan = plan_subjects(["A", "B", "C"], {"train": ["A", "B"]}, {"B": "S04", "C": "S10"})
    assert plan.mapping == {"A": "S05", "B": "S04", "C": "S10"}


@pytest.mark.parametrize(
    ("split", "explicit", "message"),
    [
        ({"train": ["A"]}, {"B": "S05"}, "--subject-map B=S05 would train on B, which the split"),
        ({"train": ["A"]}, {"A": "S08"}, "--subject-map A=S08: A is in split train, but the"),
        ({"train": ["A"]}, {"B": "P2"}, "--subject-map B=P2: the repository never loads a"),
        ({"train": ["A", "B"]}, {"A": "S05", "B": "S05"}, "gives two subjects the name 'S05'"),
        ({"train": ["A"]}, {"X": "S04"}, "--subject-map names 'X', not a subject"),
        ({"train": []}, None, "s.h5: 3 subjects are outside split train (A, B, C); the"),
    ],
)
def test_maps_that_do_not_honour_the_split_are_refused_in_one_line(split, explicit, message):
    with pytest.raises(ConfigError) as refused:
        plan_subjects(["A", "B", "C"], split, explicit, where="s.h5")
    assert message in str(refused.value) and "\n" not in str(refused.value)


def test_more_train_subjects_than_its_training_names_are_refused():
    names = [f"P{i}" for i in range(6)]
    with pytest.raises(ConfigError, match="split train has 6 subjects; the repository trains"):
        plan_subjects(names, {"train": names})
    assert len(HELD_OUT_SUBJECTS) == 2
