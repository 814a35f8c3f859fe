"""Shared fixtures: the real recordings in ../shared/data/real (read in place), and one
synthetic session with its run, generated once for every session-level test."""

from __future__ import annotations

import importlib.util
import shutil
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
SHARED = REPO_ROOT.parent / "shared" / "data"


@pytest.fixture(scope="session")
def real_data() -> Path:
    """Folder of the real recordings; a missing folder is a failure, never a skip."""
    path = SHARED / "real"
    if not path.is_dir():
        raise FileNotFoundError(
            f"real data not found at {path} (expected ../shared beside the repo)"
        )
    return path


@pytest.fixture(scope="session")
def reference_data() -> Path:
    path = SHARED / "reference"
    if not path.is_dir():
        raise FileNotFoundError(f"reference data not found at {path}")
    return path


# --- one synthetic session for every session-level test -------------------------------------
# Generating it (videos included) and running it cost about 25 s: done once per test run.
# Tests read the shared folders in place and never write into them; a test that edits inputs
# or outputs works on its own copy (`session_copy`).


@pytest.fixture(scope="session")
def synthetic_session(tmp_path_factory):
    """2 subjects x 2 trials of 1.5 s at 100 Hz, three cameras with videos, seed 3."""
    from roofing_pipeline.session.synth import generate_session

    folder = tmp_path_factory.mktemp("shared_synthetic") / "session"
    made = generate_session(folder, n_subjects=2, trials_per_subject=2, duration_s=1.5, seed=3)
    # with error bars, which the export and the KinematicNet conversion carry on
    with made.session_toml.open("a", encoding="utf-8") as toml:
        toml.write("\n[settings.ik]\nuncertainty = true\n")
    return made


@pytest.fixture(scope="session")
def synthetic_run(synthetic_session, tmp_path_factory):
    """The shared session run into its own folder (scale, IK, export) in 2 worker processes."""
    from roofing_pipeline.config.session import load_session
    from roofing_pipeline.session.runner import run_session

    out = tmp_path_factory.mktemp("shared_run") / "run"
    session = load_session(synthetic_session.session_toml)
    return run_session(session, out, workers=2, progress=False)


@pytest.fixture
def session_copy(synthetic_session, synthetic_run, tmp_path):
    """A private copy of the shared session and of its finished run folder:
    (session folder, run folder), free to edit."""
    session_dir = tmp_path / "session"
    run_dir = tmp_path / "run"
    shutil.copytree(synthetic_session.out_dir, session_dir)
    shutil.copytree(synthetic_run.dataset.parent, run_dir)
    return session_dir, run_dir


@pytest.fixture(scope="session")
def opensim_data() -> Path:
    """The shared OpenSim model and setups (read-only, read in place)."""
    path = SHARED / "opensim" / "pose2sim"
    if not path.is_dir():
        raise FileNotFoundError(f"OpenSim data not found at {path}")
    return path


@pytest.fixture(scope="session")
def opensim():
    """`call(requests) -> results` of scripts/opensim_oracle.py: OpenSim 4.6 in a child
    process (its bundled libcasadi cannot share a process with casadi)."""
    spec = importlib.util.spec_from_file_location(
        "opensim_oracle", REPO_ROOT / "scripts" / "opensim_oracle.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.call
