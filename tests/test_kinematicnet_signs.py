"""The sign of each joint's label against OpenSim's coordinates, on poses of known flexion.

Each pose bends one joint of the generic model (roofing_pipeline/model, human36) by 30 deg
from the neutral standing pose, in the direction that is anatomically flexion (or
dorsiflexion, extension, ...) by what it does to a point distal to the joint; the labels
come through the exporter's path (pose outputs -> ik.pose_maker.keypoint_zxy_deg -> KinematicNet's
label_rotations). z is right-handed about the parent's lateral axis (+Z, right), so it
carries OpenSim's sign where OpenSim's coordinate turns about +Z (gait2392 / Hamner
full-body: hip, knee, ankle, lumbar, arm and elbow flexion), and the opposite where a model
turns about -Z (Rajagopal / the shared pose2sim model's knee_angle: flexion positive).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from roofing_pipeline.dataset.kinematicnet_labels import label_rotations
from roofing_pipeline.ik.pose import pose_outputs_from_q
from roofing_pipeline.ik.pose_maker import keypoint_zxy_deg
from roofing_pipeline.model.build import build_human_model

ANGLE_DEG = 30.0
FORWARD, UP, RIGHT = np.eye(3)  # model frame: X forward, Y up, Z right
BACKWARD, LEFT = -FORWARD, -RIGHT

# keypoint, coordinate bent, probe (a keypoint or "com:<body>"), where flexion moves the
# probe (model frame), the label's z sign for that flexion, OpenSim coordinate it matches.
FLEXIONS = [
    ("r_hip", "right_hip_Z", "r_knee", FORWARD, +1, "hip_flexion_r +"),
    ("l_hip", "left_hip_Z", "l_knee", FORWARD, +1, "hip_flexion_l +"),
    ("r_knee", "right_knee_Z", "r_ankle", BACKWARD, -1, "knee_angle_r (gait2392) -"),
    ("l_knee", "left_knee_Z", "l_ankle", BACKWARD, -1, "knee_angle_l (gait2392) -"),
    ("r_ankle", "right_ankle_Z", "com:right_foot", UP, +1, "ankle_angle_r dorsiflexion +"),
    ("l_ankle", "left_ankle_Z", "com:left_foot", UP, +1, "ankle_angle_l dorsiflexion +"),
    ("back", "middle_thoracic_Z", "r_shoulder", FORWARD, -1, "lumbar_extension: flexion -"),
    ("r_shoulder", "right_shoulder_Z", "r_elbow", FORWARD, +1, "arm_flex_r +"),
    ("l_shoulder", "left_shoulder_Z", "l_elbow", FORWARD, +1, "arm_flex_l +"),
    ("r_elbow", "right_elbow_Z", "r_wrist", FORWARD, +1, "elbow_flex_r +"),
    ("l_elbow", "left_elbow_Z", "l_wrist", FORWARD, +1, "elbow_flex_l +"),
    # The hand's mass centre forward of the hanging forearm: flexion with the palm forward.
    ("r_wrist", "right_wrist_Z", "com:right_hand", FORWARD, +1, "wrist_flex_r +"),
    ("l_wrist", "left_wrist_Z", "com:left_hand", FORWARD, +1, "wrist_flex_l +"),
]
# x and y turn about the parent's forward and up axes on both sides (not mirrored): the
# right hip's adduction and internal rotation are positive (OpenSim hip_adduction_r,
# hip_rotation_r), the left's are negative (opposite to hip_adduction_l, hip_rotation_l).
HIP_XY = [
    ("r_hip", "right_hip_X", "r_knee", LEFT, 1, +1, "adduction r +"),
    ("l_hip", "left_hip_X", "l_knee", RIGHT, 1, -1, "adduction l -"),
    ("r_hip", "right_hip_Y", "com:right_foot", LEFT, 2, +1, "internal rotation r +"),
    ("l_hip", "left_hip_Y", "com:left_foot", RIGHT, 2, -1, "internal rotation l -"),
]


@pytest.fixture(scope="module")
def human():
    return build_human_model()


def _labels(human, q):
    """(14, 3) zxy_deg labels of one configuration, as to-kinematicnet writes them (full)."""
    pose = pose_outputs_from_q(human, q[None])
    hinge = np.array([k.hinge for k in human.definition.keypoints])
    zxy = keypoint_zxy_deg(pose.local_rotations, solved=np.ones(1, bool), hinge=hinge)
    names = [k.name for k in human.definition.keypoints]
    return label_rotations(zxy, names, mode="full")[0], pose.keypoints_lab_m[0]


def _probe(human, q, probe: str, keypoints_lab_m) -> np.ndarray:
    """The probe point (model frame, m) of a configuration."""
    R_model_lab = human.definition.R_model_lab
    if not probe.startswith("com:"):
        names = [k.name for k in human.definition.keypoints]
        return R_model_lab @ keypoints_lab_m[names.index(probe)]
    model = human.model
    joint = model.frames[human.body_frame_id(probe[4:])].parentJoint
    data = model.createData()
    pin.forwardKinematics(model, data, q)
    return R_model_lab @ data.oMi[joint].act(model.inertias[joint].lever)


def _bent(human, coordinate, probe, direction):
    """The configuration with `coordinate` at +-30 deg that moves the probe along direction,
    and how far the probe moves (m, along direction) for each sign."""
    q0 = human.neutral_q()
    _, kp0 = _labels(human, q0)
    start = _probe(human, q0, probe, kp0)
    moves = {}
    for sign in (+1, -1):
        q = q0.copy()
        q[human.model.joints[human.joint_id(coordinate)].idx_q] = sign * np.deg2rad(ANGLE_DEG)
        _, kp = _labels(human, q)
        moves[sign] = (q, float((_probe(human, q, probe, kp) - start) @ direction))
    q, _ = max(moves.values(), key=lambda item: item[1])
    return q, sorted(m for _, m in moves.values())


@pytest.mark.parametrize(
    ("keypoint", "coordinate", "probe", "direction", "sign", "opensim"), FLEXIONS
)
def test_flexion_sign_of_each_joint(human, keypoint, coordinate, probe, direction, sign, opensim):
    q, moves = _bent(human, coordinate, probe, direction)
    # The two signs move the probe opposite ways, by centimetres: flexion is well defined.
    assert moves[0] < -0.01 and moves[1] > 0.01
    labels, _ = _labels(human, q)
    k = [kp.name for kp in human.definition.keypoints].index(keypoint)
    np.testing.assert_allclose(labels[k], [sign * ANGLE_DEG, 0.0, 0.0], atol=1e-4)
    others = np.delete(labels, k, axis=0)
    assert np.abs(others).max() < 1e-4  # only the bent joint's label changes


@pytest.mark.parametrize(
    ("keypoint", "coordinate", "probe", "direction", "axis", "sign", "what"), HIP_XY
)
def test_hip_adduction_and_rotation_signs(
    human, keypoint, coordinate, probe, direction, axis, sign, what
):
    q, moves = _bent(human, coordinate, probe, direction)
    assert moves[0] < -0.005 and moves[1] > 0.005
    labels, _ = _labels(human, q)
    expected = np.zeros(3)
    # direction is adduction / internal rotation of that side.
    expected[axis] = sign * ANGLE_DEG
    k = [kp.name for kp in human.definition.keypoints].index(keypoint)
    np.testing.assert_allclose(labels[k], expected, atol=1e-4)


def test_pelvis_posterior_tilt_is_positive(human):
    """The pelvis label is relative to the model world: tilting the whole body back about
    the lateral axis (posterior tilt, OpenSim pelvis_tilt +) gives z = +30."""
    q = human.neutral_q()
    R_model_lab = human.definition.R_model_lab
    tilt = pin.exp3(np.deg2rad(ANGLE_DEG) * RIGHT)  # about the model's +Z
    R_lab_root = pin.Quaternion(q[3:7]).toRotationMatrix()
    q[3:7] = pin.Quaternion(R_model_lab.T @ tilt @ R_model_lab @ R_lab_root).coeffs()
    labels, keypoints = _labels(human, q)
    back = R_model_lab @ (keypoints[7] - keypoints[0])
    assert back @ BACKWARD > 0.05  # the trunk leans back: posterior tilt
    np.testing.assert_allclose(labels[0], [ANGLE_DEG, 0.0, 0.0], atol=1e-4)


def test_seed_labels_zero_ankles_and_wrists_only(human):
    q = human.neutral_q()
    for coordinate in ("right_ankle_Z", "left_wrist_Z", "right_knee_Z"):
        q[human.model.joints[human.joint_id(coordinate)].idx_q] = np.deg2rad(ANGLE_DEG)
    full, _ = _labels(human, q)
    names = [k.name for k in human.definition.keypoints]
    seed = label_rotations(full[None], names, mode="seed")[0]
    assert np.all(seed[[3, 6, 10, 13]] == 0.0) and abs(full[3, 0]) > 29
    np.testing.assert_array_equal(seed[2], full[2])  # the knee keeps its -30


# The default model (pose2sim, an imported OpenSim full-body model): each OpenSim coordinate
# at +30 deg from the default pose, and the label's z change it gives. Its knee (walker
# knee, knee_angle in [0, 155] deg) flexes positive, so z = -knee_angle there; the skewed
# elbow axis and the ankle's oblique one give slightly less than 30 deg about the lateral
# axis.
POSE2SIM = [
    ("r_hip", "hip_flexion_r", +1), ("l_hip", "hip_flexion_l", +1),
    ("r_knee", "knee_angle_r", -1), ("l_knee", "knee_angle_l", -1),
    ("r_ankle", "ankle_angle_r", +1), ("l_ankle", "ankle_angle_l", +1),
    ("back", "L5_S1_Flex_Ext", +1),
    ("r_shoulder", "arm_flex_r", +1), ("l_shoulder", "arm_flex_l", +1),
    ("r_elbow", "elbow_flex_r", +1), ("l_elbow", "elbow_flex_l", +1),
    ("r_wrist", "wrist_flex_r", +1), ("l_wrist", "wrist_flex_l", +1),
]  # fmt: skip


@pytest.fixture(scope="module")
def pose2sim():
    from roofing_pipeline.ik.pose import pose_outputs
    from roofing_pipeline.ik.track import ChunkResult
    from roofing_pipeline.model.definition import load_model_definition

    human = build_human_model(load_model_definition("pose2sim"))
    q0 = human.neutral_q()
    R0 = pin.Quaternion(q0[3:7]).toRotationMatrix()
    hinge = np.array([k.hinge for k in human.definition.keypoints])
    free = [c.name for c in human.free_coordinates]

    def labels(changes: dict[str, float]):
        values = human.free_defaults().copy()
        for name, value in changes.items():
            values[free.index(name)] += value
        chunk = ChunkResult(
            p_lab_root_m=q0[None, :3], R_lab_root=R0[None], coordinates=values[None],
            marker_errors_m=np.zeros((1, 0)), model_markers_lab_m=np.zeros((1, 0, 3)),
            flags=np.zeros(1, np.uint16),
            iterations=np.zeros(1, np.int32), restarts=np.zeros(1, np.int32),
        )  # fmt: skip
        pose = pose_outputs(human, chunk)
        zxy = keypoint_zxy_deg(pose.local_rotations, solved=np.ones(1, bool), hinge=hinge)
        names = [k.name for k in human.definition.keypoints]
        return label_rotations(zxy, names, mode="full")[0], pose.keypoints_lab_m[0]

    return human, labels


@pytest.mark.parametrize(("keypoint", "coordinate", "sign"), POSE2SIM)
def test_default_model_labels_against_its_opensim_coordinates(pose2sim, keypoint, coordinate, sign):
    human, labels = pose2sim
    k = [kp.name for kp in human.definition.keypoints].index(keypoint)
    before, _ = labels({})
    after, _ = labels({coordinate: np.deg2rad(ANGLE_DEG)})
    dz = after[k, 0] - before[k, 0]
    assert sign * dz == pytest.approx(ANGLE_DEG, abs=1.0)
    changed = np.abs(after - before).max(axis=1) > 1e-6
    assert np.flatnonzero(changed).tolist() == [k]


def test_default_model_knee_angle_is_flexion_and_lowers_z(pose2sim):
    """OpenSim's knee_angle_r > 0 is flexion in this model (the ankle goes back), and the
    label's z goes negative: the sign of gait2392's knee_angle, not of this model's."""
    human, labels = pose2sim
    R_model_lab = human.definition.R_model_lab
    _, kp0 = labels({})
    z, kp = labels({"knee_angle_r": np.deg2rad(ANGLE_DEG)})
    assert (R_model_lab @ (kp[3] - kp0[3])) @ BACKWARD > 0.1
    assert z[2, 0] < -29
