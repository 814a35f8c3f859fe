"""What real labs' C3D files do that ezc3d alone gets wrong: more labels than points, a header
that disagrees with the parameters, big-endian bytes, truncated units, points named like
Plug-in Gait outputs in files without any. Each file is built here with ezc3d, then edited."""

from __future__ import annotations

import json
import struct

import ezc3d
import numpy as np
import pytest
from test_markers_helpers import make_c3d, smooth_xyz

from roofing_pipeline.cli import main
from roofing_pipeline.errors import InputFileError
from roofing_pipeline.markers.c3d_bytes import MIPS, parameter_records, swap_byte_order
from roofing_pipeline.markers.io import read_markers


def _record(blob: bytes, group: str, name: str):
    records = parameter_records(blob, endian="<")
    (found,) = [r for r in records if (r.group, r.name) == (group, name)]
    return found


def _rename(blob: bytearray, group: str, name: str, new: str) -> None:
    record = _record(bytes(blob), group, name)
    assert len(new) == len(name)
    blob[record.name_offset : record.name_offset + len(new)] = new.encode()


def _set_int16(blob: bytearray, group: str, name: str, value: int) -> None:
    record = _record(bytes(blob), group, name)
    blob[record.data_offset : record.data_offset + 2] = struct.pack("<h", value)


def test_labels_longer_than_used_take_the_first_used(tmp_path):
    xyz = smooth_xyz(8, 2, seed=5, scale=1000)
    path = make_c3d(
        tmp_path / "a.c3d", ["X", "Y"], xyz, point_groups={"LABELZ": ["LASI", "RASI", "EXTRA"]}
    )
    blob = bytearray(path.read_bytes())
    _rename(blob, "POINT", "LABELS", "LABELY")
    _rename(blob, "POINT", "LABELZ", "LABELS")
    edited = tmp_path / "labels_longer.c3d"
    edited.write_bytes(bytes(blob))
    point = ezc3d.c3d(str(edited))["parameters"]["POINT"]
    assert (len(point["LABELS"]["value"]), point["USED"]["value"][0]) == (3, 2)
    m = read_markers(edited)
    assert m.labels == ("LASI", "RASI")
    np.testing.assert_allclose(m.positions_m, xyz / 1000, rtol=1e-6)


def _analog_file(tmp_path, xyz):
    """Points with one analog channel of 6 samples a frame (header word 3 says 6)."""
    path = make_c3d(tmp_path / "an.c3d", ["A", "B"], xyz, analog_per_frame=6)
    blob = bytearray(path.read_bytes())
    assert struct.unpack("<H", blob[4:6]) == (6,)
    return blob


def test_header_analog_words_disagreeing_with_analog_used_decoded_with_the_header(tmp_path):
    xyz = smooth_xyz(30, 2, seed=6, scale=1000)
    blob = _analog_file(tmp_path, xyz)
    _set_int16(blob, "ANALOG", "USED", 0)
    path = tmp_path / "used0.c3d"
    path.write_bytes(bytes(blob))
    # ezc3d reads with the parameters' stride: the analog words land in the markers.
    garbage = ezc3d.c3d(str(path))["data"]["points"][:3].transpose(2, 1, 0)
    assert np.nanmax(np.abs(garbage - xyz)) > 1000.0
    m = read_markers(path)
    np.testing.assert_allclose(m.positions_m, xyz / 1000, rtol=1e-6)


def test_header_analog_words_fitting_neither_layout_is_refused(tmp_path):
    blob = _analog_file(tmp_path, smooth_xyz(30, 2, seed=7, scale=1000))
    _set_int16(blob, "ANALOG", "USED", 0)
    blob[4:6] = struct.pack("<H", 40)
    path = tmp_path / "neither.c3d"
    path.write_bytes(bytes(blob))
    with pytest.raises(InputFileError, match=r"40 analog words per frame.*fits neither") as err:
        read_markers(path)
    assert "\n" not in str(err.value)


def test_big_endian_file_reads_as_its_little_endian_twin(tmp_path):
    xyz = smooth_xyz(12, 3, seed=8, scale=1000)
    little = make_c3d(tmp_path / "le.c3d", ["LASI", "RASI", "LPSI"], xyz, rate_hz=120.0)
    blob = little.read_bytes()
    big_blob = swap_byte_order(blob, source_endian="<", processor=MIPS)
    # Independent checks of the big-endian bytes: header words, scale and first coordinate.
    assert big_blob[(big_blob[0] - 1) * 512 + 3] == MIPS
    assert struct.unpack(">H", big_blob[2:4]) == (3,)
    assert struct.unpack(">f", big_blob[12:16])[0] < 0
    (data_start,) = struct.unpack(">H", big_blob[16:18])
    first_x = struct.unpack(">f", big_blob[(data_start - 1) * 512 : (data_start - 1) * 512 + 4])
    assert first_x[0] == pytest.approx(xyz[0, 0, 0], rel=1e-6)
    big = tmp_path / "be.c3d"
    big.write_bytes(big_blob)
    with pytest.raises(Exception):  # noqa: B017 - ezc3d alone cannot read it
        ezc3d.c3d(str(big))
    a, b = read_markers(little), read_markers(big)
    assert b.labels == a.labels
    assert (b.rate_hz, b.n_frames, b.metadata.original_units) == (120.0, 12, "mm")
    np.testing.assert_array_equal(b.positions_m, a.positions_m)


def _int16_copy(blob: bytes, *, scale: float) -> bytes:
    """The float-stored C3D `blob` (ezc3d writes only float) stored as int16 times `scale`."""
    out = bytearray(blob)
    out[12:16] = struct.pack("<f", scale)
    record = _record(blob, "POINT", "SCALE")
    out[record.data_offset : record.data_offset + 4] = struct.pack("<f", scale)
    (n_points,) = struct.unpack("<H", blob[2:4])
    (data_start,) = struct.unpack("<H", blob[16:18])
    offset = (data_start - 1) * 512
    values = np.frombuffer(blob, dtype="<f4", offset=offset).reshape(-1, n_points, 4)
    words = np.zeros(values.shape, dtype="<i2")
    words[..., :3] = np.round(values[..., :3] / scale)
    words[..., 3] = np.where(values[..., 3] < 0, -1, 0)
    data = words.tobytes()
    return bytes(out[:offset]) + data + bytes(-len(data) % 512)


def test_big_endian_int16_file_reads_as_its_little_endian_twin(tmp_path):
    xyz = smooth_xyz(9, 2, seed=10, scale=1000)
    residuals = np.zeros((9, 2))
    residuals[3, 1] = -1.0
    blob = make_c3d(tmp_path / "f.c3d", ["A", "B"], xyz, residuals=residuals).read_bytes()
    little = tmp_path / "int_le.c3d"
    little.write_bytes(_int16_copy(blob, scale=0.1))
    big = tmp_path / "int_be.c3d"
    big.write_bytes(swap_byte_order(little.read_bytes(), source_endian="<", processor=MIPS))
    a, b = read_markers(little), read_markers(big)
    expected = xyz / 1000
    expected[3, 1] = np.nan
    np.testing.assert_allclose(a.positions_m, expected, atol=0.06e-3)  # 0.1 mm steps
    np.testing.assert_array_equal(b.positions_m, a.positions_m)


def test_header_disagreeing_with_parameters_that_fit_is_decoded_with_the_parameters(tmp_path):
    xyz = smooth_xyz(30, 2, seed=11, scale=1000)
    blob = _analog_file(tmp_path, xyz)
    blob[4:6] = struct.pack("<H", 40)  # the header is wrong, the parameters right
    path = tmp_path / "header40.c3d"
    path.write_bytes(bytes(blob))
    np.testing.assert_allclose(read_markers(path).positions_m, xyz / 1000, rtol=1e-6)


@pytest.mark.parametrize(("units", "scale"), [("mete", 1.0), ("metres", 1.0), ("mill", 1e-3)])
def test_truncated_and_spelled_out_units_read(tmp_path, units, scale):
    xyz = smooth_xyz(6, 2, seed=9)
    m = read_markers(make_c3d(tmp_path / "u.c3d", ["A", "B"], xyz, units=units))
    np.testing.assert_allclose(m.positions_m, xyz * scale, rtol=1e-6)


@pytest.mark.parametrize("units", ["me", "mil", "inch"])
def test_ambiguous_units_are_still_refused(tmp_path, units):
    path = make_c3d(tmp_path / "u.c3d", ["A"], smooth_xyz(6, 1), units=units)
    with pytest.raises(InputFileError, match=f"unknown length unit '{units}'"):
        read_markers(path)


def test_pig_named_markers_are_kept_in_a_file_without_pig_outputs(tmp_path):
    labels = ["LASI", "RFOO", "LFOO", "PELO"]
    descriptions = ["", "Right foot marker", "Left foot marker", ""]
    path = make_c3d(tmp_path / "feet.c3d", labels, smooth_xyz(5, 4), descriptions=descriptions)
    m = read_markers(path)
    assert m.labels == tuple(labels)
    assert m.metadata.dropped_points == ()


def test_pig_virtual_points_dropped_only_beside_pig_outputs_unless_described_as_markers(
    tmp_path, capsys
):
    labels = ["LASI", "PELO", "LFOO", "LHipAngles"]
    descriptions = ["", "", "Left foot marker", ""]
    path = make_c3d(
        tmp_path / "pig.c3d",
        labels,
        smooth_xyz(5, 4),
        descriptions=descriptions,
        point_groups={"ANGLES": ["LHipAngles"]},
    )
    m = read_markers(path)
    assert m.labels == ("LASI", "LFOO")
    dropped = dict(zip(m.metadata.dropped_points, m.metadata.dropped_reasons, strict=True))
    why = "Plug-in Gait virtual point: the file lists model outputs in POINT:ANGLES"
    assert dropped == {"PELO": why, "LHipAngles": "model output"}
    # Reported by `markers inspect` and in the clean report, each point with its reason.
    assert main(["markers", "inspect", str(path)]) == 0
    out = capsys.readouterr().out
    assert f"  {why} (1):\n    PELO\n" in out and "  model output (1):\n    LHipAngles" in out
    assert main(["markers", "clean", str(path), "-o", str(tmp_path / "c.trc")]) == 0
    report = json.loads((tmp_path / "c.clean.json").read_text())
    assert report["dropped_points"] == [
        {"label": "PELO", "reason": why},
        {"label": "LHipAngles", "reason": "model output"},
    ]


def test_duplicate_labels_error_names_the_flag(tmp_path):
    path = make_c3d(tmp_path / "d.c3d", ["LASI", "LASI"], smooth_xyz(5, 2))
    with pytest.raises(InputFileError, match="keep the first of each with --duplicates first"):
        read_markers(path)
