"""The CLI's entry points, and the model definition's explicit lab-to-model rotation."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from roofing_pipeline import __version__
from roofing_pipeline.cli import main
from roofing_pipeline.errors import ConfigError
from roofing_pipeline.model.build import build_human_model
from roofing_pipeline.model.definition import load_model_definition
from roofing_pipeline.model.urdf_location import find_human_urdf

MODELS = Path(__file__).parents[1] / "models"


def test_version_and_help(capsys):
    with pytest.raises(SystemExit) as done:
        main(["--version"])
    assert done.value.code == 0 and __version__ in capsys.readouterr().out
    with pytest.raises(SystemExit):
        main(["--help"])
    text = capsys.readouterr().out
    for command in ("scale", "ik", "export-h5", "run", "demo", "synth", "report", "markers"):
        assert command in text


def test_every_command_prints_its_help(capsys):
    """argparse formats help text with %: a bare percent sign breaks one command's --help."""
    from roofing_pipeline.cli import build_parser

    parser = build_parser()
    commands = next(a for a in parser._actions if a.choices and "ik" in a.choices).choices
    for command in commands:
        with pytest.raises(SystemExit) as done:
            main([command, "--help"])
        assert done.value.code == 0, command
        assert "usage:" in capsys.readouterr().out, command


def test_info_names_versions_and_the_urdf(capsys):
    assert main(["info"]) == 0
    out = capsys.readouterr().out
    assert pin.__version__ in out and str(find_human_urdf()) in out
    assert find_human_urdf().is_file() and "site-packages" in str(find_human_urdf())


def test_module_entry_point_runs():
    done = subprocess.run(
        [sys.executable, "-m", "roofing_pipeline.cli", "--version"], capture_output=True, text=True
    )
    assert done.returncode == 0 and __version__ in done.stdout


def _head_direction_in_lab(definition) -> np.ndarray:
    human = build_human_model(definition)
    data = human.model.createData()
    pin.framesForwardKinematics(human.model, data, human.neutral_q())
    head = data.oMf[human.body_frame_id("middle_head")].translation
    feet = data.oMf[human.body_frame_id("left_foot")].translation
    return (head - feet) / np.linalg.norm(head - feet)


def test_vicon_lab_is_z_up_and_the_model_stands_upright_in_it():
    definition = load_model_definition("human36")
    np.testing.assert_allclose(definition.R_model_lab @ [0, 0, 1], [0, 1, 0])
    assert _head_direction_in_lab(definition)[2] > 0.99


def test_lab_to_model_rotation_is_configurable(tmp_path):
    text = (MODELS / "human36.toml").read_text()
    y_up = text.replace(
        "R_model_lab = [[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]]",
        "R_model_lab = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]",
    )
    assert y_up != text
    path = tmp_path / "y_up.toml"
    path.write_text(y_up)
    definition = load_model_definition(path)
    assert _head_direction_in_lab(definition)[1] > 0.99


def test_a_reflection_is_refused(tmp_path):
    text = (MODELS / "human36.toml").read_text().replace("[0.0, -1.0, 0.0]]", "[0.0, 1.0, 0.0]]")
    path = tmp_path / "mirror.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match="R_model_lab"):
        load_model_definition(path)


def test_printed_defaults_load_back_as_the_defaults(tmp_path, capsys):
    from roofing_pipeline.config.session import PipelineSettings, load_settings

    assert main(["settings"]) == 0
    path = tmp_path / "settings.toml"
    path.write_text(capsys.readouterr().out)
    assert load_settings(path) == PipelineSettings()
    path.write_text("[settings.ik]\nmax_iteration = 3\n")
    unknown = r"unknown key 'max_iteration' in \[settings.ik\]; did you mean 'max_iterations'\?$"
    with pytest.raises(ConfigError, match=unknown):
        load_settings(path)


def test_ik_config_file_sets_the_options(tmp_path, monkeypatch):
    import roofing_pipeline.trial.run_ik as run_ik_module

    seen = {}

    def fake_run_ik(trial, subject, out, options, progress, lab_up, units):
        seen["options"], seen["lab_up"] = options, lab_up
        return {
            "frames": 1,
            "frames_solved": 1,
            "marker_rms_mean_m": 0.0,
            "marker_max_m": 0.0,
            "worst_marker": "A",
            "frames_per_second": 1.0,
            "flag_counts": {},
        }

    monkeypatch.setattr(run_ik_module, "run_ik", fake_run_ik)
    config = tmp_path / "settings.toml"
    config.write_text("[settings.ik]\nmax_iterations = 7\n[settings.clean]\nmax_gap_s = 0.1\n")
    args = ["ik", "t.c3d", "--subject", "s", "-o", "o", "--config", str(config), "--workers", "1"]
    assert main(args) == 0
    assert seen["options"].ik.max_iterations == 7 and seen["options"].ik.workers == 1
    assert seen["options"].clean.max_gap_s == 0.1
    assert seen["lab_up"] is None
    assert main([*args, "--lab-up", "y"]) == 0
    assert seen["lab_up"] == "Y"


@pytest.mark.parametrize("content", [b"\xff\xfe\x00binary", b"[session\nname = 1"])
def test_unreadable_session_file_is_one_line_exit_2(tmp_path, capsys, content):
    path = tmp_path / "session.toml"
    path.write_bytes(content)
    assert main(["run", str(path), "-o", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "session.toml" in err
    assert not (tmp_path / "out").exists()
