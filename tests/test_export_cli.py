"""`roofing-pipeline export-h5` from the command line on the shared synthetic session: a new
file, `--append`, its exit-2 refusals (the file left byte for byte), and ik.mot by unit."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest
from ik_outputs import check_mot_against_coordinates
from session_files import write_session_subset

from roofing_pipeline.cli import main
from roofing_pipeline.config.session import load_session
from roofing_pipeline.dataset.inputs import UNCERTAINTY_FIELDS
from roofing_pipeline.dataset.layout import validate_h5
from roofing_pipeline.provenance import sha256_file

S1 = [("S1", "shingles_01"), ("S1", "shingles_02")]


def _export(capsys, toml: Path, out: Path, work: Path, *extra: str) -> tuple[int, str, str]:
    args = ["export-h5", str(toml), "-o", str(out), "--work-dir", str(work), "--workers", "1"]
    code = main([*args, "--no-progress", *extra])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def _content(path: Path) -> dict[str, object]:
    """Every dataset but the provenance JSON (strings and JPEG crops as bytes)."""
    out = {}

    def visit(name, obj) -> None:
        if isinstance(obj, h5py.Dataset) and name != "recordings/provenance_json":
            value = obj[()]
            if value.dtype.kind == "O":
                value = [bytes(v) if isinstance(v, bytes) else v.tobytes() for v in value.flat]
            out[name] = value

    with h5py.File(path, "r") as h5:
        h5.visititems(visit)
    return out


def _assert_same(a: dict, b: dict) -> None:
    assert a.keys() == b.keys()
    for name in a:
        if isinstance(a[name], list):
            assert a[name] == b[name], name
        else:
            np.testing.assert_array_equal(a[name], b[name], err_msg=name)


@pytest.fixture
def work(synthetic_run, tmp_path) -> Path:
    """A copy of the shared run's subjects and trials: export-h5 finds every step done."""
    folder = tmp_path / "work"
    for part in ("subjects", "trials"):
        shutil.copytree(synthetic_run.dataset.parent / part, folder / part)
    return folder


def test_export_then_append_gives_the_whole_session_dataset(
    synthetic_session, synthetic_run, work, tmp_path, capsys
):
    session = load_session(synthetic_session.session_toml)
    first = write_session_subset(session, S1, tmp_path / "s1.toml")
    out = tmp_path / "ds.h5"
    code, printed, err = _export(capsys, first, out, work)
    assert (code, err) == (0, "") and f"dataset: {out}" in printed
    assert printed.count("(reused)") == 2  # S1's two trials, solved by the shared run
    assert validate_h5(out) == ()
    with h5py.File(out, "r") as h5:
        assert list(h5["subject_names"].asstr()[()]) == ["S1"]
        s1_samples = int(h5["recordings/sample_count"][()].sum())
        s1_jpeg = [bytes(v) for v in h5["crops/jpeg"][()].flat]
    code, printed, err = _export(capsys, synthetic_session.session_toml, out, work, "--append")
    assert (code, err) == (0, "") and printed.count("(reused)") == 4
    assert validate_h5(out) == ()
    appended, whole = _content(out), _content(synthetic_run.dataset)
    # S1's samples are untouched by the append, and the result is the whole session's file.
    assert appended["crops/jpeg"][: 3 * s1_samples] == s1_jpeg
    _assert_same(appended, whole)
    with h5py.File(out, "r") as h5:
        provenance = [json.loads(p) for p in h5["recordings/provenance_json"][()]]
    assert [p["session_file"] for p in provenance] == [str(first)] * 2 + [
        str(synthetic_session.session_toml)
    ] * 2


def test_append_refusals_exit_2_and_leave_the_file(
    synthetic_session, synthetic_run, work, tmp_path, capsys
):
    session = load_session(synthetic_session.session_toml)
    out = tmp_path / "ds.h5"
    code, _, _ = _export(capsys, write_session_subset(session, S1, tmp_path / "s1.toml"), out, work)
    assert code == 0
    digest = sha256_file(out)
    s2 = [("S2", "shingles_01")]
    quality = write_session_subset(
        session, s2, tmp_path / "q.toml", extra="[settings.export]\njpeg_quality = 80\n"
    )
    two_cameras = write_session_subset(session, s2, tmp_path / "cams.toml")
    text = two_cameras.read_text()
    two_cameras.write_text(re.sub(r', cam_2 = "[^"]*"', "", text))
    junk = tmp_path / "junk.h5"
    junk.write_bytes(b"not an HDF5 file")
    cases = [
        (quality, out, "was written with export setting jpeg_quality = 90, the session asks 80"),
        (two_cameras, out, "videos for cameras ['cam_0', 'cam_1'], but the dataset's cameras"),
        (synthetic_session.session_toml, junk, "junk.h5: not a readable HDF5 file"),
    ]
    for toml, target, message in cases:
        before = target.read_bytes()
        code, _, err = _export(capsys, toml, target, work, "--append")
        assert code == 2, (toml, err)
        assert err.startswith("roofing-pipeline: error: ") and err.count("\n") == 1, err
        assert message in err, err
        assert target.read_bytes() == before  # byte for byte
        assert sorted(p.name for p in target.parent.glob(f".{target.stem}*")) == []
    assert sha256_file(out) == digest


def test_ik_mot_columns_are_the_ik_h5_coordinates_by_unit(synthetic_run):
    for trial in synthetic_run.ik:
        with h5py.File(trial.folder / "ik.h5", "r") as h5:
            names = list(h5["coordinates"].attrs["names"])
            time_s, coordinates = h5["time_s"][()], h5["coordinates"][()]
        assert len(names) == 6 + 36 and coordinates.shape == (150, 42)
        check_mot_against_coordinates(trial.folder / "ik.mot", names, time_s, coordinates)


def _session_without_videos(folder: Path) -> Path:
    """A session file (its files empty: nothing is read) whose trial has no videos."""
    for name in ("static.c3d", "t1.c3d"):
        (folder / name).write_bytes(b"")
    path = folder / "no_videos.toml"
    path.write_text(
        '[[subjects]]\nname = "S1"\nstatic = "static.c3d"\n'
        '[[subjects.trials]]\nname = "t1"\nc3d = "t1.c3d"\n'
    )
    return path


def test_export_h5_refuses_an_existing_file_and_a_session_without_videos(tmp_path, capsys):
    existing = tmp_path / "notes.txt"
    existing.write_text("hours of work\n")
    session = _session_without_videos(tmp_path)
    assert main(["export-h5", str(session), "-o", str(existing)]) == 2
    err = capsys.readouterr().err
    assert "notes.txt: exists: give --overwrite to replace it, or --append to add trials" in err
    assert existing.read_text() == "hours of work\n"
    target = tmp_path / "ds.h5"
    assert main(["export-h5", str(session), "-o", str(target)]) == 2
    err = capsys.readouterr().err
    assert f"{session}: no trial has videos" in err and err.count("\n") == 1
    # Said before any work, and nothing claimed: no dataset, no work folder.
    assert not target.exists() and not (tmp_path / "ds_work").exists()
    assert main(["export-h5", str(session), "-o", str(existing), "--overwrite"]) == 2
    assert "no trial has videos" in capsys.readouterr().err
    assert existing.read_text() == "hours of work\n"


def test_the_samples_carry_their_ik_rows_error_bars(synthetic_run):
    """samples/uncertainty/* are ik.h5 uncertainty/'s rows at each sample's mocap_idx."""
    with h5py.File(synthetic_run.dataset, "r") as h5:
        recordings = json.loads(h5["recordings/provenance_json"][0])
        rec, mocap = h5["samples/recording_idx"][()], h5["samples/mocap_idx"][()]
        ours = {n: h5[f"samples/uncertainty/{n}"][()] for n in UNCERTAINTY_FIELDS}
    with h5py.File(recordings["ik_h5"], "r") as ik:
        for name, value in ours.items():
            expected = ik[f"uncertainty/{name}"][()][mocap[rec == 0]]
            np.testing.assert_array_equal(value[rec == 0], expected, name)
    assert np.isfinite(ours["keypoints_cov_m2"]).all()
