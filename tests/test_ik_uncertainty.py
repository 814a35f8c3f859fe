"""Per-frame uncertainty (ik.uncertainty*): the estimator against analytic covariances, the
prior of what no marker determines, the weights' effect, and ik.h5's uncertainty/ fields.
Its calibration against OpenSim-made truth: scripts/calibrate_uncertainty.py."""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest
from ik_trials import small_trial

from roofing_pipeline.ik.trial import solve_trial, trial_arrays
from roofing_pipeline.ik.uncertainty import AnchorInputs, covariances
from roofing_pipeline.ik.uncertainty_jacobians import uncertainty_maker
from roofing_pipeline.ik.uncertainty_trial import (
    NoiseLevels,
    TrialUncertainty,
    estimate_noise,
    frame_uncertainty,
    weighted_anchors,
)


def _pendulum(theta: float, lengths, weights, *, filled=None, prior=(1e-7, 0.5), L=1.0):
    """AnchorInputs of a planar one-joint toy: x = [theta], markers at `lengths` (m) along a
    link at angle theta, one pull row sqrt(p) (theta - target) with prior sd; the keypoint at
    L (its Jacobian L (-sin, cos, 0)); the rotation's Jacobian e_z; the coordinate itself."""
    t = np.array([-np.sin(theta), np.cos(theta), 0.0])
    w = np.asarray(weights, float)
    rows = [np.sqrt(wi) * li * t for li, wi in zip(lengths, w, strict=True)]
    p, sd_p = prior
    J = np.concatenate([*rows, [np.sqrt(p)]]).reshape(1, -1, 1)
    M = len(lengths)
    filled = np.zeros((1, M), bool) if filled is None else np.array([filled])
    outputs = (L * t.reshape(1, 3, 1), np.array([[[0.0], [0.0], [1.0]]]), np.ones((1, 1, 1)))
    return AnchorInputs(
        J=J, sqrt_w=np.sqrt(w)[None], filled=filled, prior_var=np.array([[p * sd_p**2]]),
        free=np.ones((1, 1), bool), errors_m=np.zeros((1, M)), outputs=outputs,
    )  # fmt: skip


def test_one_joint_toy_equals_the_analytic_sandwich():
    lengths, weights, theta, sigma = [0.3, 0.5, 0.8], [1.0, 4.0, 10.0], 0.7, 0.002
    p, sd_p = 1e-3, 0.5
    (kp, rot, coords), _ = covariances(
        _pendulum(theta, lengths, weights, prior=(p, sd_p)), noise=np.zeros(1, bool)
    )
    l, w = np.array(lengths), np.array(weights)
    H = np.sum(w * l**2) + p
    var_unit = np.sum(w**2 * l**2) / H**2  # per m^2 of marker noise (the tangent axis only)
    var_prior = p**2 * sd_p**2 / H**2
    np.testing.assert_allclose(coords[0, 0, 0], var_unit, rtol=1e-12)
    np.testing.assert_allclose(coords[0, 2, 0], var_prior, rtol=1e-12)
    t = np.array([-np.sin(theta), np.cos(theta), 0.0])
    total = sigma**2 * kp[0, 0, 0] + kp[0, 2, 0]
    np.testing.assert_allclose(total, (sigma**2 * var_unit + var_prior) * np.outer(t, t),
                               rtol=1e-12, atol=1e-20)  # fmt: skip
    np.testing.assert_allclose(rot[0, 0, 0][2, 2], var_unit, rtol=1e-12)  # about z, rad^2


def test_a_coordinate_no_marker_moves_takes_its_range_not_the_pull():
    """With no marker (weights 0) the 1e-7 pull is all there is: the sd is the prior's."""
    (_, _, coords), _ = covariances(
        _pendulum(0.3, [0.5], [0.0], prior=(1e-7, 0.9)), noise=np.zeros(1, bool)
    )
    assert coords[0, 0, 0] == 0.0  # no marker noise reaches it
    np.testing.assert_allclose(np.sqrt(coords[0, 2, 0]), 0.9, rtol=1e-9)


def test_a_doubled_weight_on_a_precise_marker_shrinks_its_coordinate_only():
    """Weights as the inverse of the noise (a marker twice as precise, weighed twice): the
    coordinate it determines shrinks by sqrt(2). With the noise unchanged, doubling the
    weight of a coordinate's only marker changes nothing: the weights are not variances."""

    def sd(weights, filled, sigmas):
        (_, _, coords), _ = covariances(
            _pendulum(0.4, [0.5, 0.6], weights, filled=filled), noise=np.zeros(1, bool)
        )
        return np.sqrt(coords[0, 0, 0] * sigmas[0] ** 2 + coords[0, 1, 0] * sigmas[1] ** 2)

    sigma = 0.002
    base = sd([1.0, 1.0], [False, True], (sigma, sigma))
    precise = sd([1.0, 2.0], [False, True], (sigma, sigma / np.sqrt(2)))
    assert precise < base
    # one marker alone: sd = sigma / lever arm, whatever its weight
    one = [sd([w, 0.0], [False, True], (sigma, sigma)) for w in (1.0, 2.0)]
    np.testing.assert_allclose(one, [sigma / 0.5] * 2, rtol=1e-6)


@pytest.fixture(scope="module")
def small():
    """small_trial with the hands' markers weighing 0: the wrists are determined by none."""
    import dataclasses

    from roofing_pipeline.model.build import build_human_model

    problem, markers = small_trial(frames=60, chunk_frames=60)
    hands = np.array(["hand" in s for s in problem.marker_segments])
    assert hands.any()
    problem = dataclasses.replace(problem, weights=np.where(hands, 0.0, problem.weights))
    human = build_human_model()
    solution = solve_trial(problem, markers, workers=1).result
    _, sqrt_w, filled = trial_arrays(problem, markers)
    return human, problem, solution, sqrt_w, filled


def _bars(human, problem, solution, sqrt_w, filled):
    maker = uncertainty_maker(human, problem)
    chunk = maker(solution, sqrt_w, filled, start=0)
    trial = TrialUncertainty(len(sqrt_w))
    trial.add(0, chunk, np.isfinite(solution.coordinates[:, 0]))
    return maker, chunk, trial


def test_undetermined_coordinates_come_out_large(small):
    from roofing_pipeline.ik.problem import undetermined_coordinates

    human, problem, solution, sqrt_w, filled = small
    names = tuple(c.name for c in human.free_coordinates)
    undetermined = undetermined_coordinates(problem, names)
    assert any("wrist" in n for n in undetermined), undetermined
    _, _, trial = _bars(human, problem, solution, sqrt_w, filled)
    levels = NoiseLevels(np.array([0.003, 0.003]), np.array([0.003, 0.003]), np.array([1, 1]))
    frames = np.arange(len(sqrt_w))
    K, C = trial.parts[0].keypoints.shape[2], trial.parts[0].coordinates.shape[2]
    weighted = weighted_anchors(trial.parts, levels, n_keypoints=K, n_coordinates=C)
    bars = frame_uncertainty(frames, weighted, trial.solved, np.zeros((len(frames), K, 3)),
                             np.zeros(K, bool))  # fmt: skip
    columns = human.root.names + tuple(c.name for c in human.coordinates)
    sd_deg = np.rad2deg(np.nanmedian(bars.coordinates_sd, axis=0))
    for name in undetermined:
        assert sd_deg[columns.index(name)] > 10.0, (name, sd_deg[columns.index(name)])
    hips = [columns.index(n) for n in columns if "hip" in n.lower()]
    assert hips and np.all(sd_deg[hips] < 2.0), sd_deg[hips]


def test_noise_estimate_recovers_the_trials_noise(small):
    """small_trial's markers carry 3 mm of noise per axis: the leverage-corrected residuals
    say so (the raw residual RMS is below it)."""
    human, problem, solution, sqrt_w, filled = small
    _, _, trial = _bars(human, problem, solution, sqrt_w, filled)
    levels = estimate_noise(trial.noise, floor_m=1e-4)
    assert 0.0027 < levels.sd_m[0] < 0.0033, levels
    raw = np.sqrt(np.nanmean(solution.marker_errors_m**2) / 3)
    assert raw < levels.sd_m[0]


def test_ik_h5_uncertainty_fields(tmp_path, real_data):
    import subprocess
    import sys
    from pathlib import Path

    cli = str(Path(sys.executable).with_name("roofing-pipeline"))
    subject, out = tmp_path / "subject", tmp_path / "trial"
    pycgm = real_data / "pycgm"
    subprocess.run([cli, "scale", str(pycgm / "Static_trial.c3d"), "--model", "human36",
                    "--markerset", "plug_in_gait", "-o", str(subject)], check=True,
                   capture_output=True)  # fmt: skip
    subprocess.run([cli, "ik", str(pycgm / "Movement_trial.c3d"), "--subject", str(subject),
                    "-o", str(out), "--no-progress", "--uncertainty"], check=True,
                   capture_output=True)  # fmt: skip
    with h5py.File(out / "ik.h5") as h5:
        F, K, C = h5["keypoints_lab_m"].shape[0], h5["keypoints_lab_m"].shape[1], h5[
            "coordinates"].shape[1]  # fmt: skip
        g = h5["uncertainty"]
        shapes = {"coordinates_sd": (F, C), "keypoints_cov_m2": (F, K, 3, 3),
                  "keypoints_sd_m": (F, K, 3), "rotations_zxy_sd_deg": (F, K, 3),
                  "rotations_angle_sd_deg": (F, K)}  # fmt: skip
        for name, shape in shapes.items():
            assert g[name].shape == shape, name
        assert g["keypoints_cov_m2"].attrs["units"] == "m^2"
        assert g["keypoints_sd_m"].attrs["units"] == "m"
        assert g["rotations_zxy_sd_deg"].attrs["units"] == "deg"
        assert list(g["coordinates_sd"].attrs["units"]) == list(h5["coordinates"].attrs["units"])
        cov, sd = g["keypoints_cov_m2"][:], g["keypoints_sd_m"][:]
        np.testing.assert_allclose(np.sqrt(np.diagonal(cov, axis1=-2, axis2=-1)), sd, rtol=1e-5)
        assert np.all(np.linalg.eigvalsh(cov.astype(float)) > -1e-12)
        hinge = h5["hinge"][:]
        assert np.all(g["rotations_zxy_sd_deg"][:, hinge, 1:] == 0)
        levels = json.loads(g.attrs["noise_levels"])
        assert levels["measured"]["sd_m"] >= g.attrs["noise_floor_m"]
        assert "sandwich" in g.attrs["noise_model"]
        # real markers on a model that does not fit them to a few mm: a noise of mm, not um
        assert 0.002 < levels["measured"]["sd_m"] < 0.05
    report = json.loads((out / "ik_report.json").read_text())
    assert report["uncertainty_noise_levels"]["measured"]["samples"] > 0
    assert 0 < report["uncertainty_seconds"] < report["solve_seconds"]


def test_the_c_kernel_gives_what_the_numpy_path_gives(small):
    """uncertainty_kernel.c against ik.uncertainty.covariances on the same anchors: measured
    and gap-filled samples, coordinates on a bound (a bound put through one coordinate's
    path, so that it is held in about half of the frames) and the noise sums."""
    import dataclasses

    human, problem, solution, sqrt_w, filled = small
    j = int(np.argmax(np.ptp(solution.coordinates, axis=0)))
    lower = problem.lower.copy()
    lower[j] = np.median(solution.coordinates[:, j])
    problem = dataclasses.replace(problem, lower=lower)
    filled = filled.copy()
    filled[10:30, :4] = sqrt_w[10:30, :4] > 0  # pretend four markers were gap-filled there
    maker = dataclasses.replace(uncertainty_maker(human, problem), stride=4)
    assert maker.shape is not None  # compiled here: the kernel's path
    held = maker._held(solution.coordinates)
    assert 0 < held[:, j].sum() < len(held)
    fast = maker(solution, sqrt_w, filled, start=0)
    slow = dataclasses.replace(maker, shape=None)(solution, sqrt_w, filled, start=0)
    np.testing.assert_array_equal(fast.anchors.frames, slow.anchors.frames)
    for name in ("keypoints", "rotations", "coordinates"):
        a, b = getattr(fast.anchors, name), getattr(slow.anchors, name)
        for g in range(3):
            scale = np.abs(b[:, g]).max()
            assert scale > 0, (name, g)
            np.testing.assert_allclose(a[:, g], b[:, g], rtol=1e-7, atol=1e-9 * scale)
    for name in ("residual_m2", "design", "prior", "samples"):
        np.testing.assert_allclose(getattr(fast.noise, name), getattr(slow.noise, name),
                                   rtol=1e-9, atol=1e-15)  # fmt: skip
    assert fast.noise.samples[0, 1] > 0  # the filled class had samples


def test_the_c_anchor_rule_is_the_python_one():
    """uncertainty_kernel.c's unc_pattern (settled, runs) and unc_anchors (choose_anchors)
    against the Python rules: a gap, a fill, an unsolved spell, flickers onto a bound."""
    from pathlib import Path

    from roofing_pipeline.ik.c_build import default_cache_dir
    from roofing_pipeline.ik.uncertainty_chunk import choose_anchors, runs, settled
    from roofing_pipeline.ik.uncertainty_native import (
        kernel_library,
        native_anchors,
        native_pattern,
    )
    from roofing_pipeline.rotations import exp_so3

    rng = np.random.default_rng(3)
    F, n, M = 400, 5, 4
    x = np.cumsum(rng.normal(scale=0.05, size=(F, n)), axis=0)
    x[150:160] = np.nan  # an unsolved spell
    R = np.array([exp_so3(np.array([0.0, 0.0, 0.01 * f])) for f in range(F)])
    sqrt_w = np.ones((F, M))
    sqrt_w[200:230, 1] = 0.0
    filled = np.zeros((F, M), bool)
    filled[300:310, 2] = True
    held = np.zeros((F, n), bool)
    held[50:90, 0] = True
    held[:3, 1] = held[120:122, 1] = held[130:170, 1] = held[140:141, 1] = True  # flickers
    held[::3, 2] = True  # runs of 1 and 2 frames only: no long run, kept as it is
    held[250:255, 3] = True  # exactly 5 frames: long for settle=5
    lib = kernel_library(Path(default_cache_dir()))
    solved = np.isfinite(x[:, 0])
    for settle in (1, 5, 24):
        ours, flags = native_pattern(lib, sqrt_w, filled, held, solved, settle=settle)
        theirs = settled(held, frames=settle)
        np.testing.assert_array_equal(ours, theirs)
        np.testing.assert_array_equal(flags[:, 0], solved)
        np.testing.assert_array_equal(flags[:, 1], runs(x, R, sqrt_w, filled, theirs)[1])
    assert not np.array_equal(settled(held, frames=5), held)  # the flickers were settled
    for stride, deg in ((24, 20.0), (1, 0.0), (1000, 5.0)):
        rad = np.deg2rad(deg)
        _, flags = native_pattern(lib, sqrt_w, filled, held, solved, settle=5)
        theirs = settled(held, frames=5)
        python = choose_anchors(x, R, sqrt_w, filled, theirs, stride=stride, anchor_rad=rad)
        native = native_anchors(lib, x, R, flags, stride=stride, anchor_rad=rad)
        np.testing.assert_array_equal(native, python)


def test_a_coordinate_flickering_on_its_bound_keeps_one_state():
    """settled: spells on (or off) a bound shorter than `frames` take the state before them;
    long ones stay; frames=1 keeps every change."""
    from roofing_pipeline.ik.uncertainty_chunk import settled

    h = np.zeros((60, 2), bool)
    h[10:13, 0] = True  # a 3-frame flicker onto the bound: dropped
    h[20:50, 0] = True  # a long hold
    h[30:32, 0] = False  # a 2-frame flicker off it: dropped
    h[:4, 1] = True  # a short first run takes the first long run's state (off)
    out = settled(h, frames=5)
    expected = np.zeros((60, 2), bool)
    expected[20:50, 0] = True
    np.testing.assert_array_equal(out, expected)
    np.testing.assert_array_equal(settled(h, frames=1), h)


def test_every_frames_error_bars_in_c_are_numpys(small):
    """frame_uncertainty's C path (float32) against its NumPy path: interpolation, the
    Euler rates, hinges, NaN for frames not solved."""
    human, problem, solution, sqrt_w, filled = small
    maker, _, trial = _bars(human, problem, solution, sqrt_w, filled)
    solved = trial.solved.copy()
    solved[5:8] = False
    levels = NoiseLevels(np.array([0.002, 0.004]), np.array([0.002, 0.004]), np.array([1, 1]))
    K, C = trial.parts[0].keypoints.shape[2], trial.parts[0].coordinates.shape[2]
    weighted = weighted_anchors(trial.parts, levels, n_keypoints=K, n_coordinates=C)
    frames = np.arange(len(sqrt_w))
    zxy = np.random.default_rng(2).uniform(-80.0, 80.0, (len(frames), K, 3))
    zxy[3, 2] = np.nan
    hinge = np.arange(K) % 3 == 0
    args = (frames, weighted, solved, zxy, hinge)
    fast = frame_uncertainty(*args, library=maker.library())
    slow = frame_uncertainty(*args)
    for name in ("keypoints_cov_m2", "keypoints_sd_m", "rotations_zxy_sd_deg",
                 "rotations_angle_sd_deg", "coordinates_sd"):  # fmt: skip
        a, b = getattr(fast, name), getattr(slow, name)
        assert a.dtype == np.float32 and a.shape == b.shape, name
        np.testing.assert_array_equal(np.isnan(a), np.isnan(b), name)
        assert np.isnan(a[5]).all() and np.isfinite(a[10]).all(), name
        np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-6 * np.nanmax(np.abs(b)), err_msg=name)


def test_the_noise_sample_keeps_32_anchors_of_a_trial_whatever_its_chunks(small):
    """1 anchor in 8 lends its residuals, 1 in fewer where the trial would have fewer than
    NOISE_ANCHORS: each chunk its share by frames (a parallel run's 250-frame chunks of a
    long trial stay at 1 in 8)."""
    import dataclasses

    from roofing_pipeline.ik.uncertainty_chunk import NOISE_ANCHORS, NOISE_EVERY

    human, problem, _, _, _ = small
    maker = uncertainty_maker(human, problem)
    assert maker._noise_step(60, 1200) == 1  # a whole short trial: all 60
    assert maker._noise_step(300, 6000) == NOISE_EVERY
    long = dataclasses.replace(maker, trial_frames=6000)
    assert long._noise_step(18, 250) == NOISE_EVERY  # its share: 2 of 18
    assert long._noise_step(272, 4000) == NOISE_EVERY
    short = dataclasses.replace(maker, trial_frames=1200)
    sampled = sum(-(-a // short._noise_step(a, f)) for a, f in ((50, 1000), (10, 200)))
    assert sampled >= NOISE_ANCHORS  # two chunks of one short trial: still 32 at least


def test_weighted_anchors_skip_a_batch_without_anchors(small):
    """A batch none of whose frames was solved has no anchors: the others' weighted
    values are what they are without it (and in frame order)."""
    from roofing_pipeline.ik.uncertainty import AnchorCovariances

    human, problem, solution, sqrt_w, filled = small
    _, chunk, _ = _bars(human, problem, solution, sqrt_w, filled)
    part = chunk.anchors
    K, C = part.keypoints.shape[2], part.coordinates.shape[2]
    empty = AnchorCovariances(np.zeros(0, int), part.keypoints[:0], part.rotations[:0],
                              part.coordinates[:0])  # fmt: skip
    later = AnchorCovariances(part.frames + 1000, part.keypoints, part.rotations,
                              part.coordinates)  # fmt: skip
    levels = NoiseLevels(np.array([0.002, 0.004]), np.array([0.002, 0.004]), np.array([1, 1]))
    alone = weighted_anchors([part], levels, n_keypoints=K, n_coordinates=C)
    joined = weighted_anchors([part, empty, later], levels, n_keypoints=K, n_coordinates=C)
    A = len(part.frames)
    np.testing.assert_array_equal(joined.frames, np.concatenate([part.frames, later.frames]))
    np.testing.assert_array_equal(joined.values[:A], alone.values)
    np.testing.assert_array_equal(joined.values[A:], alone.values)


def test_error_bars_of_a_trial_solved_in_parallel_are_those_of_one_process(tmp_path, real_data):
    """`ik --uncertainty` on worker processes (the pycgm movement in 4 chunks of 100 frames,
    which the workers make outputs of and this process joins by batches) writes the error
    bars one process writes, to their anchors' interpolation (a chunk's ends are anchors of
    its own: 37 against 20 here; median 1 %, 99th percentile 9 %), and counts their time."""
    import subprocess
    import sys
    from pathlib import Path

    cli = str(Path(sys.executable).with_name("roofing-pipeline"))
    subject = tmp_path / "subject"
    pycgm = real_data / "pycgm"
    subprocess.run([cli, "scale", str(pycgm / "Static_trial.c3d"), "--markerset",
                    "plug_in_gait", "-o", str(subject)],
                   check=True, capture_output=True)  # fmt: skip
    bars = {}
    for workers in (1, 2):
        config = tmp_path / f"w{workers}.toml"
        config.write_text(f"[settings.ik]\nworkers = {workers}\nuncertainty = true\n"
                          "chunk_frames = 100\nmin_parallel_frames = 0\n")  # fmt: skip
        out = tmp_path / f"trial{workers}"
        done = subprocess.run([cli, "ik", str(pycgm / "Movement_trial.c3d"), "--subject",
                               str(subject), "-o", str(out), "--no-progress", "--config",
                               str(config)], capture_output=True, text=True)  # fmt: skip
        assert done.returncode == 0, done.stderr
        report = json.loads((out / "ik_report.json").read_text())
        assert report["uncertainty_seconds"] > 0
        with h5py.File(out / "ik.h5") as h5:
            bars[workers] = h5["uncertainty/keypoints_sd_m"][:].astype(float)
        assert len(report["chunks_by_workers"]) == (0 if workers == 1 else 1), report
    assert report["chunks_by_workers"][0] > 0  # the worker solved chunks, made their bars
    assert np.isfinite(bars[2]).all()
    relative = np.abs(bars[2] - bars[1]) / bars[1]
    assert np.median(relative) < 0.03 and np.percentile(relative, 99) < 0.15, relative.max()
