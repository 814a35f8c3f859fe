"""to-kinematicnet's undistorted frames and check-kinematicnet, on a wide-angle synthetic rig
(k1 = -0.3, the subject off the image centre) and on exports with planted faults."""

from __future__ import annotations

import cv2
import h5py
import numpy as np
import pytest

from roofing_pipeline.cameras.projection import project_points
from roofing_pipeline.cameras.synthetic import ring_rig
from roofing_pipeline.cli import main
from roofing_pipeline.config.export import ExportSettings, KinematicNetCheckSettings
from roofing_pipeline.dataset import synthetic as synthetic_trials
from roofing_pipeline.dataset.export import export_session_dataset
from roofing_pipeline.dataset.kinematicnet import to_kinematicnet
from roofing_pipeline.dataset.kinematicnet_check import check_kinematicnet
from roofing_pipeline.dataset.kinematicnet_views import pinhole, recording_cameras
from roofing_pipeline.dataset.synthetic import COLOURS_BGR, TrialSpec, synthetic_session

K1 = -0.3
SIZE = (640, 360)
WRISTS = (10, 13)
# These exports hold 12 video frames per subject, fewer than the configs' batch of 32.
SMALL_BATCHES = KinematicNetCheckSettings(batch_size=8)
_standing = synthetic_trials.keypoints_at


def _crouched(time_s, *, seed):
    """The synthetic figure lowered to 80 % of its height above the ankles (a crouch): its
    shoulders then lie inside the +-1250 mm cuboid around the left ankle."""
    points = _standing(time_s, seed=seed)
    points[..., 2] = 0.08 + 0.8 * (points[..., 2] - 0.08)
    return points


def _hands_overhead(time_s, *, seed):
    points = _crouched(time_s, seed=seed)
    up = np.asarray(time_s) < 0.12  # the first half: wrists ~1.9 m above the ankles
    points[np.ix_(up, WRISTS, [2])] += 1.0
    points[np.ix_(up, (9, 12), [2])] += 0.5
    return points


def _export(folder, pose, *, subjects=("S04", "S05")):
    rig = ring_rig(
        3, image_size_px=SIZE, f_px=300, radius_m=2.5, target_world_m=(0.6, 0.6, 0.5),
        distortion=(K1, 0.0, 0.0, 0.0, 0.0),
    )  # fmt: skip
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(synthetic_trials, "keypoints_at", pose)
        session, made = synthetic_session(
            folder, rig, subjects=subjects, trials=("T1",), spec=TrialSpec(n_mocap_samples=24),
            settings=ExportSettings(bbox_margin_px=10),
            split={"train": subjects[:1], "test": subjects[1:]},
        )  # fmt: skip
        out = folder / "ds.h5"
        export_session_dataset(session, {k: t.folder for k, t in made.items()}, out, progress=False)
    return out, made


@pytest.fixture(scope="module")
def lens(tmp_path_factory):
    folder = tmp_path_factory.mktemp("lens")
    dataset, made = _export(folder, _crouched)
    summary = to_kinematicnet(dataset, folder / "kn", progress=False)
    with pytest.warns(UserWarning, match=r"lens distortion \(largest coefficient 0\.3, up to"):
        to_kinematicnet(dataset, folder / "raw", undistort=False, progress=False)
    load = lambda name: np.load(folder / name / "annotations.npy", allow_pickle=True).item()  # noqa: E731
    return dataset, made, folder, summary, load("kn"), load("raw")


def test_undistorted_cameras_keep_k_and_write_no_distortion(lens):
    dataset, _, _, summary, labels, raw = lens
    assert summary.undistorted and labels["conversion"]["undistorted"]
    with h5py.File(dataset) as h5:
        K = h5["recordings/cameras/K_px"][0]
        np.testing.assert_allclose(labels["cameras"][0]["K"], K, rtol=1e-6)
        assert np.all(labels["cameras"]["dist"][:2] == 0.0)  # then placeholders: NaN
        np.testing.assert_allclose(raw["cameras"][0]["dist"][:, 0], K1, rtol=1e-6)
        stored = h5["samples/bbox_tlbr_px"][()]
    np.testing.assert_array_equal(raw["table"]["bbox_by_camera_tlbr"], stored)
    # Boxes moved to the pinhole projection: by several pixels where the lens bends most.
    assert np.abs(labels["table"]["bbox_by_camera_tlbr"].astype(int) - stored).max() >= 3


def test_boxes_hold_the_pinhole_projection_with_the_export_margin(lens):
    dataset, _, _, _, labels, _ = lens
    with h5py.File(dataset) as h5:
        cameras = recording_cameras(h5, 1)
    rows = labels["table"][labels["table"]["subject_idx"] == 1]
    lab_m = (rows["keypoints"] + labels["conversion"]["origin_lab_mm"]) / 1000
    for c, camera in enumerate(cameras):
        px = project_points(pinhole(camera), lab_m.reshape(-1, 3)).points_px
        px = px.reshape(len(rows), 14, 2)
        _, left, bottom, _ = np.moveaxis(rows["bbox_by_camera_tlbr"][:, c], -1, 0)
        # box_tlbr: [min - margin, max + margin] grown to whole pixels (margin 10 px).
        assert np.all(left == np.floor(px[..., 0].min(1) - 10 + 0.5))
        assert np.all(bottom == np.ceil(px[..., 1].max(1) + 10 + 0.5))


def _frame(made, camera, index):
    capture = cv2.VideoCapture(str(made[("S04", "T1")].videos[camera]))
    for _ in range(index + 1):
        frame = capture.read()[1]
    capture.release()
    return frame


def test_frames_are_remapped_to_the_pinhole_image(lens):
    dataset, made, folder, _, labels, _ = lens
    with h5py.File(dataset) as h5:
        camera = recording_cameras(h5, 0)[1]  # cam_2: the strongest bend at the keypoints
    row = labels["table"][labels["table"]["subject_idx"] == 0][4]
    name = f"S04/T1/cam_2/{row['frame_idx']}.jpg"
    ours = cv2.imread(str(folder / "kn" / "images" / name)).astype(int)
    recorded = _frame(made, "cam_2", int(row["frame_idx"]))
    opencv = cv2.undistort(recorded, camera.K_px, camera.distortion)  # an independent path
    assert np.abs(ours[8:-8, 8:-8] - opencv[8:-8, 8:-8]).mean() < 2.0
    # Each keypoint's disc is where the pinhole camera puts it: the wrist bent most by the
    # lens (> 5 px, the disc radius) has its colour there, and the recorded frame does not.
    points = (row["keypoints"] + labels["conversion"]["origin_lab_mm"]) / 1000
    ideal = project_points(pinhole(camera), points).points_px
    bent = project_points(camera, points).points_px
    k = max(WRISTS, key=lambda j: np.linalg.norm(ideal[j] - bent[j]))
    assert np.linalg.norm(ideal[k] - bent[k]) > 5.5
    raw = cv2.imread(str(folder / "raw" / "images" / name)).astype(int)
    # Within 2 px of the pinhole pixel (the lens stretches the disc's outer side; measured
    # 1.3 px), as cv2.undistort's frame, and far from where the recorded frame has it.
    centre = _disc_centre(ours, ideal[k], k)
    assert np.linalg.norm(centre - ideal[k]) < 2.0
    assert np.linalg.norm(centre - _disc_centre(opencv.astype(int), ideal[k], k)) < 0.5
    assert np.linalg.norm(_disc_centre(raw, ideal[k], k) - ideal[k]) > 4.0


def _disc_centre(image, near_px, k, *, window=10):
    """Centroid (px) of keypoint k's colour within `window` px of near_px (JPEG-tolerant)."""
    u0, v0 = np.round(near_px).astype(int)
    patch = image[v0 - window : v0 + window + 1, u0 - window : u0 + window + 1]
    mask = np.linalg.norm(patch - np.array(COLOURS_BGR[k]), axis=-1) < 90
    vv, uu = np.nonzero(mask)
    return np.array([uu.mean() + u0 - window, vv.mean() + v0 - window])


def test_check_passes_the_undistorted_export(lens):
    _, _, folder, _, _, _ = lens
    check = check_kinematicnet(folder / "kn", SMALL_BATCHES)
    assert check.exit_code == 0 and not check.warnings, check.text
    assert set(check.inside_fraction.values()) == {1.0}
    assert max(check.distortion_px.values()) < 1e-9
    assert check.outside_cuboid_fraction == {"global": 0.0, "local": 0.0}
    assert 1000 < check.largest_offset_mm["global"] < 1250
    assert check.split_samples == {"train": 12, "test": 12}  # 12 video frames each
    # With the configs' own batch of 32, these 12 training samples make no batch.
    (error,) = check_kinematicnet(folder / "kn").errors
    assert "training set has 12 samples, fewer than a batch (32)" in error


def test_check_finds_distorted_frames(lens, capsys):
    _, _, folder, _, _, _ = lens
    check = check_kinematicnet(folder / "raw")
    assert check.exit_code == 2
    bent = [e for e in check.errors if "keep lens distortion" in e]
    assert bent and all("convert with --undistort" in e for e in bent)
    assert 5.0 < max(check.distortion_px.values()) < 30.0
    # A looser limit makes the same finding a warning only.
    # The pinhole projection also leaves the boxes made on the recorded frames.
    assert any("keypoints inside their boxes" in e for e in check.errors)
    assert min(check.inside_fraction.values()) < 0.95
    loose = check_kinematicnet(
        folder / "raw",
        KinematicNetCheckSettings(max_distortion_px=40, min_inside_fraction=0.5, batch_size=8),
    )
    assert loose.exit_code == 0 and any("keep lens distortion" in w for w in loose.warnings)
    assert main(["check-kinematicnet", str(folder / "raw")]) == 2
    assert "error: S04 cam_" in capsys.readouterr().out


def test_command_line_without_undistortion_warns_and_fails_the_check(lens, tmp_path, capfd):
    dataset = lens[0]
    argv = ["to-kinematicnet", str(dataset), str(tmp_path / "kn"), "--no-progress"]
    with pytest.warns(UserWarning, match=r"lens distortion \(largest coefficient 0\.3, up to 165"):
        assert main([*argv, "--no-undistort", "--rotations", "full"]) == 2
    out = capfd.readouterr().out
    # 7 of the distortion and boxes (as before), 1 of the batch of 32 (12 training samples).
    assert "(as recorded)" in out and "rotations full" in out and "verdict: 8 error(s)" in out
    assert out.count("error: ") == 8 and out.count("fewer than a batch") == 1


def test_check_finds_hands_overhead_outside_the_cuboid(tmp_path, capsys):
    dataset, _ = _export(tmp_path, _hands_overhead, subjects=("S04",))
    to_kinematicnet(dataset, tmp_path / "kn", progress=False)
    check = check_kinematicnet(tmp_path / "kn", SMALL_BATCHES)
    assert check.exit_code == 0  # degrades training, does not break it
    assert check.outside_cuboid_fraction["global"] == 0.5
    assert check.largest_offset_mm["global"] > 1500
    assert any("outside the +-1250 mm cuboid around l_ankle" in w for w in check.warnings)
    assert "r_wrist" in check.text or "l_wrist" in check.text
    # The flag sets the side: a 4 m cuboid holds every joint.
    argv = ["check-kinematicnet", str(tmp_path / "kn"), "--batch-size", "8"]
    assert main([*argv, "--cuboid-half-side-mm", "2000"]) == 0
    out = capsys.readouterr().out
    assert out.count("0.00 % of samples have a joint outside") == 2  # global/ and local/
    # --root-mode keeps one config family's cuboid.
    assert main([*argv, "--cuboid-half-side-mm", "2000", "--root-mode", "local"]) == 0
    out = capsys.readouterr().out
    assert "cuboid of the local/ configs" in out and "cuboid of the global/" not in out


def test_check_finds_missing_images_and_refuses_other_folders(lens, tmp_path, capsys):
    labels = lens[4]
    copy = tmp_path / "kn"
    copy.mkdir()
    np.save(copy / "annotations.npy", np.array(labels, dtype=object), allow_pickle=True)
    check = check_kinematicnet(copy)
    assert check.exit_code == 2 and any(
        "images of visible views are missing" in e for e in check.errors
    )
    assert main(["check-kinematicnet", str(tmp_path / "none")]) == 2
    err = capsys.readouterr().err.strip()
    assert "none/annotations.npy: not found" in err and "\n" not in err
