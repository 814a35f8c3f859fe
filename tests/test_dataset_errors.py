"""Bad export inputs: clear errors naming the file, and nothing half-written."""

from __future__ import annotations

import dataclasses

import cv2
import h5py
import numpy as np
import pytest

from roofing_pipeline.cameras.io import write_rig
from roofing_pipeline.cameras.synthetic import ring_rig
from roofing_pipeline.config.export import ExportSettings
from roofing_pipeline.dataset.export import export_session_dataset
from roofing_pipeline.dataset.synthetic import TrialSpec, synthetic_session
from roofing_pipeline.errors import CalibrationError, ConfigError, InputFileError, VideoError

SIZE = (320, 180)
RIG = ring_rig(3, image_size_px=SIZE, f_px=150)
SETTINGS = ExportSettings(bbox_margin_px=15, crop_size_px=64)


def _session(folder, spec=None, **kwargs):
    session, made = synthetic_session(
        folder, RIG, spec=spec or TrialSpec(n_mocap_samples=40), settings=SETTINGS, **kwargs
    )
    return session, made, {k: t.folder for k, t in made.items()}


def _truncate(path, n_frames: int) -> None:
    """Rewrite a video keeping its first n_frames frames."""
    capture = cv2.VideoCapture(str(path))
    frames = [capture.read()[1] for _ in range(n_frames)]
    capture.release()
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 50.0, SIZE)
    for frame in frames:
        writer.write(frame)
    writer.release()


def _assert_nothing_written(out):
    assert not out.exists()
    assert not [p.name for p in out.parent.iterdir() if p.name.startswith(f".{out.stem}.")]


def test_a_video_shorter_than_the_trial_is_an_error_naming_it(tmp_path):
    session, made, dirs = _session(tmp_path)
    _truncate(made[("S01", "T1")].videos["cam_2"], 15)  # the trial needs frames 0..19
    out = tmp_path / "out.h5"
    with pytest.raises(VideoError, match=r"cam_2\.avi: 15 frames, but the trial needs 20"):
        export_session_dataset(session, dirs, out, progress=False)
    _assert_nothing_written(out)


def test_a_calibration_with_fewer_cameras_than_videos_is_an_error(tmp_path):
    session, made, dirs = _session(tmp_path)
    calibration = made[("S01", "T1")].calibration
    write_rig(calibration, RIG.subset(["cam_1", "cam_2"]))
    out = tmp_path / "out.h5"
    with pytest.raises(CalibrationError, match=r"calibration\.toml: 2 cameras .* no camera cam_3"):
        export_session_dataset(session, dirs, out, progress=False)
    _assert_nothing_written(out)


def test_a_video_whose_size_differs_from_its_calibration_is_an_error(tmp_path):
    spec = TrialSpec(n_mocap_samples=40, video_size_px={"cam_3": (160, 90)})
    session, _, dirs = _session(tmp_path, spec)
    out = tmp_path / "out.h5"
    with pytest.raises(CalibrationError, match=r"cam_3\.avi: frames are 160x90 px but camera"):
        export_session_dataset(session, dirs, out, progress=False)
    _assert_nothing_written(out)


def test_a_failed_export_leaves_the_previous_file(tmp_path):
    session, made, dirs = _session(tmp_path)
    out = tmp_path / "out.h5"
    out.write_bytes(b"previous contents")
    _truncate(made[("S01", "T1")].videos["cam_1"], 5)
    with pytest.raises(VideoError):
        export_session_dataset(session, dirs, out, progress=False)
    assert out.read_bytes() == b"previous contents"


def test_a_video_that_fails_mid_decoding_leaves_nothing(tmp_path):
    """The container claims enough frames but decoding stops early."""
    session, made, dirs = _session(tmp_path)
    video = made[("S01", "T1")].videos["cam_1"]
    data = bytearray(video.read_bytes())
    video.write_bytes(bytes(data[: len(data) * 2 // 3]))  # cut, index gone
    out = tmp_path / "out.h5"
    with pytest.raises(
        VideoError, match=r"cam_1\.avi: (frame \d+ cannot be decoded|the video ends)"
    ):
        export_session_dataset(session, dirs, out, progress=False)
    _assert_nothing_written(out)


def test_unknown_trials_missing_ik_and_bad_ik_files(tmp_path):
    session, made, dirs = _session(tmp_path)
    out = tmp_path / "out.h5"
    with pytest.raises(ConfigError, match="no trial 'T9' of subject 'S01'"):
        export_session_dataset(session, {("S01", "T9"): tmp_path}, out, progress=False)
    with pytest.raises(InputFileError, match=r"no ik\.h5 for subject S01 trial T1"):
        export_session_dataset(session, {("S01", "T1"): tmp_path}, out, progress=False)
    ik = made[("S01", "T1")].folder / "ik.h5"
    with h5py.File(ik, "a") as h5:
        del h5["keypoint_names"]
        h5["keypoint_names"] = np.array([f"k{i}" for i in range(14)], dtype="S")
    with pytest.raises(InputFileError, match=r"ik\.h5: keypoint_names"):
        export_session_dataset(session, dirs, out, progress=False)
    _assert_nothing_written(out)


def test_bad_settings_and_trials_without_calibration(tmp_path):
    session, _, dirs = _session(tmp_path)
    out = tmp_path / "out.h5"
    # Settings are checked where they are made (rules.py): no export ever sees a bad one.
    match = r"settings\.export\.frame_step must be a whole number >= 1, got 0"
    with pytest.raises(ConfigError, match=match):
        dataclasses.replace(SETTINGS, frame_step=0)
    subject = session.subjects[0]
    trial = dataclasses.replace(subject.trials[0], calibration=None)
    no_cal = dataclasses.replace(session, subjects=(dataclasses.replace(subject, trials=(trial,)),))
    with pytest.raises(ConfigError, match="subject S01 trial T1: the trial has no calibration"):
        export_session_dataset(no_cal, dirs, out, progress=False)
    _assert_nothing_written(out)


def test_trials_must_share_the_camera_names(tmp_path):
    session, _, dirs = _session(tmp_path, subjects=("S01", "S02"))
    s2 = session.subjects[1]
    videos = dict(s2.trials[0].videos)
    videos["cam_9"] = videos.pop("cam_3")
    trial = dataclasses.replace(s2.trials[0], videos=videos)
    odd = dataclasses.replace(
        session, subjects=(session.subjects[0], dataclasses.replace(s2, trials=(trial,)))
    )
    out = tmp_path / "out.h5"
    with pytest.raises(ConfigError, match=r"subject S02 trial T1: videos for cameras"):
        export_session_dataset(odd, dirs, out, progress=False)
    _assert_nothing_written(out)


def test_a_rate_ratio_that_contradicts_the_frame_rates_is_warned_about(tmp_path):
    session, _, dirs = _session(tmp_path)  # 50 fps videos, 100 Hz mocap: ratio 2
    subject = session.subjects[0]
    trial = dataclasses.replace(subject.trials[0], rate_ratio=2.5)
    wrong = dataclasses.replace(session, subjects=(dataclasses.replace(subject, trials=(trial,)),))
    with pytest.warns(
        UserWarning,
        match=r"cam_1\.avi: 50 fps with mocap at 100 Hz implies rate_ratio 2, the session says 2.5",
    ):
        summary = export_session_dataset(wrong, dirs, tmp_path / "out.h5", progress=False)
    assert summary.trials[0].samples_written > 0  # a warning, not an error
