"""OpenSim's Gait2354 example pipeline as shipped, by OpenSim 4.6 and by us (scripts/gait2354.py).

Ours: import-osim with the version-20302 scale setup (which names the generic model and the
version-20302 marker set) and the version-30000 IK setup; scale and ik on the shipped TRC
files, whose setups' time ranges apply (the ModelScaler's 1-2 s, the MarkerPlacer's 1-1.01 s,
the IK tool's 0.4-1.6 s). OpenSim: its ScaleTool on the same setup, its IK tool run to
convergence (1e-8; the setup says 1e-5), on the model its ScaleTool made and on the one its
placement makes once converged. Figures measured on this machine in the docstrings.
"""

from __future__ import annotations

import importlib
import json
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import REPO_ROOT

CLI = str(Path(sys.executable).with_name("roofing-pipeline"))


def _module():
    sys.path.insert(0, str(REPO_ROOT / "scripts"))
    return importlib.import_module("gait2354")


@pytest.fixture(scope="module")
def runs(tmp_path_factory, opensim):
    g = _module()
    folder = tmp_path_factory.mktemp("gait2354_pipeline")
    runs = g.run_both(folder, cli=CLI)
    return g, runs, g.rotational_columns(runs.opensim_model)


def _angles(errors: dict, rotational: dict) -> tuple[float, float]:
    values = [v for n, v in errors["per_coordinate"].items() if rotational.get(n)]
    return max(v[0] for v in values), float(np.mean([v[1] for v in values]))


def test_scale_factors_equal_opensims_scaletool(runs):
    """Measured: 4.6e-6 (0.0005 %) at most; the manual femur and tibia factors exactly."""
    g, r, _ = runs
    errors = g.factor_errors(r.ours_subject / "scale_report.json", r.opensim_scales)
    assert {"pelvis", "torso", "femur_r", "calcn_l", "toes_r"} <= set(errors)
    assert max(errors.values()) < 1e-4, errors  # the bar: 0.01 %
    report = json.loads((r.ours_subject / "scale_report.json").read_text())
    assert report["static_window"]["source"] == "the ModelScaler's time range 1-2 s"
    assert (report["static_window"]["start_frame"], report["static_window"]["stop_frame"]) == (
        60,
        121,
    )
    assert report["placement_window"]["stop_frame"] - report["placement_window"]["start_frame"] == 1
    # The TRC declares no up axis and none was given: the static's markers told (Y up).
    assert (report["lab_up"]["axis"], report["lab_up"]["source"]) == ("Y", "data")


def test_placed_markers_within_two_millimetres_of_opensims_converged_placement(runs):
    """Measured: 0.27 mm at most (Top.Head), median 0.0002 mm. OpenSim's own MarkerPlacer
    stops at accuracy 1e-4 and leaves the torso markers up to 9.9 mm from its converged
    placement, which is what ours is compared with."""
    g, r, rotational = runs
    errors = g.placement_errors(r, rotational)
    assert len(errors) == 39
    assert max(errors.values()) < 0.002, errors


def test_ik_equals_opensims_converged_pipeline(runs):
    """Coordinates against OpenSim's converged IK on the model its ScaleTool made: measured
    0.17 deg mean, 0.67 deg max (its placement stopped early); on the model its converged
    placement makes: 0.003 deg mean, 0.034 deg max, translations 0.005 mm. Same 73 frames,
    same times (the TRC's Time column: 0.4, 0.417, ...)."""
    g, r, rotational = runs
    scaletool = g.coordinate_errors(r.ours_trial / "ik.mot", r.opensim_ik_mot, rotational)
    converged = g.coordinate_errors(r.ours_trial / "ik.mot", r.converged_ik_mot, rotational)
    assert scaletool["rows"] == converged["rows"] == 73
    worst, mean = _angles(scaletool, rotational)
    assert mean < 0.3 and worst < 1.0, (mean, worst)
    worst, mean = _angles(converged, rotational)
    assert mean < 0.02 and worst < 0.1, (mean, worst)
    metres = [v[0] for n, v in converged["per_coordinate"].items() if not rotational.get(n)]
    assert max(metres) < 0.05  # mm


def test_beside_opensims_published_results(runs):
    """OutputReference (made by an older OpenSim): ours 0.63 deg mean (4.0 deg max) from its
    IK; OpenSim 4.6's own converged run of the same files, 0.63 deg (4.1 deg): we differ from
    the published results as OpenSim 4.6 does."""
    g, r, rotational = runs
    published = g.PUBLISHED / "subject01_walk1_ik.mot"
    ours = g.coordinate_errors(r.ours_trial / "ik.mot", published, rotational, tolerance_s=0.008)
    theirs = g.coordinate_errors(r.opensim_ik_mot, published, rotational, tolerance_s=0.008)
    assert ours["rows"] == theirs["rows"] == 73
    ours_mean, theirs_mean = _angles(ours, rotational)[1], _angles(theirs, rotational)[1]
    assert ours_mean < 1.0 and abs(ours_mean - theirs_mean) < 0.2, (ours_mean, theirs_mean)
