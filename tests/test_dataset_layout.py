"""The documented layout: docs/dataset_h5.md agrees with LAYOUT; validate_h5 finds faults."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest

from roofing_pipeline.cameras.synthetic import ring_rig
from roofing_pipeline.config.export import ExportSettings
from roofing_pipeline.dataset.export import export_session_dataset
from roofing_pipeline.dataset.layout import LAYOUT, validate_h5
from roofing_pipeline.dataset.synthetic import TrialSpec, synthetic_session
from roofing_pipeline.errors import InputFileError

DOC = Path(__file__).resolve().parents[1] / "docs" / "dataset_h5.md"
ROW = re.compile(r"^\| `([^`]+)` \| \(([^)]*)\) \| (\S+) \| (\S+) \| (.*) \|$")


def _doc_rows() -> dict[str, tuple[str, str, str, str]]:
    rows = {}
    for line in DOC.read_text().splitlines():
        match = ROW.match(line)
        if match:
            name, shape, dtype, units, convention = match.groups()
            rows[name] = (shape, dtype, units, convention)
    return rows


def test_the_doc_table_lists_every_dataset_as_the_layout_does():
    rows = _doc_rows()
    for spec in LAYOUT:
        assert spec.name in rows, f"{spec.name} missing from {DOC.name}"
        shape, dtype, units, convention = rows[spec.name]
        assert [s.strip() for s in shape.split(",") if s.strip()] == [str(d) for d in spec.shape]
        assert (dtype, units) == (spec.dtype, spec.units), spec.name
        assert convention.startswith(spec.convention), spec.name
    assert set(rows) - {s.name for s in LAYOUT} == {"split/<part>"}


@pytest.fixture(scope="module")
def valid(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("layout")
    session, made = synthetic_session(
        folder,
        ring_rig(2, image_size_px=(320, 180), f_px=150),
        subjects=("S01", "S02"),
        spec=TrialSpec(n_mocap_samples=20),
        settings=ExportSettings(bbox_margin_px=15, crop_size_px=32),
    )
    out = folder / "ds.h5"
    export_session_dataset(session, {k: t.folder for k, t in made.items()}, out, progress=False)
    assert validate_h5(out) == ()
    return out


def _broken(valid: Path, tmp_path: Path, edit) -> tuple[str, ...]:
    path = tmp_path / "broken.h5"
    shutil.copyfile(valid, path)
    with h5py.File(path, "a") as h5:
        edit(h5)
    return validate_h5(path)


def _replace(h5, name, data):
    attrs = dict(h5[name].attrs)
    del h5[name]
    h5[name] = data
    h5[name].attrs.update(attrs)


@pytest.mark.parametrize(
    ("edit", "problem"),
    [
        (lambda h5: h5.__delitem__("samples/visible"), "dataset samples/visible is missing"),
        (lambda h5: h5.create_dataset("samples/extra", data=[1]), "samples/extra is not in"),
        (
            lambda h5: _replace(h5, "samples/flags", h5["samples/flags"][()].astype("i4")),
            "samples/flags has dtype int32, expected u2",
        ),
        (
            lambda h5: _replace(h5, "samples/time_s", h5["samples/time_s"][:-1]),
            "samples/time_s has shape",
        ),
        (lambda h5: h5["samples/keypoints_px"].attrs.__setitem__("units", "m"), "attribute units"),
        (lambda h5: h5.attrs.__setitem__("crops", "png"), "attribute crops is 'png'"),
        (
            lambda h5: h5.attrs.__setitem__("format_version", 1),  # before samples/uncertainty
            "format_version 1 is not 2 (another roofing-pipeline wrote it: export it again)",
        ),
        (
            lambda h5: h5["recordings/sample_count"].__setitem__(0, 3),
            "recordings sample ranges are not contiguous",
        ),
        (
            lambda h5: h5["samples/subject_idx"].__setitem__(0, 7),
            "samples/subject_idx outside [0, 2)",
        ),
        (
            lambda h5: h5["samples/bbox_tlbr_px"].__setitem__((0, 0), [0, 0, 0, 0]),
            "samples/visible disagrees",
        ),
        (
            lambda h5: h5["samples/bbox_tlbr_px"].__setitem__((0, 1), [5, 5, 181, 50]),
            "a visible box is empty or leaves its image",
        ),
        (
            lambda h5: h5["split"].create_dataset("val", data=np.array(["S09"], dtype=object),
                                                  dtype=h5py.string_dtype()),
            "split/val names unknown subjects ['S09']",
        ),
    ],
)  # fmt: skip
def test_validate_finds_each_fault(valid, tmp_path, edit, problem):
    problems = _broken(valid, tmp_path, edit)
    assert any(problem in p for p in problems), problems


def test_validate_refuses_a_file_that_is_not_hdf5(tmp_path):
    path = tmp_path / "x.h5"
    path.write_text("hello")
    with pytest.raises(InputFileError, match=r"x\.h5: not a readable HDF5 file"):
        validate_h5(path)
