"""frame_count_hint: a trial's frame count from its header, to plan work before reading it."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from roofing_pipeline.markers.io import read_markers
from roofing_pipeline.markers.peek import frame_count_hint
from roofing_pipeline.markers.trajectories import MarkerTrajectories
from roofing_pipeline.markers.trc_io import write_trc

REAL = Path(__file__).resolve().parents[2] / "shared" / "data" / "real"


def test_the_hint_is_the_frame_count_of_real_c3d_files():
    for path in (
        REAL / "pycgm" / "Movement_trial.c3d",
        REAL / "ktk" / "kinematics_tennis_serve.c3d",
    ):
        assert frame_count_hint(path) == read_markers(path).n_frames


def test_the_hint_is_the_frame_count_of_a_trc(tmp_path):
    rng = np.random.default_rng(3)
    markers = MarkerTrajectories(("A", "B"), rng.normal(size=(137, 2, 3)), rate_hz=100.0)
    write_trc(markers, tmp_path / "t.trc")
    assert frame_count_hint(tmp_path / "t.trc") == 137


def test_no_hint_for_what_is_not_a_trial(tmp_path):
    (tmp_path / "x.c3d").write_bytes(b"\x00" * 600)
    (tmp_path / "y.trc").write_text("not a trc\n")
    assert frame_count_hint(tmp_path / "x.c3d") is None
    assert frame_count_hint(tmp_path / "y.trc") is None
    assert frame_count_hint(tmp_path / "missing.c3d") is None
