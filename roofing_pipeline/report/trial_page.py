"""The report page of one trial: figures, verdict and reprojection check in one HTML file.

write_trial_report writes `report.html` and `verdict.json` into the output folder (by
default `<trial folder>/report/`), each atomically.
"""

from __future__ import annotations

import dataclasses
import json
import shutil
from dataclasses import dataclass
from pathlib import Path

from roofing_pipeline.atomic import atomic_dir, write_text
from roofing_pipeline.errors import InputFileError
from roofing_pipeline.report import fig_markers, fig_subject, fig_trajectories, sections
from roofing_pipeline.report.html import badge, esc, page, section
from roofing_pipeline.report.plotly_js import plotly_file_name, plotly_head, write_plotly
from roofing_pipeline.report.references import MotData, TruthData, read_mot, read_truth
from roofing_pipeline.report.reprojection import Reprojection, TrialVideos, reprojection_views
from roofing_pipeline.report.sections import Figure
from roofing_pipeline.report.trial_data import TrialData, read_trial
from roofing_pipeline.report.verdict import Thresholds, Verdict, evaluate, verdict_dict
from roofing_pipeline.report.viewer import viewer_html
from roofing_pipeline.report.viewer_video import MEDIA_DIR, video_thumbnails

PAGE_FILE = "report.html"
VERDICT_FILE = "verdict.json"
SCALE_REPORT = "scale_report.json"


@dataclass(frozen=True)
class TrialPage:
    """A built page: its HTML, verdict, figures (static or interactive) by key and
    reprojection views."""

    html: str
    verdict: Verdict
    figures: dict[str, Figure | None]
    reprojection: Reprojection | None
    media: dict[str, bytes] = dataclasses.field(default_factory=dict)


def find_subject_dir(trial: TrialData, given: Path | None = None) -> Path | None:
    """The subject folder: given, else ik.h5's subject_dir, else <run>/subjects/<subject>."""
    if given is not None:
        if not (given / SCALE_REPORT).is_file():
            raise InputFileError(given / SCALE_REPORT, "missing: not a subject folder")
        return given
    candidates = []
    stored = trial.attrs.get("subject_dir")
    if stored:
        candidates.append(Path(stored))
    parents = trial.folder.resolve().parents
    if len(parents) > 2:  # a run folder: <run>/trials/<subject>/<trial>
        candidates.append(parents[2] / "subjects" / trial.folder.resolve().parent.name)
    return next((p for p in candidates if (p / SCALE_REPORT).is_file()), None)


def _scale_report(subject_dir: Path | None) -> dict | None:
    if subject_dir is None:
        return None
    path = subject_dir / SCALE_REPORT
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise InputFileError(path, f"invalid JSON ({exc})") from None


def trial_figures(
    trial: TrialData,
    thresholds: Thresholds,
    *,
    truth: TruthData | None = None,
    reference: MotData | None = None,
    scale_report: dict | None = None,
) -> dict[str, Figure | None]:
    """Every figure of the page by key (None where the data for it is missing)."""
    guides = fig_markers.trial_guides(thresholds)
    figures = {
        "keypoint_angles": fig_trajectories.keypoint_angle_figure(trial, truth),
        "coordinates": fig_trajectories.coordinate_figure(trial, truth, reference),
        "marker_error": fig_markers.marker_error_figure(trial, thresholds),
        "marker_rms": fig_markers.marker_bar_figure(
            trial.per_marker_rms_m(), guides, title="RMS per marker over the trial, worst first",
            xlabel="marker RMS error (mm)",
        ),
        "gap_map": fig_markers.gap_map_figure(trial),
    }  # fmt: skip
    if scale_report is not None:
        figures["scale_factors"] = fig_subject.scale_factor_figure(scale_report)
        figures["static_errors"] = fig_subject.static_error_figure(scale_report)
    return figures


def _caption(fig: Figure | None, what: str) -> str:
    if fig is None:
        return ""
    labels = sorted({label for labels in fig.series.values() for label in labels})
    return f"{what}; series on each axes: {', '.join(labels)}"


def _trajectory_sections(figs: dict, reference: MotData | None) -> str:
    angles = sections.figure_html(
        figs["keypoint_angles"], "keypoint_angles", missing="",
        caption=_caption(figs["keypoint_angles"], "intrinsic ZXY angles of each keypoint (deg)"),
    )  # fmt: skip
    missing = "The reference shares no column name with the model coordinates."
    coords = sections.figure_html(
        figs["coordinates"], "coordinates", missing=missing,
        caption=_caption(figs["coordinates"], "model coordinates (deg; pelvis translation m)"),
    )  # fmt: skip
    where = f" against {reference.path}" if reference is not None else ""
    return section("Joint angles", angles, element_id="angles") + section(
        f"Model coordinates{where}", coords, element_id="coordinates"
    )


def _marker_section(figs: dict) -> str:
    body = sections.figure_html(figs["marker_error"], "marker_error", missing="")
    body += sections.figure_html(figs["marker_rms"], "marker_rms", missing="")
    return section("Marker errors", body, element_id="markers")


def _header(trial: TrialData, verdict: Verdict, index_href: str | None) -> str:
    links = [("motion", "3D viewer"), ("summary", "Summary"), ("verdict", "Verdict"),
             ("angles", "Joint angles"), ("coordinates", "Coordinates"),
             ("markers", "Marker errors"), ("gaps", "Gaps"),
             ("subject", "Subject"), ("reprojection", "Reprojection")]  # fmt: skip
    nav = "".join(f'<a href="#{k}">{esc(v)}</a>' for k, v in links)
    if index_href:
        nav = f'<a href="{esc(index_href)}">&larr; all trials</a>' + nav
    title = f"{esc(trial.subject)} / {esc(trial.name)}"
    return f"<h1>Trial {title} {badge(verdict.passed)}</h1><nav>{nav}</nav>"


def build_trial_page(
    trial: TrialData,
    *,
    thresholds: Thresholds | None = None,
    truth: TruthData | None = None,
    reference: MotData | None = None,
    subject_dir: Path | None = None,
    video: TrialVideos | None = None,
    index_href: str | None = None,
    plotly_src: str | None = None,
) -> TrialPage:
    """Evaluate the trial and lay out its page (nothing written). plotly_src: the page's
    relative URL of plotly.js (default: beside the page, as write_trial_report puts it)."""
    thresholds = thresholds or Thresholds()
    verdict = evaluate(trial, thresholds)
    report = _scale_report(subject_dir)
    figs = trial_figures(trial, thresholds, truth=truth, reference=reference, scale_report=report)
    reproj = reprojection_views(video, trial, truth=truth) if video is not None else None
    thumbnails = video_thumbnails(video, trial) if video is not None else None
    motion = section("3D viewer", viewer_html(trial, thresholds, video=thumbnails),
                     element_id="motion")  # fmt: skip
    compared = {"truth": truth.path if truth else None,
                "reference": reference.path if reference else None}  # fmt: skip
    body = "".join((
        _header(trial, verdict, index_href),
        motion,
        sections.summary_section(trial, compared),
        sections.verdict_section(verdict, VERDICT_FILE),
        _trajectory_sections(figs, reference),
        _marker_section(figs),
        sections.gaps_section(trial, figs["gap_map"]),
        sections.subject_section(report, subject_dir, figs),
        sections.reprojection_section(reproj),
    ))  # fmt: skip
    head = plotly_head(plotly_src or plotly_file_name())
    html = page(f"{trial.subject} / {trial.name}: quality report", body, head=head)
    media = thumbnails.files() if thumbnails is not None else {}
    return TrialPage(html, verdict, figs, reproj, media)


def write_page(page_: TrialPage, out_dir: Path) -> Path:
    """Write the page's media folder, verdict.json and report.html into out_dir, each
    atomically, the page last (it never names a file not yet there); returns its path."""
    if page_.media:
        with atomic_dir(out_dir / MEDIA_DIR) as tmp:
            for name, data in page_.media.items():
                target = tmp / Path(name).relative_to(MEDIA_DIR)
                target.parent.mkdir(parents=True, exist_ok=True)
                target.write_bytes(data)
    elif (out_dir / MEDIA_DIR).is_dir():  # an earlier page's: this one names none
        shutil.rmtree(out_dir / MEDIA_DIR)
    verdict = json.dumps(verdict_dict(page_.verdict), indent=2, allow_nan=False)
    write_text(out_dir / VERDICT_FILE, verdict + "\n")
    return write_text(out_dir / PAGE_FILE, page_.html)


def _metres(trial) -> frozenset[str]:
    return frozenset(
        n for n, u in zip(trial.coordinate_names, trial.coordinate_units, strict=True) if u == "m"
    )


def write_trial_report(
    trial_dir: str | Path,
    *,
    reference_mot: str | Path | None = None,
    truth_h5: str | Path | None = None,
    subject_dir: str | Path | None = None,
    video: TrialVideos | None = None,
    out_dir: str | Path | None = None,
    thresholds: Thresholds | None = None,
    index_href: str | None = None,
) -> Path:
    """Write the page and verdict of a trial folder; returns the path of report.html.

    out_dir: default <trial_dir>/report. index_href: link back to a run's index page.
    """
    trial = read_trial(trial_dir)
    built = build_trial_page(
        trial,
        thresholds=thresholds,
        truth=read_truth(truth_h5) if truth_h5 is not None else None,
        reference=read_mot(reference_mot, translational=_metres(trial))
        if reference_mot is not None
        else None,
        subject_dir=find_subject_dir(trial, Path(subject_dir) if subject_dir else None),
        video=video,
        index_href=index_href,
    )
    out = Path(out_dir) if out_dir is not None else trial.folder / "report"
    write_plotly(out)
    return write_page(built, out)
