"""The package works installed from a wheel, not only in editable mode: the wheel carries the
model definitions and marker sets, and the shipped models load from it."""

from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
CHECK = """
import roofing_pipeline, sys
from pathlib import Path
from roofing_pipeline.model.build import build_human_model
from roofing_pipeline.model.definition import load_model_definition
from roofing_pipeline.model.markerset_io import markerset_for
from roofing_pipeline.resources import data_dir
site = Path(sys.argv[1]).resolve()
assert Path(roofing_pipeline.__file__).resolve().is_relative_to(site), roofing_pipeline.__file__
for name in ("pose2sim", "human36"):
    human = build_human_model(load_model_definition(name))
    markers = markerset_for("plug_in_gait", human)
    assert markers.source.resolve().is_relative_to(site), markers.source
    print(name, human.model.nq, len(markers.markers), data_dir("models"))
"""


def test_a_wheel_carries_the_models_and_marker_sets(tmp_path):
    source = tmp_path / "source"  # a copy: building writes build/ and egg-info beside it
    shutil.copytree(
        REPO,
        source,
        ignore=shutil.ignore_patterns(".*", "out", "build", "*.egg-info", "__pycache__", "_data"),
    )
    wheels = tmp_path / "wheels"
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(wheels), str(source)],
        check=True,
        capture_output=True,
    )
    (wheel,) = wheels.glob("roofing_pipeline-*.whl")
    site = tmp_path / "site"
    with zipfile.ZipFile(wheel) as archive:
        names = archive.namelist()
        archive.extractall(site)
    shipped_files = (
        "models/human36.toml",
        "models/pose2sim/model.osim",
        "markersets/hamner2010.toml",
    )
    for shipped in shipped_files:
        assert f"roofing_pipeline/_data/{shipped}" in names
    assert "roofing_pipeline/report/viewer.js" in names  # package data, read by the report
    # Run from an empty folder with the wheel's files first on the path: no repository.
    run = subprocess.run(
        [sys.executable, "-c", CHECK, str(site)],
        cwd=tmp_path,
        env={"PYTHONPATH": str(site), "PATH": "/usr/bin:/bin", "HOME": str(Path.home())},
        capture_output=True,
        text=True,
    )
    assert run.returncode == 0, run.stderr[-2000:]
    lines = run.stdout.splitlines()
    assert [line.split()[0] for line in lines] == ["pose2sim", "human36"]
    assert all(str(site) in line for line in lines)
