"""CasADi forward kinematics against Pinocchio's own, over random configurations."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

from roofing_pipeline.model.build import build_human_model
from roofing_pipeline.model.kinematics import (
    joint_placements_sx,
    joint_translations,
    point_on_body,
    points_sx,
)


@pytest.fixture(scope="module")
def human():
    return build_human_model()


def test_casadi_points_match_pinocchio_forward_kinematics(human):
    model = human.model
    rng = np.random.default_rng(0)
    bodies = [f.name for f in model.frames if f.type == pin.FrameType.BODY]
    offsets = rng.normal(scale=0.1, size=(len(bodies), 3))
    points = [
        point_on_body(model, human.body_frame_id(b), o)
        for b, o in zip(bodies, offsets, strict=True)
    ]
    p = ca.SX.sym("p", 3)
    R = ca.SX.sym("R", 3, 3)
    a = ca.SX.sym("a", human.n_joints)
    ids = [pt.joint_id for pt in points]
    in_joint = ca.DM(np.stack([pt.offset_in_joint_m for pt in points], axis=1))
    fixed = points_sx(joint_placements_sx(model, p, R, a), ids, in_joint)
    T = ca.SX.sym("T", 3, model.njoints)
    O = ca.SX.sym("O", 3, len(points))
    free = points_sx(joint_placements_sx(model, p, R, a, T), ids, O)
    f = ca.Function("f", [p, R, a], [fixed])
    g = ca.Function("g", [p, R, a, T, O], [free])
    translations = joint_translations(model)
    data = model.createData()
    lower, upper = human.joint_limits_rad()
    worst = 0.0
    for _ in range(50):
        q = pin.randomConfiguration(model, np.r_[-np.ones(7), lower], np.r_[np.ones(7), upper])
        pin.framesForwardKinematics(model, data, q)
        expected = np.stack(
            [data.oMf[human.body_frame_id(b)].act(o) for b, o in zip(bodies, offsets, strict=True)],
            axis=1,
        )
        R_root = pin.Quaternion(q[3:7]).toRotationMatrix()
        got = np.asarray(f(q[:3], R_root, q[7:]))
        got_free = np.asarray(g(q[:3], R_root, q[7:], translations, in_joint))
        worst = max(
            worst, float(np.abs(got - expected).max()), float(np.abs(got_free - expected).max())
        )
    assert worst < 1e-9, worst
