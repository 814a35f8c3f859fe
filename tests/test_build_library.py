"""Compiled C libraries: the first flag set the compiler takes, built once per machine."""

from __future__ import annotations

import subprocess

import pytest

from roofing_pipeline.errors import SolverError
from roofing_pipeline.ik import c_build

SOURCE = "double twice(double x) { return 2.0 * x; }\n"
REJECTED = "-O2 -fno-such-flag-at-all"


def _count_compiles(monkeypatch) -> list[list[str]]:
    calls: list[list[str]] = []
    run = subprocess.run

    def counting(cmd, **kwargs):
        calls.append(list(cmd))
        return run(cmd, **kwargs)

    monkeypatch.setattr(c_build.subprocess, "run", counting)
    return calls


def test_a_rejected_flag_set_falls_through_and_is_not_retried(tmp_path, monkeypatch):
    calls = _count_compiles(monkeypatch)
    flags = (REJECTED, "-O1")
    library = c_build.build_first_library("twice", SOURCE, tmp_path, flags)
    assert library.is_file() and len(calls) == 2  # the rejected set, then -O1
    assert library == c_build._library_path("twice", SOURCE, tmp_path, "-O1")
    again = c_build.build_first_library("twice", SOURCE, tmp_path, flags)
    assert again == library and len(calls) == 2  # found in the cache: nothing compiled


def test_the_last_flag_set_rejected_is_an_error(tmp_path):
    with pytest.raises(SolverError, match="compiling twice failed"):
        c_build.build_first_library("twice", SOURCE, tmp_path, ("-O1 -fno-x", REJECTED))


def test_native_code_is_kept_per_kind_of_cpu(tmp_path, monkeypatch):
    native = c_build._library_path("twice", SOURCE, tmp_path, "-O3 -march=native")
    monkeypatch.setattr(c_build, "_cpu_signature", lambda: "another cpu")
    assert c_build._library_path("twice", SOURCE, tmp_path, "-O3 -march=native") != native
    plain = c_build._library_path("twice", SOURCE, tmp_path, "-O3")
    monkeypatch.setattr(c_build, "_cpu_signature", lambda: "a third cpu")
    assert c_build._library_path("twice", SOURCE, tmp_path, "-O3") == plain
