"""Build the IK problem: CasADi residual and Jacobian of the weighted marker errors.

Decision variables x = [p_lab_root (3, m), omega (3, rad), free coordinates (n, rad or m)].
The root rotation is R_lab_root = R0 exp([omega]x), linearised at omega = 0 and re-centred
(R0 <- R0 exp(omega)) after every step: a local increment, so the floating base has no
singularity. Every other Pinocchio joint takes scale * f(coordinate) (identity for URDF
models; OpenSim's coupled knee: splines of knee_angle). The Jacobian is the geometric one,
axis x lever arm (revolute) or axis (prismatic) per joint, times df/dx by the chain rule: exact,
and far smaller as generated code than automatic differentiation of the forward kinematics.
"""

from __future__ import annotations

import threading
from pathlib import Path
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from roofing_pipeline.errors import SolverError
from roofing_pipeline.ik.branches import euler_triples
from roofing_pipeline.ik.compiled import compile_or_fallback
from roofing_pipeline.ik.core import IKProblem
from roofing_pipeline.ik.settings import IKSettings
from roofing_pipeline.model.human import HumanModel
from roofing_pipeline.model.kinematics import (
    joint_axis,
    joint_placements_sx,
    joint_translations,
    point_jacobian_sx,
    point_on_body,
    points_sx,
    root_coordinates_sx,
)

if TYPE_CHECKING:
    from roofing_pipeline.model.markerset import MarkerSet


def _coupled_pairs(human: HumanModel) -> list[tuple[int, int, float]]:
    """(a, b, sign) free-coordinate indices of the definition's coupled pairs present here.

    sign: +1, or the dot product of the two joints' axes when each drives one joint as is
    (URDF models: lumbar and thoracic Z axes may point opposite ways)."""
    names = [c.name for c in human.free_coordinates]
    index = {c.name: i for i, c in enumerate(human.coordinates)}
    pairs = []
    for a, b in human.definition.coupled:
        if a not in names or b not in names:
            continue
        sign = 1.0
        da = [d for d in human.drives if d.coordinate == index[a] and d.function is None]
        db = [d for d in human.drives if d.coordinate == index[b] and d.function is None]
        if len(da) == 1 and len(db) == 1:
            model = human.model
            sign = float(joint_axis(model, da[0].joint_id) @ joint_axis(model, db[0].joint_id))
        pairs.append((names.index(a), names.index(b), sign))
    return pairs


def _regularization_rows(human: HumanModel, x: ca.SX, sqrt_reg: ca.SX, target: ca.SX) -> ca.SX:
    """sqrt_reg[:n] * (x - target) (pulls), then sqrt_reg[n + k] * (coupled differences)."""
    n = x.shape[0]
    rows = [sqrt_reg[:n] * (x - target)]
    for k, (a, b, sign) in enumerate(_coupled_pairs(human)):
        rows.append(sqrt_reg[n + k] * (x[a] - sign * x[b]))
    return ca.vertcat(*rows)


def _root_rows(human: HumanModel, p, R0, sqrt_w, target) -> tuple[ca.SX, ca.SX]:
    """Rows sqrt_w * (root coordinate - target) (OpenSim's coordinate tasks on the root) and
    their Jacobian on (p, omega) at omega = 0."""
    values, J = root_coordinates_sx(human.root, p, R0, human.definition.R_model_lab)
    return sqrt_w * (values - target), ca.diag(sqrt_w) @ J


def build_residual_function(human: HumanModel, joint_ids: list[int]) -> ca.Function:
    """Weighted residual and its analytic Jacobian at omega = 0; depends on structure only.

    Inputs (p, R0, x, targets (3, M), sqrt_w (M), offsets (3, M), translations (3, nj),
    drive_scales (n_drives), sqrt_reg (n + n_coupled), reg_target (n), root_sqrt_w (6),
    root_target (6)); outputs r (3M + n_reg + 6), J (3M + n_reg + 6, 6 + n), model
    points (3, M).
    """
    model, cmap = human.model, human.coordinate_map
    n, m, n_drives = len(cmap.free_indices), len(joint_ids), len(human.drives)
    p, x, R0 = ca.SX.sym("p", 3), ca.SX.sym("x", n), ca.SX.sym("R0", 3, 3)
    targets, sqrt_w = ca.SX.sym("targets", 3, m), ca.SX.sym("sqrt_w", m)
    offsets, translations = ca.SX.sym("offsets", 3, m), ca.SX.sym("T", 3, model.njoints)
    scales = ca.SX.sym("scales", n_drives)
    sqrt_reg = ca.SX.sym("sqrt_reg", n + len(_coupled_pairs(human)))
    reg_target = ca.SX.sym("reg_target", n)
    root_w, root_target = ca.SX.sym("root_sqrt_w", 6), ca.SX.sym("root_target", 6)
    values = cmap.joint_values_sx(x, scales)
    dvalues = [ca.jacobian(v, x) for v in values]
    placements = joint_placements_sx(model, p, R0, values, translations)
    model_points = points_sx(placements, joint_ids, offsets)
    diff = (model_points - targets) @ ca.diag(sqrt_w)
    reg = _regularization_rows(human, x, sqrt_reg, reg_target)
    blocks = [
        sqrt_w[k] * point_jacobian_sx(model, placements, R0, p, model_points[:, k], j, dvalues, n)
        for k, j in enumerate(joint_ids)
    ]
    J_reg = ca.horzcat(ca.SX.zeros(reg.shape[0], 6), ca.jacobian(reg, x))
    root_rows, J_root = _root_rows(human, p, R0, root_w, root_target)
    r = ca.vertcat(ca.vec(diff), reg, root_rows)
    J = ca.vertcat(*blocks, J_reg, ca.horzcat(J_root, ca.SX.zeros(6, n)))
    inputs = [p, R0, x, targets, sqrt_w, offsets, translations, scales, sqrt_reg, reg_target]
    inputs += [root_w, root_target]
    return ca.Function(f"ik_residual_m{m}", inputs, [r, J, model_points])


# In-process memo of compiled residuals: scaling builds a problem before and after marker
# placement, and the runner one per trial, all on one structure; generating the C source again
# only to find its hash in the disk cache costs ~0.2 s each time. A compiled function owns its
# work buffers, so the memo is per thread (a Dask worker may run several jobs at once).
_COMPILED: dict[tuple, object] = {}


def structure_key(human: HumanModel, joint_ids: list[int], cache_dir: Path | None) -> tuple:
    """What the generated code depends on: the tree, its axes and fixed rotations, the
    coordinate map, the markers' joints (translations, offsets, scales are inputs)."""
    model = human.model
    tree = tuple(
        (model.parents[j], model.joints[j].shortname(), model.jointPlacements[j].rotation.tobytes())
        for j in range(1, model.njoints)
    )
    axes = tuple(joint_axis(model, j).tobytes() for j in range(2, model.njoints))
    return (
        tree,
        axes,
        human.coordinate_map.key(),
        human.root.key(),
        human.definition.R_model_lab.tobytes(),
        human.definition.coupled,
        tuple(joint_ids),
        str(cache_dir),
        threading.get_ident(),
    )


def _compiled_residual(human: HumanModel, joint_ids: list[int], cache_dir: Path | None):
    key = structure_key(human, joint_ids, cache_dir)
    if key not in _COMPILED:
        _COMPILED[key] = compile_or_fallback(build_residual_function(human, joint_ids), cache_dir)
    return _COMPILED[key]


def _tasks(human: HumanModel, tasks) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(weights (n), targets (n)) of the coordinate tasks on the free coordinates, and
    (weights (6), targets (6)) of those on the root coordinates; a task without a value pulls
    towards the coordinate's default, as OpenSim's default_value tasks do."""
    free = human.free_coordinates
    names = [c.name for c in free]
    weights, targets = np.zeros(len(free)), np.array([c.default for c in free])
    root_w, root_t = np.zeros(6), human.root.defaults.astype(float).copy()
    for task in tasks:
        if task.weight <= 0:
            continue
        if task.coordinate in names:
            k = names.index(task.coordinate)
            weights[k] = task.weight
            targets[k] = free[k].default if task.value is None else task.value
        elif task.coordinate in human.root.names:
            k = human.root.names.index(task.coordinate)
            root_w[k] = task.weight
            root_t[k] = human.root.defaults[k] if task.value is None else task.value
    return weights, targets, root_w, root_t


def cold_start_masks(human: HumanModel, segments: tuple[str, ...]) -> tuple[np.ndarray, ...]:
    """(M,) 0/1 masks of the markers used in each cold-start stage (cumulative), from the
    definition's stages; the last, implicit stage uses every marker."""
    segs = np.array(segments)
    masks, allowed = [], set()
    for stage in human.definition.cold_start_stages:
        allowed |= set(stage)
        mask = np.isin(segs, sorted(allowed)).astype(float)
        if mask.any() and (not masks or (mask != masks[-1]).any()):
            masks.append(mask)
    return tuple(masks)


def build_ik_problem(
    human: HumanModel,
    markerset: MarkerSet,
    settings: IKSettings | None = None,
    *,
    cache_dir: Path | None = None,
    placement_weights: bool = False,
) -> IKProblem:
    """The IK problem over every marker of the set, in set order (absent markers weigh 0).

    The compiled residual depends only on the model's structure and which joint carries each
    marker, so every subject scaled from the same model and marker set shares one library.
    placement_weights: use the markers' placement weights and the set's placement coordinate
        tasks (the static fit of marker placement).
    """
    settings = settings or IKSettings()
    names = markerset.names
    if not names:
        raise SolverError(f"marker set {markerset.name!r} has no markers")
    defs = [markerset.marker(n) for n in names]
    model = human.model
    points = [point_on_body(model, human.body_frame_id(d.body), np.array(d.offset_m)) for d in defs]
    joint_ids = [pt.joint_id for pt in points]
    residual = _compiled_residual(human, joint_ids, cache_dir)
    segments = tuple(human.definition.segment_of_body(d.body) for d in defs)
    root_segment = human.definition.segment_of_body(human.definition.root_body)
    lower, upper = human.ik_bounds()
    free = human.free_coordinates
    tasks = markerset.placement_tasks if placement_weights else markerset.ik_tasks
    task_w, task_t, root_w, root_t = _tasks(human, tasks)
    n_coupled = len(_coupled_pairs(human))
    return IKProblem(
        marker_names=names,
        weights=np.array([d.static_weight if placement_weights else d.weight for d in defs]),
        marker_segments=segments,
        marker_joint_ids=np.array(joint_ids),
        root_marker_mask=np.array([s == root_segment for s in segments]),
        offsets_in_joint_m=np.stack([pt.offset_in_joint_m for pt in points], axis=1),
        translations_m=joint_translations(model),
        drive_scales=np.array([d.scale for d in human.drives]),
        regularization=np.full(len(free), settings.regularization_m2_per_rad2),
        task_weights=task_w,
        task_targets=task_t,
        coupling_sqrt=np.full(n_coupled, np.sqrt(settings.coupling_m2_per_rad2)),
        root_task_weights=root_w,
        root_task_targets=root_t,
        lower=lower,
        upper=upper,
        sample_lower=np.array([c.range[0] for c in free]),
        sample_upper=np.array([c.range[1] for c in free]),
        start=np.clip(human.free_defaults(), lower, upper),
        rotational=np.array([c.rotational for c in free]),
        stages=cold_start_masks(human, segments),
        euler_triples=euler_triples(human),
        residual=residual,
        settings=settings,
    )


def undetermined_coordinates(problem: IKProblem, names: tuple[str, ...]) -> tuple[str, ...]:
    """Free coordinates that no marker of weight > 0 moves (their Jacobian columns are zero
    at the start pose with every marker present): held by the regularisation, never measured.
    names: the problem's free-coordinate names, in order."""
    from roofing_pipeline.ik.solver import FramePose, FrameSolver

    solver = FrameSolver(problem)
    pose = FramePose(np.zeros(3), np.eye(3), problem.start.copy())
    targets = np.zeros((3, problem.n_markers))
    _, J, _, _ = solver.evaluate(pose, targets, np.sqrt(problem.weights))
    moved = np.abs(J[: 3 * problem.n_markers, 6:]).sum(axis=0) > 0
    return tuple(n for n, m in zip(names, moved, strict=True) if not m)
