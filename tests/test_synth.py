"""The synthetic roofing session: motion, subjects, markers, videos, truth files, session.toml."""

from __future__ import annotations

import json

import h5py
import numpy as np
import pinocchio as pin
import pytest

from roofing_pipeline import toml_compat as tomllib
from roofing_pipeline.cameras.io import read_rig
from roofing_pipeline.cameras.projection import in_image, project_points
from roofing_pipeline.cameras.video import VideoReader, probe_video
from roofing_pipeline.cli import main
from roofing_pipeline.ik.pose import pose_outputs_from_q
from roofing_pipeline.markers.io import read_markers
from roofing_pipeline.model.build import build_human_model
from roofing_pipeline.model.definition import load_model_definition
from roofing_pipeline.model.markerset_io import load_markerset
from roofing_pipeline.session.synth import (
    GAP_MARKERS,
    Roof,
    crouching_mask,
    generate_session,
    make_motion,
    make_static_trial,
    make_subject,
    simulate_marker_parts,
    simulate_markers,
    true_markerset,
    true_model,
)
from roofing_pipeline.session.synth.anthropometry import FACTOR_RANGE
from roofing_pipeline.session.synth.posing import contact_distances_m
from roofing_pipeline.session.synth.render import (
    COLOURS_BGR,
    render_frame,
    roof_background,
    skeleton_points_lab_m,
)

RATE_HZ = 100.0
DURATION_S = 4.0
LIMB_KEYPOINTS = ("r_knee", "r_ankle", "r_elbow", "r_wrist", "l_knee", "l_ankle", "l_elbow")


def _q_index(human, joint: str) -> int:
    return human.model.joints[human.joint_id(joint)].idx_q


def _angles_deg(human, q, joint: str) -> np.ndarray:
    return np.rad2deg(q[:, _q_index(human, joint)])


@pytest.fixture(scope="module")
def markerset():
    return load_markerset("hamner2010")


@pytest.fixture(scope="module")
def subject(markerset):
    return make_subject(3, "S1", markerset=markerset)


@pytest.fixture(scope="module")
def human(subject):
    return true_model(subject)


@pytest.fixture(scope="module")
def placed(subject, markerset):
    return true_markerset(subject, markerset)


@pytest.fixture(scope="module")
def q(human):
    return make_motion(human, duration_s=DURATION_S, rate_hz=RATE_HZ, seed=5, roof=Roof())


@pytest.fixture(scope="module")
def parts(human, placed, q):
    return simulate_marker_parts(human, placed, q, seed=11, rate_hz=RATE_HZ, subject="S1")


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    """Two subjects, one short trial each, with videos (the slowest fixture, ~5 s)."""
    return generate_session(tmp_path_factory.mktemp("synth"), n_subjects=2, duration_s=1.0)


# --- subjects -----------------------------------------------------------------------------


def test_subject_factors_mass_and_placement(subject, markerset):
    definition = load_model_definition()
    assert set(subject.factors) == set(definition.segments)
    assert all(FACTOR_RANGE[0] <= f <= FACTOR_RANGE[1] for f in subject.factors.values())
    assert subject.factors["r_thigh"] == subject.factors["l_thigh"]
    assert subject.factors["r_forearm"] == subject.factors["l_forearm"]
    assert 45.0 < subject.mass_kg < 120.0
    technical = {m.name for m in markerset.markers if not m.anatomical}
    assert set(subject.placement_offsets_m) == technical
    lengths = [np.linalg.norm(v) for v in subject.placement_offsets_m.values()]
    assert 0.0 < min(lengths) and max(lengths) <= 0.0100001
    assert make_subject(3, "S1", markerset=markerset) == subject
    assert make_subject(4, "S2", markerset=markerset).factors != subject.factors


# --- motion -------------------------------------------------------------------------------


def test_motion_is_deterministic_and_varies_with_the_seed(human, q):
    again = make_motion(human, duration_s=DURATION_S, rate_hz=RATE_HZ, seed=5, roof=Roof())
    other = make_motion(human, duration_s=DURATION_S, rate_hz=RATE_HZ, seed=6, roof=Roof())
    assert q.shape == (400, human.model.nq)
    np.testing.assert_array_equal(again, q)
    assert np.abs(other[:, 7:] - q[:, 7:]).max() > np.deg2rad(5.0)


def test_motion_within_limits_and_unit_quaternions(human, q):
    lower, upper = human.joint_limits_rad()
    assert np.all(q[:, 7:] >= lower) and np.all(q[:, 7:] <= upper)
    np.testing.assert_allclose(np.linalg.norm(q[:, 3:7], axis=1), 1.0, atol=1e-12)
    assert np.all(np.sum(q[1:, 3:7] * q[:-1, 3:7], axis=1) > 0.99)  # no sign flips


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_motion_reaches_the_large_ranges(human, seed):
    q = make_motion(human, duration_s=DURATION_S, rate_hz=RATE_HZ, seed=seed, roof=Roof())
    for side in ("right", "left"):
        assert _angles_deg(human, q, f"{side}_hip_Z").max() >= 95.0
        assert _angles_deg(human, q, f"{side}_knee_Z").max() >= 120.0
        assert _angles_deg(human, q, f"{side}_shoulder_Z").max() >= 110.0
    assert _angles_deg(human, q, "right_elbow_Z").max() >= 100.0
    trunk = _angles_deg(human, q, "middle_lumbar_Z") + _angles_deg(human, q, "middle_thoracic_Z")
    assert trunk.max() >= 45.0 and trunk.max() <= 75.0
    assert trunk.min() <= 30.0


def test_lumbar_equals_thoracic(human, q):
    for axis in ("Z", "X"):
        np.testing.assert_array_equal(
            _angles_deg(human, q, f"middle_lumbar_{axis}"),
            _angles_deg(human, q, f"middle_thoracic_{axis}"),
        )


def test_motion_is_smooth(human, q):
    # Accelerations stay human-sized; the hammering arm is allowed a brisk swing.
    acceleration = np.abs(np.diff(q, n=2, axis=0)) * RATE_HZ**2
    swing = ("right_shoulder", "right_elbow", "right_wrist", "right_clavicle")
    arm = [_q_index(human, j) for j in human.joint_names if j.startswith(swing)]
    others = sorted(set(range(7, human.model.nq)) - set(arm))
    assert acceleration[:, :3].max() < 20.0  # pelvis, m/s^2
    assert acceleration[:, others].max() < 100.0  # rad/s^2
    assert acceleration[:, arm].max() < 1000.0


def test_worker_kneels_and_crouches_on_the_roof(human, q):
    # Knees, toes or heels touch the roof within a couple of centimetres in every frame.
    lowest = contact_distances_m(human, q, roof=Roof()).min(axis=1)
    assert np.all(lowest > -0.02) and np.all(lowest < 0.025)
    crouching = crouching_mask(human, q)
    assert 0.1 < crouching.mean() < 0.7
    # The support passes from the knees (contact 0 of each leg) to the toes or heels (2, 3).
    support = set((contact_distances_m(human, q, roof=Roof()).argmin(axis=1) % 4).tolist())
    assert 0 in support and support & {2, 3}


# --- markers ------------------------------------------------------------------------------


def test_noise_free_markers_are_fk_of_the_true_model(human, placed, q):
    markers = simulate_markers(
        human, placed, q, noise_m=0.0, soft_tissue=False, gaps=False, seed=1, rate_hz=RATE_HZ
    )
    data = human.model.createData()
    for f in (0, 137, 399):
        pin.framesForwardKinematics(human.model, data, q[f])
        for k, marker in enumerate(placed.markers):
            frame = data.oMf[human.body_frame_id(marker.body)]
            expected = frame.act(np.asarray(marker.offset_m))
            np.testing.assert_allclose(markers.positions_m[f, k], expected, rtol=0, atol=1e-12)
    assert markers.labels == placed.names and markers.rate_hz == RATE_HZ


def test_placed_markers_are_scaled_and_offset(subject, markerset, placed):
    definition = load_model_definition()
    for name in ("R.Thigh.Front", "R.Knee.Lat", "Sternum"):
        nominal, true = markerset.marker(name), placed.marker(name)
        factor = subject.factors[definition.segment_of_body(nominal.body)]
        extra = subject.placement_offsets_m.get(name, (0.0, 0.0, 0.0))
        expected = np.asarray(nominal.offset_m) * factor + extra
        np.testing.assert_allclose(true.offset_m, expected, atol=1e-12)


def test_soft_tissue_is_larger_on_the_thigh_than_the_shank(human, placed, parts):
    segments = [human.definition.segment_of_body(m.body) for m in placed.markers]

    def rms_mm(segment: str) -> float:
        columns = [k for k, s in enumerate(segments) if s == segment]
        return 1000.0 * float(np.sqrt(np.mean(np.sum(parts.sta_m[:, columns] ** 2, axis=2))))

    assert 3.0 < rms_mm("r_thigh") < 12.0
    assert rms_mm("r_thigh") > 1.5 * rms_mm("r_shank")
    assert rms_mm("r_upper_arm") > 1.5 * rms_mm("r_forearm")
    # Slow: consecutive samples are strongly correlated (white noise would give ~0).
    sta = parts.sta_m.reshape(len(parts.sta_m), -1)
    lag1 = [np.corrcoef(sta[1:, k], sta[:-1, k])[0, 1] for k in range(sta.shape[1])]
    assert min(lag1) > 0.95


def test_noise_has_the_requested_spread(parts):
    assert np.std(parts.noise_m) == pytest.approx(0.001, rel=0.05)
    assert abs(np.mean(parts.noise_m)) < 5e-5


def test_gaps_only_while_crouching_and_only_in_front_markers(human, q, parts):
    gaps = parts.gap_mask
    assert gaps.any()
    crouching = crouching_mask(human, q)
    assert not gaps[~crouching].any()
    gapped = {parts.labels[k] for k in np.flatnonzero(gaps.any(axis=0))}
    assert gapped <= set(GAP_MARKERS)
    for k in np.flatnonzero(gaps.any(axis=0)):
        runs = np.diff(np.concatenate([[0], gaps[:, k].astype(int), [0]]))
        lengths = np.flatnonzero(runs == -1) - np.flatnonzero(runs == 1)
        assert lengths.min() >= 5  # 0.05 s at 100 Hz
    positions = parts.trajectories.positions_m
    np.testing.assert_array_equal(np.isnan(positions).any(axis=2), gaps)


def test_switches_turn_off_soft_tissue_and_gaps(human, placed, q):
    off = simulate_marker_parts(
        human, placed, q, soft_tissue=False, gaps=False, seed=11, rate_hz=RATE_HZ
    )
    assert not off.gap_mask.any() and not np.isnan(off.trajectories.positions_m).any()
    np.testing.assert_allclose(off.trajectories.positions_m, off.clean_m + off.noise_m)


def test_static_trial_stands_still_without_gaps(human, placed):
    static = make_static_trial(human, placed, seed=2, rate_hz=RATE_HZ, subject="S1")
    assert static.q.shape[0] == 200
    assert not np.isnan(static.markers.trajectories.positions_m).any()
    angles = np.abs(np.rad2deg(static.q[:, 7:]))
    assert angles.max() < 5.0
    heels = static.markers.clean_m[:, [placed.names.index(n) for n in ("R.Heel", "L.Heel")]]
    assert np.all(heels[..., 2] > 0.0) and np.all(heels[..., 2] < 0.08)
    assert np.ptp(static.q[:, :2], axis=0).max() < 0.02


# --- the generated session ----------------------------------------------------------------


def test_session_toml_parses_and_every_path_exists(session):
    path = session.session_toml
    data = tomllib.loads(path.read_text())
    assert data["session"] == {
        "name": "synthetic_roofing",
        "model": "human36",
        "markerset": "hamner2010",
    }
    assert data["split"] == {"train": ["S1"], "test": ["S2"]}
    assert [s["name"] for s in data["subjects"]] == ["S1", "S2"]
    for entry, record in zip(data["subjects"], session.subjects, strict=True):
        assert entry["mass_kg"] == record.truth.mass_kg
        assert (path.parent / entry["static"]).is_file()
        (trial,) = entry["trials"]
        for key in ("c3d", "calibration"):
            assert (path.parent / trial[key]).is_file()
        assert sorted(trial["videos"]) == ["cam_0", "cam_1", "cam_2"]
        assert all((path.parent / v).is_file() for v in trial["videos"].values())
        assert 0.05 <= trial["sync_offset_s"] <= 0.1 and trial["rate_ratio"] == 1.0
    assert all(p.is_file() for p in session.files())


def test_c3d_reads_back_the_simulated_markers(session, markerset):
    for record in session.subjects:
        (trial,) = record.trials
        markers = read_markers(trial.c3d)
        assert markers.metadata.subject == record.name
        assert markers.labels == markerset.names  # "S1:" prefix stripped
        assert markers.rate_hz == RATE_HZ
        expected = trial.markers.trajectories.positions_m
        np.testing.assert_array_equal(np.isnan(markers.positions_m), np.isnan(expected))
        np.testing.assert_allclose(markers.positions_m, expected, rtol=0, atol=1e-6)
        static = read_markers(record.static_c3d)
        assert static.n_frames == 200 and not np.isnan(static.positions_m).any()


def test_c3d_labels_carry_the_subject_prefix(session):
    import ezc3d

    labels = ezc3d.c3d(str(session.subjects[0].trials[0].c3d))["parameters"]["POINT"]["LABELS"]
    assert labels["value"][0] == "S1:R.ASIS"


def test_xcp_round_trip_gives_the_true_cameras(session):
    rig = read_rig(session.calibration)
    assert rig.names == ("cam_0", "cam_1", "cam_2")
    assert rig.allclose(session.rig, atol=1e-9)
    assert rig.allclose(read_rig(session.cameras_toml), atol=1e-9)
    for camera in rig:
        assert camera.image_size_px == (1280, 720)
        assert camera.distortion[0] < 0
        np.testing.assert_allclose(camera.distortion[2:], 0.0, atol=1e-12)
        distance = np.linalg.norm(camera.center_world_m[:2])
        assert 3.0 < distance < 4.3 and 1.5 < camera.center_world_m[2] < 2.6


def test_truth_files_match_the_generator(session):
    record = session.subjects[0]
    truth = json.loads(record.truth_json.read_text())
    assert truth["factors"] == record.truth.factors and truth["mass_kg"] == record.truth.mass_kg
    assert set(truth["placement_offsets_m"]) == set(record.truth.placement_offsets_m)
    human = build_human_model(urdf_path=record.urdf)
    (trial,) = record.trials
    with h5py.File(trial.truth_h5) as f:
        q = f["q"][()]
        np.testing.assert_array_equal(q, trial.q)
        pose = pose_outputs_from_q(human, q)
        np.testing.assert_allclose(f["keypoints_lab_m"][()], pose.keypoints_lab_m, atol=1e-12)
        assert f["rotations/zxy_deg"].shape == (len(q), 14, 3)
        assert f["rotations/quat_wxyz"].shape == (len(q), 14, 4)
        assert f["rotations/matrix"].shape == (len(q), 14, 3, 3)
        assert f["coordinates"].shape[1] == len(f["coordinate_names"])
        assert f["keypoint_names"].asstr()[()].tolist()[0] == "pelvis"
        np.testing.assert_array_equal(f["markers/true_m"][()], trial.markers.clean_m)
        np.testing.assert_allclose(f["time_s"][()], np.arange(len(q)) / RATE_HZ)
        assert f["video"].attrs["sync_offset_s"] == trial.sync_offset_s
    with h5py.File(record.static_truth_h5) as f:
        np.testing.assert_array_equal(f["q"][()], record.static_q)


def test_video_frames_follow_the_sync(session):
    trial = session.subjects[0].trials[0]
    first = round(trial.sync_offset_s * RATE_HZ)
    with h5py.File(trial.truth_h5) as f:
        index = f["video/mocap_index"][()]
        pixels = f["video/cam_1/keypoints_px"][()]
    np.testing.assert_array_equal(index, first + np.arange(len(trial.q) - first))
    for camera in session.rig:
        info = probe_video(trial.videos[camera.name], count_frames=True)
        assert info.frame_count == len(index) and info.image_size_px == (1280, 720)
        assert info.fps == pytest.approx(RATE_HZ)
    assert in_image(session.rig["cam_1"], pixels.reshape(-1, 2), margin_px=20).all()


def _nearest_colour(pixel: np.ndarray) -> str:
    return min(COLOURS_BGR, key=lambda n: np.abs(np.asarray(COLOURS_BGR[n]) - pixel).sum())


def test_keypoints_land_on_their_segment_colour(session):
    record = session.subjects[0]
    human = build_human_model(urdf_path=record.urdf)
    trial = record.trials[0]
    names = [k.name for k in human.definition.keypoints]
    video_frame = 40
    sample = round(trial.sync_offset_s * RATE_HZ) + video_frame
    points = skeleton_points_lab_m(human, trial.q[sample : sample + 1])[0]
    hits = total = decoded_hits = 0
    for camera in session.rig:
        frame = render_frame(camera, roof_background(camera, session.roof), points)
        with VideoReader(trial.videos[camera.name]) as reader:
            decoded = reader.read(video_frame)
        assert np.abs(decoded.astype(int) - frame.astype(int)).mean() < 4.0
        px = project_points(camera, points[: len(names)]).points_px
        for name in LIMB_KEYPOINTS:
            u, v = np.round(px[names.index(name)]).astype(int)
            colour = _nearest_colour(frame[v, u])
            assert colour in ("right", "left", "trunk", "head")  # on the body, never background
            expected = "right" if name.startswith("r_") else "left"
            hits += colour == expected
            decoded_hits += _nearest_colour(decoded[v, u]) == expected
            total += 1
    # A limb hidden behind another in one view shows the colour of the one in front.
    assert hits >= 0.75 * total and decoded_hits >= 0.6 * total


def test_generation_is_deterministic(tmp_path):
    a = generate_session(tmp_path / "a", n_subjects=1, duration_s=1.0, seed=7, video=False)
    b = generate_session(tmp_path / "b", n_subjects=1, duration_s=1.0, seed=7, video=False)
    c = generate_session(tmp_path / "c", n_subjects=1, duration_s=1.0, seed=8, video=False)
    ma, mb = read_markers(a.trials[0].c3d), read_markers(b.trials[0].c3d)
    np.testing.assert_array_equal(ma.positions_m, mb.positions_m)
    assert a.subjects[0].truth == b.subjects[0].truth
    assert a.subjects[0].truth.factors != c.subjects[0].truth.factors
    assert a.session_toml.read_text() == b.session_toml.read_text()
    data = tomllib.loads(a.session_toml.read_text())
    assert data["split"] == {"train": ["S1"], "test": []}
    assert "videos" not in data["subjects"][0]["trials"][0]


def test_subjects_generated_in_two_processes_give_the_same_files(tmp_path):
    kw = {"n_subjects": 2, "duration_s": 1.0, "seed": 5, "video": False}
    one = generate_session(tmp_path / "one", workers=1, **kw)
    two = generate_session(tmp_path / "two", workers=2, **kw)
    files = sorted(p.relative_to(one.out_dir) for p in one.out_dir.rglob("*") if p.is_file())
    assert len(files) > 10
    assert files == sorted(
        p.relative_to(two.out_dir) for p in two.out_dir.rglob("*") if p.is_file()
    )
    for name in files:
        if name.suffix in (".toml", ".json", ".urdf"):  # they may name their own folder
            text = (two.out_dir / name).read_text().replace(str(two.out_dir), str(one.out_dir))
            assert text == (one.out_dir / name).read_text(), name
        elif name.suffix == ".c3d":
            assert (one.out_dir / name).read_bytes() == (two.out_dir / name).read_bytes(), name
    assert [s.truth for s in one.subjects] == [s.truth for s in two.subjects]
    for a, b in zip(one.trials, two.trials, strict=True):
        np.testing.assert_array_equal(a.q, b.q)


def test_cli_writes_a_session(tmp_path, capsys):
    out = tmp_path / "cli"
    code = main(["synth", "-o", str(out), "--subjects", "1", "--duration-s", "1", "--no-video",
                 "--noise-mm", "0.5", "--no-gaps", "--seed", "3"])  # fmt: skip
    assert code == 0
    printed = capsys.readouterr().out
    assert f"wrote {out / 'session.toml'}" in printed
    markers = read_markers(out / "S1" / "shingles_01.c3d")
    assert not np.isnan(markers.positions_m).any()
