"""Appending trials to an existing dataset: new trials only, and the file safe on failure."""

from __future__ import annotations

import dataclasses

import h5py
import numpy as np
import pytest

from roofing_pipeline.cameras.synthetic import ring_rig
from roofing_pipeline.config.export import ExportSettings
from roofing_pipeline.config.session import PipelineSettings
from roofing_pipeline.dataset.export import export_session_dataset
from roofing_pipeline.dataset.layout import validate_h5
from roofing_pipeline.dataset.synthetic import TrialSpec, synthetic_session
from roofing_pipeline.errors import ConfigError, InputFileError, VideoError
from roofing_pipeline.provenance import sha256_file

SIZE = (320, 180)
SETTINGS = ExportSettings(bbox_margin_px=15, crop_size_px=64)


@pytest.fixture
def session(tmp_path):
    """Subjects S01, S02 (trial T1) and S03 (T1, T2); S01 in train, the others in test."""
    rig = ring_rig(3, image_size_px=SIZE, f_px=150)
    session, made = synthetic_session(
        tmp_path,
        rig,
        subjects=("S01", "S02", "S03"),
        trials=("T1", "T2"),
        spec=TrialSpec(n_mocap_samples=30),
        settings=SETTINGS,
        split={"train": ("S01",), "test": ("S02", "S03")},
    )
    return session, {k: t.folder for k, t in made.items()}, made


def _pick(dirs, *keys):
    return {k: dirs[k] for k in keys}


def _arrays(path) -> dict[str, np.ndarray]:
    with h5py.File(path) as h5:
        return {k: h5[f"samples/{k}"][()] for k in ("frame_idx", "keypoints_lab_m", "bbox_tlbr_px")}


def test_append_adds_new_trials_and_keeps_the_old_samples(session, tmp_path):
    cfg, dirs, _ = session
    out = tmp_path / "ds.h5"
    first = export_session_dataset(cfg, _pick(dirs, ("S01", "T1")), out, progress=False)
    before = _arrays(out)
    summary = export_session_dataset(
        cfg, _pick(dirs, ("S01", "T1"), ("S02", "T1"), ("S01", "T2")), out, append=True,
        progress=False,
    )  # fmt: skip
    assert summary.appended and summary.already_present == (("S01", "T1"),)
    assert [(t.subject, t.trial) for t in summary.trials] == [("S01", "T2"), ("S02", "T1")]
    assert validate_h5(out) == ()
    after = _arrays(out)
    n0 = first.samples_written
    for key, value in before.items():
        np.testing.assert_array_equal(after[key][:n0], value)
    with h5py.File(out) as h5:
        assert list(h5["subject_names"].asstr()[()]) == ["S01", "S02"]
        assert list(h5["trial_names"].asstr()[()]) == ["T1", "T2"]
        assert h5["recordings/sample_count"][()].tolist() == [n0] * 3
        assert h5["recordings/subject_idx"][()].tolist() == [0, 0, 1]
        assert h5["recordings/trial_idx"][()].tolist() == [0, 1, 0]
        assert list(h5["split/train"].asstr()[()]) == ["S01"]
        assert list(h5["split/test"].asstr()[()]) == ["S02"]  # S03 is not in the file
        assert len(h5["samples/frame_idx"]) == 3 * n0 == len(h5["crops/jpeg"])


def test_append_of_present_trials_changes_no_sample(session, tmp_path):
    cfg, dirs, _ = session
    out = tmp_path / "ds.h5"
    export_session_dataset(cfg, _pick(dirs, ("S01", "T1"), ("S02", "T1")), out, progress=False)
    before = _arrays(out)
    summary = export_session_dataset(
        cfg, _pick(dirs, ("S02", "T1")), out, append=True, progress=False
    )
    assert summary.trials == () and summary.already_present == (("S02", "T1"),)
    for key, value in _arrays(out).items():
        np.testing.assert_array_equal(value, before[key])


def test_a_failed_append_leaves_the_file_byte_for_byte(session, tmp_path):
    cfg, dirs, made = session
    out = tmp_path / "ds.h5"
    export_session_dataset(cfg, _pick(dirs, ("S01", "T1")), out, progress=False)
    digest = sha256_file(out)
    made[("S03", "T2")].videos["cam_2"].write_bytes(b"not a video")
    with pytest.raises(VideoError, match=r"S03/T2/cam_2\.avi"):
        # S03/T1 is appended to the temporary copy before S03/T2 fails
        export_session_dataset(
            cfg, _pick(dirs, ("S03", "T1"), ("S03", "T2")), out, append=True, progress=False
        )
    assert sha256_file(out) == digest
    assert sorted(p.name for p in tmp_path.iterdir() if p.suffix == ".h5") == ["ds.h5"]
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".ds.")]


def test_append_needs_an_existing_valid_file_and_the_same_settings(session, tmp_path):
    cfg, dirs, _ = session
    out = tmp_path / "ds.h5"
    one = _pick(dirs, ("S01", "T1"))
    with pytest.raises(InputFileError, match="append needs an existing dataset file"):
        export_session_dataset(cfg, one, out, append=True, progress=False)
    out.write_bytes(b"junk")
    with pytest.raises(InputFileError, match="not a readable HDF5 file"):
        export_session_dataset(cfg, one, out, append=True, progress=False)
    export_session_dataset(cfg, one, out, progress=False)
    digest = sha256_file(out)
    other = dataclasses.replace(
        cfg, settings=PipelineSettings(export=dataclasses.replace(SETTINGS, bbox_margin_px=40))
    )
    with pytest.raises(ConfigError, match="export setting bbox_margin_px = 15"):
        export_session_dataset(other, _pick(dirs, ("S02", "T1")), out, append=True, progress=False)
    assert sha256_file(out) == digest
