"""`roofing-pipeline scale`: scale the human model to a subject from a static trial."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from roofing_pipeline.cli.arguments import (
    add_lab_up,
    add_time_range,
    add_units,
    non_negative_int,
    positive,
    time_range,
)


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "scale", help="scale the model to a subject from a static trial and place the markers"
    )
    p.add_argument("static", type=Path, help="static trial (.c3d or .trc)")
    p.add_argument(
        "--markerset",
        metavar="NAME|PATH",
        help="e.g. hamner2010 (default: the model's own marker set, for imported models)",
    )
    p.add_argument("--mass", type=positive, metavar="KG", help="subject mass (kg)")
    add_time_range(
        p,
        what="static frames A to B, for both the factors and the placement",
        default="the scale setup's ModelScaler and MarkerPlacer ranges when the static is "
        "their marker file, else the stillest second",
    )
    p.add_argument("--separate-sides", action="store_true", help="left/right factors apart")
    p.add_argument(
        "--factor",
        action="append",
        default=[],
        metavar="SEGMENT=S",
        help="manual factor overriding the measured one (repeatable)",
    )
    p.add_argument(
        "--refine-factors",
        type=non_negative_int,
        default=0,
        metavar="N",
        help="fixed-point refinements of pairs spanning two segments (default 0, as OpenSim)",
    )
    p.add_argument(
        "--config", type=Path, help="settings TOML ([settings.scale], [settings.ik] tables)"
    )
    p.add_argument(
        "--model",
        default=None,
        metavar="NAME|DIR",
        help="model: a shipped name (models/) or a folder from import-osim (default "
        "pose2sim, chosen by measurement: README)",
    )
    p.add_argument("--subject", help="subject prefix to keep when the file has several")
    add_lab_up(p)
    add_units(p)
    p.add_argument("-o", "--output", type=Path, required=True, help="subject folder to write")
    p.set_defaults(run=run)


def _manual(pairs: list[str]) -> dict[str, float]:
    from roofing_pipeline.errors import ConfigError

    out = {}
    for item in pairs:
        segment, _, value = item.partition("=")
        try:
            factor = float(value)
        except ValueError:
            raise ConfigError(f"--factor {item!r}: expected SEGMENT=NUMBER") from None
        if not (math.isfinite(factor) and factor > 0):
            raise ConfigError(f"--factor {item!r}: the factor must be a positive number")
        out[segment.strip()] = factor
    return out


def run(args: argparse.Namespace) -> int:
    from roofing_pipeline.atomic import prepare_output

    prepare_output(args.output, folder=True)  # a bad output path fails before the work
    from roofing_pipeline.markers.io import read_markers
    from roofing_pipeline.model.build import build_human_model
    from roofing_pipeline.model.definition import DEFAULT_MODEL, load_model_definition
    from roofing_pipeline.model.markerset_io import markerset_for
    from roofing_pipeline.provenance import sha256_file
    from roofing_pipeline.subject.folder import scale_report, write_subject
    from roofing_pipeline.subject.records import MODEL_FILES, ScaleOptions
    from roofing_pipeline.subject.scale import scale_subject

    window, manual = time_range(args), _manual(args.factor)
    from roofing_pipeline.config.session import PipelineSettings, load_settings

    # The file gives the base; the flags that were given override it. Checked first.
    settings = PipelineSettings() if args.config is None else load_settings(args.config)
    generic = build_human_model(load_model_definition(args.model or DEFAULT_MODEL))
    _refuse_unused_flags(args, generic.definition)
    markerset = markerset_for(args.markerset, generic)
    static = read_markers(args.static, subject=args.subject, lab_up=args.lab_up, units=args.units)
    options = ScaleOptions(
        mass_kg=args.mass,
        time_range_s=window,
        pooled=settings.scale.pooled and not args.separate_sides,
        manual_factors=manual,
        refine_iterations=args.refine_factors or settings.scale.refine_iterations,
        ik=settings.ik,
    )
    subject = scale_subject(static, markerset, options, generic=generic, subject_dir=args.output)
    report = scale_report(
        subject, static_file=str(args.static), static_sha256=sha256_file(args.static)
    )
    write_subject(subject, args.output, report)
    print(format_scale_summary(report))
    model_file = MODEL_FILES[generic.definition.kind]
    print(f"wrote {args.output}/ ({model_file}, model.toml, markerset.toml, scale_report.json)")
    return 0


def _refuse_unused_flags(args: argparse.Namespace, definition) -> None:
    """ConfigError for a flag an OpenSim model's scaling would not use (asked for, so not
    ignored): it scales as its ScaleTool measurements say, sides apart when they are."""
    from roofing_pipeline.errors import ConfigError

    if definition.kind != "osim":
        return
    for flag, given in (("--separate-sides", args.separate_sides),
                        ("--refine-factors", args.refine_factors)):  # fmt: skip
        if given:
            raise ConfigError(
                f"{definition.name}: {flag} applies to the built-in URDF models; an OpenSim "
                "model scales as its ScaleTool measurements say (markerset.toml)"
            )


def format_scale_summary(report: dict) -> str:
    """Factors per segment with their source, then the static fit."""
    lines = ["segment        factor  source"]
    for seg, factor in report["scale_factors"].items():
        source = report["factor_sources"][seg]
        if isinstance(factor, (list, tuple)):
            if all(s == "unscaled" for s in source):
                continue
            values = " ".join(f"{v:6.3f}" for v in factor)
            kinds = ", ".join(sorted(set(source)))
            lines.append(f"{seg:<14} {values}  {kinds}")
        else:
            lines.append(f"{seg:<14} {factor:6.3f}  {source}")
    up = report.get("lab_up") or {}
    if up:
        lines.append(f"static's up axis: {up['axis']} ({up['source']})")
    for meas, a, b in report["missing_pairs"]:
        lines.append(f"missing pair ({meas}): {a} - {b} seen in no static frame")
    for key, label in (
        ("static_fit_before_placement", "before marker placement (judge the static by it)"),
        ("static_fit_after_placement", "after marker placement"),
    ):
        fit = report[key]
        lines.append(
            f"static marker RMS {fit['rms_m'] * 1000:.1f} mm, max {fit['max_m'] * 1000:.1f} mm "
            f"({fit['worst_marker']}) {label}"
        )
    if report["standing_height_m"] is not None:
        lines.append(f"standing height {report['standing_height_m'] * 1000:.0f} mm")
    return "\n".join(lines)
