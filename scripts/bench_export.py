"""Throughput of the dataset export against plain decoding of the same videos.

Writes a synthetic 3-camera trial (1920x1080 by default, noisy background so that frames
cost what real footage costs to decode), then times:
  decode (sequential): every frame of every video read with cv2.VideoCapture, one video
      after the other, nothing else: the baseline;
  decode (threads): the same, one thread per video, as the export reads them;
  export: export_session_dataset with the session's settings (crops JPEG by default).
Prints samples/s (a sample = one frame of every camera) and export / decode time.
Target: export within 2x of the sequential decode.

    .venv/bin/python scripts/bench_export.py [--frames 300] [--size 1920x1080] [--raw]
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import tempfile
import time
from pathlib import Path

import cv2

from roofing_pipeline.cameras.synthetic import ring_rig
from roofing_pipeline.config.export import ExportSettings
from roofing_pipeline.dataset.export import export_session_dataset
from roofing_pipeline.dataset.synthetic import TrialSpec, synthetic_session


def decode_all(path: Path) -> int:
    capture = cv2.VideoCapture(str(path))
    n = 0
    while capture.read()[0]:
        n += 1
    capture.release()
    return n


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=300, help="video frames per camera")
    parser.add_argument("--size", default="1920x1080", help="WIDTHxHEIGHT")
    parser.add_argument("--codec", default="MJPG", choices=("MJPG", "mp4v"))
    parser.add_argument("--raw", action="store_true", help="raw crops instead of JPEG")
    parser.add_argument("--no-crops", action="store_true", help="boxes only")
    parser.add_argument("--texture", type=float, default=25.0, help="background noise SD")
    args = parser.parse_args()
    width, height = (int(v) for v in args.size.lower().split("x"))
    f_px = 1400.0 * width / 1920
    settings = ExportSettings(crops=not args.no_crops, jpeg=not args.raw)
    spec = TrialSpec(
        n_mocap_samples=2 * args.frames,
        video_fps=50.0,
        extra_video_frames=0,
        fourcc=args.codec,
        suffix=".avi" if args.codec == "MJPG" else ".mp4",
        texture_grey=args.texture,
        radius_px=8,
    )
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        t = time.perf_counter()
        rig = ring_rig(3, image_size_px=(width, height), f_px=f_px)
        session, made = synthetic_session(folder, rig, spec=spec, settings=settings)
        print(f"wrote 3 x {args.frames} frames {width}x{height} {args.codec} in "
              f"{time.perf_counter() - t:.1f} s")  # fmt: skip
        videos = list(made[("S01", "T1")].videos.values())
        decode_all(videos[0])  # warm the page cache and OpenCV

        t = time.perf_counter()
        n = [decode_all(v) for v in videos]
        t_seq = time.perf_counter() - t
        t = time.perf_counter()
        with cf.ThreadPoolExecutor(len(videos)) as pool:
            list(pool.map(decode_all, videos))
        t_thr = time.perf_counter() - t

        t = time.perf_counter()
        summary = export_session_dataset(
            session, {k: v.folder for k, v in made.items()}, folder / "ds.h5", progress=False
        )
        t_exp = time.perf_counter() - t
        size_mb = (folder / "ds.h5").stat().st_size / 1e6
    (trial,) = summary.trials
    samples = trial.samples_written
    print(f"decode (sequential): {t_seq:6.2f} s  {min(n) / t_seq:7.1f} frames/s (x3 cameras)")
    print(f"decode (threads):    {t_thr:6.2f} s  {min(n) / t_thr:7.1f} frames/s")
    print(f"export:              {t_exp:6.2f} s  {samples / t_exp:7.1f} samples/s "
          f"({samples} samples, {size_mb:.1f} MB)")  # fmt: skip
    print(f"  of which inputs {trial.seconds_inputs:.2f} s (ik.h5, probe, sha256), decode wait "
          f"{trial.seconds_decode:.2f} s, crops {trial.seconds_crops:.2f} s, "
          f"write {trial.seconds_write:.2f} s")  # fmt: skip
    print(f"export / sequential decode = {t_exp / t_seq:.2f} (target <= 2)")


if __name__ == "__main__":
    main()
