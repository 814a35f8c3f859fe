"""Size and load time of trial report pages (budget: a page under 2 MB for 4000 frames).

For each page: its size and what takes the room (viewer data, images, interactive figure
specs; plotly.js, once per report folder, and the page's video thumbnails, files beside it,
are counted apart), the report folder's size, then headless Chromium (offline, software
WebGL) loading it: wall time of the whole browser run, the same for an empty page (browser
start-up, to subtract), and the page's own times to DOMContentLoaded and to the load event
(performance.now(), which includes drawing the viewer's first frame: plotly.js draws in
Plotly.newPlot, called while the page's scripts run). Timings are noisy on a shared machine:
run a few times. With --build RUN_DIR the run's report is written first (and timed).

    .venv/bin/python scripts/bench_report_page.py out/demo/run/report/trials/*/*/report.html
    .venv/bin/python scripts/bench_report_page.py --build out/long/run --repeat 3
"""

from __future__ import annotations

import argparse
import html
import json
import re
import statistics
import subprocess
import tempfile
import time
from pathlib import Path

from roofing_pipeline.report.plotly_js import plotly_js
from roofing_pipeline.report.session import write_run_report
from roofing_pipeline.report.viewer_video import MEDIA_DIR

CHROMIUM = "/usr/bin/chromium"
FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader",
         "--no-first-run", "--disable-component-update", "--disable-sync",
         "--host-resolver-rules=MAP * ~NOTFOUND", "--proxy-server=127.0.0.1:9")  # fmt: skip
TIMING = """<script>
window.addEventListener("load", function () {
  var n = performance.getEntriesByType("navigation")[0];
  var pre = document.createElement("pre");
  pre.id = "__timing";
  pre.textContent = JSON.stringify({dom_ms: n.domContentLoadedEventEnd,
                                    load_ms: performance.now()});
  document.body.appendChild(pre);
});
</script>"""
MB = 1e6


def _folder_mb(path: Path) -> float:
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file()) / MB


def composition(text: str, page: Path | None = None) -> dict[str, float]:
    """MB of the page's parts (UTF-8 bytes; base64 and JSON are ASCII), and with `page`, of
    the files beside it: its thumbnails (MEDIA_DIR) and plotly.js (once per folder)."""
    viewer = re.search(r'id="viewer-data">(.*?)</script>', text, re.S)
    images = re.findall(r'<img src="data:image/(?:png|jpeg);base64,[A-Za-z0-9+/=]*', text)
    specs = re.findall(r'id="plot-[^"]*-spec">(.*?)</script>', text, re.S)
    out = {
        "page": len(text.encode()) / MB,
        "plotly.js inlined": len(plotly_js()) / MB if plotly_js()[:2000] in text else 0.0,
        "viewer data": len(viewer.group(1)) / MB if viewer else 0.0,
        "images": sum(map(len, images)) / MB,
        "plot specs": sum(map(len, specs)) / MB,
    }
    if page is not None and (page.parent / MEDIA_DIR).is_dir():
        out["thumbnail files"] = _folder_mb(page.parent / MEDIA_DIR)
    return out


def frames_shown(text: str) -> str:
    viewer = re.search(r'id="viewer-data">(.*?)</script>', text, re.S)
    if not viewer:
        return "no viewer"
    data = json.loads(viewer.group(1))
    cams = (data.get("video") or {}).get("cameras", {})
    thumbs = ", ".join(f"{c} {len(v['images'])}" for c, v in cams.items()) or "none"
    return f"{len(data['samples'])} of {data['n_samples']} samples (step {data['step']}); " + (
        f"thumbnails {thumbs}"
    )


def report_folder(page: Path) -> Path:
    """The report folder of a page: a run's (three levels up, with index.html) or its own."""
    run = page.parents[3] if len(page.parents) > 3 else page.parent
    return run if (run / "index.html").is_file() else page.parent


def browser_run(page: Path, profile: Path) -> tuple[float, dict | None]:
    """Wall time (s) of a headless --dump-dom run, and the page's timing probe (if any)."""
    t0 = time.perf_counter()
    done = subprocess.run(
        [CHROMIUM, *FLAGS, f"--user-data-dir={profile}", "--dump-dom", page.as_uri()],
        capture_output=True, text=True, timeout=300, check=True,
    )  # fmt: skip
    wall = time.perf_counter() - t0
    found = re.search(r'<pre id="__timing">(.*?)</pre>', done.stdout, re.S)
    return wall, json.loads(html.unescape(found.group(1))) if found else None


def load_times(page: Path, repeat: int, work: Path) -> dict[str, float]:
    # beside the page: it loads plotly.js and its thumbnails by relative paths
    probed = page.resolve().with_name(f".timed_{page.name}")
    probed.write_text(page.read_text().replace("<head>", "<head>\n" + TIMING, 1))
    empty = work / "empty.html"
    empty.write_text("<!DOCTYPE html><html><head></head><body></body></html>")
    try:
        runs = [browser_run(probed, work / f"profile{k}") for k in range(repeat)]
    finally:
        probed.unlink()
    base = [browser_run(empty, work / f"profile_e{k}")[0] for k in range(repeat)]
    med = statistics.median
    return {
        "wall_s": med(w for w, _ in runs),
        "empty_page_wall_s": med(base),
        "dom_content_loaded_s": med(t["dom_ms"] for _, t in runs) / 1000,
        "load_event_s": med(t["load_ms"] for _, t in runs) / 1000,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("pages", nargs="*", type=Path, help="report.html files")
    parser.add_argument("--build", type=Path, help="write this run folder's report first")
    parser.add_argument("--session", type=Path, help="session file of --build")
    parser.add_argument("--repeat", type=int, default=3, help="browser runs per page (median)")
    args = parser.parse_args()
    pages = list(args.pages)
    if args.build:
        t0 = time.perf_counter()
        index = write_run_report(args.build, session=args.session)
        print(f"report of {args.build} written in {time.perf_counter() - t0:.1f} s")
        pages += sorted((index.parent / "trials").glob("*/*/report.html"))
    with tempfile.TemporaryDirectory() as tmp:
        for page in pages:
            text = page.read_text()
            sizes = composition(text, page)
            times = load_times(page, args.repeat, Path(tmp))
            print(f"\n{page}\n  viewer: {frames_shown(text)}")
            print("  size MB: " + ", ".join(f"{k} {v:.2f}" for k, v in sizes.items()))
            folder = report_folder(page)
            print(f"  report folder {folder}: {_folder_mb(folder):.2f} MB")
            print(f"  Chromium (median of {args.repeat}): "
                  + ", ".join(f"{k} {v:.2f}" for k, v in times.items()))  # fmt: skip


if __name__ == "__main__":
    main()
