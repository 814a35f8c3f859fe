"""Report pages of a real run: a trial of the shared synthetic session (truth, videos) plus
the same trial with two markers swapped for one second; the pages are opened in headless
Chromium."""

from __future__ import annotations

import json
import shutil
from dataclasses import dataclass
from pathlib import Path

import cv2
import h5py
import numpy as np
import pytest
from browser import (
    CHROMIUM,
    console_problems,
    external_references,
    open_in_browser,
    screenshot,
)
from viewer_data import unpacked

from roofing_pipeline.cli import main
from roofing_pipeline.config.session import load_session
from roofing_pipeline.ik.settings import IKSettings
from roofing_pipeline.markers.io import read_markers, write_markers
from roofing_pipeline.report.references import read_mot, read_truth
from roofing_pipeline.report.session import find_session_file, write_run_report
from roofing_pipeline.report.trial_data import read_trial
from roofing_pipeline.report.trial_page import build_trial_page, find_subject_dir
from roofing_pipeline.report.verdict import Thresholds
from roofing_pipeline.report.viewer import flagged_samples, viewer_frames, viewer_payload
from roofing_pipeline.trial.run_ik import IKOptions, run_ik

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
    assert all(checks[n]["passed"] for n in ("landmark_rms", "marker_rms", "gross_errors"))
    assert checks["marker_swaps"]["passed"] and not set(SWAPPED) & set(verdict["markers"])


def test_swapped_markers_fail_and_are_named_with_their_frames(run):
    verdict = _verdict(run, "swapped")
    assert verdict["verdict"] == "fail" and "marker_swaps" in verdict["failed_checks"]
    assert set(verdict["markers"][:2]) == set(SWAPPED)
    swaps = next(c for c in verdict["checks"] if c["name"] == "marker_swaps")
    assert set(swaps["markers"]) == set(SWAPPED)
    for r in swaps["ranges"]:  # found where each sits at the other's model marker
        assert r["frames"] >= 3 and r["note"].startswith("swapped with ")
    peak = next(c for c in verdict["checks"] if c["name"] == "gross_errors")
    assert set(peak["markers"]) == set(SWAPPED)
    start, stop = SWAP_FRAMES
    for name in SWAPPED:
        ranges = [r for r in peak["ranges"] if r["marker"] == name]
        assert len(ranges) == 1, ranges
        assert abs(ranges[0]["first_index"] - start) <= 1
        assert abs(ranges[0]["last_index"] - (stop - 1)) <= 1
        assert ranges[0]["peak_m"] > 0.1
    page = (run.index.parent / "trials" / "S1" / "swapped" / "report.html").read_text()
    assert f"<b>{', '.join(verdict['markers'])}</b>" in page and "Markers by class" in page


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


@pytest.fixture(scope="module")
def chromium() -> Path:
    if not CHROMIUM.is_file():
        pytest.fail(f"{CHROMIUM} is missing: run scripts/install_test_browser.sh")
    return CHROMIUM


def _trial_page(run: Run, trial: str) -> Path:
    return run.index.parent / "trials" / "S1" / trial / "report.html"


def test_browser_probe_sees_errors(chromium, tmp_path):
    page = tmp_path / "broken.html"
    page.write_text(
        "<!DOCTYPE html><html><head><title>x</title></head><body>"
        '<img src="missing.png" alt="gone"><script>console.error("boom")</script>'
        '<img src="https://example.org/x.png" alt="online"></body></html>'
    )
    result = open_in_browser(chromium, page, tmp_path / "profile")
    assert [i["width"] for i in result["images"]] == [0, 0]  # offline: the remote one fails too
    assert any("boom" in e for e in result["errors"]) and result["console"]
    assert "https://example.org/x.png" in result["resources"]
    assert external_references(page.read_text()) == ['src="https://']


def test_pages_load_in_chromium_without_errors(run, chromium, tmp_path):
    pages = [run.index, *sorted((run.index.parent / "trials").glob("*/*/report.html"))]
    assert len(pages) == 3
    for k, page in enumerate(pages):
        text = page.read_text()
        assert external_references(text) == [], page  # no CDN, nothing from the network
        result = open_in_browser(chromium, page, tmp_path / f"profile{k}")
        assert result["errors"] == [] and console_problems(result) == [], (page, result)
        assert result["resources"] == [], page
        widths = [i["width"] for i in result["images"] if not i["viewer"]]
        assert len(widths) == text.count("<img "), page
        assert all(w > 0 for w in widths), (page, result["images"])
    synthetic = _trial_page(run, run.trial_dir.name).read_text()
    assert synthetic.count("<img ") == 4 + 9  # static figures, 3 views x 3 cameras


@pytest.mark.parametrize("trial", ["synthetic", "swapped"])
def test_viewer_draws_and_steps_in_chromium(run, chromium, tmp_path, trial):
    """The viewer renders the skeleton, moving the slider's frame redraws it, the camera
    thumbnail shows (synthetic: videos), a click on a flagged frame jumps there (swapped)."""
    folder = run.trial_dir if trial == "synthetic" else run.swapped_dir
    page = _trial_page(run, folder.name)
    result = open_in_browser(chromium, page, tmp_path / "profile", viewer=True, budget_ms=30000)
    assert result["errors"] == [], result["errors"]
    assert console_problems(result) == [], result["console"]
    viewer = result["viewer"]
    assert "error" not in viewer, viewer
    data = read_trial(folder)
    assert viewer["frames"] == data.n_frames and viewer["canvases"] >= 1  # short: every frame
    assert viewer["coloured_pixels"] > 500, viewer  # bones, markers, error lines
    middle = data.n_frames // 2
    assert viewer["current"] == middle and viewer["slider"] == str(middle)
    assert viewer["label"].startswith(f"frame {middle + data.first_frame} ")
    assert viewer["first_label"].startswith(f"frame {data.first_frame} ")
    assert viewer["changed_pixels"] > 200, viewer
    if trial == "synthetic":
        assert viewer["video_width"] == 256  # the chosen camera's thumbnail is shown
    else:  # gross-error frames in the swap: the middle tick's frame, not the slider's
        start, stop = SWAP_FRAMES
        assert start <= viewer["click_expected"] < stop and viewer["click_expected"] != middle
        assert viewer["click_current"] == viewer["click_expected"]


def test_viewer_screenshot_shows_the_skeleton(run, chromium, tmp_path):
    """What the screen shows (composited WebGL canvas): right bones in their orange and left
    in their blue, both present in the viewer area at the top of the page."""
    page = _trial_page(run, run.trial_dir.name)
    png = screenshot(chromium, page, tmp_path / "shot.png", tmp_path / "profile", budget_ms=15000)
    rgb = cv2.imread(str(png))[..., ::-1].astype(int)
    for colour in ((0xE6, 0x9F, 0x00), (0x00, 0x72, 0xB2)):  # SIDE r and l in viewer.js
        near = (np.abs(rgb - np.array(colour)).sum(axis=2) < 40).sum()
        assert near > 100, (colour, near)


def test_viewer_data_holds_markers_and_flags(run):
    """The page's viewer data: measured and model markers that ik.h5 stores, |model -
    measured| equal to the stored marker errors, and the verdict's flagged frames."""
    trial = read_trial(run.swapped_dir)
    with h5py.File(run.swapped_dir / "ik.h5") as h5:
        model = h5["markers/model_lab_m"][()]
        measured = h5["markers/measured_lab_m"][()]
    present = np.isfinite(trial.errors_m)
    distance = np.linalg.norm(model - measured, axis=2)
    np.testing.assert_allclose(distance[present], trial.errors_m[present], atol=1e-6)
    payload = viewer_payload(trial, Thresholds(), frames=viewer_frames(trial.n_frames))
    a = trial.marker_names.index(SWAPPED[0])
    start, stop = SWAP_FRAMES
    errors = np.array(unpacked(payload["markers"]["errors_tenth_mm"]), float)[:, a] / 1e4
    assert np.all(errors[start + 1 : stop - 1] > 0.04) and np.all(errors[: start - 2] < 0.04)
    flagged = flagged_samples(trial, Thresholds())
    assert {f["sample"] for f in flagged} >= set(range(start + 2, stop - 2))
    assert all("gross error" in f["flags"] for f in flagged if start + 2 <= f["sample"] < stop - 2)


def test_video_views_see_the_lab_frame_of_a_y_up_trial(run, monkeypatch):
    """The reprojection figures and the viewer's thumbnails both draw with the cameras turned
    into the trial's lab frame (R_cam_lab = R_cam_file R_lab_file^T), as the export does."""
    import dataclasses

    from roofing_pipeline.cameras import read_rig
    from roofing_pipeline.markers.lab_frame import R_LAB_FILE
    from roofing_pipeline.report import reprojection, viewer_video
    from roofing_pipeline.report.session import trial_config, trial_videos

    session = load_session(run.session_toml)
    videos = trial_videos(trial_config(session, "S1", run.trial_dir.name))
    R_lab_file = R_LAB_FILE["Y"]
    trial = read_trial(run.trial_dir)
    trial = dataclasses.replace(trial, attrs={**trial.attrs, "R_lab_file": R_lab_file.tolist()})
    seen: dict[str, list] = {"reprojection": [], "viewer_video": []}

    def spying(key, real):
        def spy(camera, points):
            seen[key].append((camera.name, camera.R_cam_world))
            return real(camera, points)

        return spy

    for key, module in (("reprojection", reprojection), ("viewer_video", viewer_video)):
        monkeypatch.setattr(module, "project_points", spying(key, module.project_points))
    reprojection.reprojection_views(videos, trial)
    viewer_video.video_thumbnails(videos, trial)
    rig = read_rig(videos.calibration)
    for key, calls in seen.items():
        assert calls, key
        for name, R in calls:
            expected = rig.camera(name).R_cam_world @ R_lab_file.T
            np.testing.assert_allclose(R, expected, atol=1e-12, err_msg=f"{key} {name}")
