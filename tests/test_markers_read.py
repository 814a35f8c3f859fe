"""Reading markers from C3D: the real recordings and what real files do (units, missing
samples, subject prefixes, model outputs, >255 points, duplicates, bad files)."""

from __future__ import annotations

import numpy as np
import pytest
from test_markers_helpers import PIG_39, make_c3d, smooth_xyz

from roofing_pipeline.errors import InputFileError
from roofing_pipeline.markers.c3d_io import read_c3d
from roofing_pipeline.markers.io import read_markers
from roofing_pipeline.markers.labels import PLUG_IN_GAIT_VIRTUAL_POINTS, split_subject

REAL = {
    "pycgm/Static_trial.c3d": (498, 120.0, "mm", "Test", 1),
    "pycgm/Movement_trial.c3d": (323, 120.0, "mm", "Test", 695),
    "ktk/kinematics_tennis_serve.c3d": (1092, 50.0, "m", "Derrick", 1),
    "ktk/kinematics_tennis_serve_nan.c3d": (1092, 50.0, "m", "Derrick", 1),
}


@pytest.mark.parametrize("name", sorted(REAL))
def test_real_files_read_as_39_pig_markers_in_metres(real_data, name):
    frames, rate, units, subject, first = REAL[name]
    m = read_markers(real_data / name)
    assert sorted(m.labels) == sorted(PIG_39)
    assert (m.n_frames, m.rate_hz, m.first_frame) == (frames, rate, first)
    assert m.metadata.original_units == units
    assert m.metadata.subject == subject
    assert not any(":" in x for x in m.labels)
    # Metres: a standing adult's markers lie within a few metres, and the head is above 1 m.
    assert 1.0 < np.nanmedian(m.marker("LFHD")[:, 2]) < 2.2
    assert np.nanmax(np.abs(m.positions_m)) < 5.0


def test_pycgm_model_outputs_and_unlabelled_are_dropped_and_reported(real_data):
    m = read_markers(real_data / "pycgm" / "Movement_trial.c3d")
    dropped = dict(zip(m.metadata.dropped_points, m.metadata.dropped_reasons, strict=True))
    assert len(dropped) == 239 - 39
    virtual = (
        "Plug-in Gait virtual point: the file lists model outputs in POINT:ANGLES, "
        "POINT:FORCES, POINT:MOMENTS, POINT:POWERS, POINT:MODELED_MARKERS"
    )
    assert dropped["PELO"] == dropped["LFEO"] == virtual
    assert dropped["LHipAngles"] == dropped["LHipPower"] == "model output"
    assert dropped["CentreOfMass"] == "model output"  # listed in POINT:MODELED_MARKERS
    assert dropped["*115"] == dropped["*156"] == "unlabelled"


def test_ktk_nan_file_has_the_145_missing_rsho_samples(real_data):
    m = read_markers(real_data / "ktk" / "kinematics_tennis_serve_nan.c3d")
    missing = ~m.valid
    assert missing[:, m.index("RSHO")].sum() == 145
    assert missing.sum() == 145


def test_pig_virtual_point_list_does_not_contain_any_real_marker():
    assert not set(PIG_39) & PLUG_IN_GAIT_VIRTUAL_POINTS
    assert {"PELO", "PELA", "LFEO", "LTIO", "LFOO", "LTOO", "HEDO", "TRXO", "LCLO"} <= (
        PLUG_IN_GAIT_VIRTUAL_POINTS
    )


@pytest.mark.parametrize(
    ("units", "scale"), [("mm", 1e-3), ("m", 1.0), ("cm", 1e-2), (" MM ", 1e-3)]
)
def test_units_are_converted_from_the_parameter(tmp_path, units, scale):
    xyz = smooth_xyz(10, 2, seed=1)
    m = read_markers(make_c3d(tmp_path / "u.c3d", ["A", "B"], xyz, units=units))
    np.testing.assert_allclose(m.positions_m, xyz * scale, rtol=1e-6)


def test_units_are_never_guessed_from_magnitudes(tmp_path):
    # Values of ~1000 stored as metres stay 1000 m: the file says m.
    xyz = smooth_xyz(10, 2, scale=1000.0)
    m = read_markers(make_c3d(tmp_path / "big.c3d", ["A", "B"], xyz, units="m"))
    assert np.nanmin(m.positions_m) > 100.0


@pytest.mark.parametrize(
    ("units", "problem"),
    [("furlong", "unknown length unit 'furlong'"), ("", "POINT:UNITS missing")],
)
def test_unknown_or_missing_units_are_refused(tmp_path, units, problem):
    path = make_c3d(tmp_path / "x.c3d", ["A"], smooth_xyz(5, 1), units=units)
    with pytest.raises(InputFileError, match=problem) as err:
        read_markers(path)
    assert err.value.path == path


def test_negative_residual_and_exact_zero_are_missing(tmp_path):
    xyz = smooth_xyz(6, 2, scale=1000)
    xyz[2, 1] = 0.0
    residuals = np.zeros((6, 2))
    residuals[4, 0] = -1.0
    m = read_markers(make_c3d(tmp_path / "r.c3d", ["A", "B"], xyz, residuals=residuals))
    expected = np.ones((6, 2), dtype=bool)
    expected[2, 1] = expected[4, 0] = False
    np.testing.assert_array_equal(m.valid, expected)
    # A single zero coordinate is a position, not a missing sample.
    xyz[3, 0, 0] = 0.0
    m = read_markers(make_c3d(tmp_path / "r2.c3d", ["A", "B"], xyz))
    assert m.valid[3, 0]


def test_subject_prefix_is_stripped_and_kept(tmp_path):
    path = make_c3d(tmp_path / "s.c3d", ["Bob:LASI", "Bob:RASI", "*3"], smooth_xyz(5, 3))
    m = read_markers(path)
    assert m.labels == ("LASI", "RASI")
    assert m.metadata.subject == "Bob"
    assert m.metadata.dropped_points == ("*3",)


def test_several_subjects_is_an_error_naming_them_unless_one_is_chosen(tmp_path):
    labels = ["Bob:LASI", "Bob:RASI", "Ann:LASI", "Ann:RASI"]
    path = make_c3d(tmp_path / "two.c3d", labels, smooth_xyz(5, 4))
    with pytest.raises(InputFileError, match=r"several subjects \(Bob, Ann\).*--subject"):
        read_markers(path)
    ann = read_markers(path, subject="Ann")
    assert ann.labels == ("LASI", "RASI")
    assert ann.metadata.subject == "Ann"
    assert ann.metadata.dropped_points == ("Bob:LASI", "Bob:RASI")
    assert set(ann.metadata.dropped_reasons) == {"other subject"}
    with pytest.raises(InputFileError, match="subject 'Eve' not in file"):
        read_markers(path, subject="Eve")


def test_subject_name_from_subjects_group_when_labels_have_no_prefix(tmp_path):
    path = make_c3d(tmp_path / "n.c3d", ["LASI"], smooth_xyz(5, 1), subjects=["Test"])
    assert read_markers(path).metadata.subject == "Test"
    assert read_markers(path, subject="Test").labels == ("LASI",)


def test_model_output_groups_are_dropped(tmp_path):
    labels = ["LASI", "LHipAngles", "LKneeMoment", "Bob", "PELO"]
    groups = {"ANGLES": ["LHipAngles"], "MOMENTS": ["LKneeMoment"], "SCALARS": ["Bob"]}
    m = read_markers(make_c3d(tmp_path / "g.c3d", labels, smooth_xyz(5, 5), point_groups=groups))
    assert m.labels == ("LASI",)
    assert m.metadata.dropped_reasons == (
        "model output",
        "model output",
        "model output",
        "Plug-in Gait virtual point: the file lists model outputs in POINT:ANGLES, "
        "POINT:MOMENTS, POINT:SCALARS",
    )


def test_more_than_255_points_are_read_with_labels2(tmp_path):
    import ezc3d

    labels = [f"M{i:03d}" for i in range(300)]
    xyz = smooth_xyz(4, 300, seed=3, scale=1000)
    path = make_c3d(tmp_path / "big.c3d", labels, xyz)
    # ezc3d splits the labels into LABELS and LABELS2 and does not merge them on reading.
    point = ezc3d.c3d(str(path))["parameters"]["POINT"]
    assert len(point["LABELS"]["value"]) == 255
    assert len(point["LABELS2"]["value"]) == 45
    m = read_markers(path)
    assert m.labels == tuple(labels)
    np.testing.assert_allclose(m.positions_m, xyz / 1000, rtol=1e-6)


def test_duplicate_labels_error_or_first_kept_with_warning(tmp_path):
    xyz = smooth_xyz(5, 3, seed=4)
    path = make_c3d(tmp_path / "d.c3d", ["LASI", "RASI", "LASI"], xyz)
    with pytest.raises(InputFileError, match="duplicate marker labels: LASI"):
        read_markers(path)
    with pytest.warns(UserWarning, match="duplicate marker labels LASI: kept the first"):
        m = read_markers(path, duplicates="first")
    assert m.labels == ("LASI", "RASI")
    np.testing.assert_allclose(m.marker("LASI"), xyz[:, 0] / 1000, rtol=1e-6)
    assert m.metadata.dropped_reasons == ("duplicate",)


def test_duplicates_after_prefix_stripping_are_detected(tmp_path):
    path = make_c3d(tmp_path / "d2.c3d", ["Bob:LASI", "Bob:LASI "], smooth_xyz(5, 2))
    with pytest.raises(InputFileError, match="duplicate"):
        read_markers(path)


def test_first_frame_as_stored(tmp_path):
    path = make_c3d(tmp_path / "f.c3d", ["A"], smooth_xyz(5, 1), first_frame=42)
    assert read_markers(path).first_frame == 42


def test_split_subject():
    assert split_subject("Derrick:LASI") == ("Derrick", "LASI")
    assert split_subject(" LASI ") == ("", "LASI")


def test_c3d_without_markers_is_an_error(tmp_path):
    path = make_c3d(tmp_path / "none.c3d", [], np.zeros((10, 0, 3)))
    with pytest.raises(InputFileError, match="no marker points"):
        read_markers(path)
    only_outputs = make_c3d(
        tmp_path / "outputs.c3d",
        ["PELO", "*1"],
        smooth_xyz(5, 2),
        point_groups={"ANGLES": ["LHipAngles"]},
    )
    with pytest.raises(InputFileError, match="no markers among its 2 points"):
        read_markers(only_outputs)


def test_bad_c3d_files_give_clean_errors(tmp_path, real_data):
    blob = (real_data / "ktk" / "kinematics_tennis_serve.c3d").read_bytes()
    cases = {
        "empty.c3d": (b"", "empty file"),
        "text.c3d": (b"hello, this is not a C3D\n" * 30, "not a C3D file"),
        "short.c3d": (blob[:300], "header needs 512"),
        # Cut in the parameter section: ezc3d itself would hang on some of these.
        "params.c3d": (blob[:1500], "header and parameters need"),
        "data.c3d": (blob[: len(blob) // 2], "header gives 1092 frames, data holds"),
    }
    for name, (content, problem) in cases.items():
        path = tmp_path / name
        path.write_bytes(content)
        with pytest.raises(InputFileError, match=problem) as err:
            read_c3d(path)
        assert err.value.path == path
        assert "\n" not in str(err.value)


def test_missing_file_and_unknown_suffix(tmp_path):
    with pytest.raises(InputFileError, match="no such file"):
        read_markers(tmp_path / "nope.c3d")
    other = tmp_path / "x.csv"
    other.write_text("a,b\n")
    with pytest.raises(InputFileError, match=r"unknown marker file type '\.csv'"):
        read_markers(other)


def test_markers_package_does_not_import_downstream_packages():
    import ast
    from pathlib import Path

    import roofing_pipeline.markers as pkg

    forbidden = ("roofing_pipeline.model", "roofing_pipeline.ik", "roofing_pipeline.cameras")
    for source in Path(pkg.__file__).parent.glob("*.py"):
        for node in ast.walk(ast.parse(source.read_text())):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else []
            if isinstance(node, ast.ImportFrom):
                names = [node.module or ""]
            assert not [n for n in names if n.startswith(forbidden)], source.name
