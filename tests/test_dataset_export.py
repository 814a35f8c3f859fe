"""Export of a synthetic 3-camera session: frame accounting, boxes, crops, layout."""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest

from roofing_pipeline.cameras.io import read_rig
from roofing_pipeline.cameras.projection import project_points
from roofing_pipeline.cameras.rig import Camera, CameraRig
from roofing_pipeline.cameras.synthetic import look_at_camera, ring_rig
from roofing_pipeline.config.export import ExportSettings
from roofing_pipeline.dataset.export import export_session_dataset
from roofing_pipeline.dataset.layout import validate_h5
from roofing_pipeline.dataset.samples import box_contains, decode_jpeg
from roofing_pipeline.dataset.summary import format_export_summary
from roofing_pipeline.dataset.synthetic import (
    BACKGROUND_BGR,
    COLOURS_BGR,
    TrialSpec,
    synthetic_session,
)

SIZE = (640, 360)
# Video frame i shows mocap sample 2 i - 4: frames 0, 1 precede the mocap; frame 4 is black;
# frame 12 shows sample 20, not solved (21 is shown by no frame); frames 32-34 follow it.
SPEC = TrialSpec(
    n_mocap_samples=60,
    sync_offset_s=-0.04,
    black_frames=(4,),
    not_solved=(20, 21),
    extra_video_frames=3,
    radius_px=3,
)
SETTINGS = ExportSettings(bbox_margin_px=30)


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    folder = tmp_path_factory.mktemp("export")
    rig = ring_rig(3, image_size_px=SIZE, f_px=300)
    session, made = synthetic_session(
        folder,
        rig,
        subjects=("S01", "S02"),
        spec=SPEC,
        settings=SETTINGS,
        split={"train": ("S01",), "test": ("S02",)},
    )
    out = folder / "dataset.h5"
    summary = export_session_dataset(
        session, {k: t.folder for k, t in made.items()}, out, progress=False
    )
    return out, summary, made


def test_file_validates_against_the_layout(exported):
    out, _, _ = exported
    assert validate_h5(out) == ()
    assert not [p.name for p in out.parent.iterdir() if ".tmp" in p.name]


def test_every_frame_is_counted_once(exported):
    _, summary, _ = exported
    assert [(t.subject, t.trial) for t in summary.trials] == [("S01", "T1"), ("S02", "T1")]
    for t in summary.trials:
        assert t.video_frames == 35
        assert (t.frames_without_mocap, t.black_frames, t.frames_not_solved) == (5, 1, 1)
        assert (t.frames_stepped_over, t.frames_no_visible_view, t.views_not_visible) == (0, 0, 0)
        assert t.samples_written == 28
        counts = t.counts()
        del counts["video_frames"], counts["views_not_visible"]
        assert sum(counts.values()) == 35
    assert summary.samples_written == 56
    assert "S02/T1: 28/35 frames written" in format_export_summary(summary)


def test_samples_are_the_synced_frames_and_their_ik_rows(exported):
    out, _, made = exported
    with h5py.File(out) as h5:
        s = h5["samples"]
        rec = s["recording_idx"][()]
        frames, mocap = s["frame_idx"][()], s["mocap_idx"][()]
        expected = [f for f in range(32) if f not in (0, 1, 4, 12)]
        assert frames[rec == 0].tolist() == expected
        np.testing.assert_array_equal(mocap, 2 * frames - 4)
        np.testing.assert_allclose(s["time_s"][()], mocap / 100.0)
        with h5py.File(made[("S02", "T1")].folder / "ik.h5") as ik:
            m = mocap[rec == 1]
            for name in ("matrix", "zxy_deg", "quat_wxyz", "6d"):
                np.testing.assert_array_equal(
                    s[f"rotations/{name}"][rec == 1], ik[f"rotations/{name}"][()][m]
                )
            np.testing.assert_array_equal(
                s["keypoints_lab_m"][rec == 1], ik["keypoints_lab_m"][()][m]
            )
        np.testing.assert_array_equal(s["pelvis_translation_lab_m"][()], s["keypoints_lab_m"][:, 0])
        assert ((s["marker_rms_m"][()] > 0.002) & (s["marker_rms_m"][()] < 0.012)).all()
        assert (s["marker_max_m"][()] >= s["marker_rms_m"][()]).all()
        assert (s["flags"][()] == 0).all()
        assert h5["rotation_has_dof"][()].all() and h5["hinge"][()].sum() == 4


def test_boxes_contain_the_independently_projected_keypoints(exported):
    out, _, made = exported
    with h5py.File(out) as h5:
        s = h5["samples"]
        boxes, visible = s["bbox_tlbr_px"][()], s["visible"][()]
        rec, mocap = s["recording_idx"][()], s["mocap_idx"][()]
        names = list(h5["camera_names"].asstr()[()])
    assert visible.all()  # every camera of the ring sees the whole figure
    for r, key in enumerate([("S01", "T1"), ("S02", "T1")]):
        trial = made[key]
        rig = read_rig(trial.calibration)
        for c, name in enumerate(names):
            truth = trial.keypoints_lab_m[mocap[rec == r]]
            px = project_points(rig[name], truth.reshape(-1, 3)).points_px.reshape(-1, 14, 2)
            assert box_contains(boxes[rec == r, c], px).all()
            # and the boxes are tight: the margin is 30 px, not more (unless clamped)
            top, left = boxes[rec == r, c, 0], boxes[rec == r, c, 1]
            unclamped = top > 0
            assert (px[unclamped, :, 1].min(axis=1) - top[unclamped] <= 30.5).all()
            assert (px[:, :, 0].min(axis=1) - left < 31).all()


def _crop_colour_hits(h5, i: int, c: int, shift_px: float) -> np.ndarray:
    """Per keypoint: the crop pixel at its K_crop projection is closer to its colour than
    to the background."""
    crop = decode_jpeg(h5["crops/jpeg"][i, c]).astype(float)
    r = h5["samples/recording_idx"][i]
    camera_dist = h5["recordings/cameras/distortion"][r, c]
    K = h5["samples/K_crop_px"][i, c]
    camera = Camera(
        "crop",
        (crop.shape[1], crop.shape[0]),
        K,
        camera_dist,
        h5["recordings/cameras/R_cam_world"][r, c],
        h5["recordings/cameras/t_cam_world_m"][r, c],
    )
    px = project_points(camera, h5["samples/keypoints_lab_m"][i]).points_px + shift_px
    u = np.clip(np.round(px[:, 0]).astype(int), 0, crop.shape[1] - 1)
    v = np.clip(np.round(px[:, 1]).astype(int), 0, crop.shape[0] - 1)
    colour = crop[v, u]
    to_own = np.linalg.norm(colour - np.array(COLOURS_BGR), axis=1)
    return to_own < np.linalg.norm(colour - np.array(BACKGROUND_BGR), axis=1)


def test_crops_show_each_keypoint_where_their_intrinsics_project_it(exported):
    out, _, _ = exported
    with h5py.File(out) as h5:
        assert h5["crops/jpeg"][0, 0].dtype == np.uint8
        assert decode_jpeg(h5["crops/jpeg"][0, 0]).shape == (256, 256, 3)
        hits = np.array(
            [_crop_colour_hits(h5, i, c, 0.0) for i in range(0, 56, 5) for c in range(3)]
        )
        shifted = np.array(
            [_crop_colour_hits(h5, i, c, 6.0) for i in range(0, 56, 5) for c in range(3)]
        )
    assert hits.mean() > 0.95
    assert shifted.mean() < 0.5  # the check can fail: 6 px off, the discs are missed


def test_split_cameras_and_provenance(exported):
    out, _, made = exported
    with h5py.File(out) as h5:
        assert list(h5["split/train"].asstr()[()]) == ["S01"]
        assert list(h5["split/test"].asstr()[()]) == ["S02"]
        assert list(h5["camera_names"].asstr()[()]) == ["cam_1", "cam_2", "cam_3"]
        rig = read_rig(made[("S01", "T1")].calibration)
        np.testing.assert_array_equal(h5["recordings/cameras/K_px"][0, 1], rig["cam_2"].K_px)
        assert h5["recordings/cameras/image_size_px"][0, 0].tolist() == list(SIZE)
        provenance = json.loads(h5["recordings/provenance_json"][1])
        assert provenance["subject"] == "S02" and provenance["counts"]["black_frames"] == 1
        assert len(provenance["videos"]["cam_3"]["sha256"]) == 64
        assert json.loads(h5.attrs["settings"])["bbox_margin_px"] == 30
        assert h5.attrs["crops"] == "jpeg"


def test_frame_step_raw_crops_and_hidden_views(tmp_path):
    """Every 3rd frame, raw crops, and a camera that never sees the subject."""
    ring = ring_rig(2, image_size_px=SIZE, f_px=300)
    away = look_at_camera(
        "cam_away",
        center_world_m=(0, -4, 1.5),
        target_world_m=(0, -9, 1.5),
        image_size_px=SIZE,
        f_px=300,
    )
    rig = CameraRig((*ring.cameras, away))
    settings = ExportSettings(bbox_margin_px=30, jpeg=False, frame_step=3, crop_size_px=64)
    session, made = synthetic_session(
        tmp_path, rig, spec=TrialSpec(n_mocap_samples=40), settings=settings
    )
    out = tmp_path / "raw.h5"
    summary = export_session_dataset(
        session, {k: t.folder for k, t in made.items()}, out, progress=False
    )
    assert validate_h5(out) == ()
    (t,) = summary.trials
    assert t.video_frames == 23 and t.frames_without_mocap == 3
    assert t.samples_written == 7 and t.frames_stepped_over == 13  # 0, 3, ..., 18
    assert t.views_not_visible == 7
    with h5py.File(out) as h5:
        assert "crops/jpeg" not in h5 and h5["crops/raw"].shape == (7, 3, 64, 64, 3)
        assert h5["samples/frame_idx"][()].tolist() == [0, 3, 6, 9, 12, 15, 18]
        assert (h5["samples/bbox_tlbr_px"][:, 2] == 0).all()
        assert not h5["samples/visible"][:, 2].any() and h5["samples/visible"][:, :2].all()
        assert (h5["crops/raw"][:, 2] == 0).all() and h5["crops/raw"][:, 0].std() > 10
        assert (h5["samples/K_crop_px"][:, 2] == 0).all()
