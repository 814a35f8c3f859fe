"""Compiled frame placements (ik.pose_frames) against Pinocchio and the NumPy batch path."""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest

from roofing_pipeline.ik.pose_frames import FramePlacements, frame_placements
from roofing_pipeline.model.build import build_human_model
from roofing_pipeline.model.definition import load_model_definition


def _configurations(human, n: int, seed: int) -> np.ndarray:
    model = human.model
    lower, upper = model.lowerPositionLimit.copy(), model.upperPositionLimit.copy()
    lower[:7], upper[:7] = -1.0, 1.0
    lower, upper = np.maximum(lower, -3.0), np.minimum(upper, 3.0)
    rng = np.random.default_rng(seed)
    q = np.stack([pin.randomConfiguration(model, lower, upper) for _ in range(n)])
    q[:, :3] = rng.normal(scale=1.0, size=(n, 3))
    return q


def _roots(q: np.ndarray):
    R = np.stack([pin.Quaternion(x[3:7]).normalized().toRotationMatrix() for x in q])
    return q[:, :3], R


@pytest.fixture(scope="module", params=["human36", "pose2sim"])
def human(request):
    return build_human_model(load_model_definition(request.param))


def test_placements_and_pair_rotations_equal_pinocchio(human, tmp_path):
    model = human.model
    frame_ids = tuple(range(1, model.nframes, 3))  # a third of the frames, any type
    pairs = ((-1, 0), (0, 1), (2, len(frame_ids) - 1), (len(frame_ids) - 1, 2))
    placements = frame_placements(human, frame_ids, pairs, cache_dir=tmp_path)
    assert placements.compiled  # the C path is under test
    q = _configurations(human, 40, seed=1)
    p_root, R_root = _roots(q)
    got = placements.evaluate(p_root, R_root, q[:, 7:])
    data = model.createData()
    R_world = human.definition.R_model_lab.T
    worst_p = worst_R = 0.0
    for f in range(len(q)):
        pin.framesForwardKinematics(model, data, q[f])
        R_true = [data.oMf[i].rotation for i in frame_ids]
        p_true = [data.oMf[i].translation for i in frame_ids]
        worst_p = max(worst_p, np.abs(got.p_lab_frame_m[f] - p_true).max())
        worst_R = max(worst_R, np.abs(got.R_lab_frame[f] - R_true).max())
        for k, (a, b) in enumerate(pairs):
            R_a = R_world if a < 0 else R_true[a]
            np.testing.assert_allclose(got.R_relative[f, k], R_a.T @ R_true[b], atol=1e-12)
    assert worst_p < 1e-12 and worst_R < 1e-12
    numpy = FramePlacements(human, frame_ids, pairs, None)  # no compiled code: NumPy
    assert not numpy.compiled
    numpy = numpy.evaluate(p_root, R_root, q[:, 7:])
    for name in ("R_lab_frame", "p_lab_frame_m", "R_relative"):
        np.testing.assert_allclose(getattr(got, name), getattr(numpy, name), atol=1e-12)


def test_a_scaled_copy_shares_the_code_but_not_the_numbers(tmp_path):
    human = build_human_model(load_model_definition("human36"))
    scaled_model = human.model.copy()
    for j in range(2, scaled_model.njoints):
        placement = scaled_model.jointPlacements[j]
        scaled_model.jointPlacements[j] = pin.SE3(placement.rotation, 1.3 * placement.translation)
    scaled = dataclasses.replace(human, model=scaled_model)
    frame_ids = tuple(range(1, human.model.nframes, 5))
    first = frame_placements(human, frame_ids, cache_dir=tmp_path)
    second = frame_placements(scaled, frame_ids, cache_dir=tmp_path)
    assert first._function is second._function  # one library per structure
    q = _configurations(human, 5, seed=2)
    p_root, R_root = _roots(q)
    a = first.evaluate(p_root, R_root, q[:, 7:]).p_lab_frame_m
    b = second.evaluate(p_root, R_root, q[:, 7:]).p_lab_frame_m
    data = scaled_model.createData()
    for f in range(len(q)):
        pin.framesForwardKinematics(scaled_model, data, q[f])
        expected = [data.oMf[i].translation for i in frame_ids]
        np.testing.assert_allclose(b[f], expected, atol=1e-12)
    assert np.abs(a - b).max() > 0.05  # 30 % longer segments move the distal frames


def test_rows_refuses_inputs_of_the_wrong_size(tmp_path):
    human = build_human_model(load_model_definition("human36"))
    placements = frame_placements(human, (1, 2), cache_dir=tmp_path)
    q = _configurations(human, 3, seed=3)
    p_root, R_root = _roots(q)
    with pytest.raises(ValueError, match="for 3 rows"):
        placements._function.rows(p_root, R_root.reshape(3, 9), q[:, 8:], *[None] * 4)
