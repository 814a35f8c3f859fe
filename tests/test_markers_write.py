"""Writers: TRC as OpenSim reads it and C3D through ezc3d; round trips and the TRC reader."""

from __future__ import annotations

import ezc3d
import numpy as np
import pytest
from test_markers_helpers import smooth_xyz

from roofing_pipeline.errors import InputFileError, MarkerError
from roofing_pipeline.markers.io import read_markers, write_markers
from roofing_pipeline.markers.trajectories import MarkerTrajectories, TrajectoryMetadata
from roofing_pipeline.markers.trc_io import read_trc, write_trc


def _record(n_frames=20, labels=("LASI", "RASI", "C7"), *, first_frame=1, seed=0):
    xyz = smooth_xyz(n_frames, len(labels), seed=seed)
    xyz[3:6, 1] = np.nan
    xyz[-1, 2] = np.nan
    meta = TrajectoryMetadata(subject="Bob", original_units="m")
    return MarkerTrajectories(labels, xyz, 120.0, first_frame=first_frame, metadata=meta)


def test_trc_header_is_the_opensim_layout(tmp_path):
    path = write_trc(_record(), tmp_path / "walk.trc")
    lines = path.read_text().split("\n")
    assert lines[0] == "PathFileType\t4\t(X/Y/Z)\twalk.trc"
    assert lines[1].split("\t") == [
        "DataRate",
        "CameraRate",
        "NumFrames",
        "NumMarkers",
        "Units",
        "OrigDataRate",
        "OrigDataStartFrame",
        "OrigNumFrames",
    ]
    assert lines[2].split("\t") == ["120", "120", "20", "3", "mm", "120", "1", "20"]
    assert lines[3].split("\t") == ["Frame#", "Time", "LASI", "", "", "RASI", "", "", "C7", "", ""]
    assert lines[4].split("\t") == ["", "", "X1", "Y1", "Z1", "X2", "Y2", "Z2", "X3", "Y3", "Z3"]
    assert lines[5] == ""
    row = lines[6 + 4].split("\t")  # frame 5: RASI missing
    assert row[:2] == ["5", "0.03333333333"]
    assert row[5:8] == ["", "", ""]
    assert len(row) == 12 and row[-1] == ""


def _opensim_tokens(line: str) -> list[str]:
    """Fields as OpenSim 4's tokenizer sees a line: empty fields kept except a last one."""
    fields = line.split("\t")
    return fields[:-1] if fields[-1] == "" else fields


def test_trc_rows_have_the_field_count_opensim_requires(tmp_path):
    m = _record()
    p = m.positions_m.copy()
    p[7, 2] = np.nan  # the last marker missing: its fields end the line
    lines = write_trc(m.replace(positions_m=p), tmp_path / "o.trc").read_text().splitlines()
    rows = [line for line in lines[6:] if line]
    assert len(rows) == 20
    assert {len(_opensim_tokens(r)) for r in rows} == {2 + 3 * 3}


@pytest.mark.parametrize("units", ["mm", "m"])
def test_trc_round_trip_within_its_precision(tmp_path, units):
    original = _record(first_frame=35)
    back = read_trc(write_trc(original, tmp_path / "rt.trc", units=units))
    assert back.labels == original.labels
    assert (back.rate_hz, back.first_frame, back.metadata.original_units) == (120.0, 35, units)
    np.testing.assert_array_equal(back.valid, original.valid)
    # 6 decimals in mm or 9 in m: half of 1e-9 m at most.
    assert np.nanmax(np.abs(back.positions_m - original.positions_m)) <= 0.5e-9 + 1e-15


def test_c3d_round_trip_within_float32(tmp_path):
    original = _record(first_frame=695)
    back = read_markers(write_markers(original, tmp_path / "rt.c3d"))
    assert back.labels == original.labels
    assert (back.rate_hz, back.first_frame) == (120.0, 695)
    assert back.metadata.original_units == "mm"
    assert back.metadata.subject == "Bob"  # from SUBJECTS:NAMES
    np.testing.assert_array_equal(back.valid, original.valid)
    mm32 = (original.positions_m * 1000).astype(np.float32).astype(np.float64)
    # The file holds float32 millimetres: what comes back is exactly those, up to the m/mm
    # conversion in float64.
    expected = np.where(original.valid[..., None], mm32, np.nan)
    np.testing.assert_allclose(back.positions_m * 1000, expected, rtol=1e-15, atol=0)
    err = np.nanmax(np.abs(back.positions_m - original.positions_m))
    assert err <= np.nanmax(np.abs(original.positions_m)) * 2.0**-23


def test_c3d_missing_written_as_residual_minus_one_and_zeros(tmp_path):
    path = write_markers(_record(), tmp_path / "m.c3d")
    c = ezc3d.c3d(str(path), ignore_bad_formatting=False)
    residuals = c["data"]["meta_points"]["residuals"][0]
    assert residuals[1, 3:6].tolist() == [-1.0, -1.0, -1.0]
    assert residuals[0].max() == 0.0
    assert c["parameters"]["POINT"]["UNITS"]["value"] == ["mm"]
    raw = path.read_bytes()
    assert raw[1] == 0x50


def test_c3d_subject_prefix_written_and_stripped_on_reading(tmp_path):
    path = write_markers(_record(), tmp_path / "p.c3d", subject_prefix=True)
    labels = ezc3d.c3d(str(path))["parameters"]["POINT"]["LABELS"]["value"]
    assert labels == ["Bob:LASI", "Bob:RASI", "Bob:C7"]
    back = read_markers(path)
    assert back.labels == ("LASI", "RASI", "C7")
    assert back.metadata.subject == "Bob"


def test_real_ktk_round_trips_through_c3d_and_trc(tmp_path, real_data):
    original = read_markers(real_data / "ktk" / "kinematics_tennis_serve_nan.c3d")
    via_c3d = read_markers(write_markers(original, tmp_path / "k.C3D"))
    via_trc = read_markers(write_markers(original, tmp_path / "k.trc", subject_prefix=True))
    for back in (via_c3d, via_trc):
        assert back.labels == original.labels
        assert back.metadata.subject == "Derrick"
        np.testing.assert_array_equal(back.valid, original.valid)
    assert np.nanmax(np.abs(via_c3d.positions_m - original.positions_m)) < 2e-7  # float32 of mm
    assert np.nanmax(np.abs(via_trc.positions_m - original.positions_m)) <= 0.5e-9 + 1e-15
    assert sorted(p.name for p in tmp_path.iterdir()) == ["k.C3D", "k.trc"]  # no temp left


def test_output_suffix_checked(tmp_path):
    with pytest.raises(MarkerError, match=r"must end in \.c3d or \.trc"):
        write_markers(_record(), tmp_path / "x.csv")
    with pytest.raises(MarkerError, match="no subject"):
        write_markers(
            _record().replace(metadata=TrajectoryMetadata()),
            tmp_path / "x.trc",
            subject_prefix=True,
        )
    assert list(tmp_path.iterdir()) == []


def _trc_text(rows, *, num_frames=None, units="mm", labels=("A", "B")):
    n = len(labels)
    frames = len(rows) if num_frames is None else num_frames
    head = [
        "PathFileType\t4\t(X/Y/Z)\tt.trc",
        "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame",
        f"100\t100\t{frames}\t{n}\t{units}\t100\t1",
        "Frame#\tTime\t" + "\t".join(f"{x}\t\t" for x in labels),
        "\t\t" + "\t".join(f"X{i}\tY{i}\tZ{i}" for i in range(1, n + 1)),
        "",
    ]
    return "\n".join(head + ["\t".join(r) for r in rows]) + "\n"


ROWS = [
    ["1", "0.00", "1", "2", "3", "4", "5", "6"],
    ["2", "0.01", "1.5", "2", "3", "", "", ""],
    ["3", "0.02", "0", "0", "0", "4", "5", "6.5"],
]


def test_trc_reader_missing_fields_and_zeros(tmp_path):
    path = tmp_path / "t.trc"
    path.write_text(_trc_text(ROWS))
    m = read_trc(path)
    assert m.labels == ("A", "B")
    assert (m.rate_hz, m.first_frame, m.n_frames) == (100.0, 1, 3)
    np.testing.assert_array_equal(m.valid, [[True, True], [True, False], [False, True]])
    np.testing.assert_allclose(m.marker("B")[2], [0.004, 0.005, 0.0065])


def test_trc_frame_count_disagreeing_with_rows_warns_and_trusts_rows(tmp_path):
    path = tmp_path / "t.trc"
    path.write_text(_trc_text(ROWS, num_frames=10))
    with pytest.warns(UserWarning, match="NumFrames 10 but the file has 3 data rows"):
        m = read_trc(path)
    assert m.n_frames == 3


def test_trc_values_with_blanks_read_and_a_bad_value_is_named(tmp_path):
    path = tmp_path / "t.trc"
    rows = [r.copy() for r in ROWS]
    rows[0][2], rows[2][7] = " 1 ", "6.5 "  # a full row and a row with zeros, blanks kept
    rows[1][5:] = [" ", "", "  "]  # a missing sample written as blanks
    path.write_text(_trc_text(rows))
    m = read_trc(path)
    assert np.isnan(m.marker("B")[1]).all()
    np.testing.assert_allclose(m.marker("A")[0], [0.001, 0.002, 0.003])
    np.testing.assert_allclose(m.marker("B")[2], [0.004, 0.005, 0.0065])
    rows[2][3] = "2,5"  # a decimal comma
    path.write_text(_trc_text(rows))
    with pytest.raises(InputFileError, match="line 9: '2,5' is not a number"):
        read_trc(path)


def test_trc_with_a_missing_column_is_an_error(tmp_path):
    path = tmp_path / "t.trc"
    path.write_text(_trc_text([r[:-1] for r in ROWS]))
    with pytest.raises(InputFileError, match="line 7 has 7 fields, expected 8"):
        read_trc(path)
    text = _trc_text(ROWS).replace("\tZ2", "")
    path.write_text(text)
    with pytest.raises(InputFileError, match="5 coordinate columns for 2 markers"):
        read_trc(path)


def test_trc_unknown_units_and_not_a_trc(tmp_path):
    path = tmp_path / "t.trc"
    path.write_text(_trc_text(ROWS, units="in"))
    with pytest.raises(InputFileError, match="unknown length unit 'in' in TRC Units"):
        read_trc(path)
    path.write_text("hello\n")
    with pytest.raises(InputFileError, match="not a TRC file"):
        read_trc(path)
    path.write_bytes(b"\xff\xfe\x00binary")
    with pytest.raises(InputFileError, match="not UTF-8"):
        read_trc(path)


def test_trc_subject_prefixes(tmp_path):
    path = tmp_path / "t.trc"
    path.write_text(_trc_text(ROWS, labels=("Bob:A", "Ann:A")))
    with pytest.raises(InputFileError, match="several subjects"):
        read_trc(path)
    m = read_trc(path, subject="Ann")
    assert (m.labels, m.metadata.subject) == (("A",), "Ann")


def test_c3d_writer_refuses_more_frames_than_its_header_holds(tmp_path):
    from roofing_pipeline.errors import MarkerError
    from roofing_pipeline.markers.io import write_markers
    from roofing_pipeline.markers.trajectories import MarkerTrajectories

    long = MarkerTrajectories(("A",), np.zeros((65536, 1, 3)) + 1.0, rate_hz=100.0)
    with pytest.raises(MarkerError, match="at most 65535"):
        write_markers(long, tmp_path / "long.c3d")
    assert not list(tmp_path.iterdir())
