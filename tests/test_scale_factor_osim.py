"""`scale --factor` on an imported OpenSim model (it used to be ignored there)."""

from __future__ import annotations

import json

from roofing_pipeline.cli import main


def test_manual_factor_overrides_a_measured_one_on_an_imported_model(real_data, tmp_path, capsys):
    """`scale --factor SEGMENT=S` on an OpenSim model: every body of the segment takes S on
    its three axes (it used to be ignored); a name the model lacks is one line, exit 2."""
    static, out = str(real_data / "pycgm" / "Static_trial.c3d"), tmp_path / "subject"
    args = ["scale", static, "--markerset", "plug_in_gait", "--mass", "85", "-o", str(out)]
    assert main([*args, "--factor", "pelvis=1.1", "--factor", "humerus_r=0.97"]) == 0
    report = json.loads((out / "scale_report.json").read_text())
    assert report["scale_factors"]["humerus_r"] == [0.97] * 3
    assert report["scale_factors"]["pelvis"] == report["scale_factors"]["sacrum"] == [1.1] * 3
    assert report["factor_sources"]["humerus_r"] == ["manual"] * 3
    assert report["scale_factors"]["humerus_l"] != [0.97] * 3
    capsys.readouterr()
    assert main([*args, "--factor", "wing=1.1"]) == 2
    err = capsys.readouterr().err.strip()
    assert "no segment or body 'wing'" in err and "\n" not in err
