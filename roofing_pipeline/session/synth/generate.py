"""generate_session: a complete synthetic roofing session with its ground truth.

Layout under out_dir (`layout="ours"`; the capture layouts of `synth --layout`: layouts.py;
paths in session.toml are relative to it):
    session.toml                      subjects, trials, videos, sync, split
    calibration.xcp                   the three true video cameras (Vicon XML)
    S1/static.c3d                     static trial, Vicon-like labels "S1:R.ASIS"
    S1/shingles_01.c3d                task trial
    S1/shingles_01_cam_0.avi ...      one video per camera (unless video=False)
    truth/session.json                roof, cameras, seeds and generator settings
    truth/cameras.toml                the cameras in our TOML format
    truth/S1.json, truth/S1.urdf      true factors, mass, marker placement; the true model
    truth/S1_static.h5, truth/S1_shingles_01.h5   true q, keypoints, rotations, markers
Every file is written atomically; session.toml is written last.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from roofing_pipeline.atomic import write_text
from roofing_pipeline.cameras.io import write_rig
from roofing_pipeline.cameras.rig import CameraRig
from roofing_pipeline.errors import ConfigError
from roofing_pipeline.markers.c3d_io import write_c3d
from roofing_pipeline.model.build import build_human_model
from roofing_pipeline.model.definition import GENERATOR_MODEL, load_model_definition
from roofing_pipeline.model.human import HumanModel
from roofing_pipeline.model.markerset import MarkerSet
from roofing_pipeline.model.markerset_io import load_markerset
from roofing_pipeline.names import relative_posix
from roofing_pipeline.session.synth.anthropometry import (
    make_subject,
    true_markerset,
    true_urdf_xml,
)
from roofing_pipeline.session.synth.camera_rig import make_rig
from roofing_pipeline.session.synth.layouts import (
    STATIC,
    TRUTH_DIR,
    CaptureLayout,
    write_nexus_files,
    write_pose2sim_files,
)
from roofing_pipeline.session.synth.markers import SimulatedMarkers, simulate_marker_parts
from roofing_pipeline.session.synth.motion import make_motion
from roofing_pipeline.session.synth.records import SubjectRecord, SyntheticSession, TrialTruth
from roofing_pipeline.session.synth.render import skeleton_points_lab_m
from roofing_pipeline.session.synth.roof import Roof, make_roof
from roofing_pipeline.session.synth.seeds import derive_seed
from roofing_pipeline.session.synth.session_file import (
    MARKERSET,
    SubjectEntry,
    TrialEntry,
    write_session_toml,
)
from roofing_pipeline.session.synth.static import make_static_trial
from roofing_pipeline.session.synth.truth import (
    VideoTruth,
    json_text,
    write_subject_truth,
    write_trial_truth,
)
from roofing_pipeline.session.synth.video_out import write_trial_videos

SYNC_OFFSET_RANGE_S = (0.05, 0.10)  # drawn as whole mocap samples, so frames align exactly


def _check(n_subjects: int, trials: int, duration_s: float, rate_hz: float, noise_m: float):
    if n_subjects < 1 or trials < 1:
        raise ConfigError(f"need at least one subject and one trial, got {n_subjects}, {trials}")
    if not duration_s > 0 or not rate_hz > 0:
        raise ConfigError(f"duration and rate must be positive, got {duration_s} s, {rate_hz} Hz")
    if not noise_m >= 0:
        raise ConfigError(f"noise must be >= 0, got {noise_m} m")
    if round(duration_s * rate_hz) <= int(np.ceil(SYNC_OFFSET_RANGE_S[1] * rate_hz)) + 1:
        raise ConfigError(f"duration {duration_s} s is too short for a video after the sync")


def sync_offset_samples(seed: int, rate_hz: float) -> int:
    """Whole mocap samples before video frame 0, drawn in SYNC_OFFSET_RANGE_S."""
    low = int(np.ceil(SYNC_OFFSET_RANGE_S[0] * rate_hz - 1e-9))
    high = int(np.floor(SYNC_OFFSET_RANGE_S[1] * rate_hz + 1e-9))
    return int(np.random.default_rng(seed).integers(low, max(low, high) + 1))


@dataclass(frozen=True)
class _Options:
    """The generate_session arguments every trial needs."""

    out_dir: Path
    seed: int
    duration_s: float
    rate_hz: float
    noise_m: float
    soft_tissue: bool
    gaps: bool
    video: bool
    progress: bool
    roof: Roof
    rig: CameraRig
    layout: CaptureLayout


def _write_markers(markers: SimulatedMarkers, path: Path, parameters: dict | None) -> Path:
    # Vicon Nexus writes "Subject:Marker" labels; so do we.
    return write_c3d(markers.trajectories, path, subject_prefix=True, parameters=parameters)


def _make_trial(
    options: _Options, human: HumanModel, placed: MarkerSet, subject: str, trial: str,
    parameters: dict | None,
) -> TrialTruth:  # fmt: skip
    o = options
    q = make_motion(
        human,
        duration_s=o.duration_s,
        rate_hz=o.rate_hz,
        seed=derive_seed(o.seed, subject, trial, "motion"),
        roof=o.roof,
    )
    markers = simulate_marker_parts(
        human,
        placed,
        q,
        noise_m=o.noise_m,
        soft_tissue=o.soft_tissue,
        gaps=o.gaps,
        seed=derive_seed(o.seed, subject, trial, "markers"),
        rate_hz=o.rate_hz,
        subject=subject,
    )
    c3d = _write_markers(markers, o.layout.c3d(subject, trial), parameters)
    first = sync_offset_samples(derive_seed(o.seed, subject, trial, "sync"), o.rate_hz)
    first = 0 if o.layout.videos_start_with_mocap else first
    video = VideoTruth(first / o.rate_hz, 1.0, len(q) - first, o.rig)
    videos: dict[str, Path] = {}
    if o.video:
        names = o.rig.names
        videos = {c: o.layout.video(subject, trial, c, k) for k, c in enumerate(names)}
        points = skeleton_points_lab_m(human, q[video.mocap_index(o.rate_hz)])
        write_trial_videos(
            videos,
            o.rig,
            points,
            roof=o.roof,
            fps=o.rate_hz / video.rate_ratio,
            progress=o.progress,
            description=f"{subject} {trial}",
        )
    truth_h5 = write_trial_truth(
        o.out_dir / TRUTH_DIR / f"{subject}_{trial}.h5",
        human,
        q,
        markers,
        subject=subject,
        trial=trial,
        rate_hz=o.rate_hz,
        video=video if o.video else None,
    )
    return TrialTruth(
        subject=subject,
        name=trial,
        c3d=c3d,
        truth_h5=truth_h5,
        videos=videos,
        sync_offset_s=video.sync_offset_s,
        rate_ratio=video.rate_ratio,
        q=q,
        markers=markers,
    )


def _make_subject(
    options: _Options, markerset: MarkerSet, index: int, n_trials: int
) -> SubjectRecord:
    o = options
    definition = load_model_definition()
    name = f"S{index + 1}"
    truth = make_subject(derive_seed(o.seed, name, "subject"), name, markerset=markerset)
    urdf_xml = true_urdf_xml(truth, definition)
    urdf = o.out_dir / TRUTH_DIR / f"{name}.urdf"
    human = build_human_model(definition, urdf_path=urdf, urdf_xml=urdf_xml)
    placed = true_markerset(truth, markerset, definition)
    truth_json = write_subject_truth(urdf.parent, truth, markerset, placed, urdf_xml)
    static = make_static_trial(
        human,
        placed,
        seed=derive_seed(o.seed, name, "static"),
        rate_hz=o.rate_hz,
        noise_m=o.noise_m,
        soft_tissue=o.soft_tissue,
        subject=name,
    )
    parameters = o.layout.c3d_parameters(mass_kg=truth.mass_kg, stature_m=truth.stature_m)
    static_c3d = _write_markers(static.markers, o.layout.c3d(name, STATIC), parameters)
    static_h5 = write_trial_truth(
        o.out_dir / TRUTH_DIR / f"{name}_static.h5",
        human,
        static.q,
        static.markers,
        subject=name,
        trial="static",
        rate_hz=o.rate_hz,
    )
    trials = tuple(_make_trial(o, human, placed, name, trial_name(k), parameters)
                   for k in range(n_trials))  # fmt: skip
    return SubjectRecord(truth, truth_json, urdf, static_c3d, static_h5, static.q, trials)


@dataclass(frozen=True)
class _SubjectJob:
    """One subject to generate (picklable: runs in a worker of the session's pool)."""

    options: _Options
    markerset: MarkerSet
    index: int
    n_trials: int


def _subject_job(job: _SubjectJob) -> SubjectRecord:
    return _make_subject(job.options, job.markerset, job.index, job.n_trials)


def trial_name(index: int) -> str:
    """Name of the index-th (0-based) task trial of a subject: shingles_01, shingles_02, ..."""
    return f"shingles_{index + 1:02d}"


def _session_entries(options: _Options, subjects) -> list[SubjectEntry]:
    """The session file's subjects, paths relative to the session file."""
    layout = options.layout
    base = layout.session_toml().parent
    entries = []
    for s in subjects:
        trials = tuple(
            TrialEntry(
                name=t.name,
                c3d=relative_posix(t.c3d, base),
                calibration=relative_posix(layout.trial_calibration(s.name, t.name), base),
                videos={c: relative_posix(p, base) for c, p in t.videos.items()},
                sync_offset_s=t.sync_offset_s,
                rate_ratio=t.rate_ratio,
            )
            for t in s.trials
        )
        entries.append(
            SubjectEntry(s.name, relative_posix(s.static_c3d, base), s.truth.mass_kg, trials)
        )
    return entries


def _write_session_json(options: _Options, path: Path, n_subjects: int, n_trials: int) -> None:
    o = options
    data = {
        "generator": "roofing_pipeline.session.synth",
        "seed": o.seed,
        "n_subjects": n_subjects,
        "trials_per_subject": n_trials,
        "duration_s": o.duration_s,
        "rate_hz": o.rate_hz,
        "noise_m": o.noise_m,
        "soft_tissue": o.soft_tissue,
        "gaps": o.gaps,
        "video": o.video,
        "markerset": MARKERSET,
        "roof": o.roof.to_dict(),
        "calibration": relative_posix(o.layout.calibration(), o.out_dir),
        "cameras_toml": "cameras.toml",
    }
    write_text(path, json_text(data))


def generate_session(
    out_dir: Path,
    *,
    n_subjects: int = 2,
    trials_per_subject: int = 1,
    duration_s: float = 4.0,
    seed: int = 0,
    video: bool = True,
    noise_m: float = 0.001,
    soft_tissue: bool = True,
    gaps: bool = True,
    rate_hz: float = 100.0,
    progress: bool = False,
    solve_model: str = GENERATOR_MODEL,
    workers: int = 1,
    layout: str = "ours",
) -> SyntheticSession:
    """Generate a synthetic roofing session into `out_dir` (layout in the module docstring).

    duration_s: task trial length (s); noise_m: marker noise SD per coordinate (m);
    soft_tissue, gaps, video: switch those parts on; progress: tqdm bars for the videos.
    solve_model: the model session.toml solves with (the truth is generated with human36).
    workers: subjects generated in parallel processes (session.runner.run_jobs); every
    subject's draws come from its own seeds, so the files do not depend on it.
    layout: "ours", or a capture software's ("nexus", "pose2sim", "plain": layouts.py).
    The same arguments always give the same files.
    """
    from roofing_pipeline.session.runner import run_jobs

    _check(n_subjects, trials_per_subject, duration_s, rate_hz, noise_m)
    out_dir = Path(out_dir)
    capture = CaptureLayout(layout, out_dir)
    roof = make_roof(derive_seed(seed, "roof"))
    rig = make_rig(derive_seed(seed, "cameras"), roof=roof)
    options = _Options(
        out_dir=out_dir,
        seed=int(seed),
        duration_s=float(duration_s),
        rate_hz=float(rate_hz),
        noise_m=float(noise_m),
        soft_tissue=soft_tissue,
        gaps=gaps,
        video=video,
        progress=progress and workers <= 1,  # one bar per video: readable from one process
        roof=roof,
        rig=rig,
        layout=capture,
    )
    calibration = capture.write_calibration(rig)
    cameras_toml = write_rig(out_dir / TRUTH_DIR / "cameras.toml", rig)
    markerset = load_markerset(MARKERSET)
    jobs = [_SubjectJob(options, markerset, i, trials_per_subject) for i in range(n_subjects)]
    subjects = tuple(run_jobs(_subject_job, jobs, workers=workers, scheduler=None,
                              desc="synth", progress=progress and workers > 1))  # fmt: skip
    extra = write_nexus_files(capture, rig, subjects) if layout == "nexus" else ()
    extra = write_pose2sim_files(capture, subjects) if layout == "pose2sim" else extra
    session_json = out_dir / TRUTH_DIR / "session.json"
    _write_session_json(options, session_json, n_subjects, trials_per_subject)
    session_toml = write_session_toml(
        capture.session_toml(), _session_entries(options, subjects), solve_model=solve_model
    )
    return SyntheticSession(
        out_dir=out_dir,
        session_toml=session_toml,
        calibration=calibration,
        cameras_toml=cameras_toml,
        session_json=session_json,
        rig=rig,
        roof=roof,
        seed=int(seed),
        rate_hz=float(rate_hz),
        subjects=subjects,
        layout=layout,
        extra_files=extra,
    )
