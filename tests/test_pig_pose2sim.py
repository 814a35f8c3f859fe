"""The Plug-in Gait set of the default model (pose2sim) and what it gives on real recordings.

The set follows OpenSim's best practice (docs/markersets.md): classes, weights, the placer's
assumed static pose; it is made by scripts/place_osim_markers.py.
"""

from __future__ import annotations

import importlib
import json
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from roofing_pipeline.cli import main
from roofing_pipeline.model.markerset import marker_kinds
from roofing_pipeline.model.markerset_io import load_markerset
from roofing_pipeline.report.trial_data import read_trial
from roofing_pipeline.report.verdict import evaluate

REPO = Path(__file__).resolve().parents[1]
PIG = REPO / "models" / "pose2sim" / "markersets" / "plug_in_gait.toml"


def test_plug_in_gait_on_pose2sim_names_every_class_and_why():
    """OpenSim's practice: bony landmarks heavy, wands and the head band lighter, the markers
    the model cannot follow (no shoulder girdle) light and saying why; in placement the
    acromia, the scapula, the leg wands and the PSIS do not set the static pose."""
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
    # the leg wands and the PSIS sit at guessed locations until placed: they do not pose it
    assert {ms.marker(n).static_weight for n in ("RTHI", "LTIB", "RPSI", "LPSI")} == {0.0}
    assert ms.place_unweighted_on_settled_pose
    held = {t.coordinate for t in ms.placement_tasks}
    assert {"subtalar_angle_r", "mtp_angle_l", "neck_flexion", "wrist_dev_r"} <= held
    assert all(t.value is None and t.weight == 1000.0 for t in ms.placement_tasks)


def test_pose2sim_sets_are_what_the_placement_script_writes():
    run = subprocess.run(
        [sys.executable, str(REPO / "scripts" / "place_osim_markers.py"), "--check"],
        cwd=REPO, capture_output=True, text=True, timeout=300, check=False,
    )  # fmt: skip
    assert run.returncode == 0, run.stdout + run.stderr


@pytest.fixture(scope="module")
def cases(real_data, tmp_path_factory):
    """Every case of scripts/pig_faults.py solved: name -> (trial folder, subject, expected)."""
    sys.path.insert(0, str(REPO / "scripts"))
    faults = importlib.import_module("pig_faults")
    work = tmp_path_factory.mktemp("pig")

    def run(*args: str) -> None:
        assert main([*map(str, args)]) == 0, args

    subjects = {}
    for name, static, mass in (
        ("pycgm", real_data / "pycgm" / "Static_trial.c3d", ("--mass", "85")),
        ("ktk", real_data / "ktk" / "kinematics_tennis_serve.c3d", ()),
    ):
        subjects[name] = work / name
        run("scale", static, "--markerset", "plug_in_gait", *mass, "-o", subjects[name])
    with warnings.catch_warnings():  # Gait2354's scale setup names its patellae: as OpenSim
        warnings.filterwarnings("ignore", ".*body scales name bodies the model lacks")
        made = faults.cases(work / "faults", (subjects["pycgm"],), (subjects["ktk"],), run)
    out = {}
    for k, (name, (subject, trial, expected)) in enumerate(made.items()):
        folder = work / f"case{k}"
        run("ik", trial, "--subject", subject, "-o", folder, "--no-progress")
        out[name] = (folder, subject, expected)
    return out


def _report(folder: Path) -> dict:
    return json.loads((folder / "ik_report.json").read_text())


def test_real_recordings_fit_as_measured(cases):
    """Marker RMS on the shared recordings (issue 27; before it: pycgm 27.8 mm, ktk 25.6 mm),
    measured 17.9 and 23.0 mm; bounds about 5 % above. The trunk no longer sinks towards the
    arms: C7, CLAV, STRN were 42, 38, 45 mm on pycgm (now 18, 14, 24); the pelvis, no longer
    tilted in the static by the guessed leg-wand and PSIS locations: ASIS 24, 25 (now 13, 12),
    PSIS 40 and 32 (35, 28 before that, now 24, 15); the thigh wands, placed on the settled
    static pose, 26, 29 (now 26, 28); the elbows 48 and 46 (now 31, 22)."""
    pycgm, ktk = _report(cases["pycgm movement"][0]), _report(cases["ktk serve"][0])
    assert pycgm["marker_rms_mean_m"] < 0.0188 and ktk["marker_rms_mean_m"] < 0.0242
    per = pycgm["per_marker_rms_m"]
    assert max(per[n] for n in ("C7", "CLAV", "STRN")) < 0.025
    assert max(per[n] for n in ("RASI", "LASI")) < 0.014
    assert max(per[n] for n in ("RPSI", "LPSI")) < 0.025
    assert max(per[n] for n in ("RTHI", "LTHI")) < 0.029
    assert max(per[n] for n in ("RELB", "LELB")) < 0.033


def test_unweighted_markers_are_placed_on_the_settled_static_pose(cases):
    """The leg wands, PSIS, acromia and scapula take no part in the static fit: placed on the
    pose it settles on, they sit on their measured positions there (on the first solve's pose
    they were 18-23 mm off it), while the fixed landmarks fit as well as before (8.6 mm)."""
    subject = cases["pycgm movement"][1]
    scale = json.loads((subject / "scale_report.json").read_text())
    after = scale["static_fit_after_placement"]["marker_errors_m"]
    unweighted = ("RTHI", "LTHI", "RTIB", "LTIB", "RPSI", "LPSI", "RSHO", "LSHO", "RBAK")
    assert max(after[n] for n in unweighted) < 1e-4
    fixed = [after[m.name] for m in load_markerset(PIG).markers if m.anatomical]
    assert np.sqrt(np.mean(np.square(fixed))) < 0.009


def test_the_placer_settles_on_a_plausible_standing_pose(cases):
    """Subtalar, mtp, neck and wrist neutral, as the placer assumes (they were on their
    clamped limits: subtalar 20, neck 28.6 deg); pelvis and lumbar within 15 deg; the hips
    9 and 11 deg flexed (13 and 15 while the guessed leg-wand and PSIS locations tilted the
    pelvis)."""
    subject = cases["pycgm movement"][1]
    lines = (subject / "static_pose.mot").read_text().splitlines()
    end = next(i for i, line in enumerate(lines) if line.strip() == "endheader")
    pose = dict(zip(lines[end + 1].split("\t"), map(float, lines[end + 2].split("\t")),
                    strict=True))  # fmt: skip
    held = [n for n in pose if n.startswith(("subtalar", "mtp", "neck", "wrist"))]
    assert len(held) == 11 and all(abs(pose[n]) < 0.1 for n in held)
    assert all(abs(pose[n]) < 15 for n in ("pelvis_tilt", "pelvis_list", "L5_S1_Flex_Ext"))
    assert all(abs(pose[n]) < 12.5 for n in ("hip_flexion_r", "hip_flexion_l"))


def test_verdicts_pass_real_trials_and_fail_each_planted_fault_naming_it(cases):
    """The shared recordings and OpenSim's Gait2354 walk (its model scaled by its setup, and
    OpenSim's published model) pass; a swap, a wrong static and another subject's trial fail,
    naming the markers (docs/report.md, Verdict)."""
    verdicts = {name: evaluate(read_trial(folder)) for name, (folder, _, _) in cases.items()}
    assert {n: v.passed for n, v in verdicts.items()} == {
        n: expected == "pass" for n, (_, _, expected) in cases.items()
    }
    failed = {n: {c.name: c for c in v.failed} for n, v in verdicts.items()}
    pairs = {"swap RKNE-RANK": {"RKNE", "RANK"}, "swap RFRM-LFRM": {"RFRM", "LFRM"},
             "static RKNE-RTHI": {"RKNE", "RTHI"},
             "static LASI-LPSI": {"LASI", "LPSI"}}  # fmt: skip
    for name, pair in pairs.items():
        case = next(n for n in cases if name in n)
        assert set(failed[case]["marker_swaps"].markers) == pair, case
        if name.startswith("swap"):  # the swap leads the markers named
            assert set(verdicts[case].markers[:2]) == pair
    # LASI is fixed: with LPSI's label the static cannot be fitted (LPSI is placed)
    assert "LASI" in failed["pycgm, static LASI-LPSI"]["static_fit"].markers
    for case in ("ktk serve on the pycgm subject", "pycgm movement on the ktk subject"):
        assert "most landmarks are off in most frames" in failed[case]["landmark_rms"].summary
        assert "marker_swaps" not in failed[case]


def test_markers_the_model_cannot_follow_are_shown_with_why(cases):
    verdict = evaluate(read_trial(cases["pycgm movement"][0]))
    shown = {j.name: j for j in verdict.judged if j.kind == "unfollowed"}
    assert set(shown) == {"RSHO", "LSHO", "RBAK"}
    assert all(j.passed is None and j.note for j in shown.values())
    assert 0.030 < shown["RSHO"].rms_m < 0.045  # the girdle's movement: 38 mm
    gait = evaluate(read_trial(cases["Gait2354 walk, its model scaled by its setup"][0]))
    assert {j.name for j in gait.judged if j.kind == "unfollowed"} == {
        "R.Acromium", "L.Acromium", "Top.Head"}  # fmt: skip
