"""Export one trial: choose its frames, decode its videos once, append its samples."""

from __future__ import annotations

import datetime
import time
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from tqdm import tqdm

from roofing_pipeline.cameras.sync import VideoSync, frames_with_mocap
from roofing_pipeline.config.export import ExportSettings
from roofing_pipeline.config.session import TrialConfig
from roofing_pipeline.dataset.batch import SampleBatch, view_crops
from roofing_pipeline.dataset.frames import synced_frames
from roofing_pipeline.dataset.h5_writer import DatasetWriter
from roofing_pipeline.dataset.inputs import (
    IKTrial,
    TrialVideos,
    check_video_lengths,
    read_ik_h5,
    trial_videos,
    warn_unlikely_rate_ratio,
)
from roofing_pipeline.dataset.samples import ViewBoxes, view_boxes
from roofing_pipeline.dataset.summary import TrialExport
from roofing_pipeline.errors import InputFileError
from roofing_pipeline.model.definition import KEYPOINT_ORDER
from roofing_pipeline.provenance import sha256_file, versions

BATCH_SAMPLES = 128  # samples buffered before an HDF5 write


@dataclass(frozen=True)
class TrialJob:
    """One trial to export: its subject, session entry and ik.h5."""

    subject: str
    trial: TrialConfig
    ik_h5: Path


@dataclass(frozen=True)
class FramePlan:
    """The video frames to decode (with their mocap rows) and the frames left out before."""

    frame_idx: np.ndarray
    mocap_idx: np.ndarray
    without_mocap: int
    stepped_over: int
    not_solved: int
    no_visible_view: int


def plan_frames(
    sync: VideoSync,
    *,
    n_video_frames: int,
    solved: np.ndarray,
    any_visible: np.ndarray,
    frame_step: int,
) -> FramePlan:
    """Frames with a mocap sample, on the frame_step grid (index % step == 0), solved, seen.

    solved, any_visible: (F,) per mocap sample.
    """
    frames = frames_with_mocap(sync, n_video_frames=n_video_frames, n_mocap_samples=len(solved))
    on_step = frames[frames % frame_step == 0]
    mocap = sync.nearest_mocap_sample(on_step)
    ok_solved = solved[mocap]
    ok = ok_solved & any_visible[mocap]
    return FramePlan(
        frame_idx=on_step[ok],
        mocap_idx=mocap[ok],
        without_mocap=n_video_frames - len(frames),
        stepped_over=len(frames) - len(on_step),
        not_solved=int((~ok_solved).sum()),
        no_visible_view=int((ok_solved & ~any_visible[mocap]).sum()),
    )


@dataclass(frozen=True)
class TrialInputs:
    """A trial's checked inputs and what follows from them before any frame is decoded."""

    job: TrialJob
    ik: IKTrial
    videos: TrialVideos
    boxes: ViewBoxes
    plan: FramePlan


def prepare_trial(job: TrialJob, camera_names: tuple[str, ...], settings: ExportSettings, *,
                  hinge: np.ndarray, keypoints_present: np.ndarray,
                  where: str) -> TrialInputs:  # fmt: skip
    """Read and check the inputs (errors name the file), box every mocap sample, plan.

    hinge, keypoints_present: (14,) the dataset's; the trial's ik.h5 must agree.
    """
    ik = read_ik_h5(job.ik_h5)
    check_keypoints(ik, keypoints_present)
    if not np.array_equal(hinge, ik.hinge):
        raise InputFileError(ik.path, "hinge differs from the dataset's (another model?)")
    videos = trial_videos(job.trial, camera_names, where=where, R_lab_file=ik.R_lab_file)
    sync = VideoSync(job.trial.sync_offset_s, ik.rate_hz, job.trial.rate_ratio)
    warn_unlikely_rate_ratio(videos, sync)  # first: it may explain the error that follows
    check_video_lengths(videos, sync, n_mocap_samples=ik.n_samples)
    boxes = view_boxes(
        videos.cameras,
        ik.keypoints_lab_m,
        margin_px=settings.bbox_margin_px,
        min_keypoints_in_image=settings.min_keypoints_in_image,
        keypoints_present=ik.keypoints_present,
    )
    plan = plan_frames(
        sync,
        n_video_frames=videos.n_frames,
        solved=ik.solved,
        any_visible=boxes.visible.any(axis=1),
        frame_step=settings.frame_step,
    )
    return TrialInputs(job, ik, videos, boxes, plan)


def check_keypoints(ik: IKTrial, keypoints_present: np.ndarray) -> None:
    """InputFileError unless the trial has the dataset's keypoints: one mask per file, so
    every recording of a dataset comes from models with the same keypoints."""
    ours = np.asarray(keypoints_present, bool)
    if np.array_equal(ours, ik.keypoints_present):
        return
    lacks = [n for n, a, b in zip(KEYPOINT_ORDER, ours, ik.keypoints_present, strict=True) if a > b]
    extra = [n for n, a, b in zip(KEYPOINT_ORDER, ours, ik.keypoints_present, strict=True) if b > a]
    said = [f"lacks {', '.join(lacks)}"] * bool(lacks) + [f"has {', '.join(extra)}"] * bool(extra)
    raise InputFileError(
        ik.path, f"keypoints differ from the dataset's: it {' and '.join(said)} (another model?)"
    )


def provenance(inputs: TrialInputs, session_path: Path) -> dict:
    """The recording's provenance: input paths and sha256, versions, time of export."""
    ik, videos = inputs.ik, inputs.videos
    return {
        "subject": inputs.job.subject,
        "trial": inputs.job.trial.name,
        "session_file": str(session_path),
        "ik_h5": str(ik.path),
        "ik_h5_sha256": sha256_file(ik.path),
        "ik_input_sha256": ik.input_sha256,
        "calibration": str(videos.calibration),
        "calibration_sha256": sha256_file(videos.calibration),
        "videos": {
            camera.name: {
                "path": str(video.path),
                "sha256": sha256_file(video.path),
                "frame_count": video.frame_count,
                "fps": video.fps,
            }
            for camera, video in zip(videos.cameras, videos.videos, strict=True)
        },
        "versions": versions(),
        "exported_utc": datetime.datetime.now(datetime.timezone.utc).isoformat(),
    }


def is_black(frame: np.ndarray, *, threshold: float) -> bool:
    """cameras.video.is_black_frame, from the channel means of every 8th row.

    BT.601 grey is linear in the channels, so this is the mean grey level of those rows
    but for cvtColor's per-pixel rounding (< 0.5 grey level); a row sample of a camera
    image differs from the full mean by a fraction of a grey level. 30x cheaper (memory
    bound), which matters: it runs on every decoded frame.
    """
    b, g, r, _ = cv2.mean(frame[::8])
    return 0.114 * b + 0.587 * g + 0.299 * r < threshold


class _SampleSink:
    """Takes decoded frames: drops black ones, crops the others, writes them in batches."""

    def __init__(self, writer: DatasetWriter, inputs: TrialInputs, ids, settings: ExportSettings):
        self.writer, self.inputs, self.ids, self.settings = writer, inputs, ids, settings
        self.mocap_of = dict(
            zip(inputs.plan.frame_idx.tolist(), inputs.plan.mocap_idx.tolist(), strict=True)
        )
        self.batch = SampleBatch(writer.crops, len(writer.camera_names))
        self.black = self.hidden = self.written = 0
        self.seconds_crops = self.seconds_write = 0.0

    def take(self, index: int, frames: list[np.ndarray]) -> None:
        t = time.perf_counter()
        m, s = self.mocap_of[index], self.settings
        if any(is_black(f, threshold=s.black_threshold) for f in frames):
            self.black += 1
        else:
            visible = self.inputs.boxes.visible[m]
            crops, K = [], None
            if self.writer.crops != "none":
                crops, K = view_crops(
                    frames,
                    self.inputs.boxes.bbox_tlbr_px[m],
                    visible,
                    self.inputs.videos.cameras,
                    mode=self.writer.crops,
                    size_px=s.crop_size_px,
                    jpeg_quality=s.jpeg_quality,
                )
            self.hidden += int((~visible).sum())
            self.batch.add(index, m, crops, K)
        self.seconds_crops += time.perf_counter() - t
        if len(self.batch) >= BATCH_SAMPLES:
            self.flush()

    def flush(self) -> None:
        if len(self.batch):
            t = time.perf_counter()
            self.writer.append_samples(
                self.batch.columns(self.inputs.ik, self.inputs.boxes, self.ids)
            )
            self.written += len(self.batch)
            self.batch = SampleBatch(self.writer.crops, len(self.writer.camera_names))
            self.seconds_write += time.perf_counter() - t


def _decode_into(sink: _SampleSink, *, progress: bool, label: str) -> float:
    """Feed the planned frames of every video to the sink; returns seconds waiting on decode.

    label: the progress bar's label ("S1 shingles_01": subject and trial, no paths).
    """
    plan = sink.inputs.plan
    stream = synced_frames([v.path for v in sink.inputs.videos.videos], plan.frame_idx.tolist())
    waited = 0.0
    with tqdm(total=len(plan.frame_idx), unit="frame", desc=label, disable=not progress) as bar:
        while True:
            t = time.perf_counter()
            item = next(stream, None)
            waited += time.perf_counter() - t
            if item is None:
                break
            sink.take(*item)
            bar.update()
    sink.flush()
    return waited


def export_trial(
    writer: DatasetWriter,
    job: TrialJob,
    *,
    settings: ExportSettings,
    session_path: Path,
    progress: bool,
) -> TrialExport:
    """Append one trial to the writer's file as a new recording; returns its accounting."""
    t0 = time.perf_counter()
    where = f"{session_path}: subject {job.subject} trial {job.trial.name}"
    inputs = prepare_trial(job, writer.camera_names, settings, hinge=writer.hinge,
                           keypoints_present=writer.keypoints_present, where=where)  # fmt: skip
    record = provenance(inputs, session_path)
    ik, videos, plan = inputs.ik, inputs.videos, inputs.plan
    ids = writer.begin_recording(
        subject=job.subject,
        trial=job.trial.name,
        cameras=videos.cameras,
        n_video_frames=videos.n_frames,
        mocap_rate_hz=ik.rate_hz,
        sync_offset_s=job.trial.sync_offset_s,
        rate_ratio=job.trial.rate_ratio,
    )
    t_inputs = time.perf_counter() - t0
    sink = _SampleSink(writer, inputs, ids, settings)
    label = f"{job.subject} {job.trial.name}"
    t_decode = _decode_into(sink, progress=progress, label=label)
    result = TrialExport(
        subject=job.subject,
        trial=job.trial.name,
        video_frames=videos.n_frames,
        samples_written=sink.written,
        frames_without_mocap=plan.without_mocap,
        frames_stepped_over=plan.stepped_over,
        frames_not_solved=plan.not_solved,
        frames_no_visible_view=plan.no_visible_view,
        black_frames=sink.black,
        views_not_visible=sink.hidden,
        seconds_inputs=t_inputs,
        seconds_decode=t_decode,
        seconds_crops=sink.seconds_crops,
        seconds_write=sink.seconds_write,
        seconds_total=time.perf_counter() - t0,
    )
    writer.end_recording(ids[0], provenance={**record, "counts": result.counts()})
    return result
