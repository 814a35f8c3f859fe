"""Models with any subset of the 14 keypoints: model.toml's [[keypoints]], the importer's
mapping (a keypoint no joint matches is left out and named), cold-start stages without it."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import pytest
from osim_models import MODEL, V4
from osim_xml import model_xml

from roofing_pipeline import toml_compat as tomllib
from roofing_pipeline.cli import main
from roofing_pipeline.errors import ConfigError
from roofing_pipeline.model.definition import (
    KEYPOINT_ORDER,
    keypoint_order_problem,
    load_model_definition,
)
from roofing_pipeline.osim_import.importer import import_osim
from roofing_pipeline.resources import data_dir

ARMS = ("r_shoulder", "r_elbow", "r_wrist", "l_shoulder", "l_elbow", "l_wrist")


def _human36_with(tmp_path: Path, names) -> Path:
    """models/human36.toml with only the [[keypoints]] tables of `names`, in that order."""
    text = (data_dir("models") / "human36.toml").read_text(encoding="utf-8")
    text, tail = text.split("\n[ik]\n")  # the tables after the keypoints
    head, *tables = re.split(r"(?m)^\[\[keypoints\]\]\n", text)
    by_name = {re.search(r'name = "(\w+)"', t).group(1): t for t in tables}
    assert set(by_name) == set(KEYPOINT_ORDER)  # the file as this test knows it
    path = tmp_path / "model.toml"
    kept = "".join(f"[[keypoints]]\n{by_name[n]}" for n in names)
    path.write_text(f"{head}{kept}\n[ik]\n{tail}")
    return path


def test_a_definition_takes_any_subset_in_the_order(tmp_path):
    names = tuple(n for n in KEYPOINT_ORDER if n not in ARMS)
    definition = load_model_definition(_human36_with(tmp_path, names))
    assert definition.keypoint_names == names
    assert definition.missing_keypoints == ARMS
    assert "l_knee" in definition.keypoint_names and "r_elbow" not in definition.keypoint_names
    full = load_model_definition("human36")
    assert full.keypoint_names == KEYPOINT_ORDER and full.missing_keypoints == ()


@pytest.mark.parametrize(
    ("names", "problem"),
    [
        (("pelvis", "r_hip", "r_knee", "back", "r_hip"), "'r_hip' is listed twice"),
        (("pelvis", "back", "r_hip"), "must follow the order"),
        ((), "none given"),
    ],
)
def test_a_definition_refuses_repeats_disorder_and_none(tmp_path, names, problem):
    path = _human36_with(tmp_path, names)
    if not names:  # no table at all: an empty list of them
        path.write_text(path.read_text().replace("[model]", "keypoints = []\n[model]", 1))
    with pytest.raises(ConfigError, match=re.escape(problem)) as err:
        load_model_definition(path)
    assert str(path) in str(err.value) and "[[keypoints]]" in str(err.value)


def test_a_definition_refuses_an_unknown_keypoint(tmp_path):
    path = _human36_with(tmp_path, ("pelvis", "r_hip"))
    path.write_text(path.read_text().replace('name = "r_hip"', 'name = "r_toe"'))
    with pytest.raises(ConfigError, match="unknown keypoint 'r_toe'"):
        load_model_definition(path)


def test_the_order_rule_itself():
    assert keypoint_order_problem(KEYPOINT_ORDER) is None
    assert keypoint_order_problem(("pelvis", "back")) is None
    assert "order" in keypoint_order_problem(("l_wrist", "pelvis"))


def _renamed(tmp_path: Path, **new_names: str) -> Path:
    """The test model (version 4) with joints renamed so no keypoint pattern finds them."""
    joints = tuple(
        dataclasses.replace(j, name=new_names[j.name]) if j.name in new_names else j
        for j in MODEL.joints
    )
    path = tmp_path / "renamed.osim"
    path.write_text(model_xml(dataclasses.replace(MODEL, joints=joints), V4, name="renamed"))
    return path


def test_import_leaves_out_a_keypoint_no_joint_matches(tmp_path, capsys):
    """The test model's right knee renamed: imported without r_knee, which a note and a
    model.toml comment name; the tibia drops out of the cold start's second stage."""
    model = _renamed(tmp_path, knee_r="joint_7")
    out = tmp_path / "model"
    assert main(["import-osim", str(model), "-o", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "note: no joint matched 1 of the 14 keypoints" in printed and "r_knee" in printed
    definition = load_model_definition(out)
    assert definition.missing_keypoints == ("r_knee",)
    assert definition.keypoint_names == tuple(n for n in KEYPOINT_ORDER if n != "r_knee")
    text = (out / "model.toml").read_text()
    assert "# Missing keypoints (no joint matched): r_knee." in text
    first, second = definition.cold_start_stages
    assert "tibia_l" in second and "tibia_r" not in first + second
    full = import_osim(_renamed(tmp_path), tmp_path / "full")
    assert full.missing_keypoints == ()
    assert "tibia_r" in load_model_definition(full.folder).cold_start_stages[1]


def test_import_without_arms_or_back(tmp_path):
    """Shoulders, elbows, wrists and the back renamed: the legs and pelvis remain, and the
    cold start keeps what it can (the pelvis and thighs, then the shanks)."""
    arms = {"acromial_r", "elbow_r", "radius_hand_r", "acromial_l", "elbow_l", "radius_hand_l"}
    names = {j: f"j{i}" for i, j in enumerate(sorted(arms | {"back"}))}
    result = import_osim(_renamed(tmp_path, **names), tmp_path / "legs")
    assert result.missing_keypoints == ("back", *ARMS)
    definition = load_model_definition(result.folder)
    first, second = definition.cold_start_stages
    assert {"pelvis", "femur_r", "femur_l"} <= set(first) and "torso" not in first
    assert {"tibia_r", "tibia_l"} <= set(second)
    assert not {"humerus_r", "ulna_r", "hand_r"} & set(first + second)


def test_a_full_model_imports_as_the_shipped_one(tmp_path, opensim_data):
    """pose2sim imported again (the files models/pose2sim/ was made from): the keypoints
    and cold-start stages the reworked mapping writes are those shipped."""
    with pytest.warns(UserWarning, match="body scales name bodies the model lacks"):
        result = import_osim(
            opensim_data / "Model_Pose2Sim_simple.osim",
            tmp_path / "pose2sim",
            markers=opensim_data / "Markers_LSTM.xml",
            scale_setup=opensim_data / "Scaling_Setup_Pose2Sim_LSTM.xml",
            ik_setup=opensim_data / "IK_Setup_Pose2Sim_withHands_LSTM.xml",
            name="pose2sim",
        )
    ours, shipped = load_model_definition(result.folder), load_model_definition("pose2sim")
    assert ours.keypoints == shipped.keypoints
    assert ours.cold_start_stages == shipped.cold_start_stages
    assert result.missing_keypoints == ()
    raw = tomllib.loads((result.folder / "model.toml").read_text())
    assert [k["name"] for k in raw["keypoints"]] == list(KEYPOINT_ORDER)
