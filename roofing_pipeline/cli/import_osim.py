"""`roofing-pipeline import-osim`: an OpenSim model, its markers and setups to a model folder."""

from __future__ import annotations

import argparse
from pathlib import Path


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "import-osim",
        help="import an OpenSim model (.osim, versions 20000-40600) as a model folder",
        description="Write a model folder that scale, ik, run, export-h5, synth and report "
        "accept as --model DIR: the model with its markers, model.toml (keypoints, "
        "lab-to-model rotation, the setups' time ranges and constraint weight), markerset.toml "
        "(IK and placement weights, coordinate tasks, scale measurements). Documents are read "
        "as OpenSim 4.6 reads them: wrapped in <OpenSimDocument> or bare roots, OpenSim 2.x to "
        "4.6 layouts, file names inside setups relative to the setup's folder. A scaled model "
        "(say, scaled in the OpenSim GUI) imported with its IK setup is a subject: `ik TRIAL "
        "--subject DIR`.",
    )
    p.add_argument(
        "model",
        type=Path,
        nargs="?",
        help="OpenSim model file (.osim; default: the scale setup's generic model_file, else "
        "the IK setup's model_file)",
    )
    p.add_argument(
        "--markers",
        type=Path,
        help="MarkerSet file, merged into the model's markers as OpenSim's GenericModelMaker "
        "does (default: the scale setup's marker_set_file)",
    )
    p.add_argument("--scale-setup", type=Path, help="ScaleTool setup (measurements, placer)")
    p.add_argument("--ik-setup", type=Path, help="InverseKinematicsTool setup (task weights)")
    p.add_argument("--name", help="model name (default: the folder's name)")
    p.add_argument("-o", "--output", type=Path, required=True, help="model folder to write")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from roofing_pipeline.osim_import.importer import import_osim

    result = import_osim(
        args.model,
        args.output,
        markers=args.markers,
        scale_setup=args.scale_setup,
        ik_setup=args.ik_setup,
        name=args.name,
    )
    print(f"model {result.model} ({result.model_from})")
    if result.markers is not None:
        print(f"markers {result.markers} ({result.markers_from})")
    print(
        f"{result.n_bodies} bodies, {result.n_coordinates} coordinates ({result.n_free} free "
        f"after the root's six), {result.n_markers} markers, {result.n_measurements} scale "
        "measurements"
    )
    if result.missing_keypoints:
        print(
            f"note: no joint matched {len(result.missing_keypoints)} of the 14 keypoints, "
            f"left out of model.toml: {', '.join(result.missing_keypoints)} (docs/models.md)"
        )
    print(f"wrote {result.folder}/ (model.osim, model.toml, markerset.toml)")
    return 0
