"""Jacobians of a solved frame's outputs with respect to the IK unknowns, compiled.

The uncertainty of a frame (ik.uncertainty) is the covariance of the IK unknowns x = [p_lab_root
(3, m), omega (3, rad: the root's local rotation increment, R = R0 (I + [omega]x)), free
coordinates (n)], carried to the outputs by their Jacobians at the solution: the keypoints
(lab, m per unit of x), the keypoints' parent-to-child rotations (the rotation increment
delta_theta of R_parent_child, R -> exp([delta_theta]x) R, in the parent body's frame: rad per
unit of x) and every output coordinate (the six root coordinates, then all model coordinates,
ik.h5/coordinates' columns). The keypoints' and rotations' are geometric Jacobians of the
forward kinematics of ik.pose_frames (each joint's lab axis: model.kinematics, as for the IK
residual) chained with the drives' derivatives: 9.6k operations where CasADi's derivative of
the whole kinematics took 61k (and kept a relative turn's common ancestors as nonzeros: 351
where 90 are). Compiled like the IK residual (their nonzeros) and evaluated row by row in C;
a worker process evaluates them without CasADi or Pinocchio.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from roofing_pipeline.ik.compiled import CompiledFunction, compile_or_fallback

if TYPE_CHECKING:  # a worker unpickles OutputJacobians without Pinocchio
    from roofing_pipeline.model.human import HumanModel


def build_output_jacobians_function(
    human: HumanModel, parent_joints: tuple[int, ...], pairs: tuple[tuple[int, int], ...], K: int
):
    """CasADi function of the output Jacobians at omega = 0.

    Inputs: p (3) m, R0 (3, 3), x (n), joint translations (3, njoints) m, drive scales
    (n_drives), the frames' placements in their joints (3, F) m and (9, F) (column-major
    3 x 3 per column), R_lab_world (3, 3); frames 0..K-1 are the keypoints' joint frames.
    Outputs: J_keypoints (3K, 6 + n), J_rotations (3P, 6 + n), J_coordinates
    (6 + n_coordinates, 6 + n), sparse.
    """
    import casadi as ca

    from roofing_pipeline.model import kinematics as kin

    model, cmap = human.model, human.coordinate_map
    n, nf = len(cmap.free_indices), len(parent_joints)
    p, R0, x = ca.SX.sym("p", 3), ca.SX.sym("R0", 3, 3), ca.SX.sym("x", n)
    translations = ca.SX.sym("T", 3, model.njoints)
    scales = ca.SX.sym("scales", len(human.drives))
    local_p, local_R = ca.SX.sym("local_p", 3, nf), ca.SX.sym("local_R", 9, nf)
    R_lab_world = ca.SX.sym("R_lab_world", 3, 3)
    values = cmap.joint_values_sx(x, scales)
    dvalues = [ca.jacobian(v, x) for v in values]
    placements = kin.joint_placements_sx(model, p, R0, values, translations)
    J_keypoints = ca.vertcat(*[
        kin.point_jacobian_sx(model, placements, R0, p,
                              placements[j][1] + placements[j][0] @ local_p[:, k], j, dvalues, n)
        for k, j in enumerate(parent_joints[:K])
    ])  # fmt: skip
    rows = []
    for a, b in pairs:
        chain_b = kin.chain_joints(model, parent_joints[b])
        if a < 0:  # the lab's rotation is fixed: the root's turn and the whole chain's
            turn = kin.turn_jacobian_sx(model, placements, chain_b, [], dvalues, n)
            rows.append(R_lab_world.T @ ca.horzcat(ca.SX(3, 3), R0, turn))
            continue
        # only the joints between the two bodies turn one against the other: their common
        # ancestors' columns are zero by structure, not by cancellation
        chain_a = kin.chain_joints(model, parent_joints[a])
        plus = [j for j in chain_b if j not in chain_a]
        minus = [j for j in chain_a if j not in chain_b]
        turn = kin.turn_jacobian_sx(model, placements, plus, minus, dvalues, n)
        R_a = placements[parent_joints[a]][0] @ ca.reshape(local_R[:, a], 3, 3)
        rows.append(R_a.T @ ca.horzcat(ca.SX(3, 6), turn))
    J_rotations = ca.vertcat(*rows) if rows else ca.SX(0, 6 + n)
    inputs = [p, R0, x, translations, scales, local_p, local_R, R_lab_world]
    outputs = [J_keypoints, J_rotations, _coordinates_jacobian(human, p, R0, x)]
    return ca.Function(f"output_jacobians_k{K}_f{nf}_p{len(pairs)}", inputs, outputs)


def _coordinates_jacobian(human: HumanModel, p, R0, x):
    """(6 + n_coordinates, 6 + n): the root coordinates' derivatives
    (model.kinematics.root_coordinates_sx) and the model coordinates' (couplings)."""
    import casadi as ca

    from roofing_pipeline.model.kinematics import root_coordinates_sx

    _, J_root = root_coordinates_sx(human.root, p, R0, human.definition.R_model_lab)
    n = x.shape[0]
    J_model = ca.jacobian(ca.vertcat(*human.coordinate_map.full_sx(x)), x)
    return ca.vertcat(
        ca.horzcat(J_root, ca.SX(J_root.shape[0], n)),
        ca.horzcat(ca.SX(J_model.shape[0], 6), J_model),
    )


@dataclass(frozen=True)
class OutputJacobians:
    """The compiled output Jacobians of one (scaled) model, picklable (by library path).

    constants: (translations, drive scales, frame positions, frame rotations, R_lab_world),
    the subject's own numbers (one library serves every model of the structure).
    """

    function: object
    constants: tuple[np.ndarray, ...]
    n_keypoints: int
    n_unknowns: int
    n_coordinates: int

    @property
    def compiled(self) -> bool:
        return isinstance(self.function, CompiledFunction)

    def evaluate(self, p_lab_root_m, R_lab_root, coordinates):
        """(J_keypoints (F, 3K, nx), J_rotations (F, 3P, nx), J_coordinates (F, C, nx)) at
        F solved poses: p (F, 3) m, R (F, 3, 3), free coordinates (F, n)."""
        if not self.compiled:
            return self._evaluate_vm(p_lab_root_m, R_lab_root, coordinates)
        raw = self.nonzeros(p_lab_root_m, R_lab_root, coordinates)
        return tuple(layout.dense(v) for layout, v in zip(self.layouts(), raw, strict=True))

    def nonzeros(self, p_lab_root_m, R_lab_root, coordinates) -> list[np.ndarray]:
        """The three Jacobians' nonzeros (F, nnz) as the compiled code writes them (their
        order: `layouts`); compiled only."""
        F = len(p_lab_root_m)
        self.function.load(None, None, None, *self.constants)
        R_column_major = np.swapaxes(R_lab_root, 1, 2).reshape(F, 9)
        return self.function.rows(p_lab_root_m, R_column_major, coordinates, *[None] * 5, raw=True)

    def layouts(self):
        """The three Jacobians' uncertainty_native.SparseLayout (compiled only)."""
        from roofing_pipeline.ik.uncertainty_native import SparseLayout

        shapes = self.function._shapes_out
        return tuple(
            SparseLayout.of(r, c, pattern)
            for (r, c), pattern in zip(shapes, self.function.patterns, strict=True)
        )

    def _evaluate_vm(self, p_lab_root_m, R_lab_root, coordinates):
        outs = [[], [], []]
        for p, R, x in zip(p_lab_root_m, R_lab_root, coordinates, strict=True):
            for k, value in enumerate(self.function(p, R, x, *self.constants)):
                outs[k].append(np.asarray(value))
        nx = self.n_unknowns
        return tuple(np.array(o) if o else np.zeros((0, 0, nx)) for o in outs)


_COMPILED: dict[tuple, object] = {}


def output_jacobians(human: HumanModel, *, cache_dir: Path | None = None) -> OutputJacobians:
    """The output Jacobians of `human` (its keypoints, their rotations, its coordinates),
    compiled once per model structure (cached on disk like the IK residual)."""
    from roofing_pipeline.ik.pose import keypoint_frames
    from roofing_pipeline.ik.pose_maker import frame_constants
    from roofing_pipeline.ik.problem import structure_key

    frame_ids, pairs = keypoint_frames(human)
    model, K = human.model, len(human.definition.keypoints)
    parents = tuple(int(model.frames[i].parentJoint) for i in frame_ids)
    key = (structure_key(human, parents, cache_dir), pairs, "output_jacobians")
    if key not in _COMPILED:
        function = build_output_jacobians_function(human, parents, pairs, K)
        # their nonzeros only: an output reads its own chain (uncertainty_kernel.c)
        _COMPILED[key] = compile_or_fallback(function, cache_dir)
    translations, positions, rotations, R_lab_world = frame_constants(human, frame_ids)
    scales = np.array([d.scale for d in human.drives], dtype=float)
    constants = (translations, scales, positions, rotations, R_lab_world)
    for value in constants:
        value.setflags(write=False)
    n = len(human.coordinate_map.free_indices)
    n_coordinates = len(human.root.names) + len(human.coordinates)
    return OutputJacobians(_COMPILED[key], constants, K, 6 + n, n_coordinates)


def uncertainty_maker(
    human: HumanModel, problem, *, cache_dir: Path | None = None, trial_frames: int = 0
):
    """The UncertaintyMaker of `problem` (built for `human`) with the settings' anchor rule,
    for a trial of `trial_frames` (0: any); compiles the output Jacobians once per model
    structure."""
    from roofing_pipeline.ik.problem import _coupled_pairs
    from roofing_pipeline.ik.uncertainty_chunk import UncertaintyMaker, prior_sd, separate_residual

    coupled = np.array([(a, b) for a, b, _ in _coupled_pairs(human)], dtype=int).reshape(-1, 2)
    settings = problem.settings
    jacobians = output_jacobians(human, cache_dir=cache_dir)
    return UncertaintyMaker(
        problem=problem,
        residual=separate_residual(problem.residual),
        jacobians=jacobians,
        prior_sd=prior_sd(problem, coupled),
        stride=settings.uncertainty_stride,
        anchor_rad=float(np.deg2rad(settings.uncertainty_anchor_deg)),
        settle=settings.uncertainty_settle_frames,
        shape=_kernel_shape(problem, jacobians),
        trial_frames=trial_frames,
    )


def _kernel_shape(problem, jacobians: OutputJacobians):
    """The C kernel's KernelShape of a compiled problem (None: the NumPy path: no compiled
    code, or a model too large for the kernel's buffers)."""
    from roofing_pipeline.errors import SolverError
    from roofing_pipeline.ik.compiled import jacobian_layout
    from roofing_pipeline.ik.uncertainty_native import (
        MAX_UNKNOWNS,
        SparseLayout,
        kernel_library,
        kernel_shape,
    )

    residual = problem.residual
    if not (isinstance(residual, CompiledFunction) and jacobians.compiled):
        return None
    if jacobians.n_unknowns > MAX_UNKNOWNS:
        return None
    try:
        kernel_library(Path(residual._library).parent)  # built now, before the clock starts
    except (SolverError, OSError):
        return None
    rows, nx = residual._shapes_out[1]
    J = SparseLayout.of(rows, nx, residual.patterns[1])
    order = jacobian_layout(residual)[-nx:]
    return kernel_shape(J, jacobians.layouts(), order, problem.n_markers)
