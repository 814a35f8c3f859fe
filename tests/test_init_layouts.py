"""`init` on a synthetic session written in a capture software's layout (`synth --layout`),
then run: the dataset equals the run of the generator's own session file (truth/session.toml),
dataset by dataset and attribute by attribute.

Allowed to differ, and only these: in `recordings/provenance_json`, `session_file` (the two
session files' paths), `ik_h5` (the two run folders'), `exported_utc`, and `ik_h5_sha256`:
the two ik.h5 are compared too, and differ only in their `subject_dir` attribute (the run
folder's path) and in their `settings` attribute's `origins` (the session file a setting
came from). Tiny sessions (1 subject, 1 trial of 1 s at 100 Hz, 3 cameras): seeded, ~8 s each.
"""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import pytest
from h5_compare import count_objects, differences

from roofing_pipeline.cli import main
from roofing_pipeline.config.session import load_session
from roofing_pipeline.session.runner import run_session
from roofing_pipeline.session.synth import generate_session

PROVENANCE_MAY_DIFFER = ("session_file", "ik_h5", "ik_h5_sha256", "exported_utc")
IK_ATTRS_MAY_DIFFER = ("subject_dir", "settings")
SOLVE = ["--model", "human36", "--markerset", "hamner2010"]


def _run(session_toml: Path, out: Path) -> Path:
    summary = run_session(load_session(session_toml), out, workers=1, progress=False)
    return summary.dataset


def _ik_differences(a: Path, b: Path) -> list[str]:
    """What differs between two ik.h5 but the run's paths (IK_ATTRS_MAY_DIFFER)."""
    found = [d for d in differences(a, b) if not d.startswith("/ attribute")]
    with h5py.File(a, "r") as fa, h5py.File(b, "r") as fb:
        for attr in sorted(set(fa.attrs) | set(fb.attrs)):
            if attr in IK_ATTRS_MAY_DIFFER:
                continue
            if str(fa.attrs.get(attr)) != str(fb.attrs.get(attr)):
                found.append(f"ik.h5 attribute {attr}")
        sa, sb = json.loads(fa.attrs["settings"]), json.loads(fb.attrs["settings"])
        sa.pop("origins"), sb.pop("origins")
        if sa != sb:
            found.append("ik.h5 settings (but origins)")
    return found


@pytest.mark.parametrize("layout", ["nexus", "pose2sim", "plain"])
def test_init_then_run_equals_the_generators_session(layout, tmp_path, capsys):
    capture = tmp_path / "capture"
    generate_session(capture, n_subjects=1, trials_per_subject=1, duration_s=1.0, seed=11,
                     layout=layout)  # fmt: skip
    settings = tmp_path / "settings.toml"
    settings.write_text("[settings.scale]\nrefine_iterations = 6\n")  # as the generator's
    assert main(["init", str(capture), *SOLVE, "--config", str(settings)]) == 0
    said = capsys.readouterr().out
    assert "assumed: S1/shingles_01: sync_offset_s" in said or layout == "nexus"

    theirs = _run(capture / "truth" / "session.toml", tmp_path / "run_truth")
    ours = _run(capture / "session.toml", tmp_path / "run_init")

    assert differences(theirs, ours, provenance_may_differ=PROVENANCE_MAY_DIFFER) == []
    datasets, attributes = count_objects(ours)
    assert datasets >= 40 and attributes >= 80  # the whole file was compared, not an empty one
    with h5py.File(ours, "r") as h5:
        assert h5["samples/frame_idx"].shape[0] > 50  # samples were written
    trial = Path("trials") / "S1" / "shingles_01" / "ik.h5"
    assert _ik_differences(tmp_path / "run_truth" / trial, tmp_path / "run_init" / trial) == []


def test_ours_layout_is_todays(tmp_path):
    """`layout="ours"` (the default) writes what synth wrote before layouts existed: the
    generator's session file beside the data, one calibration.xcp, videos NAME_cam.avi."""
    session = generate_session(tmp_path / "s", n_subjects=1, trials_per_subject=1,
                               duration_s=0.5, seed=2, video=False, layout="ours")  # fmt: skip
    names = sorted(p.relative_to(session.out_dir).as_posix() for p in session.files())
    assert names == [
        "S1/shingles_01.c3d", "S1/static.c3d", "calibration.xcp", "session.toml",
        "truth/S1.json", "truth/S1.urdf", "truth/S1_shingles_01.h5", "truth/S1_static.h5",
        "truth/cameras.toml", "truth/session.json",
    ]  # fmt: skip
    assert 'calibration = "calibration.xcp"' in session.session_toml.read_text()


def test_the_report_finds_the_truth_from_either_session_file(tmp_path):
    """truth_file: beside ours (DIR/session.toml -> DIR/truth/) and from the generator's own
    file of a capture layout (DIR/truth/session.toml -> DIR/truth/)."""
    from types import SimpleNamespace

    from roofing_pipeline.report.session import truth_file

    truth = tmp_path / "truth"
    truth.mkdir()
    (truth / "S1_shingles_01.h5").write_bytes(b"")
    for session_file in (tmp_path / "session.toml", truth / "session.toml"):
        found = truth_file(SimpleNamespace(path=session_file), "S1", "shingles_01")
        assert found == truth / "S1_shingles_01.h5", session_file
    assert truth_file(SimpleNamespace(path=tmp_path / "session.toml"), "S1", "walk") is None
