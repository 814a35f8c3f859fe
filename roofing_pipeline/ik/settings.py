"""IK settings: every default of the IK engine lives here."""

from __future__ import annotations

from dataclasses import dataclass, field

from roofing_pipeline.rules import check_fields, flag, number, whole


@dataclass(frozen=True)
class IKSettings:
    """Settings of the per-frame weighted marker-tracking solve.

    max_iterations: Levenberg-Marquardt iterations per warm-started frame.
    first_frame_iterations: iterations for a cold start (first frame, re-solves).
    step_tolerance: stop when the largest step component is below this (m or rad).
    cost_tolerance: or when a step lowers the cost by less than this fraction: measured
        after an accepted step, or predicted by the Gauss-Newton model before evaluating the
        next (which is then not taken).
    filled_weight_factor: weight multiplier of gap-filled samples (0..1).
    regularization_m2_per_rad2: pull of every angle towards 0, in cost units (w * m^2) per
        rad^2; tiny, it only fixes directions that no marker determines.
    coupling_m2_per_rad2: pull of coupled coordinates (lumbar/thoracic) towards equal values.
    jump_deg: a frame whose angles move more than this from the previous frame is re-solved.
    error_jump_factor: a frame whose RMS exceeds this times the running median is re-solved.
    high_error_m: per-marker error above which a frame is flagged (OpenSim guideline 4 cm).
    min_root_markers: root-segment markers needed to solve a warm-started frame (a cold
        start always needs 3, for the rigid fit of the root).
    retry_every: frames between two re-solves triggered only by outlying markers.
    restart_error_factor: a marker is an outlier (a wrong branch, worth a re-solve or a
        restart) when its error is above high_error_m and this many times the frame's median
        marker error: a model fitting every marker a few cm off is not in a wrong branch.
    cold_restarts: random restarts of badly fitted limbs after a cold start (0 = none): the
        last resort, counted per frame in ik.h5 (`restarts`).
    restart_patience: the restarts stop after this many in a row that lower the best cost
        by less than 0.1 % (a marker no branch fits, not a wrong branch). On the real ktk and
        pycgm trials every restart that helped was among the first five, the 2nd to 5th
        after up to three that did not; 4 keeps every one of them.
    chunk_frames: frames per work chunk: the memory bound and the parallel unit. Every chunk
        starts cold, so results do not depend on how many workers solve them; a trial of
        4 chunks or more has its last two in halves (ik.chunks.chunk_bounds).
    workers: processes solving chunks in parallel (1 = in process): `ik`'s own and
        workers - 1 worker processes, which read the trial from files in /dev/shm (the
        temporary folder when /dev/shm lacks room) and write their chunks' outputs there.
    min_parallel_frames: trials shorter than this are solved in process: starting worker
        processes costs about a second, more than one core needs for a few thousand frames.
    model_fill: after the IK, place markers that cleaning left missing where the solved pose
        puts them, in frames whose segment is measured by other markers (trial.model_fill).
    model_fill_min_segment_markers: present weighted markers of the marker's segment that
        such a frame needs besides the missing one.
    uncertainty: write every frame's error bars (ik.h5 uncertainty/, ik.uncertainty); off
        by default: they cost 10-14 % of the IK time (README, Measured figures).
    noise_floor_m: the least marker noise (m per axis) the error bars assume, whatever the
        residuals say: a calibrated optical system reconstructs markers to 0.1-0.3 mm, and
        a fit with more freedom than its markers (or noise-free synthetic markers) leaves
        residuals below what the markers can tell.
    uncertainty_stride: frames at most between two frames whose covariance is computed
        (ik.uncertainty_chunk: interpolated linearly between them).
    uncertainty_anchor_deg: or fewer, where a coordinate or the root turns by more than this
        since the last such frame.
    uncertainty_settle_frames: a spell of frames on a coordinate's bound, or off it, shorter
        than this takes the state of the spell before it (ik.uncertainty_chunk.settled): a
        coordinate that flickers onto its bound would otherwise make two anchors a flicker.
    """

    max_iterations: int = field(default=25, metadata=whole(at_least=1))
    first_frame_iterations: int = field(default=300, metadata=whole(at_least=1))
    step_tolerance: float = field(default=1e-6, metadata=number(above=0))
    cost_tolerance: float = field(default=1e-6, metadata=number(above=0))
    filled_weight_factor: float = field(default=0.5, metadata=number(at_least=0, at_most=1))
    regularization_m2_per_rad2: float = field(default=1e-7, metadata=number(at_least=0))
    coupling_m2_per_rad2: float = field(default=1e-2, metadata=number(at_least=0))
    jump_deg: float = field(default=45.0, metadata=number(above=0))
    error_jump_factor: float = field(default=4.0, metadata=number(above=0))
    high_error_m: float = field(default=0.04, metadata=number(above=0))
    min_root_markers: int = field(default=2, metadata=whole(at_least=1))
    chunk_frames: int = field(default=250, metadata=whole(at_least=1))
    cold_restarts: int = field(default=12, metadata=whole(at_least=0))
    restart_patience: int = field(default=4, metadata=whole(at_least=1))
    retry_every: int = field(default=10, metadata=whole(at_least=1))
    restart_error_factor: float = field(default=3.0, metadata=number(above=0))
    workers: int = field(default=2, metadata=whole(at_least=1))
    min_parallel_frames: int = field(default=5000, metadata=whole(at_least=0))
    model_fill: bool = field(default=True, metadata=flag())
    model_fill_min_segment_markers: int = field(default=2, metadata=whole(at_least=1))
    uncertainty: bool = field(default=False, metadata=flag())
    noise_floor_m: float = field(default=0.0002, metadata=number(at_least=0))
    uncertainty_stride: int = field(default=24, metadata=whole(at_least=1))
    uncertainty_anchor_deg: float = field(default=45.0, metadata=number(at_least=0))
    uncertainty_settle_frames: int = field(default=48, metadata=whole(at_least=1))

    def __post_init__(self) -> None:
        check_fields(self, "settings.ik")
