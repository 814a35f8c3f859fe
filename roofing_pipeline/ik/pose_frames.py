"""The compiled lab placements of a model's Pinocchio frames (pose_maker.FramePlacements).

The outputs of a solved trial (keypoints, segment rotations) need the placements of two dozen
frames in every frame of the trial. Forward kinematics in NumPy, batched over frames, cost
as much per frame as a fifth of the solve; the same joint tree as a CasADi function,
compiled like the IK residual and evaluated row by row in C (CompiledFunction.rows), costs
a fifth of that (1.6 against 7-8 ms per 1000 frames). Without a compiler the NumPy path
(model.kinematics.joint_placements_batch) is used; both agree with Pinocchio's
framesForwardKinematics to rounding (tests).
"""

from __future__ import annotations

from pathlib import Path

from roofing_pipeline.ik.compiled import compile_or_fallback
from roofing_pipeline.ik.pose_maker import FramePlacements
from roofing_pipeline.model.human import HumanModel


def build_frame_placements_function(
    human: HumanModel, parent_joints: tuple[int, ...], pairs: tuple[tuple[int, int], ...]
):
    """CasADi function of the lab placements of frames fixed to `parent_joints`, and of the
    rotations between `pairs` of them ((a, b): R_a^T R_b; a = -1: the model world).

    Inputs: p_lab_root (3) m, R_lab_root (3, 3), joint values (nq - 7) in q order (rad or m),
    joint translations (3, njoints) m, the frames' placements in their joints: positions
    (3, K) m and rotations (9, K) (each column a column-major 3 x 3), R_lab_world (3, 3).
    Outputs: positions (3, K) m, rotations (9, K), column k the row-major values of
    R_lab_frame_k, and the pairs' rotations (9, P), row-major likewise.
    """
    import casadi as ca

    from roofing_pipeline.model.kinematics import joint_placements_sx

    model, K = human.model, len(parent_joints)
    p, R = ca.SX.sym("p", 3), ca.SX.sym("R", 3, 3)
    values = ca.SX.sym("values", model.nq - 7)
    translations = ca.SX.sym("T", 3, model.njoints)
    local_p, local_R = ca.SX.sym("local_p", 3, K), ca.SX.sym("local_R", 9, K)
    R_lab_world = ca.SX.sym("R_lab_world", 3, 3)
    placements = joint_placements_sx(model, p, R, values, translations)
    positions, rotations = [], []
    for k, j in enumerate(parent_joints):
        R_joint, p_joint = placements[j]
        positions.append(p_joint + R_joint @ local_p[:, k])
        rotations.append(R_joint @ ca.reshape(local_R[:, k], 3, 3))
    relative = [
        ca.vec(((R_lab_world if a < 0 else rotations[a]).T @ rotations[b]).T) for a, b in pairs
    ]
    inputs = [p, R, values, translations, local_p, local_R, R_lab_world]
    outputs = [ca.horzcat(*positions), ca.horzcat(*[ca.vec(r.T) for r in rotations])]
    outputs.append(ca.horzcat(*relative) if relative else ca.SX(9, 0))
    return ca.Function(f"frame_placements_k{K}_p{len(pairs)}", inputs, outputs)


# One compiled function per model structure, frame joints and pairs, per thread (buffers).
_COMPILED: dict[tuple, object] = {}


def frame_placements(
    human: HumanModel,
    frame_ids: tuple[int, ...],
    pairs: tuple[tuple[int, int], ...] = (),
    *,
    cache_dir: Path | None = None,
) -> FramePlacements:
    """The placements of `frame_ids` of `human`'s model and the rotations between `pairs`
    of them (indices into frame_ids; -1: the model world), compiled once per structure."""
    from roofing_pipeline.ik.problem import structure_key

    parents = tuple(int(human.model.frames[i].parentJoint) for i in frame_ids)
    key = (structure_key(human, parents, cache_dir), pairs)
    if key not in _COMPILED:
        function = build_frame_placements_function(human, parents, pairs)
        _COMPILED[key] = compile_or_fallback(function, cache_dir, dense=True)
    return FramePlacements(human, frame_ids, pairs, _COMPILED[key])
