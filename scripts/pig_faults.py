"""Planted faults on the shared pycgm and ktk recordings, and the verdicts of real and faulty
trials with the default model's Plug-in Gait set (scripts/pig_breakdown.py --verdicts,
tests/test_pig_pose2sim.py).

Faults: a marker swap in the trial (RKNE and RANK for frames 100-199; RFRM and LFRM likewise),
a wrong static (two labels swapped in it: RKNE and RTHI; LASI and LPSI), a trial of another
subject (the ktk serve on the pycgm subject, the pycgm movement on the ktk subject). The
faulty files are TRC copies (lab Z up; the markers tell) written to a working folder.
"""

from __future__ import annotations

import json
from pathlib import Path

from roofing_pipeline.markers.io import read_markers
from roofing_pipeline.markers.trc_io import write_trc

REAL = Path(__file__).resolve().parents[2] / "shared" / "data" / "real"
GAIT2354 = REAL.parent / "opensim" / "gait2354"
TRIAL_SWAPS = {"swap RKNE-RANK": ("RKNE", "RANK"), "swap RFRM-LFRM": ("RFRM", "LFRM")}
STATIC_SWAPS = {"static RKNE-RTHI": ("RKNE", "RTHI"), "static LASI-LPSI": ("LASI", "LPSI")}
SWAP_FRAMES = (100, 200)


def swapped(source: Path, out: Path, a: str, b: str, frames: tuple[int, int] | None) -> Path:
    """`source` with markers a and b exchanged in frames [start, stop) (all frames: None)."""
    t = read_markers(source)
    positions = t.positions_m.copy()
    i, j = t.index(a), t.index(b)
    rows = slice(None) if frames is None else slice(*frames)
    positions[rows, [i, j]] = positions[rows, [j, i]]
    return write_trc(t.replace(positions_m=positions), out)


def cases(work: Path, pycgm: tuple[Path, Path], ktk: tuple[Path, Path], run) -> dict:
    """name -> (subject folder, trial file, expected verdict) of every case, made in `work`;
    pycgm, ktk: their (subject, trial) folders of the real trials; run(*cli args)."""
    work.mkdir(parents=True, exist_ok=True)
    movement, serve = (
        REAL / "pycgm" / "Movement_trial.c3d",
        REAL / "ktk" / "kinematics_tennis_serve.c3d",
    )
    out = {"pycgm movement": (pycgm[0], movement, "pass"), "ktk serve": (ktk[0], serve, "pass")}
    gait = work / "gait2354"
    if not (gait / "subject" / "model.osim").is_file():
        run(
            "import-osim",
            "--scale-setup",
            str(GAIT2354 / "subject01_Setup_Scale.xml"),
            "--ik-setup",
            str(GAIT2354 / "subject01_Setup_IK.xml"),
            "-o",
            str(gait / "model"),
        )
        run("scale", str(GAIT2354 / "subject01_static.trc"), "--model", str(gait / "model"),
            "-o", str(gait / "subject"))  # fmt: skip
    out["Gait2354 walk, its model scaled by its setup"] = (
        gait / "subject", GAIT2354 / "subject01_walk1.trc", "pass")  # fmt: skip
    published = gait / "published"
    if not (published / "model.osim").is_file():
        run(
            "import-osim",
            str(GAIT2354 / "OutputReference" / "subject01_simbody.osim"),
            "--ik-setup",
            str(GAIT2354 / "subject01_Setup_IK.xml"),
            "-o",
            str(published),
        )
    out["Gait2354 walk, OpenSim's published scaled model"] = (
        published, GAIT2354 / "subject01_walk1.trc", "pass")  # fmt: skip
    for name, (a, b) in TRIAL_SWAPS.items():
        path = swapped(movement, work / f"{a}_{b}.trc", a, b, SWAP_FRAMES)
        out[f"pycgm, {name} in frames 100-199"] = (pycgm[0], path, "fail")
    for name, (a, b) in STATIC_SWAPS.items():
        subject = work / f"static_{a}_{b}"
        if not (subject / "model.osim").is_file():
            static = swapped(REAL / "pycgm" / "Static_trial.c3d", work / f"static_{a}_{b}.trc",
                             a, b, None)  # fmt: skip
            run("scale", str(static), "--markerset", "plug_in_gait", "--mass", "85", "-o",
                str(subject))  # fmt: skip
        out[f"pycgm, {name}"] = (subject, movement, "fail")
    out["ktk serve on the pycgm subject"] = (pycgm[0], serve, "fail")
    out["pycgm movement on the ktk subject"] = (ktk[0], movement, "fail")
    return out


def verdict_of(subject: Path, trial: Path, folder: Path, run) -> dict:
    """verdict.json of `trial` solved on `subject` in `folder` (solved and reported once)."""
    if not (folder / "report" / "verdict.json").is_file():
        run("ik", str(trial), "--subject", str(subject), "-o", str(folder), "--no-progress")
        run("report", str(folder))
    return json.loads((folder / "report" / "verdict.json").read_text())


def row(name: str, verdict: dict) -> str:
    """One markdown row: the figures each check separates on."""
    c = {check["name"]: check for check in verdict["checks"]}
    mm = lambda v: "n/a" if v is None else f"{v * 1000:.1f} mm"  # noqa: E731
    worst = c["marker_rms"]["summary"].split("static residual ")[1].split(" (limit")[0]
    static = (
        c["static_fit"]["summary"].split("placement: ")[-1]
        if c["static_fit"]["value"]
        else "none fixed"
    )
    result = verdict["verdict"]
    if verdict["failed_checks"]:
        result += (
            ": "
            + ", ".join(verdict["failed_checks"])
            + " ("
            + ", ".join(verdict["markers"][:4])
            + ")"
        )
    return (
        f"| {name} | {mm(c['landmark_rms']['value'])} | {worst} | "
        f"{c['gross_errors']['value']:.1%} | {c['marker_swaps']['value']:g} | {static} | {result} |"
    )


def print_verdicts(work: Path, pycgm: tuple[Path, Path], ktk: tuple[Path, Path], run) -> None:
    print(
        "| trial | landmark RMS | worst landmark / technical marker RMS beyond the static | "
        "gross-error frames | longest swap (frames) | static fit (fixed landmarks) | verdict |"
    )
    print("|---|---|---|---|---|---|---|")
    for k, (name, (subject, trial, expected)) in enumerate(cases(work, pycgm, ktk, run).items()):
        verdict = verdict_of(subject, trial, work / f"case{k}", run)
        flag = "" if verdict["verdict"] == expected else f" (EXPECTED {expected.upper()})"
        print(row(name, verdict) + flag)
    print()
