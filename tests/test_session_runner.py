"""The session runner: every step written, reused, killed midway, warnings from its worker
processes, and the same dataset from a Dask cluster. On the shared synthetic session."""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
import warnings
from pathlib import Path

import h5py
import numpy as np
import pytest

from roofing_pipeline.config.session import load_session
from roofing_pipeline.dataset.layout import validate_h5
from roofing_pipeline.session.runner import _map, run_session, summary_table

REPO = Path(__file__).resolve().parents[1]


def test_run_writes_every_step_and_a_valid_dataset(synthetic_run):
    out = synthetic_run.dataset.parent
    assert len(synthetic_run.scale) == 2 and len(synthetic_run.ik) == 4
    assert not any(r.skipped for r in synthetic_run.scale + synthetic_run.ik)
    assert validate_h5(synthetic_run.dataset) == ()
    assert json.loads((out / "session.json").read_text())["session_file"].endswith("session.toml")
    table = summary_table(synthetic_run)
    assert "S2" in table and "shingles_02" in table


def test_second_run_reuses_every_step(synthetic_session, synthetic_run):
    out = synthetic_run.dataset.parent
    session = load_session(synthetic_session.session_toml)
    again = run_session(session, out, workers=1, progress=False)
    assert all(r.skipped for r in again.scale + again.ik)
    assert again.export is None  # the dataset was up to date
    assert [r.hash for r in again.ik] == [r.hash for r in synthetic_run.ik]


def test_killed_run_resumes_without_redoing_finished_trials(
    synthetic_session, synthetic_run, tmp_path
):
    """`run` killed once its first trial is done; the subjects are given (scaling is not
    what is tested) and nothing is exported (killed exports: test_atomic.py)."""
    out = tmp_path / "run"
    shutil.copytree(synthetic_run.dataset.parent / "subjects", out / "subjects")
    session_toml = synthetic_session.session_toml
    cmd = [sys.executable, "-m", "roofing_pipeline.cli", "run", str(session_toml), "-o", str(out)]
    cmd += ["--workers", "1", "--no-progress", "--no-export"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120  # measured: the first trial is done after about 3 s
    while proc.poll() is None and time.monotonic() < deadline:
        if list(out.glob("trials/*/*/.step.json")):
            break
        time.sleep(0.02)
    assert proc.poll() is None, proc.stderr.read()  # still running: killed mid-run
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    proc.stderr.close()
    finished = {p.parent: p.read_text() for p in out.glob("trials/*/*/.step.json")}
    assert 1 <= len(finished) < 4
    summary = run_session(load_session(session_toml), out, export=False, progress=False)
    assert not list(out.rglob(".*.tmp*"))  # the killed step's temporaries are gone
    assert all(r.skipped for r in summary.scale)
    reused = {r.folder for r in summary.ik if r.skipped}
    assert reused == set(finished)
    for folder, record in finished.items():
        assert (folder / ".step.json").read_text() == record
    assert [r.hash for r in summary.ik] == [r.hash for r in synthetic_run.ik]


def test_warnings_in_worker_processes_reach_the_caller():
    """warnings.warn itself is the job: each worker process warns with its job's text."""
    jobs = ["worker job 0 warns", "worker job 1 warns"]
    with pytest.warns(UserWarning) as caught:
        _map(warnings.warn, jobs, workers=2, scheduler=None, desc="w", progress=False)
    assert [str(w.message) for w in caught] == jobs
    with pytest.raises(UserWarning, match="worker job 0 warns"):  # -W error, as pytest runs
        _map(warnings.warn, jobs, workers=2, scheduler=None, desc="w", progress=False)


# Provenance entries that differ between two runs of the same inputs into two folders, and
# why: the export's clock, the run folder, and that ik.h5 records its subject folder's path.
RUN_SPECIFIC = {"exported_utc", "ik_h5", "ik_h5_sha256"}


def _h5_items(path: Path) -> dict[str, object]:
    """Every dataset (values as bytes for strings and JPEG crops) and every attribute."""
    items: dict[str, object] = {}

    def visit(name, obj):
        items.update({f"{name}@{k}": v for k, v in obj.attrs.items()})
        if isinstance(obj, h5py.Dataset):
            value = obj[()]
            if value.dtype.kind == "O":
                value = [bytes(v) if isinstance(v, bytes) else v.tobytes() for v in value.flat]
            items[name] = value

    with h5py.File(path, "r") as h5:
        items.update({f"@{k}": v for k, v in h5.attrs.items()})
        h5.visititems(visit)
    return items


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def _start(args: list[str], env: dict) -> subprocess.Popen:
    """`dask ARGS` in a process of its own (this interpreter's dask CLI), output discarded."""
    cmd = [sys.executable, "-m", "dask", *args]
    return subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


@contextlib.contextmanager
def _dask_cluster(folder: Path):
    """A `dask scheduler` and two `dask worker` processes (no nanny: each worker is the
    process started here) on localhost; (address, worker pids); every process stopped after.
    """
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), *sys.path])}
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    procs = [_start(["scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
                    env)]  # fmt: skip
    try:
        for k in range(2):
            args = ["worker", address, "--no-nanny", "--nthreads", "1", "--no-dashboard"]
            args += ["--name", f"w{k}", "--death-timeout", "60"]
            procs.append(_start([*args, "--local-directory", str(folder / f"w{k}")], env))
        yield address, {p.pid for p in procs[1:]}
    finally:
        for proc in reversed(procs):
            proc.terminate()
        for proc in reversed(procs):
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=10)


def test_dask_workers_give_the_same_dataset(synthetic_session, synthetic_run, tmp_path):
    """A real scheduler and two worker processes: scale, IK and every trial's export run on
    the workers, and the dataset equals the local run's in every dataset and attribute."""
    from distributed import Client

    with (
        _dask_cluster(tmp_path / "cluster") as (address, worker_pids),
        Client(address, timeout=60) as client,
    ):
        client.wait_for_workers(2, timeout=60)
        remote = run_session(load_session(synthetic_session.session_toml),
                             tmp_path / "dask", scheduler=address, progress=False)  # fmt: skip
        pids = client.run(os.getpid)
        done = client.run(
            lambda dask_worker: [e[0] for e in dask_worker.state.log if e[2:3] == ("memory",)]
        )
        with pytest.raises(UserWarning, match="dask job warns"):
            _map(warnings.warn, ["dask job warns"], workers=1, scheduler=address,
                 desc="w", progress=False)  # fmt: skip
    # The steps ran in the two worker processes started above, none in this one.
    assert set(pids.values()) == worker_pids and os.getpid() not in worker_pids
    keys = sorted(k.rsplit("-", 1)[0] for keys in done.values() for k in keys)
    steps = [
        f"{step}-{k}" for step, n in (("export", 4), ("ik", 4), ("scale", 2)) for k in range(n)
    ]
    assert keys == steps
    assert not any(r.skipped for r in remote.scale + remote.ik + remote.shards)
    assert remote.dataset == tmp_path / "dask" / "dataset.h5"

    local, dask = _h5_items(synthetic_run.dataset), _h5_items(remote.dataset)
    assert local.keys() == dask.keys() and len(local) > 100
    assert "crops/jpeg" in local and len(local["crops/jpeg"]) > 100
    for name, value in local.items():
        if name == "recordings/provenance_json":
            for a, b in zip(value, dask[name], strict=True):
                a, b = json.loads(a), json.loads(b)
                assert {k for k in a.keys() | b.keys() if a.get(k) != b.get(k)} == RUN_SPECIFIC
        elif isinstance(value, list):
            assert value == dask[name], name
        else:
            np.testing.assert_array_equal(value, dask[name], err_msg=name)
