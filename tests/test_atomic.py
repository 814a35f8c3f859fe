"""Atomic outputs under SIGKILL: atomic_dir killed before each of its file-system calls, and the
standalone commands (`markers clean`, `ik`, `export-h5`) killed at seeded random moments.
Whatever the moment, the target is the old output or the complete new one (or absent when
there was none), never a mix; a folder caught between its two renames is recovered."""

from __future__ import annotations

import contextlib
import json
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest
from session_files import write_session_subset

from roofing_pipeline.atomic import aside_path, atomic_dir, recover_dir, remove_stale_temporaries
from roofing_pipeline.config.session import load_session
from roofing_pipeline.dataset.layout import validate_h5
from roofing_pipeline.session.export_step import SHARD_FILE

# Put at the top of a child's script, after kill_at is set: SIGKILLs the child just before its
# kill_at-th call of a file-system function (0: never), counting them in `calls`.
KILL_AT = r"""
calls = 0

def counted(fn):
    def call(*args, **kwargs):
        global calls
        calls += 1
        if calls == kill_at:
            os.kill(os.getpid(), signal.SIGKILL)
        return fn(*args, **kwargs)
    return call

for name in ("mkdir", "rename", "replace", "unlink", "rmdir", "chmod"):
    setattr(os, name, counted(getattr(os, name)))
"""

# Run in a child process: atomic_dir writing NEW, SIGKILLed just before its kill_at-th call
# of a file-system function (0: never); prints how many calls it made.
KILLED_WRITER = (
    r"""
import json, os, signal, sys
from pathlib import Path
from roofing_pipeline.atomic import atomic_dir

target, kill_at, new = Path(sys.argv[1]), int(sys.argv[2]), json.loads(sys.argv[3])
"""
    + KILL_AT
    + r"""with atomic_dir(target) as tmp:
    for rel, text in new.items():
        (tmp / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp / rel).write_text(text)
print(calls)
"""
)
OLD = {"a.txt": "old a", "sub/b.txt": "old b"}
NEW = {"a.txt": "new a", "c.txt": "new c", "sub/d.txt": "new d"}


def _texts(folder: Path) -> dict[str, str] | None:
    if not folder.exists():
        return None
    return {p.relative_to(folder).as_posix(): p.read_text() for p in folder.rglob("*.txt")}


def _write(folder: Path, files: dict[str, str]) -> None:
    for rel, text in files.items():
        (folder / rel).parent.mkdir(parents=True, exist_ok=True)
        (folder / rel).write_text(text)


def _killed_writer(target: Path, kill_at: int) -> subprocess.CompletedProcess:
    cmd = [sys.executable, "-c", KILLED_WRITER, str(target), str(kill_at), json.dumps(NEW)]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=60)


@pytest.mark.parametrize("old", [OLD, None], ids=["replacing", "new"])
def test_atomic_dir_killed_before_any_file_system_call_leaves_old_or_new(tmp_path, old):
    parent = tmp_path / "out"
    target = parent / "step"

    def prepare():
        shutil.rmtree(parent, ignore_errors=True)
        parent.mkdir()
        if old is not None:
            _write(target, old)

    prepare()
    done = _killed_writer(target, 0)
    assert done.returncode == 0 and _texts(target) == NEW
    calls = int(done.stdout)  # mkdir, chmod, the renames, the old folder's unlinks/rmdirs
    for kill_at in range(1, calls + 1):
        prepare()
        killed = _killed_writer(target, kill_at)
        assert killed.returncode == -signal.SIGKILL, killed.stderr
        assert _texts(target) in (None, old, NEW), kill_at
        # What the next atomic_dir on the target (or the session runner) does first:
        remove_stale_temporaries(parent)
        assert _texts(target) in (old, NEW), kill_at
        assert [p.name for p in parent.iterdir()] in ([], ["step"]), kill_at


def test_atomic_dir_killed_between_its_renames_leaves_the_old_folder_recoverable(tmp_path):
    """The state a SIGKILL between the two renames leaves, made by hand: the target is
    missing and the old folder is aside. Recovery puts it back; with the new folder in
    place, it only deletes the aside."""
    target = tmp_path / "step"
    _write(aside_path(target), OLD)
    assert _texts(target) is None
    recover_dir(target)
    assert _texts(target) == OLD and not aside_path(target).exists()
    _write(aside_path(target), {"stale.txt": "x"})
    with atomic_dir(target) as tmp:  # recovers first: the target is there, the aside goes
        assert not aside_path(target).exists()
        _write(tmp, NEW)
    assert _texts(target) == NEW and sorted(p.name for p in tmp_path.iterdir()) == ["step"]


# Like KILLED_WRITER, for a pair of files written by atomic_files (markers and report).
KILLED_PAIR_WRITER = (
    r"""
import os, signal, sys
from pathlib import Path
from roofing_pipeline.atomic import atomic_files

folder, kill_at, tag = Path(sys.argv[1]), int(sys.argv[2]), sys.argv[3]
"""
    + KILL_AT
    + r"""with atomic_files(folder / "walk.trc", folder / "walk.clean.json") as (trc, report):
    trc.write_text(tag + " markers")
    report.write_text(tag + " report")
print(calls)
"""
)
PAIR = ("walk.trc", "walk.clean.json")


def _pair(folder: Path) -> list[str]:
    return [(folder / name).read_text().split()[0] for name in PAIR]


def _killed_pair_writer(folder: Path, kill_at: int, tag: str) -> subprocess.CompletedProcess:
    cmd = [sys.executable, "-c", KILLED_PAIR_WRITER, str(folder), str(kill_at), tag]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=60)


def test_atomic_files_killed_at_any_call_leaves_both_old_or_both_new(tmp_path):
    from roofing_pipeline.atomic import atomic_files

    folder = tmp_path / "out"

    def prepare():
        shutil.rmtree(folder, ignore_errors=True)
        folder.mkdir()
        for name in PAIR:
            (folder / name).write_text(f"old {name}")

    prepare()
    done = _killed_pair_writer(folder, 0, "new")
    assert done.returncode == 0 and _pair(folder) == ["new", "new"]
    calls = int(done.stdout)
    outcomes = set()
    for kill_at in range(1, calls + 1):
        prepare()
        killed = _killed_pair_writer(folder, kill_at, "new")
        assert killed.returncode == -signal.SIGKILL, killed.stderr
        # The next run of the same outputs first finishes or discards what the kill left.
        with atomic_files(folder / PAIR[0], folder / PAIR[1]) as temps:
            left = sorted(p.name for p in folder.iterdir())
            outcomes.add(tuple(_pair(folder)))
            assert _pair(folder) in (["old", "old"], ["new", "new"]), kill_at
            for tmp, name in zip(temps, PAIR, strict=True):
                tmp.write_text(f"next {name}")
        assert [p.name for p in folder.iterdir() if p.name.startswith(".")] == [], left
        assert _pair(folder) == ["next", "next"]
    assert outcomes == {("old", "old"), ("new", "new")}  # kills before and after the commit


# --- the standalone commands -------------------------------------------------------------


def _tree_bytes(path: Path) -> dict[str, bytes] | None:
    if not path.exists():
        return None
    return {p.relative_to(path).as_posix(): p.read_bytes() for p in path.rglob("*") if p.is_file()}


def _snapshot(watch: Path) -> dict[str, tuple[int, int]]:
    """Every entry below `watch`: (mtime ns, size), to see when a command starts writing."""
    out = {}
    for p in watch.rglob("*"):
        with contextlib.suppress(FileNotFoundError):  # renamed or deleted meanwhile
            stat = p.stat()
            out[p.relative_to(watch).as_posix()] = (stat.st_mtime_ns, stat.st_size)
    return out


def _wait_for_writing(proc: subprocess.Popen, watch: Path) -> float | None:
    """Poll until the process changes anything below `watch` (its first temporary, or an
    output written in place); the monotonic time then, None if it ended first."""
    before = _snapshot(watch)
    while proc.poll() is None:
        if _snapshot(watch) != before:
            return time.monotonic()
        time.sleep(0.002)
    return None


def _reference_run(cmd: list[str], watch: Path) -> float:
    """Run cmd to completion; how long it wrote (s from its first change below `watch` to
    its end). What comes before is start-up and reading."""
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    first = _wait_for_writing(proc, watch)
    proc.wait()
    end = time.monotonic()
    assert proc.returncode == 0, proc.stderr.read()
    proc.stderr.close()
    assert first is not None, "the reference run wrote nothing"
    return end - first


def _kill_repeatedly(cmd, watch, writing_s, *, seed, kills, prepare, check) -> list[str]:
    """Run cmd `kills` times, each SIGKILLed a seeded random delay (uniform over the first
    80 % of the reference run's writing time, so that runs a little faster than the
    reference are still cut short) after it starts writing below `watch`. prepare() puts
    the old output in place before each run; check() says what the target then holds
    ("old", "new", ...) or fails. Start-up time varies by tenths of a second from run to
    run: anchoring the delay to the first write keeps the kills inside the writing."""
    outcomes = []
    for delay in np.random.default_rng(seed).uniform(0, 0.8 * writing_s, size=kills):
        prepare()
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        _wait_for_writing(proc, watch)
        try:
            proc.wait(timeout=delay)
        except subprocess.TimeoutExpired:
            proc.send_signal(signal.SIGKILL)
            proc.wait()
        outcomes.append(f"{check()} after {delay:.3f} s (exit {proc.returncode})")
    assert any("exit -9" in o for o in outcomes), outcomes  # some runs were cut short
    return outcomes


def _cli(*args) -> list[str]:
    return [sys.executable, "-m", "roofing_pipeline.cli", *map(str, args)]


def test_killed_markers_clean_leaves_old_or_new_files(synthetic_session, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    target, report = out / "clean.trc", out / "clean.clean.json"
    static = synthetic_session.subjects[0].static_c3d
    subprocess.run(_cli("markers", "clean", static, "-o", target), check=True, capture_output=True)
    old = {p: p.read_bytes() for p in (target, report)}
    cmd = _cli("markers", "clean", synthetic_session.trials[0].c3d, "-o", target)
    writing_s = _reference_run(cmd, out)
    new = {p: p.read_bytes() for p in (target, report)}
    assert new != old

    def prepare():
        remove_stale_temporaries(out)
        for path, data in old.items():
            path.write_bytes(data)

    def check() -> str:
        # The pair is one commit: after the recovery the next run makes (it finishes the
        # renames a kill interrupted), both files are old or both new, and nothing is left.
        remove_stale_temporaries(out)
        states = [
            "new" if p.read_bytes() == new[p] else "old" if p.read_bytes() == old[p] else "?"
            for p in (target, report)
        ]
        assert states in (["old", "old"], ["new", "new"]), states
        assert sorted(p.name for p in out.iterdir()) == sorted([target.name, report.name])
        return states[0]

    _kill_repeatedly(cmd, out, writing_s, seed=11, kills=4, prepare=prepare, check=check)


def test_killed_ik_leaves_the_old_folder_or_a_complete_new_one(
    synthetic_session, synthetic_run, tmp_path
):
    run = synthetic_run.dataset.parent
    out = tmp_path / "out"
    out.mkdir()
    target = out / "trial"
    old_trial = run / "trials" / "S1" / "shingles_02"
    old = _tree_bytes(old_trial)
    names = {"ik.h5", "ik.mot", "marker_errors.sto", "ik_report.json", "markers.clean.json"}

    def prepare():
        remove_stale_temporaries(out)
        shutil.rmtree(target, ignore_errors=True)
        shutil.copytree(old_trial, target)

    subject = run / "subjects" / "S1"
    cmd = _cli("ik", synthetic_session.trials[0].c3d, "--subject", subject, "-o", target)
    cmd.append("--no-progress")
    prepare()
    writing_s = _reference_run(cmd, out)
    new = _tree_bytes(target)
    assert set(new) == names and new["ik.mot"] != old["ik.mot"]

    def check() -> str:
        before = _tree_bytes(target)  # a kill between the renames leaves no folder...
        remove_stale_temporaries(out)  # ...that recovery (the next atomic_dir) puts back
        after = _tree_bytes(target)
        assert before in (None, after), "a mix of old and new files"
        if after == old:
            return "old" if before else "old (recovered)"
        assert set(after) == names, sorted(after or ())
        for name in ("ik.mot", "marker_errors.sto", "markers.clean.json"):
            assert after[name] == new[name], name
        with h5py.File(target / "ik.h5", "r") as h5:
            assert h5["coordinates"].shape[0] == 150 and np.isfinite(h5["coordinates"]).all()
        json.loads(after["ik_report.json"])
        return "new"

    _kill_repeatedly(cmd, out, writing_s, seed=12, kills=4, prepare=prepare, check=check)


def test_killed_export_h5_leaves_the_old_file_or_a_complete_new_one(
    synthetic_session, synthetic_run, tmp_path
):
    """One trial (S1/shingles_01) whose subject and IK steps are given: the kills land in
    the export (its shard, rebuilt every time, or the merge). The old file is the shared
    run's dataset (four trials)."""
    run = synthetic_run.dataset.parent
    session = load_session(synthetic_session.session_toml)
    toml = write_session_subset(session, [("S1", "shingles_01")], tmp_path / "one.toml")
    out, work = tmp_path / "out", tmp_path / "work"
    out.mkdir()
    shutil.copytree(run / "subjects" / "S1", work / "subjects" / "S1")
    shutil.copytree(run / "trials" / "S1" / "shingles_01", work / "trials" / "S1" / "shingles_01")
    target = out / "ds.h5"
    old = synthetic_run.dataset.read_bytes()
    with h5py.File(synthetic_run.dataset, "r") as h5:
        first = slice(0, int(h5["recordings/sample_count"][0]))
        expected = h5["samples/keypoints_lab_m"][first]

    shard = work / "trials" / "S1" / "shingles_01" / SHARD_FILE

    def prepare():
        remove_stale_temporaries(out)
        remove_stale_temporaries(shard.parent)
        shard.unlink(missing_ok=True)
        target.write_bytes(old)

    def check() -> str:
        assert not shard.is_file() or validate_h5(shard) == ()  # no half-written shard
        if target.read_bytes() == old:
            return "old"
        assert validate_h5(target) == ()
        with h5py.File(target, "r") as h5:
            assert h5["recordings/sample_count"][()].tolist() == [len(expected)]
            np.testing.assert_array_equal(h5["samples/keypoints_lab_m"][()], expected)
        return "new"

    cmd = _cli("export-h5", toml, "-o", target, "--work-dir", work, "--workers", "1")
    cmd += ["--no-progress", "--overwrite"]  # the dataset there is replaced, or kept whole
    prepare()
    writing_s = _reference_run(cmd, out)
    assert check() == "new"
    new = target.read_bytes()
    _kill_repeatedly(cmd, out, writing_s, seed=13, kills=4, prepare=prepare, check=check)
    # The next export clears what a killed one left beside the dataset (even when the
    # dataset itself is up to date, as here).
    target.write_bytes(new)
    (out / ".ds.killed.tmp.h5").write_bytes(b"half a file")
    subprocess.run(cmd, check=True, capture_output=True)
    assert sorted(p.name for p in out.iterdir()) == ["ds.h5"] and target.read_bytes() == new
