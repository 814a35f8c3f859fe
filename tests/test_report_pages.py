"""Report pages of a real run: a trial of the shared synthetic session (truth, videos) plus
the same trial with two markers swapped for one second; the pages are opened in headless
Chromium."""

from __future__ import annotations

import html
import json
import re
import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from roofing_pipeline.cli import main
from roofing_pipeline.config.session import load_session
from roofing_pipeline.ik.settings import IKSettings
from roofing_pipeline.markers.io import read_markers, write_markers
from roofing_pipeline.report.references import read_mot, read_truth
from roofing_pipeline.report.session import find_session_file, write_run_report
from roofing_pipeline.report.trial_data import read_trial
from roofing_pipeline.report.trial_page import build_trial_page, find_subject_dir
from roofing_pipeline.trial.run_ik import IKOptions, run_ik

CHROMIUM = Path("/usr/bin/chromium")
SWAPPED = ("R.Knee.Lat", "L.Knee.Lat")
SWAP_FRAMES = (50, 150)  # sample indices [start, stop): one second at 100 Hz, to the end


@dataclass(frozen=True)
class Run:
    session_toml: Path
    run_dir: Path
    trial_dir: Path
    swapped_dir: Path
    index: Path


def _swap(c3d: Path, out: Path) -> Path:
    markers = read_markers(c3d)
    positions = markers.positions_m.copy()
    a, b = (markers.index(n) for n in SWAPPED)
    start, stop = SWAP_FRAMES
    positions[start:stop, [a, b]] = positions[start:stop, [b, a]]
    return write_markers(markers.replace(positions_m=positions), out, subject_prefix=True)


@pytest.fixture(scope="module")
def run(synthetic_session, synthetic_run, tmp_path_factory) -> Run:
    """A run folder holding subject S1 and its first trial, copied from the shared run, and
    that trial again with two markers swapped for one second."""
    root = tmp_path_factory.mktemp("report")
    shared, trial = synthetic_run.dataset.parent, synthetic_session.trials[0]
    run_dir = root / "run"
    trial_dir = run_dir / "trials" / "S1" / trial.name
    shutil.copytree(shared / "subjects" / "S1", run_dir / "subjects" / "S1")
    shutil.copytree(shared / "trials" / "S1" / trial.name, trial_dir)
    swapped_dir = run_dir / "trials" / "S1" / "swapped"
    bad = _swap(trial.c3d, root / "swapped.c3d")
    options = IKOptions(ik=IKSettings(workers=1))
    run_ik(bad, run_dir / "subjects" / "S1", swapped_dir, options, progress=False)
    # The session is found from the trials' input files; the pages render in 2 processes.
    index = write_run_report(run_dir, workers=2)
    return Run(synthetic_session.session_toml, run_dir, trial_dir, swapped_dir, index)


def _verdict(run: Run, trial: str) -> dict:
    path = run.index.parent / "trials" / "S1" / trial / "verdict.json"
    return json.loads(path.read_text())


def test_synthetic_trial_draws_truth_and_ik_on_the_same_axes(run):
    truth = read_truth(run.session_toml.parent / "truth" / f"S1_{run.trial_dir.name}.h5")
    trial = read_trial(run.trial_dir)
    page = build_trial_page(trial, truth=truth, subject_dir=find_subject_dir(trial))
    angles = page.figures["keypoint_angles"].series
    assert len(angles) == 10 * 3 + 4  # 14 keypoints, hinges (knees, elbows) flexion only
    assert all(set(labels) == {"IK", "truth"} for labels in angles.values())
    coordinates = page.figures["coordinates"].series
    assert len(coordinates) == len(trial.coordinate_names)
    assert all(set(labels) == {"IK", "truth"} for labels in coordinates.values())
    text = (run.index.parent / "trials" / "S1" / run.trial_dir.name / "report.html").read_text()
    assert "series on each axes: IK, truth" in text
    assert 'id="fig-keypoint_angles"' in text and 'id="fig-scale_factors"' in text


def test_clean_synthetic_trial_meets_the_marker_guidelines(run):
    verdict = _verdict(run, run.trial_dir.name)
    checks = {c["name"]: c for c in verdict["checks"]}
    assert checks["marker_rms_mean"]["passed"] and checks["marker_max"]["passed"]
    assert not set(SWAPPED) & set(verdict["markers"])


def test_swapped_markers_fail_and_are_named_with_their_frames(run):
    verdict = _verdict(run, "swapped")
    assert verdict["verdict"] == "fail" and "marker_max" in verdict["failed_checks"]
    assert set(verdict["markers"]) == set(SWAPPED)
    peak = next(c for c in verdict["checks"] if c["name"] == "marker_max")
    assert set(peak["markers"]) == set(SWAPPED)
    start, stop = SWAP_FRAMES
    for name in SWAPPED:
        ranges = [r for r in peak["ranges"] if r["marker"] == name]
        assert len(ranges) == 1, ranges
        assert abs(ranges[0]["first_index"] - start) <= 1
        assert abs(ranges[0]["last_index"] - (stop - 1)) <= 1
        assert ranges[0]["peak_m"] > 0.1
    page = (run.index.parent / "trials" / "S1" / "swapped" / "report.html").read_text()
    assert f"<b>{', '.join(peak['markers'])}</b>" in page


def test_index_links_every_trial_with_its_verdict(run):
    text = run.index.read_text()
    for trial, badge in ((run.trial_dir.name, "PASS"), ("swapped", "FAIL")):
        href = f"trials/S1/{trial}/report.html"
        assert f'href="{href}"' in text and (run.index.parent / href).is_file()
        assert badge in text
    verdicts = json.loads((run.index.parent / "verdicts.json").read_text())
    assert {v["trial"]: v["verdict"] for v in verdicts}["swapped"] == "fail"
    assert str(run.session_toml) in text  # the session was found without --session


def test_pages_rendered_in_process_match_the_pool(run, tmp_path):
    """workers=1 renders in this process: the same verdicts and index as the fixture's pool."""
    index = write_run_report(run.run_dir, out_dir=tmp_path / "report", workers=1)
    for name in ("verdicts.json", "index.html"):
        assert (index.parent / name).read_text() == (run.index.parent / name).read_text()
    pages = sorted(p.relative_to(index.parent) for p in index.parent.rglob("report.html"))
    assert pages == sorted(
        p.relative_to(run.index.parent) for p in run.index.parent.rglob("report.html")
    )
    assert len(pages) == 2


def test_reprojection_draws_every_camera(run):
    page = (run.index.parent / "trials" / "S1" / run.trial_dir.name / "report.html").read_text()
    session = load_session(run.session_toml)
    cameras = session.subjects[0].trials[0].videos
    for camera in cameras:
        assert page.count(f"<figcaption>{camera}: video frame") == 3
    assert "14 keypoints" in page


def test_cli_trial_report_with_reference_and_session(run, tmp_path, capsys):
    out = tmp_path / "page"
    code = main([
        "report", str(run.trial_dir), "--session", str(run.session_toml),
        "--reference", str(run.trial_dir / "ik.mot"), "-o", str(out),
    ])  # fmt: skip
    assert code == 0 and "report:" in capsys.readouterr().out
    text = (out / "report.html").read_text()
    assert "series on each axes: IK, reference, truth" in text
    assert json.loads((out / "verdict.json").read_text())["trial"] == run.trial_dir.name
    reference = read_mot(run.trial_dir / "ik.mot")  # our own .mot reads back as the coordinates
    trial = read_trial(run.trial_dir)
    k = trial.coordinate_names.index("right_knee_Z")
    np.testing.assert_allclose(reference.columns["right_knee_Z"], trial.coordinates[:, k], 1e-6)


def test_cli_rejects_a_folder_that_is_neither(tmp_path, capsys):
    assert main(["report", str(tmp_path)]) == 2
    assert "neither a trial folder" in capsys.readouterr().err


def test_session_pointer_in_the_run_folder(run, tmp_path):
    (tmp_path / "session.json").write_text(json.dumps({"session_file": str(run.session_toml)}))
    assert find_session_file(tmp_path, []) == run.session_toml


# --- the pages in a real browser -------------------------------------------------------------

# Injected at the top of a copy of each page: records script errors, failed resources and
# console errors, then writes them with every image's naturalWidth into the DOM.
PROBE = """<script>
window.__errors = [];
window.addEventListener("error", function (e) {
  var t = e.target || {};
  window.__errors.push("error: " + (e.message || t.src || t.href || "unknown"));
}, true);
window.addEventListener("unhandledrejection", function (e) {
  window.__errors.push("rejection: " + e.reason);
});
["error", "warn"].forEach(function (level) {
  var original = console[level];
  console[level] = function () {
    window.__errors.push("console." + level + ": " + Array.prototype.join.call(arguments, " "));
    original.apply(console, arguments);
  };
});
window.addEventListener("load", function () {
  var images = Array.prototype.map.call(document.images, function (i) {
    return {alt: i.alt, width: i.naturalWidth};
  });
  var out = document.createElement("pre");
  out.id = "__probe";
  out.textContent = JSON.stringify({errors: window.__errors, images: images});
  document.body.appendChild(out);
});
</script>"""


@pytest.fixture(scope="module")
def chromium() -> Path:
    if not CHROMIUM.is_file():
        pytest.fail(f"{CHROMIUM} is missing: run scripts/install_test_browser.sh")
    return CHROMIUM


def open_in_browser(browser: Path, page: Path, profile: Path) -> dict:
    """Load a probed copy of the page headless; its errors, console lines and image widths."""
    probed = page.with_name(f".probe_{page.name}")
    probed.write_text(page.read_text().replace("<head>", "<head>\n" + PROBE, 1))
    cmd = [
        str(browser), "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
        "--no-first-run", "--disable-background-networking", "--disable-component-update",
        "--disable-sync", f"--user-data-dir={profile}", "--enable-logging=stderr", "--v=0",
        "--dump-dom", probed.as_uri(),
    ]  # fmt: skip
    try:
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=120, check=True)
    finally:
        probed.unlink()
    found = re.search(r'<pre id="__probe">(.*?)</pre>', done.stdout, re.S)
    assert found, f"the probe did not run in {page}:\n{done.stderr[-2000:]}"
    result = json.loads(html.unescape(found.group(1)))
    result["console"] = [line for line in done.stderr.splitlines() if ":CONSOLE" in line]
    return result


def test_browser_probe_sees_errors(chromium, tmp_path):
    page = tmp_path / "broken.html"
    page.write_text(
        "<!DOCTYPE html><html><head><title>x</title></head><body>"
        '<img src="missing.png" alt="gone"><script>console.error("boom")</script></body></html>'
    )
    result = open_in_browser(chromium, page, tmp_path / "profile")
    assert result["images"] == [{"alt": "gone", "width": 0}]
    assert any("boom" in e for e in result["errors"]) and result["console"]


def test_pages_load_in_chromium_without_errors(run, chromium, tmp_path):
    pages = [run.index, *sorted((run.index.parent / "trials").glob("*/*/report.html"))]
    assert len(pages) == 3
    for k, page in enumerate(pages):
        result = open_in_browser(chromium, page, tmp_path / f"profile{k}")
        assert result["errors"] == [] and result["console"] == [], (page, result)
        widths = [i["width"] for i in result["images"]]
        assert len(widths) == page.read_text().count("<img "), page
        assert all(w > 0 for w in widths), (page, result["images"])
    synthetic = pages[1] if run.trial_dir.name in str(pages[1]) else pages[2]
    assert synthetic.read_text().count("<img ") == 7 + 9  # figures, 3 views x 3 cameras
