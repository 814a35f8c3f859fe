"""The worker pool: results equal to one process's whoever solves a chunk, the claims that
share out the chunks, outputs through files, and a worker's warnings, errors and death
reaching the caller."""

from __future__ import annotations

import dataclasses
import os
import pickle
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from ik_trials import FailsInWorker, WarnsWhere, small_trial

from roofing_pipeline.errors import SolverError
from roofing_pipeline.ik import chunks as chunks_module
from roofing_pipeline.ik import pool as pool_module
from roofing_pipeline.ik import shared_files
from roofing_pipeline.ik.pool import ChunkPool
from roofing_pipeline.ik.pose import coordinate_rotational, pose_maker, pose_outputs
from roofing_pipeline.ik.pose_maker import ChunkOutputMaker
from roofing_pipeline.ik.shared_files import (
    Claims,
    TrialShape,
    create_inputs,
    read_inputs,
    ship,
    unship,
)
from roofing_pipeline.ik.text import format_lines, mot_rows
from roofing_pipeline.ik.trial import (
    fill_inputs,
    iter_chunks,
    solve_chunks_then,
    solve_trial,
    trial_arrays,
)
from roofing_pipeline.ik.uncertainty_jacobians import uncertainty_maker
from roofing_pipeline.model.build import build_human_model

N_CHUNKS = 22  # of the trial fixture


@pytest.fixture(scope="module")
def trial():
    """60 frames in chunks of 3 (the last two cut in halves: 22 chunks), every one handed to
    the pool."""
    problem, markers = small_trial(chunk_frames=3)
    settings = dataclasses.replace(problem.settings, min_parallel_frames=0)
    return dataclasses.replace(problem, settings=settings), markers


@pytest.fixture
def slow_here(monkeypatch):
    """The chunks this process solves, each slowed to 0.1 s so that the workers (half a
    second to start) get some of them."""
    here = []
    plain = chunks_module.solve_chunk

    def slow(problem, chunk):
        here.append(chunk.start)
        time.sleep(0.1)
        return plain(problem, chunk)

    monkeypatch.setattr(chunks_module, "solve_chunk", slow)
    return here


@pytest.mark.parametrize("workers", [2, 3, None])
def test_pool_gives_what_one_process_gives(trial, workers, slow_here):
    """None: the settings' workers (2 here), no pool given: the pool is made for the trial."""
    problem, markers = trial
    problem = dataclasses.replace(problem, settings=dataclasses.replace(problem.settings,
                                                                        workers=2))  # fmt: skip
    one = solve_trial(problem, markers, workers=1).result
    slow_here.clear()
    many = solve_trial(problem, markers, workers=workers).result
    assert 0 < len(slow_here) < N_CHUNKS
    for name in ("coordinates", "R_lab_root", "marker_errors_m", "flags", "iterations"):
        np.testing.assert_array_equal(getattr(one, name), getattr(many, name))


def test_the_pool_counts_the_chunks_its_workers_solved(trial, slow_here):
    """ik_report.json's chunks_by_workers: with this process's chunks, every chunk once."""
    problem, markers = trial
    with ChunkPool(3) as pool:
        list(solve_chunks_then(problem, markers, None, pool=pool))
        assert len(pool.worker_chunks) == 2 and sum(pool.worker_chunks) > 0
        assert sum(pool.worker_chunks) + len(slow_here) == N_CHUNKS
        # CPU seconds on the trial of each worker that solved a chunk (none: 0)
        for chunks, cpu_s in zip(pool.worker_chunks, pool.worker_cpu_s, strict=True):
            assert (cpu_s > 0) == (chunks > 0) and cpu_s < 60
        slow_here.clear()
        list(solve_chunks_then(problem, markers, None, pool=pool))  # counted per trial
        assert sum(pool.worker_chunks) + len(slow_here) == N_CHUNKS


def test_a_workers_warnings_are_raised_again_in_the_caller(trial, slow_here):
    """A chunk solved in a worker carries its warnings back; handing it on raises them here,
    under this process's filters (pytest's warnings-as-errors included)."""
    problem, markers = trial
    with pytest.warns(UserWarning) as caught:
        made = list(solve_chunks_then(problem, markers, WarnsWhere(), workers=2))
    assert [start for start, _, _ in made] == [*range(0, 54, 3), 54, 55, 57, 58]
    pids = [pid for _, _, pid in made]
    workers = {pid for pid in pids if pid != os.getpid()}
    assert len(workers) == 1 and os.getpid() in pids
    assert sorted(str(w.message) for w in caught) == sorted(
        f"chunk {start} in process {pid}" for start, _, pid in made
    )


@pytest.mark.parametrize("how", ["raise", "exit"])
def test_a_worker_that_fails_or_dies_stops_the_trial_with_a_clear_error(
    trial, slow_here, how, monkeypatch
):
    """Its SolverError is raised here as it was; a worker that dies is named, not waited
    for; either way the trial's shared files are gone."""
    problem, markers = trial
    folders = []
    plain = pool_module.trial_folder
    monkeypatch.setattr(
        pool_module, "trial_folder", lambda n: folders.append(plain(n)) or folders[-1]
    )
    match = "failed in a worker" if how == "raise" else "IK worker process 1 ended unexpectedly"
    with pytest.raises(SolverError, match=match):
        list(solve_chunks_then(problem, markers, FailsInWorker(os.getpid(), how), workers=2))
    assert len(folders) == 1 and not folders[0].exists()


def test_claims_share_out_the_chunks_below_the_ceiling(tmp_path):
    claims = Claims(tmp_path / "claims", threading.Lock(), n_chunks=6)
    other = Claims(tmp_path / "claims", threading.Lock())  # another process's map of it
    assert claims.take() is None and not other.finished()  # ceiling 0: wait
    claims.set_ceiling(4)
    assert other.any_free_below_ceiling()
    assert [other.take(), claims.take(), other.take(), claims.take()] == [0, 1, 2, 3]
    assert other.take() is None and not other.any_free_below_ceiling()
    assert not other.finished()  # 4 and 5 are above the ceiling
    claims.set_ceiling(6)
    assert other.take() == 4
    claims.cancel()
    assert other.take() is None and other.finished() and claims.take() is None
    done = Claims(tmp_path / "done", threading.Lock(), n_chunks=2)
    done.set_ceiling(2)
    assert [done.take(), done.take(), done.take(), done.finished()] == [0, 1, None, True]


def test_inputs_filled_piecewise_into_shared_files_are_the_in_memory_ones(trial, tmp_path):
    """The pool's inputs, written by frame ranges into the files the workers map (as
    solve_in_pool does: a chunk first, the rest later), equal trial_arrays'."""
    problem, markers = trial
    filled = np.zeros(markers.positions_m.shape[:2], bool)
    filled[30:40, 2] = True  # gap-filled samples weigh less
    markers = dataclasses.replace(markers, filled=filled)
    shape = TrialShape(markers.n_frames, problem.n_markers, problem.settings.chunk_frames)
    shared = create_inputs(tmp_path, shape)
    for frames in (slice(0, 3), slice(3, 41), slice(41, None)):
        fill_inputs(problem, markers, shared, frames)
    seen = read_inputs(tmp_path, shape.chunk_frames)  # a worker's read-only maps
    targets, sqrt_w, filled = trial_arrays(problem, markers)
    assert np.isnan(targets).any() and (sqrt_w == 0).any() and filled.any()
    np.testing.assert_array_equal(seen.targets_m, targets)
    np.testing.assert_array_equal(seen.sqrt_w, sqrt_w)
    np.testing.assert_array_equal(seen.filled, filled)
    np.testing.assert_array_equal(seen.time_s, markers.time_s)
    assert seen.chunk(17).start == 51 and len(seen.chunk(17).time_s) == 3
    assert seen.chunk(21).start == 58 and len(seen.chunk(21).time_s) == 2  # a half
    # and what they hold, by hand: the marker-set order, weights reduced where filled
    k = problem.marker_names.index(markers.labels[2])
    np.testing.assert_array_equal(seen.targets_m[:, k], markers.positions_m[:, 2])
    factor = np.where(filled[:, 2], problem.settings.filled_weight_factor, 1.0)
    valid = np.isfinite(markers.positions_m[:, 2, 0])
    np.testing.assert_allclose(seen.sqrt_w[:, k], np.sqrt(problem.weights[k] * factor * valid))


def test_shipped_outputs_come_back_whole_and_writable(tmp_path):
    rng = np.random.default_rng(3)
    value = {
        "floats": rng.normal(size=(250, 56, 3)),
        "float32": rng.normal(size=(250, 14, 9)).astype(np.float32),
        "strided": rng.normal(size=(10, 4))[:, ::2],  # not contiguous: pickled in line
        "lines": format_lines(rng.normal(size=(5, 3))),
        "text": "a note",
    }
    path = tmp_path / "chunk-0"
    sizes = ship(value, path)
    back = unship(path, sizes)
    assert not path.exists() and len(sizes) == 3  # the pickle and two arrays out of band
    for key in ("floats", "float32", "strided", "lines"):
        np.testing.assert_array_equal(back[key], value[key])
        assert back[key].dtype == value[key].dtype
    assert back["text"] == "a note"
    # aligned as NumPy's own arrays (the parts are padded to 64 bytes)
    assert back["floats"].ctypes.data % 64 == 0 and back["float32"].ctypes.data % 64 == 0
    back["floats"][0, 0, 0] = 1.0  # owned here, writable


def test_a_worker_loads_no_heavy_module(trial, tmp_path):
    """What a worker runs (the pool module, a chunk solved and its outputs made) imports no
    SciPy, CasADi or Pinocchio (their imports were most of a worker's start-up, 0.6 s of
    1 s), and its outputs are those made here."""
    problem, markers = trial
    human = build_human_model()
    poses = pose_maker(human)
    assert poses.worker_safe
    rotational = coordinate_rotational(human)
    bars = uncertainty_maker(human, problem)
    assert bars.shape is not None  # the C kernel's path, as `ik` runs it
    maker = ChunkOutputMaker(
        poses, rotational, np.array([k.hinge for k in human.definition.keypoints]), bars
    )
    chunk = next(iter_chunks(problem, markers))
    job = tmp_path / "job.pkl"
    job.write_bytes(pickle.dumps((problem, maker, chunk)))
    out = tmp_path / "out.pkl"
    script = (
        "import pickle, sys\n"
        "from roofing_pipeline.ik import chunks, pool\n"
        f"problem, maker, chunk = pickle.loads(open({str(job)!r}, 'rb').read())\n"
        "chunks.one_blas_thread()\n"
        "(result, made), _ = chunks.solve_recording(problem, maker, chunk)\n"
        f"open({str(out)!r}, 'wb').write(pickle.dumps((result, made)))\n"
        "heavy = ('scipy', 'casadi', 'pinocchio', 'h5py', 'matplotlib', 'cv2')\n"
        "print(sorted({m.split('.')[0] for m in sys.modules} & set(heavy)))\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, check=True, timeout=120
    )
    assert done.stdout.strip() == "[]", done.stdout + done.stderr
    result, made = pickle.loads(out.read_bytes())
    assert len(made.uncertainty.anchors.frames) > 1  # error bars made in the worker
    assert np.isfinite(made.uncertainty.anchors.keypoints).all()
    here = pose_outputs(human, result)
    assert np.isfinite(made.pose.keypoints_lab_m).all()
    for name in ("q", "coordinates"):  # float64, as stored
        np.testing.assert_array_equal(getattr(made.pose, name), getattr(here, name), name)
    for name in ("keypoints_lab_m", "local_rotations"):  # float32, as stored
        value = getattr(made.pose, name)
        assert value.dtype == np.float32
        np.testing.assert_array_equal(value, getattr(here, name).astype(np.float32), name)
    mot = mot_rows(chunk.time_s, rotational, here.coordinates)
    assert "".join(made.mot_lines) == "".join(format_lines(mot))
    assert len(made.sto_lines) == len(chunk.time_s) == len(made.rotations.quat_wxyz)


def test_no_shared_folder_outlives_its_trial(trial, monkeypatch):
    problem, markers = trial
    folders: list[Path] = []
    plain = pool_module.trial_folder
    monkeypatch.setattr(
        pool_module, "trial_folder", lambda n: folders.append(plain(n)) or folders[-1]
    )
    solve_trial(problem, markers, workers=2)
    assert len(folders) == 1 and not folders[0].exists()


def test_folders_of_killed_runs_are_removed(tmp_path):
    """A run killed with SIGKILL leaves its shared folder (in /dev/shm: RAM until reboot);
    the next pool removes it once it has not changed for a minute, and nothing else."""
    gone = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True)  # fmt: skip
    dead = int(gone.stdout)
    old = time.time() - 2 * shared_files.STALE_AFTER_S
    stale = tmp_path / f"roofing-ik-{dead}-abc"
    fresh = tmp_path / f"roofing-ik-{dead}-def"  # its process may be in another namespace
    ours = tmp_path / f"{shared_files.folder_prefix()}ghi"
    other = tmp_path / "roofing-ik-notapid-x"
    for folder in (stale, fresh, ours, other):
        folder.mkdir()
        (folder / "claims").write_bytes(b"x")
    for folder in (stale, ours, other):
        os.utime(folder, (old, old))
    assert shared_files.remove_stale_folders(tmp_path) == [stale]
    assert not stale.exists() and fresh.exists() and ours.exists() and other.exists()
