"""Ground-truth accuracy of scaling and IK on synthetic roofing subjects (issues 3 and 4).

Static: markers of a model scaled by known factors in [0.85, 1.15], 1 mm noise: every factor
within 1 %, static marker RMS after placement under 3 mm. Trial (crouch / kneel / reach):
noise-free markers on the true model, mean absolute joint-angle error under 0.1 deg; 2 mm
noise, under 1 deg on hips, knees, shoulders and elbows and keypoints under 5 mm.
"""

from __future__ import annotations

import numpy as np
import pytest

from roofing_pipeline.ik.pose import pose_outputs, pose_outputs_from_q
from roofing_pipeline.ik.problem import build_ik_problem
from roofing_pipeline.ik.trial import solve_trial
from roofing_pipeline.model.markerset_io import load_markerset
from roofing_pipeline.rotations import matrix_to_zxy_deg, wrap_deg
from roofing_pipeline.session import synth
from roofing_pipeline.subject.records import ScaleOptions
from roofing_pipeline.subject.scale import scale_subject

TABLE = ("r_hip", "l_hip", "r_knee", "l_knee", "r_shoulder", "l_shoulder", "r_elbow", "l_elbow")


@pytest.fixture(scope="module")
def subject():
    truth = synth.make_subject(5, "S1")
    human = synth.true_model(truth)
    markerset = synth.true_markerset(truth, load_markerset("hamner2010"))
    return truth, human, markerset


@pytest.fixture(scope="module")
def motion(subject):
    _, human, _ = subject
    return synth.make_motion(human, duration_s=3.0, rate_hz=100.0, seed=5)


def _angle_errors_deg(human, q_true, result):
    """(F, 14, 3) |wrapped ZXY differences| of the keypoint local rotations."""
    true = matrix_to_zxy_deg(pose_outputs_from_q(human, q_true).local_rotations)
    est = pose_outputs(human, result)
    return np.abs(wrap_deg(matrix_to_zxy_deg(est.local_rotations) - true)), est


def test_scaling_recovers_true_factors_within_one_percent(subject):
    truth, human, markerset = subject
    static = synth.make_static_trial(human, markerset, seed=9, noise_m=0.001, soft_tissue=False)
    scaled = scale_subject(
        static.markers.trajectories,
        load_markerset("hamner2010"),
        ScaleOptions(mass_kg=truth.mass_kg, refine_iterations=6),
    )
    measured = {s: src for s, src in scaled.factors.sources.items() if src == "measured"}
    assert len(measured) >= 12
    for segment in measured:
        error = scaled.factors.factors[segment] / truth.factors[segment] - 1
        assert abs(error) < 0.01, (segment, error)
    assert scaled.fit_after.rms_m < 0.003
    assert (
        abs(sum(scaled.human.model.inertias[j].mass for j in range(1, 38)) - truth.mass_kg) < 1e-6
    )


def test_one_shot_ratios_carry_the_cross_segment_bias(subject):
    """OpenSim's single ratio: ASIS-knee pairs mix pelvis and thigh factors (1-2 % off)."""
    truth, human, markerset = subject
    static = synth.make_static_trial(human, markerset, seed=9, noise_m=0.0, soft_tissue=False)
    scaled = scale_subject(static.markers.trajectories, load_markerset("hamner2010"))
    errors = {s: scaled.factors.factors[s] / truth.factors[s] - 1 for s in ("r_thigh", "torso")}
    assert all(abs(e) < 0.03 for e in errors.values()), errors
    assert max(abs(e) for e in errors.values()) > 0.005, errors


def test_noise_free_trial_angles_within_a_tenth_of_a_degree(subject, motion):
    _, human, markerset = subject
    markers = synth.simulate_markers(
        human, markerset, motion, noise_m=0.0, soft_tissue=False, gaps=False, seed=1
    )
    problem = build_ik_problem(human, markerset)
    result = solve_trial(problem, markers, workers=1).result
    errors, _ = _angle_errors_deg(human, motion, result)
    assert np.isfinite(errors).all()
    assert errors.mean() < 0.1, errors.mean()


def test_two_mm_noise_table_joints_within_one_degree_keypoints_within_5mm(subject, motion):
    _, human, markerset = subject
    markers = synth.simulate_markers(
        human, markerset, motion, noise_m=0.002, soft_tissue=False, gaps=False, seed=2
    )
    problem = build_ik_problem(human, markerset)
    result = solve_trial(problem, markers, workers=1).result
    errors, est = _angle_errors_deg(human, motion, result)
    names = [k.name for k in human.definition.keypoints]
    for joint in TABLE:
        k = names.index(joint)
        hinge = human.definition.keypoints[k].hinge
        per_joint = errors[:, k, :1] if hinge else errors[:, k]
        assert per_joint.mean() < 1.0, (joint, per_joint.mean())
    true_kp = pose_outputs_from_q(human, motion).keypoints_lab_m
    mpjpe = np.linalg.norm(est.keypoints_lab_m - true_kp, axis=2).mean()
    assert mpjpe < 0.005, mpjpe
