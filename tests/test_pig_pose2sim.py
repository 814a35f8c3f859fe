"""The Plug-in Gait set of the default model (pose2sim) and what it gives on real recordings.

The set follows OpenSim's best practice (docs/markersets.md): classes, weights, the placer's
assumed static pose; it is made by scripts/place_osim_markers.py.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from roofing_pipeline.model.markerset import marker_kinds
from roofing_pipeline.model.markerset_io import load_markerset

REPO = Path(__file__).resolve().parents[1]
PIG = REPO / "models" / "pose2sim" / "markersets" / "plug_in_gait.toml"


def test_plug_in_gait_on_pose2sim_names_every_class_and_why():
    """OpenSim's practice: bony landmarks heavy, wands and the head band lighter, the markers
    the model cannot follow (no shoulder girdle) light and saying why; in placement the
    acromia and the scapula do not set the static pose."""
    ms = load_markerset(PIG)
    kinds = marker_kinds(ms)
    assert len(kinds) == 39 and all(m.kind is not None for m in ms.markers)
    unfollowed = sorted(n for n, k in kinds.items() if k == "unfollowed")
    assert unfollowed == ["LSHO", "RBAK", "RSHO"]
    assert all("girdle" in ms.marker(n).note or "scapula" in ms.marker(n).note for n in unfollowed)
    weights: dict[str, set] = {}
    for name, kind in kinds.items():
        weights.setdefault(kind, set()).add(ms.marker(name).weight)
    by_kind = weights
    assert by_kind == {"landmark": {10.0}, "technical": {5.0}, "unfollowed": {1.0}}
    assert {ms.marker(n).static_weight for n in unfollowed} == {0.0}
    assert {ms.marker(n).static_weight for n in ("C7", "CLAV", "STRN", "T10", "RASI")} == {10.0}
    held = {t.coordinate for t in ms.placement_tasks}
    assert {"subtalar_angle_r", "mtp_angle_l", "neck_flexion", "wrist_dev_r"} <= held
    assert all(t.value is None and t.weight == 1000.0 for t in ms.placement_tasks)


def test_pose2sim_sets_are_what_the_placement_script_writes():
    run = subprocess.run(
        [sys.executable, str(REPO / "scripts" / "place_osim_markers.py"), "--check"],
        cwd=REPO, capture_output=True, text=True, timeout=300, check=False,
    )  # fmt: skip
    assert run.returncode == 0, run.stdout + run.stderr
