"""The package works installed from a wheel, not only in editable mode: the wheel carries the
model definitions and marker sets, the shipped models load from it, and a fresh virtual
environment with the wheel installed runs `info` and `demo` from a folder outside the
repository."""

from __future__ import annotations

import shutil
import site
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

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


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    """The project's wheel, built from a copy of the repository (building writes build/ and
    egg-info beside the sources)."""
    tmp = tmp_path_factory.mktemp("wheel")
    source = tmp / "source"
    shutil.copytree(
        REPO,
        source,
        ignore=shutil.ignore_patterns(".*", "out", "build", "*.egg-info", "__pycache__", "_data"),
    )
    wheels = tmp / "wheels"
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(wheels), str(source)],
        check=True,
        capture_output=True,
    )
    (found,) = wheels.glob("roofing_pipeline-*.whl")
    return found


def test_a_wheel_carries_the_models_and_marker_sets(tmp_path, wheel):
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
    assert "roofing_pipeline/ik/uncertainty_kernel.c" in names  # compiled at run time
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


def test_the_wheel_in_a_fresh_venv_runs_info_and_demo_elsewhere(tmp_path, wheel):
    """pip installs the wheel into a new virtual environment (its dependencies are this
    environment's, seen through a .pth file: the test installs nothing from the network);
    its console script runs `info` and `demo` from an empty folder."""
    fresh = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(fresh)], check=True, capture_output=True)
    python = fresh / "bin" / "python"
    subprocess.run(
        [str(python), "-m", "pip", "install", "-q", "--no-deps", "--no-index", str(wheel)],
        check=True,
        capture_output=True,
    )
    (fresh_site,) = (fresh / "lib").glob("python3*/site-packages")
    # The dependencies' folders, with their own .pth files (pin's cmeel prefix) but not our
    # editable install's: the wheel's copy is the only roofing_pipeline there.
    deps = [Path(d) for d in site.getsitepackages()]
    lines = [str(d) for d in deps]
    for pth in (f for d in deps for f in sorted(d.glob("*.pth"))):
        if not pth.name.startswith("__editable__"):
            lines += [line.strip() for line in pth.read_text().splitlines() if line.strip()]
    (fresh_site / "dependencies.pth").write_text("\n".join(lines) + "\n")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    env = {"PATH": f"{fresh / 'bin'}:/usr/bin:/bin", "HOME": str(Path.home())}
    script = str(fresh / "bin" / "roofing-pipeline")
    info = subprocess.run(
        [script, "info"], cwd=elsewhere, env=env, capture_output=True, text=True, timeout=120
    )
    assert info.returncode == 0, info.stderr[-2000:]
    urdf = [line for line in info.stdout.splitlines() if line.startswith("human URDF")]
    assert len(urdf) == 1 and urdf[0].rstrip().endswith("human.urdf"), info.stdout
    where = subprocess.run(
        [str(python), "-c", "import roofing_pipeline; print(roofing_pipeline.__file__)"],
        cwd=elsewhere, env=env, capture_output=True, text=True, check=True,
    )  # fmt: skip
    assert Path(where.stdout.strip()).is_relative_to(fresh_site), where.stdout
    demo = subprocess.run(
        [script, "demo", "-o", "out", "--no-progress"],
        cwd=elsewhere, env=env, capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert demo.returncode == 0, demo.stderr[-3000:]
    assert (elsewhere / "out" / "run" / "report" / "index.html").is_file()
    verdicts = [line for line in demo.stdout.splitlines() if "model-filled samples" in line]
    assert len(verdicts) == 2 and all(": pass" in line for line in verdicts), demo.stdout[-2000:]
