"""The figures scripts/pig_breakdown.py prints: per-marker errors, the static pose, where the
generic markers sit, and model-free evidence from the recordings (mm, deg)."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from pathlib import Path

import h5py
import numpy as np
from scipy.optimize import least_squares

from roofing_pipeline.markers.io import read_markers
from roofing_pipeline.model.markerset import marker_kinds
from roofing_pipeline.model.markerset_io import load_markerset

RAJAGOPAL = (
    Path(__file__).resolve().parents[2] / "shared/data/opensim/rajagopal2016/Rajagopal2016.osim"
)
# A plausible standing static (deg): OpenSim's neutral is 0 for every coordinate here.
STANDING = {
    "pelvis_tilt": 15, "pelvis_list": 5, "hip_flexion": 15, "hip_adduction": 10,
    "hip_rotation": 15, "knee_angle": 15, "ankle_angle": 15, "subtalar_angle": 5,
    "mtp_angle": 5, "L5_S1": 15, "neck": 15, "wrist": 25,
}  # fmt: skip
CLUSTERS = {
    "pelvis (ASIS, PSIS)": ("RASI", "LASI", "RPSI", "LPSI"),
    "thorax (C7, T10, CLAV, STRN)": ("C7", "T10", "CLAV", "STRN"),
    "thorax with the acromia": ("C7", "T10", "CLAV", "STRN", "RSHO", "LSHO"),
    "head band": ("RFHD", "LFHD", "RBHD", "LBHD"),
    "right shank": ("RKNE", "RTIB", "RANK"),
    "right foot": ("RANK", "RHEE", "RTOE"),
    "right forearm": ("RELB", "RFRM", "RWRA", "RWRB"),
}
R_MODEL_LAB = np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]])


def markerset(subject: Path):
    return load_markerset(subject / "markerset.toml")


def _report(folder: Path, name: str) -> dict:
    return json.loads((folder / name).read_text())


def marker_cell(ms, subject: Path, trial: Path, name: str) -> str:
    """class, IK/placement weights (F fixed, P placed), static before/after, trial RMS."""
    m, kind = ms.marker(name), marker_kinds(ms).get(name, "-")
    scale = _report(subject, "scale_report.json")
    before = scale["static_fit_before_placement"]["marker_errors_m"].get(name)
    after = scale["static_fit_after_placement"]["marker_errors_m"].get(name)
    rms = _report(trial, "ik_report.json")["per_marker_rms_m"].get(name)
    mm = lambda v: "-" if v is None else f"{v * 1000:.0f}"  # noqa: E731
    fixed = "F" if m.anatomical else "P"
    return (f"{kind[:4]} {m.weight:g}/{m.static_weight:g} {fixed}, {mm(before)}/{mm(after)}, "
            f"**{mm(rms)}**")  # fmt: skip


def trial_line(subject: Path, trial: Path) -> str:
    scale, ik = _report(subject, "scale_report.json"), _report(trial, "ik_report.json")
    b, a = scale["static_fit_before_placement"], scale["static_fit_after_placement"]
    return (f"static {b['rms_m'] * 1000:.1f} mm before placement, {a['rms_m'] * 1000:.1f} after; "
            f"trial marker RMS {ik['marker_rms_mean_m'] * 1000:.1f} mm, max "
            f"{ik['marker_max_m'] * 1000:.0f} mm ({ik['worst_marker']}), flags "
            f"{ik['flag_counts']}")  # fmt: skip


def _static_pose(subject: Path) -> dict[str, float]:
    lines = (subject / "static_pose.mot").read_text().splitlines()
    end = next(i for i, line in enumerate(lines) if line.strip().lower() == "endheader")
    names, values = lines[end + 1].split("\t"), lines[end + 2].split("\t")
    return {n: float(v) for n, v in zip(names, values, strict=True) if n != "time"}


def _ranges(subject: Path) -> dict[str, tuple[float, float, bool]]:
    tree = ET.parse(subject / "model.osim")
    out = {}
    for c in tree.iter("Coordinate"):
        low, high = (np.degrees(float(v)) for v in c.findtext("range").split())
        out[c.get("name")] = (low, high, (c.findtext("clamped") or "").strip() == "true")
    return out


def print_static_pose(subject: Path) -> None:
    """The placer's static pose, with what is implausible for standing: outside STANDING or
    on a clamped limit (the markers could not be fitted inside the range)."""
    pose, ranges = _static_pose(subject), _ranges(subject)
    odd = []
    for name, value in pose.items():
        if name.endswith(("_tx", "_ty", "_tz")) or name in ("pelvis_rotation",):
            continue
        key = next((k for k in STANDING if name.startswith(k)), None)
        low, high, clamped = ranges.get(name, (-1e9, 1e9, False))
        limit = clamped and min(abs(value - low), abs(value - high)) < 0.5
        far = key is not None and abs(value) > STANDING[key]
        if limit or far:
            why = "on its clamped limit" if limit else f"beyond +-{STANDING[key]} of standing"
            odd.append(f"{name} {value:.1f} ({why})")
    print(
        ", ".join(f"{n} {v:.1f}" for n, v in pose.items() if not n.endswith(("_tx", "_ty", "_tz")))
    )
    print("\nimplausible for a standing static: " + ("; ".join(odd) or "none") + "\n")


def _rajagopal() -> dict[str, list[tuple[str, np.ndarray]]]:
    """body -> [(marker, location)] of OpenSim's Rajagopal 2016 model (empty without it)."""
    if not RAJAGOPAL.is_file():
        return {}
    out: dict[str, list] = {}
    for m in ET.parse(RAJAGOPAL).iter("Marker"):
        body = m.findtext("socket_parent_frame").rsplit("/", 1)[-1]
        loc = np.array([float(v) for v in m.findtext("location").split()])
        out.setdefault(body, []).append((m.get("name"), loc))
    return out


def print_generic_positions(model: Path) -> None:
    """Each Plug-in Gait marker's generic position and the nearest bony landmark of the model
    (its own *_study markers) and of Rajagopal 2016 on the same body."""
    pig = load_markerset(model / "markersets" / "plug_in_gait.toml")
    own = load_markerset(model / "markerset.toml")
    raj = _rajagopal()
    print("| marker | body | generic (mm) | nearest model landmark (mm) | nearest Rajagopal 2016 "
          "(mm) |")  # fmt: skip
    print("|---|---|---|---|---|")
    for m in pig.markers:
        p = np.array(m.offset_m)
        mine = [(o.name, 1000 * np.linalg.norm(np.array(o.offset_m) - p)) for o in own.markers
                if o.body == m.body and o.name.endswith("_study")]  # fmt: skip
        theirs = [(n, 1000 * np.linalg.norm(loc - p)) for n, loc in raj.get(m.body, [])
                  if not n.endswith("JC")]  # fmt: skip
        near = lambda c: "-" if not c else "{} {:.0f}".format(*min(c, key=lambda x: x[1]))  # noqa: E731
        xyz = ", ".join(f"{v * 1000:.0f}" for v in p)
        print(f"| {m.name} | {m.body} | {xyz} | {near(mine)} | {near(theirs)} |")
    print()


def _positions(path: Path, names) -> np.ndarray:
    t = read_markers(path)
    labels = [label.split(":")[-1] for label in t.labels]
    return np.stack([t.positions_m[:, labels.index(n)] for n in names], axis=1)


def _kabsch(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    ca, cb = a.mean(0), b.mean(0)
    u, _, vt = np.linalg.svd((a - ca).T @ (b - cb))
    d = np.sign(np.linalg.det(vt.T @ u.T))
    r = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
    return r, cb - r @ ca


def print_cluster_rigidity(static: Path, trial: Path, subject: Path) -> None:
    """Each cluster of the static (its stillest window), fitted rigidly to every frame of
    the trial: the residual is what no rigid segment can follow (soft tissue, a girdle)."""
    window = _report(subject, "scale_report.json")["static_window"]
    rows = []
    for label, names in CLUSTERS.items():
        ref = np.nanmean(_positions(static, names)[window["start_frame"] : window["stop_frame"]], 0)
        moving = _positions(trial, names)
        res = []
        for frame in moving:
            r, t = _kabsch(ref, frame)
            res.append(np.linalg.norm(ref @ r.T + t - frame, axis=1))
        rms = np.sqrt(np.mean(np.square(res), axis=0)) * 1000
        rows.append(
            f"| {label} | "
            + ", ".join(f"{n} {v:.1f}" for n, v in zip(names, rms, strict=True))
            + " |"
        )
    print("Rigid fit of the static's clusters to the movement (residual RMS per marker, mm):\n")
    print("| cluster | residual |\n|---|---|\n" + "\n".join(rows) + "\n")


def print_error_directions(trial: Path, label: str) -> None:
    """Mean model-minus-measured error of the trunk, pelvis and arm markers in a heading frame
    (forward, left, up; mm): a trunk pulled down (negative up) towards arms that cannot
    reach down (positive up) is the model's shoulder sitting too high."""
    with h5py.File(trial / "ik.h5") as h5:
        names = [n.decode() for n in h5["marker_names"][()]]
        meas, model = h5["markers/measured_lab_m"][()], h5["markers/model_lab_m"][()]
    g = lambda n: meas[:, names.index(n)]  # noqa: E731
    fwd = (g("RASI") + g("LASI")) / 2 - (g("RPSI") + g("LPSI")) / 2
    fwd[:, 2] = 0
    fwd /= np.linalg.norm(fwd, axis=1)[:, None]
    left = np.cross([0.0, 0.0, 1.0], fwd)
    d = (model - meas) * 1000
    print(f"Mean error (model - measured) in the heading frame, {label} (mm):\n")
    print("| marker | forward | left | up | RMS |\n|---|---|---|---|---|")
    for n in ("RPSI", "LPSI", "C7", "CLAV", "STRN", "RSHO", "LSHO", "RUPA", "RELB", "LELB"):
        k = names.index(n)
        f, lt, up = (
            np.mean(np.sum(d[:, k] * v, axis=1)) for v in (fwd, left, np.array([0, 0, 1.0]))
        )
        rms = np.sqrt(np.mean(np.sum(d[:, k] ** 2, axis=1)))
        print(f"| {n} | {f:.1f} | {lt:.1f} | {up:.1f} | {rms:.1f} |")
    print()


def _radii(x: np.ndarray, local: np.ndarray) -> np.ndarray:
    """Sphere-fit residuals: two markers about one centre x[:3], radii x[3:5] (m)."""
    return np.concatenate(
        [np.linalg.norm(local[:, i] - x[:3], axis=1) - x[3 + i] for i in range(2)]
    )


def print_shoulder_centres(trial: Path, subject: Path) -> None:
    """The centre the elbow and upper-arm markers turn about in the movement, in the frame of
    the thorax markers placed on the subject's torso, against the model's shoulder centre."""
    ms = markerset(subject)
    thorax = ("C7", "T10", "CLAV", "STRN")
    ref = np.array([ms.marker(n).offset_m for n in thorax])
    pos = _positions(trial, (*thorax, "RELB", "RUPA", "LELB", "LUPA")) @ R_MODEL_LAB.T
    factors = np.array(_report(subject, "scale_report.json")["scale_factors"]["torso"])
    print("Shoulder centre of the movement (sphere fit of ELB and UPA in the torso frame) and "
          "the model's (mm):\n")  # fmt: skip
    for side, cols, z in (("R", (4, 5), 0.17), ("L", (6, 7), -0.17)):
        model_gh = np.array([0.003155, 0.3715, z]) * factors
        local = []
        for frame in pos:
            r, t = _kabsch(ref, frame[:4])
            local.append((frame[list(cols)] - t) @ r)
        fit = least_squares(_radii, np.r_[model_gh, 0.28, 0.17], args=(np.array(local),))
        dx, dy, dz = (fit.x[:3] - model_gh) * 1000
        print(f"{side}: movement {np.round(fit.x[:3] * 1000)}, model {np.round(model_gh * 1000)}: "
              f"movement - model: forward {dx:.0f}, up {dy:.0f}, right {dz:.0f} mm "
              f"(fit RMS {np.sqrt(np.mean(fit.fun ** 2)) * 1000:.1f} mm)")  # fmt: skip
    print()


def opensim_ik_rms(subject: Path, trial: Path, work: Path) -> float:
    """Mean per-frame marker RMS (m) of OpenSim 4.6's IK tool on the subject's model.osim and
    the trial, with the subject's marker set as its task set (a child process: the solver is
    not the cause when this equals ours)."""
    import osim_trials as ot
    from opensim_oracle import call

    work.mkdir(parents=True, exist_ok=True)
    _, rate, frames = ot.lab_to_ground_trc(trial, work / "trial_ground.trc")
    mot = work / "opensim_ik.mot"
    setup = ot.ik_setup_from_markerset(
        subject / "markerset.toml", mot, model=subject / "model.osim",
        trc=work / "trial_ground.trc", time_range_s=(0.0, (frames - 1) / rate), accuracy=1e-8,
    )  # fmt: skip
    call([{"op": "ik", "setup": str(setup)}])
    tracked = [m.name for m in markerset(subject).markers if m.weight > 0]
    model = call([{"op": "mot_markers", "model": str(subject / "model.osim"), "mot": str(mot),
                   "markers": tracked}])[0]  # fmt: skip
    measured = _positions(trial, tracked) @ R_MODEL_LAB.T  # ground, as OpenSim's markers
    errors = np.stack([np.linalg.norm(np.asarray(model[n]) - measured[:, k], axis=1)
                       for k, n in enumerate(tracked)], axis=1)  # fmt: skip
    return float(np.nanmean(np.sqrt(np.nanmean(errors**2, axis=1))))
