"""OpenSim's Gait2354 example pipeline, run by OpenSim 4.6 and by us on the files as shipped.

OpenSim (scripts/opensim_oracle.py, a child process): its ScaleTool on subject01_Setup_Scale.xml
as it is (version 20302; scaled model, placed markers, scale factors), then its IK tool on
subject01_Setup_IK.xml with the accuracy raised from the setup's 1e-5 to 1e-8 (converged; the
setup's stops early) on the model its ScaleTool made, over the setup's 0.4-1.6 s. Its marker
placement is converged too: the MarkerPlacer's IK stops at OpenSim's default accuracy
(1e-4), so the static pose is solved again to 1e-8 with the MarkerPlacer's task set on the
scaled-only model, and the converged placement is the static's markers in the bodies' frames
there (`opensim_placed`).

So there are two OpenSim references: `opensim_ik_mot`, its IK (converged) on the model its
ScaleTool made (placement stopped at 1e-4: torso markers up to 10 mm from converged), and
`converged_ik_mot`, its IK (converged) on the scaled-only model with the converged placement:
OpenSim's pipeline run to convergence throughout.

Ours: `import-osim --scale-setup ... --ik-setup ...` (the model and marker set named by the
scale setup), `scale subject01_static.trc`, `ik subject01_walk1.trc` (the setups' time ranges
apply: the trials are their marker files). The TRC files are Y up and declare nothing: no
--lab-up is given, the markers tell.
The shared folder is read-only: OpenSim runs on a copy, since its tools write beside their
setups.
"""

from __future__ import annotations

import shutil
import subprocess
import time
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from opensim_oracle import call
from osim_trials import mean_frame_trc, placer_ik_setup, read_mot, read_scale_file

SHARED = Path(__file__).resolve().parents[2] / "shared" / "data" / "opensim" / "gait2354"
FILES = (
    "gait2354_simbody.osim",
    "gait2354_Scale_MarkerSet.xml",
    "subject01_Setup_Scale.xml",
    "subject01_Setup_IK.xml",
    "subject01_static.trc",
    "subject01_walk1.trc",
)
PUBLISHED = SHARED / "OutputReference"
CONVERGED_ACCURACY = 1e-8


@dataclass(frozen=True)
class Runs:
    """The outputs of both pipelines (paths) and how long each step took (s)."""

    folder: Path
    opensim_scales: Path
    opensim_scaled_only: Path
    opensim_model: Path
    opensim_static_mot: Path
    opensim_ik_mot: Path
    converged_model: Path
    converged_ik_mot: Path
    ours_model: Path
    ours_subject: Path
    ours_trial: Path
    seconds: dict[str, float]


def _setup_with(source: Path, out: Path, changes: dict[str, str]) -> Path:
    """A copy of a setup with some elements' text changed (paths below its tool)."""
    tree = ET.parse(source)
    tool = tree.getroot()[0]
    for path, text in changes.items():
        tool.find(path).text = text
    tree.write(out, encoding="UTF-8", xml_declaration=True)
    return out


def _static_mean_trc(folder: Path, window_s: tuple[float, float], out: Path) -> float:
    """The static's frames inside the MarkerPlacer's range (its averageRow), averaged, as a
    two-frame TRC in OpenSim's frame (the file's own axes)."""
    from roofing_pipeline.markers.io import read_markers
    from roofing_pipeline.markers.time_range import frames_in_range, within_rows

    static = read_markers(folder / "subject01_static.trc", lab_up="Z")  # the file's axes
    start, stop = frames_in_range(static.time_s, window_s, rule=within_rows)
    part = static.slice_frames(start, stop)
    mean_frame_trc(part.labels, part.positions_m, part.rate_hz, out)
    return part.rate_hz


def _ik_converged(folder: Path, model: str, mot: str) -> float:
    """OpenSim's IK tool with subject01_Setup_IK.xml at accuracy 1e-8 on `model`; seconds."""
    ik = _setup_with(
        folder / "subject01_Setup_IK.xml",
        folder / f"{Path(mot).stem}_Setup_IK.xml",
        {"accuracy": repr(CONVERGED_ACCURACY), "output_motion_file": mot, "model_file": model},
    )
    t0 = time.perf_counter()
    call([{"op": "ik", "setup": str(ik)}])
    return time.perf_counter() - t0


def run_opensim(folder: Path) -> dict:
    """OpenSim's ScaleTool, its static pose solved to convergence, and its converged IK on
    the ScaleTool's model (see module docstring); the converged placement's IK comes later
    (`run_converged`, which needs the converged pose)."""
    folder.mkdir(parents=True, exist_ok=True)
    for name in FILES:
        shutil.copyfile(SHARED / name, folder / name)
    seconds = {}
    t0 = time.perf_counter()
    call([{"op": "scale", "setup": str(folder / "subject01_Setup_Scale.xml")}])
    seconds["opensim_scale"] = time.perf_counter() - t0
    seconds["opensim_ik"] = _ik_converged(
        folder, "subject01_simbody.osim", "converged_walk1_ik.mot"
    )
    placer = ET.parse(folder / "subject01_Setup_Scale.xml").getroot()[0].find("MarkerPlacer")
    window = tuple(float(v) for v in placer.findtext("time_range").split())
    rate_hz = _static_mean_trc(folder, window, folder / "static_mean.trc")
    polish = placer_ik_setup(
        folder / "subject01_Setup_Scale.xml", folder / "converged_static.mot",
        model=folder / "subject01_scaledOnly.osim", trc=folder / "static_mean.trc",
        time_range_s=(0.0, 1.0 / rate_hz), accuracy=CONVERGED_ACCURACY,
    )  # fmt: skip
    call([{"op": "ik", "setup": str(polish)}])
    return seconds


def run_converged(runs: Runs, rotational: dict[str, bool]) -> None:
    """The scaled-only model with OpenSim's converged placement, and OpenSim's converged IK
    on it (runs.converged_model, runs.converged_ik_mot)."""
    placed = opensim_placed(runs, rotational)
    tree = ET.parse(runs.opensim_scaled_only)
    for marker in tree.getroot().iter("Marker"):
        _, location = placed[marker.get("name")]
        marker.find("location").text = " ".join(repr(float(v)) for v in location)
    tree.write(runs.converged_model, encoding="UTF-8", xml_declaration=True)
    _ik_converged(
        runs.converged_model.parent, runs.converged_model.name, runs.converged_ik_mot.name
    )


def run_ours(folder: Path, *, cli: str = "roofing-pipeline") -> dict:
    """Our import, scale and IK of the example as shipped (read in place)."""
    seconds = {}
    steps = (
        ("ours_import", ["import-osim", "--scale-setup", str(SHARED / "subject01_Setup_Scale.xml"),
                         "--ik-setup", str(SHARED / "subject01_Setup_IK.xml"),
                         "-o", str(folder / "ours_model")]),
        ("ours_scale", ["scale", str(SHARED / "subject01_static.trc"), "--model",
                        str(folder / "ours_model"), "-o", str(folder / "ours_subject")]),
        ("ours_ik", ["ik", str(SHARED / "subject01_walk1.trc"), "--subject",
                     str(folder / "ours_subject"), "--no-progress",
                     "-o", str(folder / "ours_trial")]),
    )  # fmt: skip
    for name, args in steps:
        t0 = time.perf_counter()
        done = subprocess.run([cli, *args], capture_output=True, text=True, check=False)
        seconds[name] = time.perf_counter() - t0
        if done.returncode != 0:
            raise RuntimeError(f"roofing-pipeline {args[0]} failed: {done.stderr.strip()}")
    return seconds


def run_both(folder: Path, *, cli: str = "roofing-pipeline") -> Runs:
    """Both pipelines into `folder` (opensim/, ours_*), OpenSim's converged one included."""
    seconds = run_opensim(folder / "opensim") | run_ours(folder, cli=cli)
    o = folder / "opensim"
    runs = Runs(
        folder=folder,
        opensim_scales=o / "subject01_scaleSet_applied.xml",
        opensim_scaled_only=o / "subject01_scaledOnly.osim",
        opensim_model=o / "subject01_simbody.osim",
        opensim_static_mot=o / "converged_static.mot",
        opensim_ik_mot=o / "converged_walk1_ik.mot",
        converged_model=o / "converged_simbody.osim",
        converged_ik_mot=o / "converged_all_walk1_ik.mot",
        ours_model=folder / "ours_model",
        ours_subject=folder / "ours_subject",
        ours_trial=folder / "ours_trial",
        seconds=seconds,
    )
    run_converged(runs, rotational_columns(runs.opensim_model))
    return runs


def rotational_columns(model: Path) -> dict[str, bool]:
    """Coordinate -> written in degrees by OpenSim (its Rotational ones)."""
    info = call([{"op": "info", "model": str(model)}])[0]
    return {c["name"]: c["motion_type"] == 1 for c in info["coordinates"]}


def coordinate_errors(
    mot_a: Path, mot_b: Path, rotational: dict[str, bool], *, tolerance_s: float = 1e-6
) -> dict:
    """Per coordinate, max and mean |a - b| (deg or mm) over the rows of `a` with a row of `b`
    within tolerance_s (OutputReference's times are k / 60 s, the TRC's 0.417 s: half a period
    pairs them), and the rows compared."""
    time_a, a = read_mot(mot_a, rotational)
    time_b, b = read_mot(mot_b, rotational)
    rows_b = np.abs(time_a[:, None] - time_b[None, :]).argmin(axis=1)
    keep = np.abs(time_b[rows_b] - time_a) < tolerance_s
    out = {}
    for name in a:
        if name not in b:
            continue
        diff = np.abs(a[name][keep] - b[name][rows_b[keep]])
        scale = np.rad2deg(1.0) if rotational.get(name) else 1000.0
        out[name] = (float(diff.max() * scale), float(diff.mean() * scale))
    return {"per_coordinate": out, "rows": int(keep.sum())}


def factor_errors(ours_report: Path, opensim_scales: Path) -> dict[str, float]:
    """Per body, the largest |ours / OpenSim's - 1| over its three factors."""
    import json

    ours = json.loads(ours_report.read_text())["scale_factors"]
    theirs = read_scale_file(opensim_scales)
    return {b: float(np.abs(np.array(ours[b]) / theirs[b] - 1).max()) for b in ours if b in theirs}


def opensim_placed(runs: Runs, rotational: dict[str, bool]) -> dict[str, tuple[str, np.ndarray]]:
    """OpenSim's converged placement: each unfixed marker of its scaled-only model moved onto
    the static's mean at the converged static pose (body, location in the body frame, m)."""
    _, pose = read_mot(runs.opensim_static_mot, rotational)
    info = call([{"op": "info", "model": str(runs.opensim_scaled_only)}])[0]
    fk = call([{"op": "fk", "model": str(runs.opensim_scaled_only), "markers": False,
                "joints": False, "bodies": True,
                "coordinates": {k: v[:1].tolist() for k, v in pose.items()}}])[0]  # fmt: skip
    from roofing_pipeline.markers.io import read_markers

    mean = read_markers(runs.folder / "opensim" / "static_mean.trc", lab_up="Z")
    at = dict(zip(mean.labels, mean.positions_m[0], strict=True))
    fixed = _fixed_markers(runs.opensim_scaled_only)
    out = {}
    for name, marker in info["markers"].items():
        body = fk["bodies"][marker["body"]]
        R, p = np.array(body["R"][0]), np.array(body["p"][0])
        location = np.array(marker["location"])
        if name in at and np.isfinite(at[name]).all() and name not in fixed:
            location = R.T @ (at[name] - p)
        out[name] = (marker["body"], location)
    return out


def _fixed_markers(model: Path) -> set[str]:
    root = ET.parse(model).getroot()
    return {
        m.get("name")
        for m in root.iter("Marker")
        if (m.findtext("fixed") or "").strip().lower() == "true"
    }


def placement_errors(runs: Runs, rotational: dict[str, bool]) -> dict[str, float]:
    """Per marker, |our placed location - OpenSim's converged one| (m), in the body frame."""
    import tomllib

    ours = {
        m["name"]: m
        for m in tomllib.loads((runs.ours_subject / "markerset.toml").read_text())["markers"]
    }
    theirs = opensim_placed(runs, rotational)
    return {
        n: float(np.linalg.norm(np.array(ours[n]["offset_m"]) - loc))
        for n, (body, loc) in theirs.items()
        if n in ours and ours[n]["body"] == body
    }
