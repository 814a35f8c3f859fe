"""Wall time of each step of a whole session run, for several worker counts, and peak RSS.

Generates a synthetic session once (`synth --subjects 7 --trials 3 --duration-s 14` by
default: the seed's size, 21 trials, 3 cameras at 1280x720) and caches it under --cache;
then, for each --workers value, runs it from scratch in a child process (so that its RSS
figures are its own): scale, IK, export (the per-trial shards in the pool), merge (one
writer copying the shards into dataset.h5), report (pages in the pool). Prints one line per
run and the export's scaling. Also times indexing the shards' crops with an HDF5 virtual
dataset instead of copying them (the alternative to the merge: docs/dataset_h5.md).

Timings are wall clock on a shared machine: noisy. Targets (issue 15): the seed-sized
session under 5 min with --workers 2, export scaling >= 1.7x from 1 to 2 workers, peak RSS
under 1 GiB.

    .venv/bin/python scripts/bench_session.py [--subjects 7 --trials 3 --duration-s 14]
        [--workers 1 2] [--cache /tmp/roofing_bench_session]
"""

from __future__ import annotations

import argparse
import json
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import h5py

from roofing_pipeline.config.session import load_session
from roofing_pipeline.report.session import write_run_report
from roofing_pipeline.session.export_step import SHARD_FILE
from roofing_pipeline.session.runner import run_session, worker_pool
from roofing_pipeline.session.synth import generate_session

STEPS = ("scale", "ik", "export", "merge", "report")


def cached_session(args: argparse.Namespace) -> Path:
    """session.toml of the cached synthetic session, generated first if missing."""
    name = f"s{args.subjects}_t{args.trials}_d{args.duration_s:g}_seed{args.seed}"
    folder = Path(args.cache) / name
    if (folder / "session.toml").is_file():
        print(f"session: {folder} (cached)")
        return folder / "session.toml"
    tmp = folder.with_name(name + ".tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    t0 = time.perf_counter()
    generate_session(
        tmp,
        n_subjects=args.subjects,
        trials_per_subject=args.trials,
        duration_s=args.duration_s,
        seed=args.seed,
        workers=args.synth_workers,
    )
    print(f"session: generated in {time.perf_counter() - t0:.1f} s "
          f"({args.synth_workers} workers) into {folder}")  # fmt: skip
    tmp.rename(folder)
    return folder / "session.toml"


def _vds_seconds(dataset: Path, shards: list[Path]) -> float:
    """Time to write a file whose crops dataset is virtual over the shards' (no copy)."""
    with h5py.File(dataset, "r") as h5:
        mode = str(h5.attrs["crops"])
    if mode == "none":
        return 0.0
    key = f"crops/{mode}"
    t0 = time.perf_counter()
    with h5py.File(shards[0], "r") as first:
        dtype, row = first[key].dtype, first[key].shape[1:]
    counts = []
    for shard in shards:
        with h5py.File(shard, "r") as h5:
            counts.append(h5[key].shape[0])
    layout = h5py.VirtualLayout(shape=(sum(counts), *row), dtype=dtype)
    start = 0
    for shard, n in zip(shards, counts, strict=True):
        layout[start : start + n] = h5py.VirtualSource(str(shard), key, shape=(n, *row))
        start += n
    with tempfile.TemporaryDirectory() as d, h5py.File(Path(d) / "vds.h5", "w") as out:
        out.create_virtual_dataset(key, layout)
    return time.perf_counter() - t0


def one_run(session_toml: Path, workers: int) -> dict:
    """Run the session from scratch with `workers`; step seconds, RSS, sizes (a dict)."""
    session = load_session(session_toml)
    with tempfile.TemporaryDirectory(prefix="bench_session_") as d:
        out = Path(d) / "run"
        t0 = time.perf_counter()
        with worker_pool(workers) as pool:  # as `run` does: one pool for steps and report
            summary = run_session(session, out, workers=workers, progress=False, pool=pool)
            t_report = time.perf_counter()
            write_run_report(out, session=session_toml, workers=workers, pool=pool)
        seconds = {**summary.step_seconds, "report": time.perf_counter() - t_report}
        total = time.perf_counter() - t0
        shards = sorted(out.glob(f"trials/*/*/{SHARD_FILE}"))
        with h5py.File(summary.dataset, "r") as h5:
            samples = int(h5["samples/frame_idx"].shape[0])
            cameras = len(h5["camera_names"])
        return {
            "workers": workers,
            "seconds": seconds,
            "total_s": total,
            "samples": samples,
            # A trial's video_frames counts instants (one frame of every camera).
            "video_frames": cameras * sum(t.video_frames for t in summary.export.trials),
            "dataset_mb": summary.dataset.stat().st_size / 1e6,
            "shards_mb": sum(p.stat().st_size for p in shards) / 1e6,
            "vds_s": _vds_seconds(summary.dataset, shards),
            # Linux: kilobytes. Children: the largest pool process waited for.
            "rss_client_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
            "rss_worker_mb": resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024,
        }


def _print(r: dict) -> None:
    steps = "  ".join(f"{k} {r['seconds'].get(k, 0.0):6.1f}" for k in STEPS)
    print(f"workers {r['workers']}: {steps}  total {r['total_s']:6.1f} s | "
          f"{r['video_frames']} camera frames -> {r['samples']} samples, export "
          f"{r['video_frames'] / max(r['seconds']['export'], 1e-9):.0f} frames/s | peak RSS "
          f"client {r['rss_client_mb']:.0f} MB, largest worker {r['rss_worker_mb']:.0f} MB | "
          f"dataset {r['dataset_mb']:.0f} MB, shards {r['shards_mb']:.0f} MB; merge "
          f"{r['seconds']['merge']:.1f} s vs virtual-dataset index of the crops "
          f"{r['vds_s']:.2f} s")  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--subjects", type=int, default=7)
    parser.add_argument("--trials", type=int, default=3, help="task trials per subject")
    parser.add_argument("--duration-s", type=float, default=14.0, help="trial length (s)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--synth-workers", type=int, default=2)
    parser.add_argument(
        "--cache", default=str(Path(tempfile.gettempdir()) / "roofing_bench_session")
    )
    parser.add_argument("--one", type=int, help=argparse.SUPPRESS)  # child: one run, JSON out
    parser.add_argument("--session", type=Path, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.one is not None:
        print(json.dumps(one_run(args.session, args.one)))
        return
    session_toml = cached_session(args)
    results = {}
    for workers in args.workers:
        cmd = [sys.executable, __file__, "--one", str(workers), "--session", str(session_toml)]
        done = subprocess.run(cmd, check=True, capture_output=True, text=True)
        results[workers] = json.loads(done.stdout.strip().splitlines()[-1])
        _print(results[workers])
    if 1 in results and 2 in results:
        one, two = results[1]["seconds"]["export"], results[2]["seconds"]["export"]
        print(f"export scaling 1 -> 2 workers: {one / two:.2f}x "
              f"(total {results[1]['total_s'] / results[2]['total_s']:.2f}x)")  # fmt: skip


if __name__ == "__main__":
    main()
