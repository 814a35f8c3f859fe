"""The error bars' output Jacobians (ik.uncertainty_jacobians, geometric) against central
differences of Pinocchio's forward kinematics, at random poses: the default model, the test
model of tests/osim_models.py (every joint and function type the importer takes: prismatic
joints, splines, couplings, locked coordinates) and Rajagopal 2016 (coupled patellae)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from conftest import SHARED
from osim_models import V4, write_model
from scipy.spatial.transform import Rotation

from roofing_pipeline.cli import main
from roofing_pipeline.ik.pose import keypoint_frames
from roofing_pipeline.ik.uncertainty_jacobians import output_jacobians
from roofing_pipeline.model.build import build_human_model
from roofing_pipeline.model.definition import load_model_definition
from roofing_pipeline.model.human import HumanModel

RAJAGOPAL = SHARED / "opensim" / "rajagopal2016" / "Rajagopal2016.osim"
STEP = 1e-6


@pytest.fixture(scope="module", params=["default", "test_v4", "rajagopal2016"])
def human(request, tmp_path_factory) -> HumanModel:
    if request.param == "default":
        return build_human_model()
    tmp = tmp_path_factory.mktemp(request.param)
    source = write_model(tmp, V4) if request.param == "test_v4" else RAJAGOPAL
    assert main(["import-osim", str(source), "-o", str(tmp / "model")]) == 0
    return build_human_model(load_model_definition(tmp / "model"))


def _outputs(human: HumanModel, frames, p, R, x) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Keypoints (3K,), the pairs' relative rotations (P, 3, 3) and the coordinates (C,);
    frames: (frame ids, pairs, K) as ik.pose.keypoint_frames gives them."""
    frame_ids, pairs, K = frames
    data = human.model.createData()
    pin.framesForwardKinematics(human.model, data, human.q_of(p, R, x))
    keypoints = np.concatenate([data.oMf[f].translation for f in frame_ids[:K]])
    R_lab_world = human.definition.R_model_lab.T
    rotation = [data.oMf[f].rotation for f in frame_ids]
    relative = np.array([(R_lab_world if a < 0 else rotation[a]).T @ rotation[b]
                         for a, b in pairs])  # fmt: skip
    R_model_lab = human.definition.R_model_lab
    coordinates = np.concatenate([
        human.root.coordinates(p, R, R_model_lab), human.coordinate_map.full(x)
    ])  # fmt: skip
    return keypoints, relative, coordinates


def _central_differences(human: HumanModel, frames, p, R, x):
    """The three Jacobians by central differences in the IK's unknowns [p, omega, x] (the
    root turned as R exp([omega]x), a relative rotation's change as its rotation vector)."""
    columns = [[], [], []]
    for c in range(6 + len(x)):
        plus_minus = []
        for sign in (1.0, -1.0):
            u = np.zeros(6 + len(x))
            u[c] = sign * STEP
            turned = R @ Rotation.from_rotvec(u[3:6]).as_matrix()
            plus_minus.append(_outputs(human, frames, p + u[:3], turned, x + u[6:]))
        (kp1, rot1, co1), (kp0, rot0, co0) = plus_minus
        columns[0].append((kp1 - kp0) / (2 * STEP))
        turn = Rotation.from_matrix(rot1 @ np.swapaxes(rot0, 1, 2)).as_rotvec()
        columns[1].append(turn.reshape(-1) / (2 * STEP))
        columns[2].append((co1 - co0) / (2 * STEP))
    return [np.stack(c, axis=1) for c in columns]


def _poses(human: HumanModel, n: int):
    rng = np.random.default_rng(11)
    lower, upper = human.ik_bounds()
    for _ in range(n):
        x = np.clip(human.free_defaults() + rng.uniform(-0.4, 0.4, len(lower)), lower, upper)
        yield rng.normal(scale=0.5, size=3), Rotation.random(random_state=rng).as_matrix(), x


def _assert_equal(ours, reference) -> None:
    for name, a, b in zip(("keypoints", "rotations", "coordinates"), ours, reference,
                              strict=True):  # fmt: skip
        assert a[0].shape == b.shape, name
        assert np.abs(b).max() > 0.1, name  # the reference moves: a real comparison
        np.testing.assert_allclose(a[0], b, atol=2e-6, err_msg=name)


def test_output_jacobians_are_the_kinematics_derivatives(human):
    jacobians = output_jacobians(human)
    frame_ids, pairs = keypoint_frames(human)
    frames = (frame_ids, pairs, len(human.definition.keypoints))
    for p, R, x in _poses(human, 3):
        ours = jacobians.evaluate(p[None], R[None], x[None])
        _assert_equal(ours, _central_differences(human, frames, p, R, x))


def test_a_turn_between_two_limbs():
    """A pair whose parent body is no ancestor of its child (the two hands): the joints of
    both chains below their common ancestor turn it, the parent's with the opposite sign."""
    from roofing_pipeline.ik.pose_maker import frame_constants
    from roofing_pipeline.ik.uncertainty_jacobians import build_output_jacobians_function

    human = build_human_model()
    hands = [b for b in ("left_hand", "right_hand") if human.model.existFrame(b)]
    assert len(hands) == 2
    frame_ids = tuple(human.body_frame_id(b) for b in hands)
    parents = tuple(int(human.model.frames[f].parentJoint) for f in frame_ids)
    function = build_output_jacobians_function(human, parents, ((0, 1),), 1)
    translations, positions, rotations, R_lab_world = frame_constants(human, frame_ids)
    scales = np.array([d.scale for d in human.drives])
    constants = (translations, scales, positions, rotations, R_lab_world.reshape(3, 3).T)
    for p, R, x in _poses(human, 2):
        ours = [np.asarray(v)[None] for v in function(p, R, x, *constants)]
        _assert_equal(ours, _central_differences(human, (frame_ids, ((0, 1),), 1), p, R, x))
