"""`roofing-pipeline markers inspect|clean`: read C3D/TRC markers, fill gaps, check the data."""

from __future__ import annotations

import argparse
import textwrap
from collections import defaultdict
from pathlib import Path

from roofing_pipeline.cli.arguments import (
    add_lab_up,
    add_units,
    clean_from_flags,
    non_negative,
    positive,
)
from roofing_pipeline.markers.labels import DUPLICATE_POLICIES, RAISE

_WIDTH = 96


def register(subparsers) -> None:
    group = subparsers.add_parser("markers", help="read, inspect and clean marker trajectories")
    sub = group.add_subparsers(dest="markers_command", metavar="ACTION", required=True)

    p = sub.add_parser("inspect", help="rate, frames, units, markers, gaps and dropped points")
    p.add_argument("file", type=Path, help="C3D or TRC file")
    _add_read_options(p)
    p.set_defaults(run=run_inspect)

    p = sub.add_parser("clean", help="fill gaps, optionally low-pass, check; write C3D or TRC")
    p.add_argument("input", type=Path, help="C3D or TRC file")
    p.add_argument("-o", "--output", type=Path, required=True, help="output .c3d or .trc")
    p.add_argument("--max-gap-s", type=non_negative, help="longest spline gap (s, default 0.2)")
    p.add_argument(
        "--lowpass-hz",
        type=positive,
        default=None,
        help="Butterworth cut-off (Hz, default 20; the default skips trials below 80 Hz)",
    )
    p.add_argument("--no-lowpass", action="store_true", help="do not low-pass the markers")
    p.add_argument("--markerset", metavar="NAME|PATH", help="marker set giving rigid clusters")
    p.add_argument("--report", type=Path, help="JSON report path (default OUT stem + .clean.json)")
    p.add_argument("--trc-units", choices=("mm", "m"), default="mm", help="units of TRC output")
    p.add_argument("--subject-prefix", action="store_true", help="write labels as Subject:Marker")
    _add_read_options(p)
    p.set_defaults(run=run_clean)


def _add_read_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--subject", help="keep the markers of this subject (Subject:Marker labels)")
    p.add_argument(
        "--duplicates",
        choices=DUPLICATE_POLICIES,
        default=RAISE,
        help="repeated marker label: stop with an error, or keep the first (warning)",
    )
    add_lab_up(p)
    add_units(p)


def _read(args: argparse.Namespace, path: Path):
    from roofing_pipeline.markers.io import read_markers

    return read_markers(
        path, subject=args.subject, duplicates=args.duplicates, lab_up=args.lab_up, units=args.units
    )


def _wrapped(names, indent: str = "  ") -> list[str]:
    return textwrap.wrap(
        " ".join(names), width=_WIDTH, initial_indent=indent, subsequent_indent=indent
    )


def inspect_lines(markers) -> list[str]:
    """The text `markers inspect` prints for a trajectories record."""
    from roofing_pipeline.markers.gaps import summarize_gaps

    meta = markers.metadata
    rate = markers.rate_hz
    lines = [
        f"file: {meta.source_file}",
        f"software: {meta.manufacturer or 'unknown'}",
        f"subject: {meta.subject or 'unknown'}",
        f"rate: {rate:g} Hz",
        f"frames: {markers.n_frames} (first frame {markers.first_frame}, "
        f"{markers.n_frames / rate:.3f} s from {markers.start_time_s:g} s)",
        f"units as stored: {meta.original_units}",
        f"lab up axis: {meta.lab_up} ({meta.lab_up_source}; read into the Z-up lab frame)",
        f"up axis the markers tell: {_markers_up(markers)}",
        f"markers ({markers.n_markers}):",
        *_wrapped(markers.labels),
        f"{'marker':<12}{'missing':>8}{'gaps':>6}  longest gap",
    ]
    for s in summarize_gaps(markers):
        longest = f"{s.longest_gap_frames} frames ({s.longest_gap_frames / rate:.3f} s)"
        lines.append(f"{s.marker:<12}{s.missing_frames:>8}{s.n_gaps:>6}  {longest}")
    if meta.non_finite_samples:
        lines.append(
            f"dropped samples: {meta.non_finite_samples} (numbers that are not finite: nan, "
            "inf, out of range; read as missing)"
        )
    lines.append(f"dropped points ({len(meta.dropped_points)}):")
    by_reason = defaultdict(list)
    reasons = meta.dropped_reasons or ("dropped",) * len(meta.dropped_points)
    for label, reason in zip(meta.dropped_points, reasons, strict=True):
        by_reason[reason].append(label)
    for reason, labels in by_reason.items():
        lines.append(f"  {reason} ({len(labels)}):")
        lines.extend(_wrapped(labels, indent="    "))
    return lines


def _markers_up(markers) -> str:
    from roofing_pipeline.markers.up_axis import up_evidence

    evidence = up_evidence(markers.positions_m, read_up=markers.metadata.lab_up)
    return f"{evidence.says() or 'cannot tell'} ({evidence.describe()})"


def run_inspect(args: argparse.Namespace) -> int:
    markers = _read(args, args.file)
    print("\n".join(inspect_lines(markers)))
    return 0


def _clusters(args: argparse.Namespace):
    """(clusters, source) from --markerset, or (None, "") for the built-in table."""
    if not args.markerset:
        return None, ""
    # Only the CLI joins the two: the markers package stays upstream of the model package.
    from roofing_pipeline.model.markerset_io import load_markerset

    markerset = load_markerset(args.markerset)
    return {k: tuple(v) for k, v in markerset.clusters.items()}, f"marker set {args.markerset}"


def _summary_lines(result, output: Path, report_path: Path) -> list[str]:
    from roofing_pipeline.markers.gaps import NONE, RIGID_BODY, SPLINE

    report = result.report
    lines = [
        f"gaps: {len(report.gaps)} ({report.count(SPLINE)} spline, "
        f"{report.count(RIGID_BODY)} rigid body, {report.count(NONE)} left missing); "
        f"missing samples {report.missing_before} -> {report.missing_after}",
    ]
    for gap in report.gaps:
        if not gap.filled:
            lines.append(
                f"  left missing: {gap.marker} from frame {gap.start_frame}, "
                f"{gap.length_frames} frames ({gap.length_s:.3f} s): {gap.detail}"
            )
    lines += [f"check: {w.message}" for w in report.warnings]
    lines += [f"wrote {output}", f"wrote {report_path}"]
    return lines


def run_clean(args: argparse.Namespace) -> int:
    from roofing_pipeline.atomic import atomic_files, prepare_output
    from roofing_pipeline.markers.cleaning import (
        CleanSettings,
        clean_markers,
        report_dict,
        report_path_for,
        report_text,
    )
    from roofing_pipeline.markers.io import check_output_suffix, in_file_axes, write_markers

    output = check_output_suffix(args.output)
    report_path = args.report or report_path_for(output)
    for path in (output, report_path):  # before the work: a bad path fails fast
        prepare_output(path, folder=False)
    clusters, source = _clusters(args)
    markers = _read(args, args.input)
    settings, origins = clean_from_flags(CleanSettings(), args, {})
    result = clean_markers(
        markers, settings=settings, clusters=clusters, clusters_source=source, origins=origins
    )
    data = report_dict(result.report, result.markers, output=str(output))
    # Both written to temporaries, then renamed in as one commit (a kill between the
    # renames is finished by the next run): never markers without their report.
    with atomic_files(output, report_path) as (tmp_output, tmp_report):
        # Written in the input's axes: a Y-up TRC cleaned stays a Y-up TRC.
        write_markers(
            in_file_axes(result.markers),
            tmp_output,
            trc_units=args.trc_units,
            subject_prefix=args.subject_prefix,
        )
        tmp_report.write_text(report_text(data), encoding="utf-8")
    print("\n".join(_summary_lines(result, output, report_path)))
    return 0
