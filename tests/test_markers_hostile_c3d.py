"""Hostile C3D files, each made here from a shared recording: what crashes ezc3d (signal 11),
what makes it allocate gigabytes, what it refuses though sound (SGI-era slack), a rate of 0,
all-zero markers, missing units. Each is read right or refused in one line naming the file;
the command survives, and no temporary file is left."""

from __future__ import annotations

import struct

import ezc3d
import numpy as np
import pytest
from test_markers_helpers import make_c3d, smooth_xyz

from roofing_pipeline.cli import main
from roofing_pipeline.errors import InputFileError
from roofing_pipeline.markers.c3d_bytes import MIPS, parameter_records, swap_byte_order
from roofing_pipeline.markers.c3d_sandbox import ReadLimits, read_limits, run_ezc3d
from roofing_pipeline.markers.io import read_markers


@pytest.fixture(scope="module")
def pycgm_static(real_data) -> bytes:
    """Vicon Nexus' static: 179 points and 69 analog channels."""
    return (real_data / "pycgm" / "Static_trial.c3d").read_bytes()


@pytest.fixture(scope="module")
def ktk_serve(real_data):
    """Motive's tennis serve (records with descriptions), and its markers as read."""
    path = real_data / "ktk" / "kinematics_tennis_serve.c3d"
    return path.read_bytes(), read_markers(path)


def _record(blob: bytes, group: str, name: str):
    records = parameter_records(blob, endian="<")
    (found,) = [r for r in records if (r.group, r.name) == (group, name)]
    return found


def _write(tmp_path, name: str, blob: bytes):
    path = tmp_path / name
    path.write_bytes(bytes(blob))
    return path


def _renamed(blob: bytes, group: str, name: str, new: str) -> bytes:
    out = bytearray(blob)
    record = _record(blob, group, name)
    out[record.name_offset : record.name_offset + len(new)] = new.encode()
    return bytes(out)


def _one_line_refusal(capsys, args, problem: str) -> str:
    assert main([str(a) for a in args]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert problem in err, err
    return err


# 1. A file that crashes ezc3d: one line, the command survives, no temporary file.


def test_analog_channels_without_offsets_crash_ezc3d_and_are_refused_in_one_line(
    pycgm_static, tmp_path, capsys, monkeypatch
):
    no_offset = _renamed(pycgm_static, "ANALOG", "OFFSET", "OFFSEX")
    little = _write(tmp_path, "no_offset.c3d", no_offset)
    big = _write(tmp_path, "no_offset_be.c3d", swap_byte_order(no_offset, source_endian="<",
                                                               processor=MIPS))  # fmt: skip
    temporaries = tmp_path / "tmp"
    temporaries.mkdir()
    monkeypatch.setenv("TMPDIR", str(temporaries))
    monkeypatch.setattr("tempfile.tempdir", str(temporaries))
    # Without the check, ezc3d dies of signal 11 on it: in the bounded child, not here,
    # also when it reads a rewritten copy (held in memory, never in a file).
    limits = read_limits(little.stat().st_size)
    for data in (None, no_offset):
        with pytest.raises(InputFileError, match=r"ezc3d crashed reading it \(SIGSEGV\)"):
            run_ezc3d(big if data else little, data=data, limits=limits)
    for path in (little, big):
        err = _one_line_refusal(capsys, ["markers", "inspect", path], "ANALOG:OFFSET holds no")
        assert f"{path}: ANALOG:USED is 69" in err
    assert list(temporaries.iterdir()) == []
    assert read_markers(_write(tmp_path, "ok.c3d", pycgm_static)).n_markers == 39


@pytest.mark.parametrize(
    ("n_dims", "problem"),
    [(0, "'UNITS' has no dimensions (a character)"), (0x90, "negative dimension count")],
)
def test_parameters_ezc3d_reads_out_of_bounds_are_refused(ktk_serve, tmp_path, n_dims, problem):
    blob = bytearray(ktk_serve[0])
    record = _record(bytes(blob), "POINT", "UNITS")
    blob[record.data_offset - len(record.dims) - 1] = n_dims
    path = _write(tmp_path, "dims.c3d", blob)
    with pytest.raises(InputFileError, match="corrupt C3D parameter section") as err:
        read_markers(path)
    assert problem in str(err.value) and "\n" not in str(err.value)
    # ezc3d alone: signal 11, contained.
    with pytest.raises(InputFileError, match="SIGSEGV"):
        run_ezc3d(path, limits=read_limits(path.stat().st_size))


# 2. Sound files strict ezc3d refuses: records followed by slack, as SGI-era writers leave.


def _with_slack(blob: bytes) -> bytes:
    """The FORCE_PLATFORM group's description one byte shorter than its record: its offset
    then points one unused byte past it (valid C3D, refused by strict ezc3d)."""
    out = bytearray(blob)
    pos = (blob[0] - 1) * 512 + 4
    while blob[pos]:  # records: name length, group id (negative for a group), name, offset
        n_chars = abs(struct.unpack("b", blob[pos : pos + 1])[0])
        after = pos + 2 + n_chars
        if blob[pos + 1] >= 128 and blob[pos + 2 : after] == b"FORCE_PLATFORM":
            assert out[after + 2] == len("Force Platforms")
            out[after + 2] -= 1
            return bytes(out)
        pos = after + struct.unpack("<H", blob[after : after + 2])[0]
    raise AssertionError("no FORCE_PLATFORM group record")


def test_sgi_big_endian_file_with_slack_reads_as_its_pc_twin(ktk_serve, tmp_path):
    blob, twin = ktk_serve
    slack = _write(tmp_path, "slack.c3d", _with_slack(blob))
    with pytest.raises(Exception, match="not standard"):  # strict ezc3d refuses it
        ezc3d.c3d(str(slack))
    sgi = _write(tmp_path, "sgi.c3d", swap_byte_order(slack.read_bytes(), source_endian="<",
                                                      processor=MIPS))  # fmt: skip
    for path in (slack, sgi):
        read = read_markers(path)
        assert read.labels == twin.labels and read.rate_hz == twin.rate_hz == 50.0
        np.testing.assert_array_equal(read.positions_m, twin.positions_m)


# 3. A corrupt parameter section: refused before ezc3d runs away; the bound behind it.


def _claiming(blob: bytes, dims: tuple[int, ...]) -> bytes:
    """POINT:DESCRIPTIONS rewritten to claim `dims` characters (its record left in place)."""
    out = bytearray(blob)
    record = _record(blob, "POINT", "DESCRIPTIONS")
    at = record.data_offset - len(record.dims) - 2  # its type byte
    out[at : at + 2 + len(dims)] = bytes([0xFF, len(dims), *dims])
    return bytes(out)


def test_a_parameter_claiming_billions_of_values_is_refused_before_ezc3d(pycgm_static, tmp_path):
    path = _write(tmp_path, "bad_parameter_section.c3d", _claiming(pycgm_static, (255,) * 4))
    with pytest.raises(InputFileError, match="corrupt C3D parameter section") as err:
        read_markers(path)
    assert "'DESCRIPTIONS' claims 4228250625 values" in str(err.value)
    # ezc3d on its own asks for gigabytes (12.6 GB measured on c3d.org's sample): the
    # child's bound stops it (scripts/bench_bad_c3d.py prints the time and memory).
    limits = read_limits(path.stat().st_size)
    with pytest.raises(InputFileError, match=r"needs more than \d+ MiB|SIGABRT"):
        run_ezc3d(path, limits=limits)
    assert limits.memory_bytes < (1 << 30) and limits.cpu_s <= 6


def test_the_memory_bound_ends_a_read_that_needs_more(pycgm_static, tmp_path):
    path = _write(tmp_path, "static.c3d", pycgm_static)
    with pytest.raises(InputFileError, match=r"needs more than 1 MiB, more than its size"):
        run_ezc3d(path, limits=ReadLimits(1 << 20, 5, 20.0))
    assert run_ezc3d(path, limits=read_limits(path.stat().st_size)).points.shape == (4, 179, 498)


def test_random_damage_to_the_parameter_section_is_read_or_refused(pycgm_static, tmp_path):
    """Seeded bytes overwritten anywhere in the parameter section: never a crash, never
    another error than one line naming the file."""
    rng = np.random.default_rng(28)
    start = (pycgm_static[0] - 1) * 512
    outcomes = {"read": 0, "refused": 0}
    for k in range(12):
        blob = bytearray(pycgm_static)
        at = start + 4 + int(rng.integers(0, 1200))
        blob[at : at + 48] = rng.integers(0, 256, 48, dtype=np.uint8).tobytes()
        path = _write(tmp_path, f"damaged_{k}.c3d", blob)
        try:
            read_markers(path)
            outcomes["read"] += 1
        except InputFileError as exc:
            assert str(exc).startswith(str(path)) and "\n" not in str(exc)
            outcomes["refused"] += 1
    assert outcomes["refused"] >= 3, outcomes


# 7., 9. The rate, all-zero markers, the units.


def test_a_rate_of_zero_is_refused_naming_the_file_and_the_parameter(pycgm_static, tmp_path):
    blob = bytearray(pycgm_static)
    record = _record(pycgm_static, "POINT", "RATE")
    blob[record.data_offset : record.data_offset + 4] = struct.pack("<f", 0.0)
    blob[20:24] = struct.pack("<f", 0.0)  # the header's rate too
    path = _write(tmp_path, "rate0.c3d", blob)
    with pytest.raises(InputFileError, match=r"rate0\.c3d: POINT:RATE is 0 Hz"):
        read_markers(path)


def test_markers_all_zero_in_every_frame_are_refused_like_no_markers(tmp_path, capsys):
    path = make_c3d(tmp_path / "zeros.c3d", ["LASI", "RASI"], np.zeros((30, 2, 3)))
    out = tmp_path / "clean.trc"
    for args in (["markers", "inspect", path], ["markers", "clean", path, "-o", out]):
        _one_line_refusal(capsys, args, "every marker is missing in every frame")
    assert not out.exists()


def test_units_of_a_c3d_without_them_come_from_the_flag(tmp_path, capsys):
    xyz = smooth_xyz(10, 2, seed=3)
    bare = make_c3d(tmp_path / "bare.c3d", ["A", "B"], xyz, units="")
    _one_line_refusal(capsys, ["markers", "inspect", bare], "POINT:UNITS missing: cannot tell")
    np.testing.assert_allclose(read_markers(bare, units="cm").positions_m, xyz / 100, rtol=1e-6)
    assert main(["markers", "inspect", str(bare), "--units", "m"]) == 0
    assert "units as stored: m (--units)" in capsys.readouterr().out
    mm = make_c3d(tmp_path / "mm.c3d", ["A", "B"], xyz, units="mm")
    _one_line_refusal(
        capsys, ["markers", "inspect", mm, "--units", "m"], "--units m contradicts the file's"
    )
    np.testing.assert_array_equal(read_markers(mm, units="mm").positions_m,
                                  read_markers(mm).positions_m)  # fmt: skip


# 9. Numbers that are not finite in a TRC: counted and reported as dropped samples.


def test_non_finite_numbers_in_a_trc_are_counted_as_dropped_samples(tmp_path, capsys):
    path = tmp_path / "odd.trc"
    rows = ["1\t0\t1\t2\t3\t4\t5\t6", "2\t0.01\tinf\t2\t3\t4\t5\t6",
            "3\t0.02\t1\t1e400\t3\tnan\tnan\tnan", "4\t0.03\t1\t2\t3\t\t\t"]  # fmt: skip
    path.write_text(
        "PathFileType\t4\t(X/Y/Z)\todd.trc\n"
        "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\n100\t100\t4\t2\tmm\n"
        "Frame#\tTime\tA\t\t\tB\t\t\n\t\tX1\tY1\tZ1\tX2\tY2\tZ2\n\n" + "\n".join(rows) + "\n"
    )
    bad = r"3 samples hold numbers that are not finite.*the first on line 8 \(A\)"
    with pytest.warns(UserWarning, match=bad):
        markers = read_markers(path)
    assert markers.metadata.non_finite_samples == 3  # the empty fields are missing, not bad
    assert int((~markers.valid).sum()) == 4
    with pytest.warns(UserWarning, match="not finite"):
        assert main(["markers", "inspect", str(path)]) == 0
    assert "dropped samples: 3 (numbers that are not finite" in capsys.readouterr().out
