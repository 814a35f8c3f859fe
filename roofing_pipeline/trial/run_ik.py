"""The `ik` step: read and clean a trial, solve it chunk by chunk, stream every output."""

from __future__ import annotations

import contextlib
import dataclasses
import itertools
import json
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np
from tqdm import tqdm

from roofing_pipeline.atomic import atomic_dir
from roofing_pipeline.errors import SolverError
from roofing_pipeline.ik import io as ik_io
from roofing_pipeline.ik import text as ik_text
from roofing_pipeline.ik.chunks import chunk_bounds
from roofing_pipeline.ik.flags import FrameFlag
from roofing_pipeline.ik.pose import (
    coordinate_names,
    coordinate_rotational,
    pose_maker,
    root_angle_columns,
    unwrap_columns,
)
from roofing_pipeline.ik.pose_maker import ChunkOutputMaker, ChunkOutputs
from roofing_pipeline.ik.problem import build_ik_problem, undetermined_coordinates
from roofing_pipeline.ik.settings import IKSettings
from roofing_pipeline.ik.trial import (
    ChunkPool,
    batched,
    in_process,
    no_frame_solved_reason,
    solve_chunks_then,
    trial_inputs,
)
from roofing_pipeline.ik.uncertainty_io import write_uncertainty
from roofing_pipeline.ik.uncertainty_jacobians import uncertainty_maker
from roofing_pipeline.ik.uncertainty_trial import TrialUncertainty
from roofing_pipeline.markers.cleaning import (
    CleanSettings,
    clean_markers,
    report_dict,
    write_report,
)
from roofing_pipeline.markers.io import read_markers
from roofing_pipeline.markers.lab_frame import R_LAB_FILE
from roofing_pipeline.markers.peek import frame_count_hint
from roofing_pipeline.markers.up_axis import settle_up, up_evidence
from roofing_pipeline.provenance import sha256_file, versions
from roofing_pipeline.subject.folder import SubjectFolder, load_subject
from roofing_pipeline.trial.marker_record import marker_record
from roofing_pipeline.trial.model_fill import ModelFiller, ModelFillResult
from roofing_pipeline.trial.stats import ErrorStats
from roofing_pipeline.trial.window import choose_solve_window, cut_to_window

OUTPUT_BATCH_FRAMES = 4000
IK_H5, MOT, STO, REPORT, CLEAN_REPORT = (
    "ik.h5",
    "ik.mot",
    "marker_errors.sto",
    "ik_report.json",
    "markers.clean.json",
)


ROOT_CONVENTIONS = {
    "lab_zxy": "pelvis_tx/ty/tz: root position in the lab (m); pelvis_rz/rx/ry: intrinsic ZXY "
    "angles of the root in the model world (rad)",
    "osim": "the OpenSim root joint's coordinates: translations (m) in its parent frame in "
    "ground (the model world), rotations (rad) body-fixed about its axes, as OpenSim defines them",
}


@dataclass(frozen=True)
class IKOptions:
    """Settings of the `ik` step: marker cleaning, the IK engine, and the frames to solve.

    time_range_s: (start, end) in s on the trial's clock (None: the IK setup's range on its
        own trial, else the whole trial; trial.window).
    origins: where settings that are not defaults came from ({"clean.lowpass_hz":
        "--lowpass-hz"}), named by errors that judge a value against the trial.
    """

    clean: CleanSettings = dataclasses.field(default_factory=CleanSettings)
    ik: IKSettings = dataclasses.field(default_factory=IKSettings)
    time_range_s: tuple[float, float] | None = None
    origins: Mapping[str, str] = dataclasses.field(default_factory=dict)


def _h5_writer(h5, subject: SubjectFolder, problem, hinge, attrs: dict) -> ik_io.IKH5Writer:
    kps = subject.human.definition.keypoints
    return ik_io.IKH5Writer(
        h5,
        coordinate_names=coordinate_names(subject.human),
        coordinate_rotational=coordinate_rotational(subject.human),
        marker_names=problem.marker_names,
        keypoint_names=tuple(k.name for k in kps),
        hinge=hinge,
        nq=subject.human.model.nq,
        attrs=attrs,
        chunk_rows=problem.settings.chunk_frames,
    )


def run_ik(
    trial_path: str | Path,
    subject_dir: str | Path,
    out_dir: str | Path,
    options: IKOptions | None = None,
    *,
    progress: bool = True,
    cache_dir: Path | None = None,
    lab_up: str | None = None,
    units: str | None = None,
) -> dict:
    """Solve a trial and write ik.h5, ik.mot, marker_errors.sto and ik_report.json to out_dir.

    lab_up: the trial file's up axis ("Z", "Y"; None: the file's declaration, else what its
        markers tell, else the subject's static's; markers.up_axis, checked in every case).
    units: the length unit of a trial file that does not say ("mm", "cm", "m"; --units).

    Returns the report (also written as ik_report.json). The folder appears only when all
    outputs are complete.
    """
    options = options or IKOptions()
    trial_path, out_dir = Path(trial_path), Path(out_dir)
    with _early_pool(trial_path, options.ik) as pool:
        return _run_ik(
            trial_path, subject_dir, out_dir, options,
            progress=progress, cache_dir=cache_dir, pool=pool, lab_up=lab_up, units=units,
        )  # fmt: skip


def _early_pool(trial_path: Path, settings: IKSettings):
    """The chunk workers, started now when the trial will use them, so that they are up
    once the trial is read and cleaned (a context manager; a null one otherwise)."""
    frames = frame_count_hint(trial_path)
    if settings.workers <= 1 or frames is None or frames < settings.min_parallel_frames:
        return contextlib.nullcontext(None)
    return ChunkPool(settings.workers)


def _run_ik(trial_path, subject_dir, out_dir, options, *, progress, cache_dir, pool, lab_up,
            units):  # fmt: skip
    subject = load_subject(subject_dir)
    raw = read_markers(trial_path, lab_up=lab_up, units=units)
    # the trial's own up axis, checked by its markers against the setting, the file's
    # declaration or else the subject's static (markers.up_axis)
    evidence = up_evidence(raw.positions_m, read_up=raw.metadata.lab_up)
    raw = settle_up(raw, evidence, prior=subject.static_up(), what="trial")
    ms = subject.markerset
    cleaned = clean_markers(
        raw,
        settings=options.clean,
        clusters=ms.clusters,
        clusters_source=f"marker set {ms.name}",
        origins=options.origins,
    )
    window = choose_solve_window(
        raw,
        trial_path,
        time_range_s=options.time_range_s,
        setup=subject.human.definition.ik_window,
    )
    window_info = window.as_dict(raw) | {"trial_frames": raw.n_frames}
    raw, cleaned = cut_to_window(raw, cleaned, window)
    markers = cleaned.markers
    problem = build_ik_problem(subject.human, ms, options.ik, cache_dir=cache_dir)
    maker = pose_maker(subject.human, cache_dir=cache_dir)  # compiled before the clock starts
    rotational = coordinate_rotational(subject.human)
    # A chunk's outputs are made where it was solved in the workers (when that needs no
    # Pinocchio), which this process writes. Solved here, they are made here by batches of
    # OUTPUT_BATCH_FRAMES: a call per chunk cost more than the outputs of its frames, and each
    # switch between solving and making outputs refills the caches (with error bars, on the
    # 6000-frame bench trial: 14 % more time by 1000 frames, 8 % by 4000, of which nothing
    # beyond the error bars' own time; ~5 kB a frame held).
    hinge = np.array([k.hinge for k in subject.human.definition.keypoints], bool)
    bars = None
    if options.ik.uncertainty:
        bars = uncertainty_maker(subject.human, problem, cache_dir=cache_dir,
                                 trial_frames=markers.n_frames)  # fmt: skip
    make = ChunkOutputMaker(maker, rotational, hinge, bars)
    here = in_process(problem, markers, pool=pool)
    then = make if maker.worker_safe and not here else None
    # the solver's inputs, made once: the solve here reads them, and so do the error bars
    # of outputs made here
    inputs = trial_inputs(problem, markers) if here or (then is None and bars) else None
    if pool:
        pool.prepare(problem, then)  # the workers load it while this process reads on
    masks = _masks(problem.marker_names, raw)
    subject_name, input_sha256 = raw.metadata.subject, sha256_file(trial_path)
    file_up, file_up_source = raw.metadata.lab_up, raw.metadata.lab_up_source
    del raw  # long trials: keep one copy of the positions, the cleaned one
    names = coordinate_names(subject.human)
    free_names = tuple(c.name for c in subject.human.free_coordinates)
    undetermined = undetermined_coordinates(problem, free_names)
    attrs = {
        "units": "SI: metres, radians, seconds (rotations/zxy_deg in degrees)",
        "lab_frame": "lab frame, Z up: the file's axes rotated by R_lab_file (v_lab = "
        "R_lab_file @ v_file; identity for a Z-up file); model world = R_model_lab @ lab",
        "lab_up": f"{file_up} ({file_up_source})",
        "lab_up_evidence": {"axis": file_up, "source": file_up_source, **evidence.to_dict()},
        "R_lab_file": R_LAB_FILE[file_up].tolist(),
        "R_model_lab": subject.human.definition.R_model_lab.tolist(),
        "model": subject.human.definition.name,
        "model_kind": subject.human.definition.kind,
        "root_coordinates": ROOT_CONVENTIONS[subject.human.root.kind],
        "rate_hz": markers.rate_hz,
        "first_frame": markers.first_frame,
        "start_time_s": markers.start_time_s,
        "solve_window": window_info,
        "input_file": str(trial_path),
        "input_sha256": input_sha256,
        "subject_dir": str(subject_dir),
        "subject_name": subject_name,
        "settings": dataclasses.asdict(options),
        "versions": versions(),
        "flag_bits": {f.name: int(f) for f in FrameFlag if f},
        # Moved by no weighted marker: held at their default by the regularisation.
        "undetermined_coordinates": list(undetermined),
    }
    stats = ErrorStats(problem.marker_names)
    filler = ModelFiller(
        problem, markers, min_segment_markers=options.ik.model_fill_min_segment_markers
    )
    time_s = markers.time_s
    uncertainty = TrialUncertainty(markers.n_frames) if bars else None
    t0, cpu_start_s = time.perf_counter(), time.process_time()
    with atomic_dir(out_dir) as tmp:
        with (
            h5py.File(tmp / IK_H5, "w") as h5,
            (tmp / MOT).open("w") as mot,
            (tmp / STO).open("w") as sto,
            tqdm(
                total=markers.n_frames, unit="frame", desc=trial_path.name, disable=not progress
            ) as bar,
        ):
            angles, last = root_angle_columns(subject.human), None
            chunks = solve_chunks_then(
                problem, markers, then, on_frames=bar.update, pool=pool, inputs=inputs
            )
            # outputs by OUTPUT_BATCH_FRAMES: their cost is mostly per call (HDF5, NumPy per joint);
            # in parallel, the last chunks alone (batched)
            bounds = chunk_bounds(markers.n_frames, options.ik.chunk_frames)
            alone = bounds[max(len(bounds) - 4, 0)] if pool else None
            batches = batched(chunks, min_frames=OUTPUT_BATCH_FRAMES, alone_from=alone)
            # the first batch before ik.h5's datasets are made (10 ms): the workers are on
            # the trial meanwhile
            first = next(batches, None)
            writer = _h5_writer(h5, subject, problem, hinge, attrs)
            mot.write(ik_text.mot_header(trial_path.stem, markers.n_frames, names))
            sto.write(ik_text.marker_errors_header(trial_path.stem, markers.n_frames))
            for start, chunk, made in itertools.chain([first] if first else [], batches):
                t = time_s[start : start + len(chunk.flags)]
                if made is None:
                    made = make.outputs(t, chunk, inputs.frames(start, len(t)) if bars else None)
                pose, mot_lines, last = _unwrapped(made, angles, last, t, rotational)
                writer.append(t, pose, chunk, made.rotations)
                mot.write("".join(mot_lines))
                sto.write("".join(made.sto_lines))
                solved = np.isfinite(pose.q[:, 0])
                if uncertainty is not None:
                    uncertainty.add(start, made.uncertainty, solved)
                stats.add(chunk.marker_errors_m, chunk.flags, solved, chunk.restarts)
                if options.ik.model_fill:
                    filler.add(start, chunk)
            if not stats.solved:  # outputs of nothing are an error, not a result
                raise SolverError(no_frame_solved_reason(problem, markers))
            if uncertainty is not None:
                applied_hz = cleaned.report.settings.lowpass_hz
                t_bars = time.perf_counter()
                levels = write_uncertainty(
                    h5, uncertainty, hinge=hinge, floor_m=options.ik.noise_floor_m,
                    attrs=_uncertainty_attrs(options, applied_hz, markers.rate_hz),
                    library=bars.library(),
                )  # fmt: skip
                attrs["uncertainty_noise_levels"] = levels.as_dict()
                bars_seconds = uncertainty.seconds + time.perf_counter() - t_bars
            seconds, cpu_s = time.perf_counter() - t0, time.process_time() - cpu_start_s
            fill = filler.result(cleaned.report.gaps)
            masks.update(_model_masks(problem.marker_names, fill))
            for key, mask in masks.items():
                ds = h5.create_dataset(key, data=mask, **ik_io.compression_for(mask.dtype))
                ds.attrs["marker_order"] = "marker_names"
            h5["markers/measured_lab_m"].attrs["units"] = "m"
            h5["markers/measured_lab_m"].attrs["convention"] = (
                "cleaned markers in the lab frame, gap fills (see markers/filled) and model "
                "fills (markers/model_filled) included, NaN where missing"
            )
        report = _report(stats, seconds, trial_path, attrs)
        if uncertainty is not None:  # their own time: covariances (summed over processes), writing
            report["uncertainty_seconds"] = bars_seconds
        # who solved the chunks: a worker that got few tells of a slow start or a busy machine
        report["chunks"] = len(bounds) - 1
        report["chunks_by_workers"] = list(pool.worker_chunks) if pool else []
        report.update(_busy(seconds, [cpu_s, *(pool.worker_cpu_s if pool else [])]))
        report["model_filled_samples"] = fill.samples
        # classes and static residuals of the markers, for the verdict (report.verdict)
        report["markers"] = marker_record(subject, problem.marker_names)
        (tmp / REPORT).write_text(json.dumps(report, indent=2) + "\n")
        clean_report = dataclasses.replace(
            cleaned.report,
            gaps=fill.gaps,
            missing_after=int((~fill.markers.valid).sum()),
            model_filled=fill.samples,
        )
        clean = report_dict(clean_report, fill.markers, source=str(trial_path))
        write_report(clean, tmp / CLEAN_REPORT)
    return report


def _uncertainty_attrs(options: IKOptions, lowpass_hz: float | None, rate_hz: float) -> dict:
    """What the error bars depend on besides the residuals (ik.h5 uncertainty/ attributes);
    lowpass_hz: the cut-off cleaning applied (None: none)."""
    return {
        "lowpass_hz": "none" if lowpass_hz is None else lowpass_hz,
        "rate_hz": rate_hz,
        "anchors": f"covariances at anchor frames (every {options.ik.uncertainty_stride} "
        f"frames at most, or where a coordinate turned by {options.ik.uncertainty_anchor_deg} "
        "deg, and where the markers or the coordinates on a bound change, spells on or off "
        f"a bound shorter than {options.ik.uncertainty_settle_frames} frames taking the state "
        "before them), interpolated linearly between them",
    }


def _masks(names: tuple[str, ...], raw) -> dict[str, np.ndarray]:
    """(F, M) mask in marker-set order: present in the file."""
    valid = raw.valid  # `valid` is derived: compute it once
    present = np.zeros((raw.n_frames, len(names)), bool)
    for k, name in enumerate(names):
        if name in raw.labels:
            present[:, k] = valid[:, raw.index(name)]
    return {"markers/present": present}


def _model_masks(names: tuple[str, ...], fill: ModelFillResult) -> dict[str, np.ndarray]:
    """In marker-set order: (F, M) filled by any method, filled by the model, and the
    (F, M, 3) cleaned positions in the lab (m, float32; NaN where missing)."""
    markers = fill.markers
    filled = np.zeros((markers.n_frames, len(names)), bool)
    model = np.zeros_like(filled)
    positions = np.full((markers.n_frames, len(names), 3), np.nan, np.float32)
    for k, name in enumerate(names):
        if name in markers.labels:
            j = markers.index(name)
            filled[:, k], model[:, k] = markers.filled[:, j], fill.model_filled[:, j]
            positions[:, k] = markers.positions_m[:, j]
    return {
        "markers/filled": filled,
        "markers/model_filled": model,
        "markers/measured_lab_m": positions,
    }


def _unwrapped(made: ChunkOutputs, angles, last, time_s, rotational):
    """The batch's pose with its root angles unwrapped (pose.unwrap_columns) and its .mot
    lines, rewritten where that changed a row; returns (pose, lines, the last unwrapped
    row)."""
    pose, lines = made.pose, made.mot_lines
    coordinates, last = unwrap_columns(pose.coordinates, angles, last)
    changed = np.flatnonzero(np.any(coordinates[:, angles] != pose.coordinates[:, angles], axis=1))
    # a subject past 180 deg of heading (every batch of the bench trial, which faces near it)
    if len(changed):
        rows = ik_text.mot_rows(time_s[changed], rotational, coordinates[changed])
        lines = lines.copy()
        lines[changed] = ik_text.format_lines(rows)
    return dataclasses.replace(pose, coordinates=coordinates), lines, last


def _busy(seconds: float, cpu_s: list[float]) -> dict:
    """How busy the processes kept while the trial was solved and written: their CPU seconds
    (`ik`'s process first) and that sum over processes x solve seconds. Below 1 is time a
    process waited (for another's chunk, at the trial's end); a machine whose cores run
    slower does not lower it, only the frames/s."""
    busy = sum(cpu_s) / (len(cpu_s) * seconds) if seconds > 0 else None
    return {"cpu_seconds_by_process": cpu_s, "processes_busy": busy}


def _report(stats: ErrorStats, seconds: float, trial_path: Path, attrs: dict) -> dict:
    summary = stats.summary()
    summary["frames_per_second"] = stats.frames / seconds if seconds > 0 else None
    summary["solve_seconds"] = seconds
    summary["flag_counts"] = {FrameFlag(k).name: v for k, v in sorted(stats.flag_counts.items())}
    summary["undetermined_coordinates"] = attrs["undetermined_coordinates"]
    if "uncertainty_noise_levels" in attrs:
        summary["uncertainty_noise_levels"] = attrs["uncertainty_noise_levels"]
    summary["solve_window"] = attrs["solve_window"]
    summary["lab_up"] = attrs["lab_up_evidence"]
    summary["input_file"] = str(trial_path)
    summary["input_sha256"] = attrs["input_sha256"]
    summary["versions"] = attrs["versions"]
    return summary
