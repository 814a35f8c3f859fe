"""Derive the shipped marker sets (markersets/*.toml) from the generic model's joints and meshes.

A marker is an anchor inside its body (body frame at the neutral pose, metres) and an outward
direction: it goes where that ray leaves the skin (the meshes of the body and its neighbours),
then out until 1 cm from the skin (a 14 mm marker on its base); `fixed` markers are the anchor
itself. Left markers mirror the right ones (z -> -z). From the repository root:
`.venv/bin/python scripts/place_markers.py [--check]` (--check: compare, do not write).
"""

from __future__ import annotations

import argparse
import sys
import textwrap

import numpy as np
import pinocchio as pin

from roofing_pipeline.markers.clusters import PLUG_IN_GAIT_CLUSTERS
from roofing_pipeline.model.build import build_human_model
from roofing_pipeline.model.human import HumanModel
from roofing_pipeline.model.markerset import MarkerDef, MarkerSet, ScaleMeasurement
from roofing_pipeline.model.markerset_io import to_toml, write_markerset
from roofing_pipeline.model.meshes import load_body_meshes
from roofing_pipeline.resources import data_dir

CLEARANCE_M, MAX_DISTANCE_M = 0.01, 0.03  # marker centre to skin: wanted, farthest allowed
STEP_M = 1e-5

# Columns: right name, left name ("-": midline marker), body (right side), anchor x y z,
# direction dx dy dz or "fixed", weight, A(natomical) / T(echnical), landmark.
# Bodies: P middle_pelvis, T middle_thorax, H middle_head, C right_clavicle, UL right_upperleg,
# LL right_lowerleg, F right_foot, UA right_upperarm, LA right_lowerarm, HA right_hand.
# Joint centres (m): hips at (0.023, -0.1, 0.082) in P; knee y -0.439 in UL; ankle y -0.44 in LL;
# elbow y -0.276 in UA; wrist y -0.287 in LA; in T: clavicle joints (jugular notch) y 0.176,
# cervical joint (C7) y 0.25, glenohumeral centre (0.008, 0.101, 0.21); GH in C at
# (0.008, -0.075, 0.21), so "C 0.008 -0.025 0.21 fixed" is 5 cm above it.
# ASIS: Harrington et al. 2007 (hip = ASIS midpoint + (-0.24 PD - 9.9 mm, -0.30 PW - 10.9 mm,
# +-(0.33 PW + 7.3 mm))) gives our hip centres within 5 mm for PW 0.216, PD 0.208 (sacral marker
# 1 cm behind the pelvis mesh). The crude pelvis mesh is narrower there: ASIS sits 2.5 cm off it.
# Sacral/PSIS at the ASIS height: a level pelvis is the neutral pose (OpenSim convention).
HAMNER = """
R.ASIS        L.ASIS        P  0.078 -0.021 0.108 fixed       50 A anterior superior iliac spine
V.Sacral      -             P  0 -0.021 0   -1 0 0          50 A sacrum (S2), between the PSIS
R.Thigh.Upper L.Thigh.Upper UL 0 -0.21 0    0.2 0 1         10 T thigh, lateral, upper
R.Thigh.Front L.Thigh.Front UL 0 -0.265 0   1 0 0.25        10 T thigh, anterior
R.Thigh.Rear  L.Thigh.Rear  UL 0 -0.32 0    0 0 1           10 T thigh, lateral, lower
R.Knee.Lat    L.Knee.Lat    UL 0 -0.439 0   0 0 1           25 A lateral femoral epicondyle
R.Knee.Med    L.Knee.Med    UL 0 -0.439 0   0 0 -1          25 A medial femoral epicondyle
R.Shank.Upper L.Shank.Upper LL 0 -0.085 0   -0.1 0 1        10 T shank, lateral, upper
R.Shank.Front L.Shank.Front LL 0 -0.15 0    1 0 0.4         10 T shank, anterior (tibial crest)
R.Shank.Rear  L.Shank.Rear  LL 0 -0.165 0   -0.25 0 1       10 T shank, posterolateral
R.Ankle.Lat   L.Ankle.Lat   LL -0.01 -0.444 0 0 0 1         25 A lateral malleolus
R.Ankle.Med   L.Ankle.Med   LL 0.005 -0.436 0 0 0 -1        25 A medial malleolus
R.Heel        L.Heel        F  0 -0.035 0   -1 0 0          50 A posterior calcaneus
R.Toe.Tip     L.Toe.Tip     F  0.15 -0.05 0 1 0.35 0        50 A tip of the toes (shoe tip)
R.Midfoot.Lat L.Midfoot.Lat F  0.05 -0.05 0 0 0 1           10 T base of the 5th metatarsal
R.Midfoot.Sup L.Midfoot.Sup F  0.065 -0.06 -0.02 0 1 -0.3   10 T dorsum of the midfoot
R.Toe.Lat     L.Toe.Lat     F  0.11 -0.055 0 0 0 1          10 T 5th metatarsal head
R.Toe.Med     L.Toe.Med     F  0.13 -0.055 0 0 0 -1         10 T 1st metatarsal head
Sternum       -             T  0 0.116 0    1 0 0           10 A sternum, 6 cm below the notch
Clavicle      -             T  0 0.176 0    1 0 0           10 A jugular notch
C7            -             T  0 0.25 0     -1 0 0          10 A spinous process of C7
T10           -             T  0 -0.014 0   -1 0 0          10 A spinous process of T10
R.Acromium    L.Acromium    C  -0.002 -0.025 0.21 fixed     10 A acromion, 5 cm above the GH
R.Bicep       L.Bicep       UA 0 -0.15 0    1 0 0           10 T biceps belly
RUA1          LUA1          UA 0 -0.049 0   0 0 1           10 T upper arm, lateral, upper
RUA2          LUA2          UA 0 -0.196 0   0 0 1           10 T upper arm, lateral, lower
RUA3          LUA3          UA 0 -0.128 0   0.83 0 0.55     10 T upper arm, anterolateral
RUAmedial     LUAmedial     UA 0 -0.245 0   -0.37 0 -0.93   10 T upper arm, medial, distal
R.Elbow       L.Elbow       UA 0 -0.276 0   0 0 1           25 A lateral humeral epicondyle
RMEL          LMEL          UA 0 -0.276 0   0 0 -1          25 A medial humeral epicondyle
RFAsuperior   LFAsuperior   LA 0 -0.186 0   -0.55 0 0.83    10 T forearm, dorsal, middle
RFAradius     LFAradius     LA 0 -0.239 0   -0.55 0 0.83    10 T forearm, dorsal, distal radius
RFAulna       LFAulna       LA 0 -0.24 0    -0.38 0 -0.92   10 T forearm, dorsal, distal ulna
R.Wrist.Med   L.Wrist.Med   LA 0 -0.282 0   0 0 -1          25 A ulnar styloid
R.Wrist.Lat   L.Wrist.Lat   LA 0 -0.282 0   0 0 1           25 A radial styloid
RHNknuckle    LHNknuckle    HA 0.017 -0.06 0 -1 0 0         10 T dorsum of the hand
RHNulna       LHNulna       HA 0.012 -0.027 0 -0.87 0 -0.5  10 T dorsum of the hand, ulnar side
RHNradius     LHNradius     HA 0.012 -0.025 0 -0.6 0 0.8    10 T dorsum of the hand, radial side
R.Temple      L.Temple      H  0 0.153 0    0.6 0 0.8       10 A temple
Top.Head      -             H  0 0.14 0     0.1 1 0         10 A vertex
"""
# Plug-in Gait: only the joint landmarks (knee, ankle, elbow, wrist) are anatomical. The model's
# generic pelvis, thorax, head and foot shapes differ from real subjects by 2-9 cm at the other
# markers (ASIS width 216 mm on the model, 250-310 mm measured; a 0.22 m deep upper thorax), so
# marker placement takes their positions from the static trial, as OpenSim does for markers
# left unfixed. No head measurement: head-band markers sit lab-specifically; the head follows
# the torso factor. IK weights are equal (every Plug-in Gait marker is skin-mounted alike, and
# equal weights minimise the unweighted marker RMS); the table's weights, heavier on pelvis,
# feet and joint landmarks, are the placement weights of the static fit.
IK_WEIGHTS = {"plug_in_gait": 10.0}
PLUG_IN_GAIT = """
RFHD          LFHD          H  0 0.19 0     0.8 0 0.6       10 T front of the head, above the temple
RBHD          LBHD          H  0 0.19 0     -0.8 0 0.6      10 T back of the head, plane of the FHD
C7            -             T  0 0.25 0     -1 0 0          10 T spinous process of C7
T10           -             T  0 -0.014 0   -1 0 0          10 T spinous process of T10
CLAV          -             T  0 0.176 0    1 0 0           10 T jugular notch
STRN          -             T  0 0.011 0    1 0 0           10 T xiphoid process
RBAK          -             T  0 0.082 0    -0.75 0 0.66     5 T right scapula
RSHO          LSHO          C  0.008 -0.025 0.195 fixed     10 T acromio-clavicular joint
RUPA          LUPA          UA 0 -0.167 0   -0.3 0 1        10 T upper arm, lateral
RELB          LELB          UA 0 -0.276 0   0 0 1           25 A lateral humeral epicondyle
RFRM          LFRM          LA 0 -0.15 0    -0.6 0 0.8      10 T forearm, dorsolateral
RWRA          LWRA          LA 0 -0.282 0   0 0 1           25 A radial styloid (thumb side)
RWRB          LWRB          LA 0 -0.282 0   0 0 -1          25 A ulnar styloid (little-finger side)
RFIN          LFIN          HA 0.017 -0.085 0.02 -1 0 0     10 T below the 2nd metacarpal head
RASI          LASI          P  0.078 -0.021 0.108 fixed     50 T anterior superior iliac spine
RPSI          LPSI          P  0 -0.021 0.045 -1 0 0        50 T posterior superior iliac spine
RTHI          LTHI          UL 0 -0.25 0    0 0 1           10 T thigh, lateral, lower half
RKNE          LKNE          UL 0 -0.439 0   0 0 1           25 A lateral femoral epicondyle
RTIB          LTIB          LL 0 -0.26 0    0 0 1           10 T shank, lateral, lower half
RANK          LANK          LL -0.01 -0.444 0 0 0 1         25 A lateral malleolus
RTOE          LTOE          F  0.17 -0.06 0 0 1 0           50 T dorsum of the forefoot, 2nd ray
RHEE          LHEE          F  0 -0.021 0   -1 0 0          50 T calcaneus, at the RTOE height
"""
BODIES = {"P": "middle_pelvis", "T": "middle_thorax", "H": "middle_head", "C": "right_clavicle",
          "UL": "right_upperleg", "LL": "right_lowerleg", "F": "right_foot",
          "UA": "right_upperarm", "LA": "right_lowerarm", "HA": "right_hand"}  # fmt: skip
# Why some choices differ from the OpenSim model (its locations fit its bones, not our mesh):
NOTES = {
    "R.Thigh.Front": "OpenSim has Front and Rear swapped against their names and subject02's trial",
    "R.Thigh.Rear": "lateral, below Upper, where subject02's static trial has it",
    "R.Toe.Tip": "OpenSim puts it over the MTP joints; the trials have it on the shoe tip",
    "R.Acromium": "on the clavicle (OpenSim: torso) so that it follows shoulder elevation",
    "Sternum": "weight 10, not the published 1: the only thorax marker the trials record",
    "R.Bicep": "OpenSim has it posterior (-0.04); L.Bicep weight 0 as in the published setup",
    "R.Temple": "not in the OpenSim model; recorded in the static and running trials",
    "RHEE": "Plug-in Gait: heel marker at the same height above the sole as the toe marker",
    "RTOE": "4 cm distal to the 2nd metatarsal head: the mesh is 6 cm thick there (HEE height)",
}
WEIGHT_OVERRIDES = {"L.Bicep": 0.0}
# Scale measurements: name, segments (comma-separated), then the marker pairs.
HAMNER_MEASUREMENTS = """
torso       torso               V.Sacral L.Acromium  V.Sacral R.Acromium
pelvis      pelvis              R.ASIS L.ASIS
thigh       r_thigh,l_thigh     R.ASIS R.Knee.Lat  L.ASIS L.Knee.Lat
shank       r_shank,l_shank     R.Knee.Lat R.Ankle.Lat  L.Knee.Lat L.Ankle.Lat
foot        r_foot,l_foot       L.Heel L.Toe.Tip  R.Heel R.Toe.Tip
humerus     r_upper_arm,l_upper_arm  L.Acromium L.Elbow  R.Acromium R.Elbow
radius_ulna r_forearm,l_forearm R.Elbow R.Wrist.Lat  R.Elbow R.Wrist.Med
                                L.Elbow L.Wrist.Lat  L.Elbow L.Wrist.Med
head        head                R.Temple L.Temple  R.Temple Top.Head  L.Temple Top.Head
"""  # head: not in the published setup (head breadth and height from its three markers)
# pelvis: width and depth, as one isotropic factor from the width alone is far too large for
# wide (soft-tissue) pelves: 1.42 (width) against 1.17 (depth) in pycgm's static trial.
PLUG_IN_GAIT_MEASUREMENTS = """
torso       torso               CLAV LASI  CLAV RASI  C7 LPSI  C7 RPSI
pelvis      pelvis              LASI RASI  LASI LPSI  RASI RPSI
thigh       r_thigh,l_thigh     RASI RKNE  LASI LKNE
shank       r_shank,l_shank     RKNE RANK  LKNE LANK
foot        r_foot,l_foot       RHEE RTOE  LHEE LTOE
upper_arm   r_upper_arm,l_upper_arm  RSHO RELB  LSHO LELB
forearm     r_forearm,l_forearm RELB RWRA  RELB RWRB  LELB LWRA  LELB LWRB
hand        r_hand,l_hand       RWRA RFIN  LWRA LFIN
"""


def measurements(table: str) -> tuple[ScaleMeasurement, ...]:
    """Parse a measurement table (a line starting with a space continues the previous one)."""
    rows: list[list[str]] = []
    for line in table.strip("\n").splitlines():
        if line[0] == " ":
            rows[-1] += line.split()
        else:
            rows.append(line.split())
    return tuple(
        ScaleMeasurement(r[0], tuple(r[1].split(",")), tuple(zip(r[2::2], r[3::2], strict=True)))
        for r in rows
    )


FALLBACKS = {"head": "torso", "r_hand": "r_forearm", "l_hand": "l_forearm"}
# Clusters: name, markers ("*_" and "#" stand for right_/left_ and the R./L. prefix, "$" for
# R/L). Epicondyles sit on the flexion axis, nearly rigid with the forearm as well; the acromia
# ride on the shoulder girdle and the hand markers sit across the wrist: loose fallbacks.
HAMNER_CLUSTERS = """
head          R.Temple L.Temple Top.Head
thorax        Sternum Clavicle C7 T10
shoulders     R.Acromium L.Acromium Sternum Clavicle C7 T10
pelvis        R.ASIS L.ASIS V.Sacral
*_thigh       #Thigh.Upper #Thigh.Front #Thigh.Rear #Knee.Lat #Knee.Med
*_shank       #Shank.Upper #Shank.Front #Shank.Rear #Ankle.Lat #Ankle.Med
*_foot        #Heel #Toe.Tip #Midfoot.Lat #Midfoot.Sup #Toe.Lat #Toe.Med
*_upper_arm   #Bicep $UA1 $UA2 $UA3 $UAmedial #Elbow $MEL
*_forearm     #Elbow $MEL $FAsuperior $FAradius $FAulna #Wrist.Med #Wrist.Lat
*_hand        $HNknuckle $HNulna $HNradius #Wrist.Med #Wrist.Lat
"""


def hamner_clusters() -> dict[str, tuple[str, ...]]:
    clusters = {}
    for line in HAMNER_CLUSTERS.strip().splitlines():
        key, *names = line.split()
        sides = (("right_", "R"), ("left_", "L")) if key.startswith("*_") else (("", ""),)
        for side, s in sides:
            subs = (("*_", side), ("#", f"{s}."), ("$", s))
            clusters[_sub(key, subs)] = tuple(_sub(n, subs) for n in names)
    return clusters


def _sub(text: str, subs: tuple[tuple[str, str], ...]) -> str:
    for old, new in subs:
        text = text.replace(old, new)
    return text


class Skin:
    """The model's visual meshes in the neutral pose, queried in body frames."""

    def __init__(self, human: HumanModel) -> None:
        self.human = human
        self.data = human.model.createData()
        pin.framesForwardKinematics(human.model, self.data, pin.neutral(human.model))
        self.world = {}  # link -> (T, 3, 3) triangles in the model-world frame
        self._cache: dict[str, np.ndarray] = {}
        for link, meshes in load_body_meshes(human.urdf_path).items():
            M = self.placement(link)
            tri = np.concatenate([m.vertices_m[m.faces] for m in meshes])
            self.world[link] = tri @ M.rotation.T + M.translation

    def placement(self, body: str) -> pin.SE3:
        return self.data.oMf[self.human.body_frame_id(body)]

    def mesh_parent(self, body: str) -> str | None:
        """Nearest ancestor link with a mesh."""
        model, meshed = self.human.model, {b: self.human.body_frame_id(b) for b in self.world}
        at = {model.frames[i].parentJoint: b for b, i in meshed.items()}
        joint = model.frames[self.human.body_frame_id(body)].parentJoint
        while joint > 0 and (joint := model.parents[joint]) not in at:
            pass
        return at.get(joint)

    def triangles(self, body: str) -> np.ndarray:
        """Skin near `body`, in its frame: its mesh, its parent's and its children's (through
        mesh-less links); a mesh-less body (clavicle) uses its mesh parent's neighbourhood."""
        if body in self._cache:
            return self._cache[body]
        own = body
        while own not in self.world:
            own = self.mesh_parent(own)
        near = [
            b for b in self.world if own in (b, self.mesh_parent(b)) or self.mesh_parent(own) == b
        ]
        M = self.placement(body).inverse()
        tri = np.concatenate([self.world[b] for b in near]) @ M.rotation.T + M.translation
        self._cache[body] = tri
        return tri


def winding_number(tri: np.ndarray, p: np.ndarray) -> float:
    """Generalised winding number of closed meshes at p: ~1 inside, ~0 outside."""
    a, b, c = tri[:, 0] - p, tri[:, 1] - p, tri[:, 2] - p
    la, lb, lc = (np.linalg.norm(v, axis=1) for v in (a, b, c))
    det = np.einsum("ij,ij->i", a, np.cross(b, c))
    dots = (a * b).sum(1) * lc + (b * c).sum(1) * la + (c * a).sum(1) * lb
    return float(np.arctan2(det, la * lb * lc + dots).sum() / (2 * np.pi))


def distance(tri: np.ndarray, p: np.ndarray) -> float:
    """Distance from p to the nearest triangle (exact: plane inside, else the nearest edge)."""
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    n = np.cross(b - a, c - a)
    n /= np.linalg.norm(n, axis=1, keepdims=True) + 1e-300
    h = ((p - a) * n).sum(1)
    q = p - h[:, None] * n
    inside = np.ones(len(tri), bool)
    for u, v in ((a, b), (b, c), (c, a)):
        inside &= (np.cross(v - u, q - u) * n).sum(1) >= 0
    best = np.where(inside, np.abs(h), np.inf)
    for u, v in ((a, b), (b, c), (c, a)):
        e = v - u
        t = np.clip(((p - u) * e).sum(1) / ((e * e).sum(1) + 1e-300), 0, 1)
        best = np.minimum(best, np.linalg.norm(u + t[:, None] * e - p, axis=1))
    return float(best.min())


def ray_hits(tri: np.ndarray, origin: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Sorted distances t > 0 at which origin + t d crosses a triangle (Moller-Trumbore)."""
    e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    pv = np.cross(d, e2)
    det = (e1 * pv).sum(1)
    ok = np.abs(det) > 1e-12
    inv = 1.0 / np.where(ok, det, 1.0)
    s = origin - tri[:, 0]
    u = (s * pv).sum(1) * inv
    qv = np.cross(s, e1)
    v = (qv @ d) * inv
    t = (e2 * qv).sum(1) * inv
    return np.sort(t[ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0)])


def place(tri: np.ndarray, anchor: np.ndarray, d: np.ndarray, what: str) -> np.ndarray:
    """First point along the ray, after it leaves the skin, CLEARANCE_M away from the skin."""
    if winding_number(tri, anchor) < 0.5:
        sys.exit(f"{what}: anchor {anchor} is not inside the skin")
    d = d / np.linalg.norm(d)
    for t in ray_hits(tri, anchor, d):
        if winding_number(tri, anchor + (t + 1e-4) * d) < 0.5:
            p = anchor + t * d
            # only triangles that can be within reach of the walk below
            centre = tri.mean(axis=1)
            radius = np.linalg.norm(tri - centre[:, None], axis=2).max(axis=1)
            near = tri[np.linalg.norm(centre - p, axis=1) - radius < 3 * MAX_DISTANCE_M]
            # distance grows at most as fast as p moves: these steps never overshoot
            while (gap := CLEARANCE_M - distance(near, p)) > 0:
                p = p + max(gap, STEP_M) * d
            if winding_number(tri, p) > 0.5:
                sys.exit(f"{what}: the ray enters the skin again")
            return p
    sys.exit(f"{what}: the ray never leaves the skin")


def _vec(v: np.ndarray, sign: float) -> str:
    return "(" + ", ".join(f"{x:g}" for x in np.asarray(v) * (1.0, 1.0, sign) + 0.0) + ")"


def build(name: str, table: str, skin: Skin) -> tuple[MarkerSet, dict[str, str]]:
    """Markers of one table (right, then mirrored left), with a comment per marker."""
    markers, comments = [], {}
    for line in table.strip().splitlines():
        f = line.split()
        right, left, body = f[0], f[1], BODIES[f[2]]
        anchor = np.array(f[3:6], float)
        fixed = f[6] == "fixed"
        direction = None if fixed else np.array(f[6:9], float)
        rest = f[7:] if fixed else f[9:]
        weight, anatomical, landmark = float(rest[0]), rest[1] == "A", " ".join(rest[2:])
        tri = skin.triangles(body)
        offset = anchor if fixed else place(tri, anchor, direction, right)
        offset = np.round(offset, 4)
        for marker, sign in ((right, 1.0), (left, -1.0)):
            if marker == "-":
                continue
            side_body = body if sign > 0 else body.replace("right_", "left_")
            p = [float(v) for v in offset * (1.0, 1.0, sign) + 0.0]  # + 0.0: no -0.0 written
            how = "fixed point" if fixed else f"ray from {_vec(anchor, sign)}"
            how += "" if fixed else f" along {_vec(direction, sign)}"
            note = NOTES.get(right, "")
            comments[marker] = textwrap.fill(f"{marker}: {landmark}; {how}. {note}".strip(), 96)
            weight_ = WEIGHT_OVERRIDES.get(marker, weight)
            ik_weight, placement = IK_WEIGHTS.get(name, weight_), None
            if ik_weight != weight_:
                placement = weight_
            markers.append(
                MarkerDef(marker, side_body, (p[0], p[1], p[2]), ik_weight, anatomical, placement)
            )
    if name == "hamner2010":
        table, clusters = HAMNER_MEASUREMENTS, hamner_clusters()
    else:
        table, clusters = PLUG_IN_GAIT_MEASUREMENTS, dict(PLUG_IN_GAIT_CLUSTERS)
    ms = MarkerSet(name, tuple(markers), measurements(table), clusters, FALLBACKS)
    return ms, comments


HEADER = """Format and conventions: docs/markersets.md. Offsets in metres in the frame of
`body` (a link of example-robot-data's human.urdf): origin at the link's joint centre, X forward,
Y up, Z to the subject's right, as in the neutral pose (standing, arms hanging, palms forward).
anatomical: true for a landmark (kept by marker placement), false for a technical marker
(moved onto the static trial). Generated by scripts/place_markers.py (rays from anatomical
anchors to 1 cm outside the model's meshes): edit it and rerun it (a test checks this file)."""
WHAT = {
    "hamner2010": "OpenSim full-body model of Hamner et al. 2010, plus its trials' head markers",
    "plug_in_gait": "Vicon Plug-in Gait full body, 39 markers",
}


def check_geometry(ms: MarkerSet, skin: Skin) -> list[str]:
    """Markers inside the skin or out of reach of it (mirrored left ones may be a bit nearer:
    the left meshes are the right ones moved, not mirrored)."""
    problems = []
    for m in ms.markers:
        tri, p = skin.triangles(m.body), np.array(m.offset_m)
        if winding_number(tri, p) > 0.5:
            problems.append(f"{ms.name}: {m.name} is inside the skin")
        elif not CLEARANCE_M - 0.003 <= distance(tri, p) <= MAX_DISTANCE_M:
            problems.append(f"{ms.name}: {m.name} is {distance(tri, p):.3f} m from the skin")
    return problems


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="compare, do not write")
    args = parser.parse_args(argv)
    human = build_human_model()
    skin = Skin(human)
    status = 0
    for name, table in (("hamner2010", HAMNER), ("plug_in_gait", PLUG_IN_GAIT)):
        ms, comments = build(name, table, skin)
        for problem in check_geometry(ms, skin):
            print(problem)
            status = 1
        header = textwrap.fill(f"Marker set {name}: {WHAT[name]}.", 96) + "\n" + HEADER
        path = data_dir("markersets") / f"{name}.toml"
        if args.check:
            text = to_toml(ms, header=header, comments=comments)
            if not path.is_file() or path.read_text(encoding="utf-8") != text:
                print(f"{path} differs from what scripts/place_markers.py writes")
                status = 1
        else:
            write_markerset(ms, path, header=header, comments=comments)
            print(f"wrote {path} ({len(ms.markers)} markers)")
    return status


if __name__ == "__main__":
    sys.exit(main())
