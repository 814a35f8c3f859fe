"""Derive the lab marker sets of the imported pose2sim model (models/pose2sim/markersets/).

Markers sit on the landmarks the model already carries where it has one (its `*_study`
markers: ASIS, PSIS, epicondyles, malleoli, calcaneus, toe, acromion, C7, styloids), else at
the location given here, in the body's frame (m). Joint landmarks (and the ASIS in the Plug-in
Gait set) are `anatomical` (OpenSim's fixed); every other marker is placed on each subject's
static trial, because trunk, heel and shoulder markers of real subjects sit centimetres from a
generic model's (pycgm static: 26-36 mm when fixed).
Left markers mirror the right ones (z -> -z) unless the model has a left landmark. From the
repository root:
`.venv/bin/python scripts/place_osim_markers.py [--check]` (--check: compare, do not write).

The Plug-in Gait set follows OpenSim's best practice (docs/markersets.md, plug_in_gait on
pose2sim): bony landmarks weigh 10 in the IK, wands, clusters and the head band 5, the markers
the model cannot follow (acromia and scapula: no shoulder girdle) 1; in marker placement the
landmarks weigh 10 and set the static pose, the others 1 or 0 (the acromia and the scapula
must not set the trunk's pose: with the arms abducted in a static their girdle is raised; nor
the leg wands and the PSIS, whose generic locations are guesses 54-135 mm off a real static's:
weighing 1 they carried more of the static fit than the fixed landmarks and tilted the pelvis
on which the PSIS are then placed; they, the acromia and the scapula are placed on the static
pose the fit settles on once the others are placed); the
coordinates no fixed marker tells (subtalar, mtp, neck, wrist) are held at their neutral
values, as OpenSim's own setups hold subtalar and mtp.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from roofing_pipeline.model.markerset import (
    CoordinateTask,
    MarkerDef,
    MarkerSet,
    ScaleMeasurement,
)
from roofing_pipeline.model.markerset_io import to_toml

FOLDER = Path(__file__).resolve().parents[1] / "models" / "pose2sim"

# right name, left name, right body, landmark (right) or "x y z", IK weight[/placement weight],
# A (anatomical: fixed) or T (placed)[:kind], what it is
PLUG_IN_GAIT = """
RASI LASI pelvis r.ASIS_study 10/10 A:landmark anterior superior iliac spine
RPSI LPSI pelvis r.PSIS_study 10/0 T:landmark posterior superior iliac spine
RTHI LTHI femur_r 0.055,-0.25,0.085 5/0 T:technical thigh wand, lateral, lower third
RKNE LKNE femur_r r_knee_study 10/10 A:landmark lateral femoral epicondyle
RTIB LTIB tibia_r 0.0,-0.23,0.075 5/0 T:technical shank wand, lateral, lower third
RANK LANK tibia_r r_ankle_study 10/10 A:landmark lateral malleolus
RHEE LHEE calcn_r r_calc_study 10/1 T:landmark posterior calcaneus
RTOE LTOE calcn_r r_toe_study 10/1 T:landmark second metatarsal head, dorsum
C7 - torso C7_study 10/10 T:landmark spinous process of C7
T10 - torso -0.10,0.22,0.0 10/10 T:landmark spinous process of T10
CLAV - torso 0.04,0.38,0.0 10/10 T:landmark jugular notch
STRN - torso 0.10,0.24,0.0 10/10 T:landmark xiphoid process
RBAK - torso -0.10,0.33,0.09 1/0 T:unfollowed right scapula
RSHO LSHO torso r_shoulder_study 1/0 T:unfollowed acromio-clavicular joint
RUPA LUPA humerus_r -0.01,-0.17,0.045 5/1 T:technical upper arm wand, lateral
RELB LELB humerus_r r_lelbow_study 10/10 A:landmark lateral humeral epicondyle
RFRM LFRM radius_r -0.02,-0.11,0.035 5/1 T:technical forearm wand, dorsal
RWRA LWRA radius_r r_lwrist_study 10/10 A:landmark radial styloid (wrist bar, thumb side)
RWRB LWRB radius_r r_mwrist_study 10/10 A:landmark ulnar styloid (wrist bar, little finger side)
RFIN LFIN hand_r 0.0,-0.07,0.02 5/1 T:technical second metacarpal head
RFHD LFHD head 0.085,0.11,0.055 5/1 T:technical head band, front, above the temple
RBHD LBHD head -0.06,0.12,0.05 5/1 T:technical head band, back
"""

# What the report says of the markers the model cannot follow, or follows only in part (right
# name: both sides).
PLUG_IN_GAIT_NOTES = {
    "RSHO": "no shoulder girdle: the acromion rides on the rigid torso, while on the subject it "
    "rises and moves 3-8 cm over the thorax with the arm",
    "RBAK": "on the scapula, which the model lacks: it slides over the rigid torso as the arm "
    "moves",
    "T10": "on the lower thorax: the model's trunk is one body bending at L5-S1 only, so thoracic "
    "bending moves T10 and STRN against C7 and CLAV (4-15 mm on the shared trials)",
    "STRN": "on the lower thorax: the model's trunk is one body bending at L5-S1 only, so "
    "thoracic bending moves T10 and STRN against C7 and CLAV (4-15 mm on the shared trials)",
}

# The placer's assumed static pose: coordinates no fixed marker tells, held at their neutral
# value (OpenSim's Gait2354 setup holds subtalar and mtp at 0 with weight 1000). The head band
# and the hand marker are placed, so the static cannot tell the neck or the wrist: Plug-in
# Gait assumes the head level in the static too (its head offset).
PLUG_IN_GAIT_PLACEMENT_TASKS = tuple(
    CoordinateTask(name, 1000.0)
    for name in (
        *(f"{c}_{s}" for c in ("subtalar_angle", "mtp_angle", "wrist_flex", "wrist_dev")
          for s in "rl"),
        "neck_flexion", "neck_bending", "neck_rotation",
    )
)  # fmt: skip

# Hamner 2010 names (shared/data/reference/hamner2010_markers.csv): its IK weights; locations
# from its own model where this model has no landmark (the two models share body frames).
HAMNER = """
R.ASIS L.ASIS pelvis r.ASIS_study 50 A anterior superior iliac spine
V.Sacral - pelvis -0.16,0.04,0.0 50 T sacrum (S2), between the PSIS
R.Thigh.Upper L.Thigh.Upper femur_r 0.018,-0.15,0.064 10 T thigh, lateral, upper
R.Thigh.Rear L.Thigh.Rear femur_r 0.08,-0.23,0.0047 10 T thigh (Hamner's Rear: anterior)
R.Thigh.Front L.Thigh.Front femur_r 0.01,-0.30,0.06 10 T thigh (Hamner's Front: lateral)
R.Knee.Lat L.Knee.Lat femur_r r_knee_study 25 A lateral femoral epicondyle
R.Knee.Med L.Knee.Med femur_r r_mknee_study 25 A medial femoral epicondyle
R.Shank.Upper L.Shank.Upper tibia_r 0.005,-0.11,0.05 10 T shank, lateral, upper
R.Shank.Rear L.Shank.Rear tibia_r 0.05,-0.18,0.0 10 T shank (Hamner's Rear: anterior)
R.Shank.Front L.Shank.Front tibia_r 0.02,-0.35,0.05 10 T shank, lateral, lower
R.Ankle.Lat L.Ankle.Lat tibia_r r_ankle_study 25 A lateral malleolus
R.Ankle.Med L.Ankle.Med tibia_r r_mankle_study 25 A medial malleolus
R.Heel L.Heel calcn_r r_calc_study 50 T posterior calcaneus
R.Toe.Tip L.Toe.Tip calcn_r r_toe_study 50 T tip of the toes (shoe tip)
R.Midfoot.Lat L.Midfoot.Lat calcn_r 0.12,0.02,0.05 10 T base of the 5th metatarsal
R.Midfoot.Sup L.Midfoot.Sup calcn_r 0.12,0.04,0.05 10 T dorsum of the midfoot
R.Toe.Lat L.Toe.Lat calcn_r r_5meta_study 10 T 5th metatarsal head
R.Toe.Med L.Toe.Med calcn_r 0.14,0.02,0.02 10 T 1st metatarsal head
Sternum - torso 0.10,0.24,0.0 10 T sternum
Clavicle - torso 0.04,0.38,0.0 10 T jugular notch
C7 - torso C7_study 10 T spinous process of C7
T10 - torso -0.10,0.22,0.0 10 T spinous process of T10
R.Acromium L.Acromium torso r_shoulder_study 10 T acromion
R.Bicep L.Bicep humerus_r -0.04,-0.15,0.0 10 T biceps belly (L.Bicep off in Hamner's IK)
RUA1 LUA1 humerus_r 0.0,-0.05,0.02 10 T upper arm cluster
RUA2 LUA2 humerus_r 0.0,-0.20,0.02 10 T upper arm cluster
RUA3 LUA3 humerus_r 0.03,-0.13,0.02 10 T upper arm cluster
RUAmedial LUAmedial humerus_r -0.01,-0.25,-0.025 10 T upper arm, medial, distal
R.Elbow L.Elbow humerus_r r_lelbow_study 20 A lateral humeral epicondyle
RMEL LMEL humerus_r r_melbow_study 20 A medial humeral epicondyle
RFAsuperior LFAsuperior ulna_r -0.02,-0.15,0.03 10 T forearm cluster
RFAradius LFAradius radius_r -0.02,-0.19312,0.032 10 T forearm cluster, distal radius
RFAulna LFAulna radius_r -0.020531,-0.20672,-0.00839 10 T forearm cluster, distal ulna
R.Wrist.Med L.Wrist.Med radius_r r_mwrist_study 20 A ulnar styloid
R.Wrist.Lat L.Wrist.Lat radius_r r_lwrist_study 20 A radial styloid
RHNknuckle LHNknuckle hand_r -0.02193,-0.05913,0.00021 10 T hand cluster
RHNulna LHNulna hand_r -0.03013,-0.02726,-0.01715 10 T hand cluster
RHNradius LHNradius hand_r -0.01901,-0.02517,0.02667 10 T hand cluster
"""

# name, [(body, axes)], pairs; "{s}" becomes r and l for per-side measurements.
# The torso from C7 to the four pelvis markers: a pelvis tilted in the static (pycgm: 31 deg
# between ASIS and PSIS) lengthens C7-ASI and shortens C7-PSI, the mean cancels it. Its width
# too: the acromia sit lab-specifically (ktk 379 mm apart, pycgm 287) and ride on the girdle.
# The pelvis as the model's own scale setup measures it: width (Z) apart from depth and
# height (XY). The humerus takes the forearm's factor: acromion-elbow spans the girdle, which
# the model lacks (pycgm: 0.94 from an abducted static, 1.03 with the arms hanging).
PLUG_IN_GAIT_MEASUREMENTS = (
    ("pelvisZ", [("pelvis", "Z")], [("RASI", "LASI")]),
    ("pelvisXY", [("pelvis", "XY")], [("RASI", "RPSI"), ("LASI", "LPSI")]),
    ("femur_r", [("femur_r", "XYZ")], [("RASI", "RKNE")]),
    ("femur_l", [("femur_l", "XYZ")], [("LASI", "LKNE")]),
    ("tibia_r", [("tibia_r", "XYZ")], [("RKNE", "RANK")]),
    ("tibia_l", [("tibia_l", "XYZ")], [("LKNE", "LANK")]),
    ("foot", [(f"{b}_{s}", "XYZ") for s in "rl" for b in ("talus", "calcn", "toes")],
     [("RHEE", "RTOE"), ("LHEE", "LTOE")]),
    ("torso", [("torso", "XYZ"), ("head", "XYZ")],
     [("C7", "RASI"), ("C7", "LASI"), ("C7", "RPSI"), ("C7", "LPSI")]),
    ("arm", [(f"{b}_{s}", "XYZ") for s in "rl" for b in ("humerus", "ulna", "radius", "hand")],
     [("RELB", "RWRA"), ("RELB", "RWRB"), ("LELB", "LWRA"), ("LELB", "LWRB")]),
)  # fmt: skip

# Hamner's Setup_Scale.xml (shared/data/reference/hamner2010_scale_measurements.csv); the head
# is a body of its own here (gait2392's torso carries it), so the torso factor scales it too.
HAMNER_MEASUREMENTS = (
    ("torso", [("torso", "XYZ"), ("head", "XYZ")],
     [("V.Sacral", "L.Acromium"), ("V.Sacral", "R.Acromium")]),
    ("pelvis", [("pelvis", "XYZ")], [("R.ASIS", "L.ASIS")]),
    ("thigh", [("femur_r", "XYZ"), ("femur_l", "XYZ")],
     [("R.ASIS", "R.Knee.Lat"), ("L.ASIS", "L.Knee.Lat")]),
    ("shank", [(f"{b}_{s}", "XYZ") for s in "rl" for b in ("tibia", "talus")],
     [("R.Knee.Lat", "R.Ankle.Lat"), ("L.Knee.Lat", "L.Ankle.Lat")]),
    ("foot", [(f"{b}_{s}", "XYZ") for s in "rl" for b in ("calcn", "toes")],
     [("L.Heel", "L.Toe.Tip"), ("R.Heel", "R.Toe.Tip")]),
    ("humerus", [("humerus_r", "XYZ"), ("humerus_l", "XYZ")],
     [("L.Acromium", "L.Elbow"), ("R.Acromium", "R.Elbow")]),
    ("radius_ulna", [(f"{b}_{s}", "XYZ") for s in "rl" for b in ("ulna", "radius", "hand")],
     [("R.Elbow", "R.Wrist.Lat"), ("R.Elbow", "R.Wrist.Med"), ("L.Elbow", "L.Wrist.Lat"),
      ("L.Elbow", "L.Wrist.Med")]),
)  # fmt: skip


def _landmarks() -> dict[str, MarkerDef]:
    from roofing_pipeline.model.build import build_human_model
    from roofing_pipeline.model.definition import load_model_definition
    from roofing_pipeline.model.markerset_io import load_markerset

    human = build_human_model(load_model_definition(FOLDER))
    own = load_markerset(FOLDER / "markerset.toml", model=human)
    return {m.name: m for m in own.markers}


def _left_landmark(name: str, landmarks: dict) -> str | None:
    for candidate in (name.replace("r_", "L_", 1), name.replace("r.", "L.", 1)):
        if candidate != name and candidate in landmarks:
            return candidate
    return None


def _weights(column: str, kind: str) -> tuple[float, float]:
    """IK and placement weights of a table row: "w/pw", or "w" (placement: w for a fixed
    landmark, w / 10 for a placed marker, whose first location is a guess and must not pull
    the static pose that places it)."""
    if "/" in column:
        ik, placement = column.split("/")
        return float(ik), float(placement)
    return float(column), float(column) if kind == "A" else float(column) / 10


def _location(where: str, landmarks: dict, mirror: bool) -> tuple[tuple, str]:
    """Offset in the body and how it was found: the model's landmark, its mirror, or given."""
    if where in landmarks:
        source = _left_landmark(where, landmarks) if mirror else where
        if source is not None:
            return landmarks[source].offset_m, f"on the model's landmark {source}"
        x, y, z = landmarks[where].offset_m
        return (x, y, -z), f"mirror of the model's landmark {where}"
    x, y, z = (float(v) for v in where.split(","))
    return (x, y, -z if mirror else z), "initial location, moved by marker placement"


def _markers(
    table: str, landmarks: dict, report_notes: dict[str, str]
) -> tuple[tuple[MarkerDef, ...], dict[str, str]]:
    out, notes = [], {}
    for line in table.strip().splitlines():
        right, left, body, where, weights, fixed, *rest = line.split()
        fixed, _, kind = fixed.partition(":")
        what, note = " ".join(rest), report_notes.get(right, "")
        ik, placement = _weights(weights, fixed)
        sides = [(right, body, False)]
        if left != "-":
            sides.append((left, body.replace("_r", "_l"), True))
        for name, side_body, mirror in sides:
            offset, text = _location(where, landmarks, mirror)
            out.append(
                MarkerDef(name, side_body, tuple(float(v) for v in offset), ik, fixed == "A",
                          placement, kind or None, note)
            )  # fmt: skip
            notes[name] = f"{name}: {what}; {text}."
    return tuple(out), notes


def _measurements(spec) -> tuple[ScaleMeasurement, ...]:
    return tuple(
        ScaleMeasurement(
            name, tuple(b for b, _ in bodies), tuple(pairs), tuple(a for _, a in bodies)
        )
        for name, bodies, pairs in spec
    )


def build_sets() -> dict[str, tuple[MarkerSet, dict[str, str], str]]:
    """name -> (marker set, per-marker comments, header) of every derived set."""
    landmarks = _landmarks()
    out = {}
    for name, table, spec, tasks, report_notes, what in (
        ("plug_in_gait", PLUG_IN_GAIT, PLUG_IN_GAIT_MEASUREMENTS, PLUG_IN_GAIT_PLACEMENT_TASKS,
         PLUG_IN_GAIT_NOTES, "Vicon Plug-in Gait full body"),
        ("hamner2010", HAMNER, HAMNER_MEASUREMENTS, (), {},
         "the Hamner et al. 2010 full-body set"),
    ):  # fmt: skip
        markers, notes = _markers(table, landmarks, report_notes)
        header = (
            f"Marker set {name} of the pose2sim model: {what}.\n"
            "Offsets in metres in the frame of `body` (OpenSim body frames: X forward, Y up,\n"
            "Z right). anatomical = OpenSim's fixed. Generated by scripts/place_osim_markers.py"
            "\nfrom the model's own landmarks: edit the script and rerun it (a test checks it)."
        )
        # Plug-in Gait's unweighted placed markers (leg wands, PSIS, acromia, scapula) go on
        # the settled static pose, where the fixed landmarks put the limbs (pycgm: the leg
        # wands sat 18-23 mm off it when placed on the first solve).
        markerset = MarkerSet(
            name, markers, _measurements(spec), {}, {}, placement_tasks=tuple(tasks),
            place_unweighted_on_settled_pose=name == "plug_in_gait",
        )  # fmt: skip
        out[name] = (markerset, notes, header)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="compare, do not write")
    args = parser.parse_args(argv)
    stale = []
    for name, (markerset, notes, header) in build_sets().items():
        path = FOLDER / "markersets" / f"{name}.toml"
        text = to_toml(markerset, header=header, comments=notes)
        if args.check:
            if not path.is_file() or path.read_text(encoding="utf-8") != text:
                stale.append(str(path))
        else:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(text, encoding="utf-8")
            print(f"wrote {path}")
    if stale:
        print("out of date: " + ", ".join(stale), file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
