"""The commented model.toml that `import-osim` writes into a model folder."""

from __future__ import annotations

import json
import math
from pathlib import Path

from roofing_pipeline.model.definition import KEYPOINT_ORDER, KeypointDef
from roofing_pipeline.osim.document import OsimDocument
from roofing_pipeline.osim.setups import IKSetup, ScaleSetup, TrialWindow
from roofing_pipeline.osim_import.keypoints import keypoints_toml, missing_keypoints_comment

VICON_R_MODEL_LAB = ((1.0, 0.0, 0.0), (0.0, 0.0, 1.0), (0.0, -1.0, 0.0))


def _s(value: str) -> str:
    return json.dumps(str(value))


def _list(values) -> str:
    return "[" + ", ".join(_s(v) for v in values) + "]"


def cold_start_stages(
    doc: OsimDocument, keypoints: tuple[KeypointDef, ...], segments: dict[str, tuple[str, ...]]
) -> list[list[str]]:
    """Proximal segments first (pelvis, trunk and what hangs on it, thighs, upper arms), then
    shanks and forearms; the rest comes last. Keypoints the model lacks add nothing (an
    arm-less model: pelvis, trunk and thighs, then shanks)."""
    seg = {body: name for name, bodies in segments.items() for body in bodies}
    joints = {j.name: j for j in doc.joints}
    kp = {k.name: joints[k.joint] for k in keypoints if k.joint in joints}

    def children(names) -> set[str]:
        return {seg[kp[n].child.body] for n in names if n in kp}

    def hanging(parents: set[str], but: set[str]) -> set[str]:
        """Segments moved by a joint whose parent is in `parents`, other than the joints of
        the keypoints `but`."""
        skip = {kp[n].name for n in but if n in kp}
        return {seg[j.child.body] for j in doc.joints
                if seg.get(j.parent.body) in parents and j.name not in skip}  # fmt: skip

    trunk = children(["back"])
    first = {seg[doc.root_joint().child.body], *trunk}
    first |= children(["r_hip", "l_hip", "r_shoulder", "l_shoulder"])
    first |= hanging(trunk, {"r_shoulder", "l_shoulder"})  # the head, a shoulder girdle
    second = children(["r_knee", "l_knee", "r_elbow", "l_elbow"])
    second |= hanging(children(["r_elbow", "l_elbow"]), {"r_wrist", "l_wrist"})
    order = list(segments)
    return [
        [s for s in order if s in first],
        [s for s in order if s in second - first],
    ]


def _window_lines(prefix: str, window: TrialWindow) -> list[str]:
    """`<prefix>_marker_file` and `<prefix>_time_range_s` of a setup's window, if it has both."""
    if window.name is None or window.time_range_s is None:
        return []
    a, b = window.time_range_s
    return [f"{prefix}_marker_file = {_s(window.name)}", f"{prefix}_time_range_s = [{a!r}, {b!r}]"]


def _scale_section(setup: ScaleSetup | None) -> list[str]:
    out = ["[scale]"]
    if setup is None:
        return [*out, "# No scale setup was given: scale with a marker set's measurements.", ""]
    out.append(f"# From {setup.path.name} (OpenSim ScaleTool); `scale` flags override these.")
    if setup.mass_kg is not None:
        out.append(f"mass_kg = {setup.mass_kg!r}")
    out.append(
        f"preserve_mass_distribution = {'true' if setup.preserve_mass_distribution else 'false'}"
    )
    out.append(f"scaling_order = {_list(setup.scaling_order)}")
    windows = _window_lines("scaler", setup.scaler_window)
    windows += _window_lines("placer", setup.placer_window)
    if windows:
        out.append("# The ModelScaler's and the MarkerPlacer's time ranges (s, on the trial's own")
        out.append("# time base), each the default of `scale` on its marker file, as OpenSim's")
        out.append("# ScaleTool uses them; --time-range overrides both; a static of another")
        out.append("# name is scaled and placed on its stillest second.")
        out += windows
    note = "" if setup.placer_apply else " (the setup's MarkerPlacer had apply = false)"
    out.append(f"# Marker placement moves the unfixed markers onto the static pose{note}.")
    out.append("marker_placement = true")
    if setup.manual_scales:
        out.append("[scale.manual]")
        out.append("# body = [sx, sy, sz] (OpenSim ScaleSet, applied per scaling_order)")
        for body, factors in setup.manual_scales.items():
            out.append(f"{_s(body)} = [{', '.join(repr(float(v)) for v in factors)}]")
    return [*out, ""]


def _ik_setup_lines(ik: IKSetup | None) -> list[str]:
    """The [ik] lines from an IK setup: its time range on its trial, its constraint weight."""
    if ik is None:
        return [
            "constraint_weight = inf  # the model's coupler constraints exact (OpenSim's default)"
        ]
    out = [f"# From {ik.path.name} (OpenSim IK tool)."]
    window = _window_lines("setup", ik.window)
    if window:
        out.append(
            "# Its time range (s, on the trial's own time base) is the default of `ik` on its"
        )
        out.append(
            "# marker file; --time-range overrides; trials of another name are solved whole."
        )
        out += window
    out.append(
        "# OpenSim's constraint_weight: inf enforces the model's coupler constraints exactly;"
    )
    out.append("# a finite weight c adds c * W * error^2 (W: the frame's total marker weight).")
    out.append(f"constraint_weight = {_float(ik.constraint_weight)}")
    return out


def _float(value: float) -> str:
    return "inf" if math.isinf(value) else repr(float(value))


def definition_toml(
    *,
    name: str,
    doc: OsimDocument,
    keypoints: tuple[KeypointDef, ...],
    segments: dict[str, tuple[str, ...]],
    setup: ScaleSetup | None,
    ik: IKSetup | None = None,
    sources: dict,
) -> str:
    """model.toml text of an imported model (see docs/models.md)."""
    given = ", ".join(f"{k} {Path(v).name}" for k, v in sources.items() if v is not None)
    root = doc.root_joint()
    R = ", ".join("[" + ", ".join(repr(v) for v in row) + "]" for row in VICON_R_MODEL_LAB)
    stages = cold_start_stages(doc, keypoints, segments)
    lines = [
        f"# Model {name}, imported by roofing-pipeline import-osim ({given}).",
        f"# OpenSim document version {doc.version}, model {doc.name!r}: {len(doc.bodies)} "
        f"bodies, {len(doc.joints)} joints. Edit freely: this file is read, never rewritten.",
        "",
        "[model]",
        f"name = {_s(name)}",
        'kind = "osim"',
        'osim = "model.osim"',
        f"root_body = {_s(root.child.body)}",
        'markerset = "markerset.toml"',
        "",
        "[lab_to_model]",
        "# v_model = R_model_lab @ v_lab. OpenSim's ground is Y-up; VICON labs are Z-up (lab X",
        "# forward, Y left, Z up: model X = lab X, Y = lab Z, Z = -lab Y). For Y-up marker files",
        "# (written for OpenSim), use the identity.",
        f"R_model_lab = [{R}]",
        "",
        "[segments]",
        "# Bodies that move as one (welded to each other), named after the top one: markers",
        "# on them share a segment (rigid-body fits, cold-start stages).",
        *(f"{_s(k)} = {_list(v)}" for k, v in segments.items()),
        "",
        "[ik]",
        "# Cold starts solve the markers of these segments first, then the next, then all.",
        f"cold_start_stages = [{_list(stages[0])}, {_list(stages[1])}]",
        "# Pairs of coordinates pulled towards equal values (none for OpenSim models).",
        "coupled = []",
        "# The IK and placement coordinate tasks of the setups are in the marker set (they",
        "# belong to its IK task set, and suit its markers only).",
        *_ik_setup_lines(ik),
        "",
        *_scale_section(setup),
        "# The dataset keypoints: the centre of `joint` (its child frame) and the rotation of",
        "# child_body relative to parent_body, stored as intrinsic ZXY degrees (z, x, y). Any of",
        "# the 14, in this order:",
        f"# {', '.join(KEYPOINT_ORDER[:7])},",
        f"# {', '.join(KEYPOINT_ORDER[7:])}.",
        *missing_keypoints_comment(keypoints),
        keypoints_toml(keypoints),
    ]
    return "\n".join(lines)
