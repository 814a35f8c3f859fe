"""to-kinematicnet: annotations.npy as KinematicNet loads it, and the images it reads."""

from __future__ import annotations

import json

import cv2
import h5py
import numpy as np
import pytest
from rotations_by_hand import wrapped_deg, zxy_deg

from roofing_pipeline.cameras.io import read_rig, write_rig
from roofing_pipeline.cameras.synthetic import ring_rig
from roofing_pipeline.cli import main
from roofing_pipeline.config.export import ExportSettings
from roofing_pipeline.dataset.export import export_session_dataset
from roofing_pipeline.dataset.kinematicnet import to_kinematicnet
from roofing_pipeline.dataset.synthetic import TrialSpec, synthetic_session
from roofing_pipeline.errors import InputFileError

SIZE = (480, 270)
CAMERAS = np.dtype(
    [("R", np.float32, (3, 3)), ("t", np.float32, (3,)), ("K", np.float32, (3, 3)),
     ("dist", np.float32, 5)]
)  # fmt: skip
TABLE = np.dtype(
    [("subject_idx", np.int32), ("action_idx", np.int32), ("frame_idx", np.int32),
     ("keypoints", np.float32, (14, 3)), ("translations", np.float32, (3,)),
     ("rotations", np.float32, (14, 3)), ("bbox_by_camera_tlbr", np.int32, (3, 4))]
)  # fmt: skip


def _export(folder, *, subjects=("S01", "S02"), trials=("T1",), settings=None, edit=None):
    session, made = synthetic_session(
        folder,
        ring_rig(3, image_size_px=SIZE, f_px=225),
        subjects=subjects,
        trials=trials,
        spec=TrialSpec(n_mocap_samples=24),
        settings=settings or ExportSettings(bbox_margin_px=20),
        split={"train": ("S01",), "test": subjects[1:]},
    )
    if edit:
        edit(made)
    out = folder / "ds.h5"
    export_session_dataset(session, {k: t.folder for k, t in made.items()}, out, progress=False)
    return out, made


@pytest.fixture(scope="module")
def converted(tmp_path_factory):
    folder = tmp_path_factory.mktemp("kn")
    dataset, made = _export(folder)
    summary = to_kinematicnet(dataset, folder / "kn", rotations="full", progress=False)
    labels = np.load(folder / "kn" / "annotations.npy", allow_pickle=True).item()
    return dataset, folder / "kn", labels, summary, made


def test_annotations_load_with_the_training_repository_dtypes(converted):
    dataset, _, labels, summary, _ = converted
    # S01 trains (split train): a training name of the repository; S02, held out, a name it
    # keeps out of training; then the five other names its constructor looks up.
    assert labels["subject_names"] == ["S04", "S08", "S05", "S06", "S07", "S09", "S10"]
    assert labels["conversion"]["subject_map"] == {"S01": "S04", "S02": "S08"}
    assert labels["conversion"]["placeholder_subjects"] == ["S05", "S06", "S07", "S09", "S10"]
    assert labels["camera_names"] == ["cam_1", "cam_2", "cam_3"]
    assert labels["action_names"] == ["T1"]
    assert labels["split"] == {"train": ["S04"], "test": ["S08"]}
    assert labels["cameras"].dtype == CAMERAS and labels["cameras"].shape == (7, 3)
    assert np.isnan(labels["cameras"]["t"][2:]).all()
    assert not (labels["table"]["subject_idx"] > 1).any()
    assert labels["table"].dtype == TABLE
    with h5py.File(dataset) as h5:
        assert len(labels["table"]) == summary.n_samples == len(h5["samples/frame_idx"])


def test_table_is_in_millimetres_and_degrees(converted):
    dataset, _, labels, _, _ = converted
    table, origin = labels["table"], labels["conversion"]["origin_lab_mm"]
    with h5py.File(dataset) as h5:
        s = h5["samples"]
        lab_mm = s["keypoints_lab_m"][()] * 1000
        # Lab axes, from the centre of the samples' extent (whole millimetres).
        np.testing.assert_allclose(table["keypoints"] + origin, lab_mm, rtol=0, atol=1e-3)
        centre = (lab_mm.reshape(-1, 3).min(0) + lab_mm.reshape(-1, 3).max(0)) / 2
        assert np.abs(origin - centre).max() <= 0.5 and np.all(origin == np.round(origin))
        np.testing.assert_allclose(table["translations"] + origin, lab_mm[:, 0], atol=1e-3)
        # ZXY of the stored matrices, by hand (not the file's own zxy_deg); hinges keep
        # their flexion only. Measured within 1e-5 deg (float32).
        zxy = zxy_deg(s["rotations/matrix"][()])
        zxy[:, h5["hinge"][()], 1:] = 0.0
        assert np.abs(wrapped_deg(table["rotations"] - zxy)).max() <= 1e-4
        np.testing.assert_array_equal(table["bbox_by_camera_tlbr"], s["bbox_tlbr_px"][()])
        np.testing.assert_array_equal(table["frame_idx"], s["frame_idx"][()])
        np.testing.assert_array_equal(table["subject_idx"], s["subject_idx"][()])
        assert 900 < (table["keypoints"] + origin)[:, 0, 2].mean() < 1100  # pelvis ~1 m high
        t_m, R = h5["recordings/cameras/t_cam_world_m"][1], h5["recordings/cameras/R_cam_world"][1]
        np.testing.assert_allclose(labels["cameras"][1]["t"], t_m * 1000 + R @ origin, atol=1e-3)
        np.testing.assert_allclose(
            labels["cameras"][1]["K"], h5["recordings/cameras/K_px"][1], rtol=1e-6
        )


def test_positions_move_with_the_cameras_and_origin_lab_keeps_the_lab(converted, tmp_path):
    dataset, _, labels, _, _ = converted
    to_kinematicnet(dataset, tmp_path / "kn", origin="lab", rotations="full", progress=False)
    lab = np.load(tmp_path / "kn" / "annotations.npy", allow_pickle=True).item()
    assert np.all(lab["conversion"]["origin_lab_mm"] == 0.0)
    with h5py.File(dataset) as h5:
        lab_mm = h5["samples/keypoints_lab_m"][()] * 1000
    np.testing.assert_allclose(lab["table"]["keypoints"], lab_mm, rtol=1e-6)
    assert np.abs(lab["table"]["keypoints"] - labels["table"]["keypoints"]).max() > 100

    def pixels(written, s, c):  # K [R | t] of the written camera, as the reader projects
        cam, rows = written["cameras"][s, c], written["table"]["subject_idx"] == s
        x = written["table"]["keypoints"][rows].astype(float) @ cam["R"].T.astype(float) + cam["t"]
        return (x @ cam["K"].T.astype(float))[..., :2] / (x @ cam["K"].T.astype(float))[..., 2:]

    for s, c in ((0, 0), (1, 2)):
        assert np.abs(pixels(labels, s, c) - pixels(lab, s, c)).max() < 1e-3


def test_seed_rotations_are_identity_for_ankles_and_wrists_only(converted, tmp_path):
    dataset, _, full, _, _ = converted
    to_kinematicnet(dataset, tmp_path / "kn", progress=False)  # seed is the default
    seed = np.load(tmp_path / "kn" / "annotations.npy", allow_pickle=True).item()
    assert seed["conversion"]["rotations"] == "seed"
    identity = [
        full["keypoint_names"].index(n) for n in ("r_ankle", "l_ankle", "r_wrist", "l_wrist")
    ]
    others = [k for k in range(14) if k not in identity]
    assert np.all(seed["table"]["rotations"][:, identity] == 0.0)
    assert np.abs(full["table"]["rotations"][:, identity]).max() > 5.0
    np.testing.assert_array_equal(
        seed["table"]["rotations"][:, others], full["table"]["rotations"][:, others]
    )


def test_full_frames_are_the_video_frames(converted):
    _, out, labels, summary, made = converted
    images = sorted((out / "images").rglob("*.jpg"))
    assert len(images) == summary.n_images == 3 * summary.n_samples
    row = labels["table"][5]
    path = out / "images" / "S04" / "T1" / "cam_2" / f"{row['frame_idx']}.jpg"
    image = cv2.imread(str(path))
    capture = cv2.VideoCapture(str(made[("S01", "T1")].videos["cam_2"]))
    for _ in range(row["frame_idx"] + 1):
        frame = capture.read()[1]
    capture.release()
    assert image.shape == (SIZE[1], SIZE[0], 3)
    assert np.abs(image.astype(int) - frame).mean() < 2


def test_the_readers_crop_and_cameras_project_onto_the_crop(converted):
    """What KinematicNet's dataset does with crop: true: TLBR -> LTRB, crop, resize to 256,
    K shifted and scaled (without our half pixel); the keypoints must land where our crop K
    puts them, to within that half-pixel convention."""
    dataset, _, labels, _, _ = converted
    with h5py.File(dataset) as h5:
        K_crop = h5["samples/K_crop_px"][()]
    for i in (0, 7, len(labels["table"]) - 1):
        row = labels["table"][i]
        for c in range(3):
            left, top, right, bottom = row["bbox_by_camera_tlbr"][c][[1, 0, 3, 2]]
            cam = labels["cameras"][row["subject_idx"], c]
            K = cam["K"].astype(float).copy()
            K[0, 2] -= left
            K[1, 2] -= top
            sx, sy = 256 / (right - left), 256 / (bottom - top)
            K[0] *= sx
            K[1] *= sy
            P = K @ np.hstack([cam["R"], cam["t"][:, None]])
            x = np.hstack([row["keypoints"], np.ones((14, 1))]) @ P.T
            theirs = x[:, :2] / x[:, 2:]
            Rt = np.hstack([cam["R"], cam["t"][:, None] / 1000])
            y = np.hstack([row["keypoints"] / 1000, np.ones((14, 1))]) @ (K_crop[i, c] @ Rt).T
            ours = y[:, :2] / y[:, 2:]
            half = 0.5 * abs(max(sx, sy) - 1) + 0.01
            assert np.abs(theirs - ours).max() <= half
            assert ((ours > -0.5) & (ours < 255.5)).all()


def test_crop_frames_are_the_stored_bytes(converted, tmp_path):
    dataset, _, labels, _, _ = converted
    with pytest.warns(UserWarning, match="crop: false"):
        summary = to_kinematicnet(dataset, tmp_path / "kn", frames="crops", progress=False)
    assert summary.n_images == 3 * summary.n_samples
    row = labels["table"][3]
    with h5py.File(dataset) as h5:
        stored = h5["crops/jpeg"][3, 0].tobytes()
    path = tmp_path / "kn" / "images" / "S04" / "T1" / "cam_1" / f"{row['frame_idx']}.jpg"
    assert path.read_bytes() == stored
    assert cv2.imread(str(path)).shape == (256, 256, 3)


def test_subjects_with_several_calibrations_keep_the_first_and_warn(tmp_path):
    def move_camera(made):
        calibration = made[("S01", "T2")].calibration
        rig = read_rig(calibration)
        moved = rig["cam_1"].replace(
            t_cam_world_m=rig["cam_1"].t_cam_world_m + np.array([0.01, 0, 0])
        )
        write_rig(calibration, rig.replace_camera(moved))

    dataset, made = _export(tmp_path, subjects=("S01",), trials=("T1", "T2"), edit=move_camera)
    with pytest.warns(
        UserWarning, match="subject S01: trial T2 has another calibration than trial T1"
    ):
        to_kinematicnet(dataset, tmp_path / "kn", progress=False)
    labels = np.load(tmp_path / "kn" / "annotations.npy", allow_pickle=True).item()
    first = read_rig(made[("S01", "T1")].calibration)["cam_1"]
    t_mm = first.t_cam_world_m * 1000 + first.R_cam_world @ labels["conversion"]["origin_lab_mm"]
    np.testing.assert_allclose(labels["cameras"][0, 0]["t"], t_mm, atol=1e-3)


def test_refusals_name_the_file(converted, tmp_path):
    dataset = converted[0]
    busy = tmp_path / "busy"
    busy.mkdir()
    (busy / "notes.txt").write_text("keep me")
    with pytest.raises(InputFileError, match="busy: holds other files"):
        to_kinematicnet(dataset, busy, progress=False)
    assert (busy / "notes.txt").read_text() == "keep me"
    no_crops, _ = _export(tmp_path / "nc", subjects=("S01",), settings=ExportSettings(crops=False))
    with pytest.raises(InputFileError, match="holds no crops"):
        to_kinematicnet(no_crops, tmp_path / "out", frames="crops", progress=False)
    assert not (tmp_path / "out").exists()
    assert to_kinematicnet(no_crops, tmp_path / "out", progress=False).n_images > 0


def test_full_frames_need_the_exported_videos_unchanged(tmp_path):
    dataset, made = _export(tmp_path, subjects=("S01",))
    video = made[("S01", "T1")].videos["cam_3"]
    video.write_bytes(video.read_bytes() + b"\0")
    with pytest.raises(InputFileError, match=r"cam_3\.avi: sha256 differs"):
        to_kinematicnet(dataset, tmp_path / "kn", progress=False)
    assert not (tmp_path / "kn").exists()


def test_command_line(converted, tmp_path, capsys):
    dataset = converted[0]
    argv = ["to-kinematicnet", str(dataset), str(tmp_path / "kn"), "--no-progress"]
    # Names that honour the split by default. These 12-frame subjects are fewer samples than
    # the configs' batch of 32: the check's one error, which --batch-size sets.
    assert main(argv) == 2
    out = capsys.readouterr().out
    assert "subjects: S01=S04 (train), S02=S08 (held out); placeholders (no samples): S05, " in out
    (error,) = [line for line in out.splitlines() if line.startswith("error:")]
    assert "training set has 12 samples, fewer than a batch (32)" in error
    written = json.loads((tmp_path / "kn" / "subject_map.json").read_text())
    assert written["subject_map"] == {"S01": "S04", "S02": "S08"}
    assert main([*argv, "--subject-map", "S01=S05"]) == 2
    out = capsys.readouterr().out
    assert "subjects: S01=S05 (train), S02=S08 (held out)" in out
    assert main(["check-kinematicnet", str(tmp_path / "kn"), "--batch-size", "8"]) == 0
    out = capsys.readouterr().out
    # This standing figure's shoulders are 1.37 m above its left ankle: outside the global/
    # configs' cuboid, which only degrades training (a warning, exit 0).
    assert "S08 cam_3: 12 views, keypoints inside boxes 100.00 %" in out
    assert "verdict: 0 error(s), 1 warning(s)" in out and "largest 1370 mm, r_shoulder)" in out
    assert "train=True [dataset/roofing.py:63, 66, 70-72]: 12 samples of S05" in out
    labels = np.load(tmp_path / "kn" / "annotations.npy", allow_pickle=True).item()
    assert labels["subject_names"][:2] == ["S05", "S08"]
    assert labels["split"] == {"train": ["S05"], "test": ["S08"]}
    assert (tmp_path / "kn" / "images" / "S08" / "T1" / "cam_1").is_dir()
    for bad in ("S01=S04,S01=S05", "S09=S04", "S01", "S01=S02", "S02=S05", "S02=P2", "S01=S08"):
        assert main([*argv, "--subject-map", bad]) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith("roofing-pipeline: error: --subject-map") and "\n" not in err
    with pytest.raises(SystemExit) as exit_:
        main(["check-kinematicnet", str(tmp_path / "kn"), "--batch-size", "0"])
    assert exit_.value.code == 2 and "must be 1 or more" in capsys.readouterr().err
    assert main(["to-kinematicnet", str(tmp_path / "none.h5"), str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("roofing-pipeline: error:") and "none.h5" in err and "\n" not in err
