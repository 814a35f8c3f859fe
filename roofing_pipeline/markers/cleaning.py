"""The cleaning pipeline (fill gaps, low-pass at 20 Hz by default, data checks) and its report.

The report is written beside the cleaned file as `<output stem>.clean.json`
(`walk.trc` -> `walk.clean.json`) unless another path is given.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from roofing_pipeline.atomic import write_text
from roofing_pipeline.errors import MarkerError
from roofing_pipeline.markers.checks import DataWarning, check_markers
from roofing_pipeline.markers.clusters import PLUG_IN_GAIT_CLUSTERS
from roofing_pipeline.markers.filtering import lowpass, short_runs
from roofing_pipeline.markers.gaps import MODEL, NONE, RIGID_BODY, SPLINE, GapFill, fill_gaps
from roofing_pipeline.markers.trajectories import MarkerTrajectories
from roofing_pipeline.rules import check_fields, flag, number, whole

REPORT_SUFFIX = ".clean.json"
REPORT_FORMAT = "roofing-pipeline markers clean report"
REPORT_VERSION = 1


DEFAULT_LOWPASS_HZ = 20.0
# The default filter needs four samples per cut-off period: slower trials keep their samples
# (at 50 Hz a 20 Hz cut-off removes little noise, and bends a tennis serve's hand by 5 cm).
DEFAULT_MIN_RATE_RATIO = 4.0


@dataclass(frozen=True)
class CleanSettings:
    """Parameters of `clean_markers` (SI units); see fill_gaps, lowpass and check_markers.

    lowpass_hz: zero-lag Butterworth cut-off (Hz), None for no filtering. The default, 20 Hz,
        keeps what human motion puts in markers and removes most camera noise: on an
        OpenSim-made 120 Hz trial with 2 mm noise and soft-tissue artefact it took the IK's
        coordinate error from 1.11 to 0.99 deg and its joint-centre error from 2.76 to
        2.45 mm (OpenSim's IK tool on the raw markers: 1.08 deg, 2.70 mm). The default is
        not applied to trials sampled below 80 Hz (the clean report says so).
    lowpass: false for no filtering whatever lowpass_hz says (a session file's way to say
        None, which TOML cannot; `--no-lowpass` on the command line).
    """

    max_gap_s: float = field(default=0.2, metadata=number(at_least=0))
    min_support: int = field(default=3, metadata=whole(at_least=2))
    max_disagreement_m: float = field(default=0.05, metadata=number(above=0))
    lowpass_hz: float | None = field(
        default=DEFAULT_LOWPASS_HZ, metadata=number(above=0, optional=True)
    )
    lowpass: bool = field(default=True, metadata=flag())
    filter_order: int = field(default=4, metadata=whole(at_least=1))
    max_jump_m: float = field(default=0.2, metadata=number(above=0))
    max_speed_m_s: float = field(default=20.0, metadata=number(above=0))
    min_presence: float = field(default=0.1, metadata=number(at_least=0, at_most=1))

    def __post_init__(self) -> None:
        check_fields(self, "settings.clean")


@dataclass(frozen=True)
class CleanReport:
    """What cleaning did: one record per gap, the data-check warnings and the settings.

    clusters_source: where the rigid clusters came from ("built-in Plug-in Gait" or the
        marker set given); unfiltered_runs: present-sample runs too short to low-pass.
    model_filled: samples filled after the IK from the solved pose (trial.model_fill; 0 when
        cleaning ran alone).
    """

    settings: CleanSettings
    clusters_source: str
    clusters: Mapping[str, tuple[str, ...]]
    gaps: tuple[GapFill, ...]
    warnings: tuple[DataWarning, ...]
    unfiltered_runs: int
    missing_before: int
    missing_after: int
    model_filled: int = 0

    def count(self, method: str) -> int:
        """Number of gaps handled by `method` ("spline", "rigid_body", "model" or "none")."""
        return sum(g.method == method for g in self.gaps)


@dataclass(frozen=True)
class CleanResult:
    markers: MarkerTrajectories
    report: CleanReport


def clean_markers(
    markers: MarkerTrajectories,
    *,
    settings: CleanSettings | None = None,
    clusters: Mapping[str, Sequence[str]] | None = None,
    clusters_source: str = "",
    origins: Mapping[str, str] | None = None,
) -> CleanResult:
    """Fill gaps, low-pass when asked, then run the data checks on the result.

    clusters: rigid clusters for long gaps; None uses PLUG_IN_GAIT_CLUSTERS.
    clusters_source: label of the clusters for the report.
    origins: where the settings came from ({"clean.lowpass_hz": "--lowpass-hz"}), named
        when a cut-off is not below the trial's Nyquist frequency (a MarkerError naming the
        trial's file, checked before any work).
    """
    settings = settings or CleanSettings()
    if not settings.lowpass:  # one way to say "off" from here on: lowpass_hz None
        settings = dataclasses.replace(settings, lowpass_hz=None, lowpass=True)
    _check_lowpass(settings, markers, origins or {})
    if clusters is None:
        clusters, clusters_source = PLUG_IN_GAIT_CLUSTERS, "built-in Plug-in Gait"
    filled = fill_gaps(
        markers,
        max_gap_s=settings.max_gap_s,
        min_support=settings.min_support,
        clusters=clusters,
        max_disagreement_m=settings.max_disagreement_m,
    )
    out = filled.markers
    unfiltered = 0
    slow = out.rate_hz < DEFAULT_MIN_RATE_RATIO * DEFAULT_LOWPASS_HZ
    if settings.lowpass_hz == DEFAULT_LOWPASS_HZ and slow:
        settings = dataclasses.replace(settings, lowpass_hz=None)
    if settings.lowpass_hz is not None:
        out = lowpass(out, cutoff_hz=settings.lowpass_hz, order=settings.filter_order)
        unfiltered = short_runs(out, order=settings.filter_order)
    found = check_markers(
        out,
        max_jump_m=settings.max_jump_m,
        max_speed_m_s=settings.max_speed_m_s,
        min_presence=settings.min_presence,
    )
    report = CleanReport(
        settings=settings,
        clusters_source=clusters_source,
        clusters={k: tuple(v) for k, v in clusters.items()},
        gaps=filled.gaps,
        warnings=found,
        unfiltered_runs=unfiltered,
        missing_before=int((~markers.valid).sum()),
        missing_after=int((~out.valid).sum()),
    )
    return CleanResult(out, report)


def _check_lowpass(settings: CleanSettings, markers: MarkerTrajectories, origins) -> None:
    cutoff, nyquist = settings.lowpass_hz, markers.rate_hz / 2.0
    if cutoff is None or cutoff < nyquist:
        return
    default = cutoff == DEFAULT_LOWPASS_HZ and "clean.lowpass_hz" not in origins
    if default and markers.rate_hz < DEFAULT_MIN_RATE_RATIO * DEFAULT_LOWPASS_HZ:
        return  # the default is not applied below 80 Hz
    origin = origins.get("clean.lowpass_hz", "the default")
    raise MarkerError(
        f"{markers.metadata.source_file or 'trajectories'}: settings.clean.lowpass_hz "
        f"{cutoff:g} Hz (from {origin}) must be below the Nyquist frequency {nyquist:g} Hz "
        f"of its {markers.rate_hz:g} Hz samples"
    )


def report_path_for(output: str | Path) -> Path:
    """`walk.c3d` -> `walk.clean.json`, beside the output."""
    output = Path(output)
    return output.with_name(output.stem + REPORT_SUFFIX)


def _finite(value):
    """JSON has no NaN: None instead (recursively)."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_finite(v) for v in value]
    return value


def report_dict(
    report: CleanReport, markers: MarkerTrajectories, *, source: str = "", output: str = ""
) -> dict:
    """The report as JSON-ready data; `markers` are the cleaned trajectories."""
    meta = markers.metadata
    data = {
        "format": REPORT_FORMAT,
        "version": REPORT_VERSION,
        "input": source or meta.source_file,
        "output": output,
        "subject": meta.subject,
        "units_stored": meta.original_units,
        "rate_hz": markers.rate_hz,
        "n_frames": markers.n_frames,
        "first_frame": markers.first_frame,
        "start_time_s": markers.start_time_s,
        "markers": list(markers.labels),
        "non_finite_samples": meta.non_finite_samples,
        "dropped_points": [
            {"label": label, "reason": reason}
            for label, reason in zip(
                meta.dropped_points,
                meta.dropped_reasons or ("",) * len(meta.dropped_points),
                strict=True,
            )
        ],
        "settings": dataclasses.asdict(report.settings),
        "clusters": {"source": report.clusters_source, "clusters": dict(report.clusters)},
        "gap_summary": {
            "gaps": len(report.gaps),
            SPLINE: report.count(SPLINE),
            RIGID_BODY: report.count(RIGID_BODY),
            MODEL: report.count(MODEL),
            NONE: report.count(NONE),
            "missing_samples_before": report.missing_before,
            "missing_samples_after": report.missing_after,
            "filled_samples": int(markers.filled.sum()),
            "model_filled_samples": report.model_filled,
        },
        "gaps": [dataclasses.asdict(g) for g in report.gaps],
        "lowpass": None
        if report.settings.lowpass_hz is None
        else {
            "cutoff_hz": report.settings.lowpass_hz,
            "order": report.settings.filter_order,
            "unfiltered_short_runs": report.unfiltered_runs,
        },
        "warnings": [dataclasses.asdict(w) for w in report.warnings],
    }
    return _finite(data)


def report_text(data: dict) -> str:
    """Report data (from report_dict) as indented, strictly valid JSON text."""
    return json.dumps(data, indent=2, allow_nan=False) + "\n"


def write_report(data: dict, path: str | Path) -> Path:
    """Write report data (from report_dict) as JSON, atomically."""
    path = Path(path)
    write_text(path, report_text(data))
    return path
