"""Marker sets: the TOML format, validation, and where the shipped markers sit on the model."""

from __future__ import annotations

import csv
import dataclasses
import subprocess
import sys
from pathlib import Path

import ezc3d
import numpy as np
import pinocchio as pin
import pytest

from roofing_pipeline.errors import MarkerSetError
from roofing_pipeline.model.build import build_human_model
from roofing_pipeline.model.markerset import MarkerDef, MarkerSet, ScaleMeasurement
from roofing_pipeline.model.markerset_io import load_markerset, write_markerset
from roofing_pipeline.model.meshes import load_body_meshes

REPO = Path(__file__).resolve().parents[1]
SETS = ("hamner2010", "plug_in_gait")
_PIG = """LFHD RFHD LBHD RBHD C7 T10 CLAV STRN RBAK LSHO LUPA LELB LFRM LWRA LWRB LFIN RSHO RUPA
RELB RFRM RWRA RWRB RFIN LASI RASI LPSI RPSI LTHI LKNE LTIB LANK LHEE LTOE RTHI RKNE RTIB RANK
RHEE RTOE"""
PLUG_IN_GAIT_39 = tuple(_PIG.split())
MINIMAL = """
[markerset]
name = "tiny"
[[markers]]
name = "A"
body = "middle_pelvis"
offset_m = [0.1, 0.0, 0.1]
weight = 1.0
anatomical = true
[[markers]]
name = "B"
body = "right_upperleg"
offset_m = [0.0, -0.4, 0.05]
weight = 2
anatomical = false
[[markers]]
name = "C"
body = "middle_pelvis"
offset_m = [-0.1, 0.0, 0.0]
weight = 1.0
anatomical = true
[[measurements]]
name = "thigh"
segments = ["r_thigh"]
pairs = [["A", "B"]]
[clusters]
pelvis = ["A", "B", "C"]
[fallbacks]
r_shank = "r_thigh"
"""


@pytest.fixture(scope="module")
def human():
    return build_human_model()


@pytest.fixture(scope="module")
def placements(human):
    """Body name -> its placement in the model world, neutral pose."""
    data = human.model.createData()
    pin.framesForwardKinematics(human.model, data, pin.neutral(human.model))
    return {f.name: data.oMf[i] for i, f in enumerate(human.model.frames) if f.type == pin.BODY}


@pytest.fixture(scope="module")
def neutral(placements):
    """(body, offset) -> model-world position in the neutral pose."""
    return lambda body, p=(0.0, 0.0, 0.0): placements[body].act(np.asarray(p, float))


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "set.toml"
    path.write_text(text, encoding="utf-8")
    return path


@pytest.mark.parametrize("name", SETS)
def test_shipped_set_loads_and_every_body_is_a_model_link(name, human):
    ms = load_markerset(name, model=human)
    assert ms.name == name and ms.source == REPO / "markersets" / f"{name}.toml"
    for m in ms.markers:
        assert human.model.existBodyName(m.body), m.name
        assert m.weight >= 0
    for meas in ms.measurements:
        assert set(meas.segments) <= set(human.definition.segments)
    assert ms.fallbacks == {"head": "torso", "r_hand": "r_forearm", "l_hand": "l_forearm"}
    assert all(len(members) >= 3 for members in ms.clusters.values())


def test_hamner2010_has_every_skin_marker_of_the_reference_table(reference_data):
    with open(reference_data / "hamner2010_markers.csv", newline="") as f:
        table = {row["name"] for row in csv.DictReader(f)}
    skin = {n for n in table if not n.endswith("JC")}
    ms = load_markerset("hamner2010")
    assert set(ms.names) == skin and len(ms.names) == 74
    assert {"L.ASIS", "R.Knee.Lat", "L.Acromium", "R.Temple", "L.Temple", "Top.Head"} <= skin
    assert ms.marker("L.Acromium").body == "left_clavicle"
    assert ms.marker("Top.Head").body == "middle_head"


def test_plug_in_gait_has_exactly_the_39_markers_of_the_real_static_trial(real_data):
    ms = load_markerset("plug_in_gait")
    assert sorted(ms.names) == sorted(PLUG_IN_GAIT_39) and len(ms.names) == 39
    labels = ezc3d.c3d(str(real_data / "pycgm" / "Static_trial.c3d"))["parameters"]["POINT"]
    assert set(PLUG_IN_GAIT_39) <= set(labels["LABELS"]["value"])


@pytest.mark.parametrize("name", SETS)
def test_write_then_load_gives_the_same_set(name, tmp_path):
    ms = load_markerset(name)
    out = tmp_path / "out" / f"{name}.toml"
    write_markerset(ms, out, header="a header\nover two lines", comments={ms.names[0]: "hi"})
    back = load_markerset(out)
    assert back == ms and back.source == out
    assert out.read_text().startswith("# a header\n# over two lines\n")


def test_the_settled_pose_placement_choice_reads_back_and_defaults_to_opensims(tmp_path):
    """Only a set that asks for it places its unweighted markers on the settled static pose;
    every other set keeps OpenSim's MarkerPlacer (all on the first solve)."""
    assert load_markerset(_write(tmp_path, MINIMAL)).place_unweighted_on_settled_pose is False
    path = _write(tmp_path, MINIMAL.replace('name = "tiny"', 'name = "tiny"\n'
                  "place_unweighted_on_settled_pose = true", 1))  # fmt: skip
    ms = load_markerset(path)
    assert ms.place_unweighted_on_settled_pose is True
    write_markerset(ms.with_markers(ms.markers), tmp_path / "back.toml")
    assert load_markerset(tmp_path / "back.toml") == ms


def test_round_trip_is_exact_for_awkward_floats_and_names(tmp_path):
    markers = (
        MarkerDef('q"uote\\d', "middle_pelvis", (0.1 + 0.2, -1e-7, 1 / 3), 1e-300, True),
        MarkerDef("ünï code", "middle_head", (-0.0, 123456.789, 5e-324), 0.0, False),
        MarkerDef("plain", "middle_head", (1.0, 2.0, 3.0), 7.0, False),
    )
    ms = MarkerSet(
        "odd name", markers, (ScaleMeasurement("m", ("head",), (("plain", "ünï code"),)),),
        {"with space": ("plain", "ünï code", 'q"uote\\d')}, {"r_hand": "head"},
    )  # fmt: skip
    write_markerset(ms, tmp_path / "odd.toml")
    back = load_markerset(tmp_path / "odd.toml")
    assert back == ms
    assert back.marker("plain").offset_m == (1.0, 2.0, 3.0)
    assert back.marker('q"uote\\d').offset_m[0] == 0.1 + 0.2


def test_unknown_body_is_an_error_naming_marker_and_body(tmp_path, human):
    path = _write(tmp_path, MINIMAL.replace('"right_upperleg"', '"right_tentacle"'))
    assert load_markerset(path).marker("B").body == "right_tentacle"  # without a model: fine
    with pytest.raises(MarkerSetError, match=r"set\.toml: marker 'B' names body 'right_tentacle'"):
        load_markerset(path, model=human)


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ('[["A", "B"]]', '[["A", "Z"]]', "measurement 'thigh' pairs unknown marker 'Z'"),
        ('[["A", "B"]]', '[["A", "A"]]', "pairs marker 'A' with itself"),
        ('["A", "B", "C"]', '["A", "B"]', "cluster 'pelvis' needs >= 3"),
        ('["A", "B", "C"]', '["A", "B", "Q"]', "cluster 'pelvis' names unknown marker 'Q'"),
        ('name = "C"', 'name = "A"', "marker 'A' is defined twice"),
        ("weight = 2", "weight = -2", "marker 'B': weight must be finite and >= 0"),
        ("weight = 2", "weight = true", "marker 'B': weight must be a number"),
        ("weight = 2", "wieght = 2", "marker 'B': unknown field 'wieght'"),
        ("anatomical = false", "", "marker 'B': missing field 'anatomical'"),
        ("anatomical = false", "anatomical = 0", "anatomical must be true or false"),
        ("[0.0, -0.4, 0.05]", "[0.0, -0.4]", "marker 'B': offset_m must be"),
        ('r_shank = "r_thigh"', 'r_shank = "r_thigh"\nr_thigh = "r_shank"', "fallbacks loop"),
        (
            "[clusters]",
            '[[measurements]]\nname = "x"\nsegments = ["r_thigh"]\n'
            'pairs = [["A", "C"]]\n[clusters]',
            "segment 'r_thigh' is also in 'thigh'",
        ),
        ("[clusters]", "[cluster]", "unknown table 'cluster'"),
        ("[[markers]]", "[[markers]]\nx = 1", "unknown field 'x'"),
        ('name = "tiny"', 'name = "tiny"\nplace_all = true', "[markerset] must hold name and at"),
        (
            'name = "tiny"',
            'name = "tiny"\nplace_unweighted_on_settled_pose = 1',
            "place_unweighted_on_settled_pose must be true or false",
        ),
    ],
)
def test_malformed_files_raise_one_line_errors(tmp_path, old, new, message):
    assert old in MINIMAL
    path = _write(tmp_path, MINIMAL.replace(old, new, 1))
    with pytest.raises(MarkerSetError) as info:
        load_markerset(path)
    assert message in str(info.value) and str(path) in str(info.value)
    assert "\n" not in str(info.value)


def test_segments_unknown_to_the_model_are_errors(tmp_path, human):
    for old, new, message in [
        ('segments = ["r_thigh"]', 'segments = ["tail"]', "measurement 'thigh' names segment"),
        ('r_shank = "r_thigh"', 'r_shank = "tail"', "fallbacks name segment 'tail'"),
    ]:
        path = _write(tmp_path, MINIMAL.replace(old, new))
        load_markerset(path)
        with pytest.raises(MarkerSetError, match=message):
            load_markerset(path, model=human)


def test_missing_file_and_bad_toml(tmp_path):
    with pytest.raises(MarkerSetError, match="no markersets entry named 'nope'"):
        load_markerset("nope")
    with pytest.raises(MarkerSetError, match="invalid TOML"):
        load_markerset(_write(tmp_path, "[markerset\nname="))


def test_marker_subset_and_with_markers(tmp_path):
    ms = load_markerset(_write(tmp_path, MINIMAL))
    assert ms.names == ("A", "B", "C") and ms.marker("B").weight == 2.0
    with pytest.raises(MarkerSetError, match="no marker 'Z'"):
        ms.marker("Z")
    sub = ms.subset(["C", "A"])
    assert sub.names == ("A", "C") and sub.measurements == () and sub.clusters == {}
    assert ms.subset(["A", "B"]).measurements == ms.measurements
    with pytest.raises(MarkerSetError, match="unknown marker 'Z'"):
        ms.subset(["A", "Z"])
    moved = ms.with_markers(dataclasses.replace(m, offset_m=(0.0, 0.0, 0.0)) for m in ms.markers)
    assert moved is not ms and moved.marker("A").offset_m == (0.0, 0.0, 0.0)
    assert ms.marker("A").offset_m == (0.1, 0.0, 0.1) and moved.clusters == ms.clusters
    with pytest.raises(MarkerSetError, match="pairs unknown marker 'B'"):
        ms.with_markers(m for m in ms.markers if m.name != "B")


def _twin(name: str) -> str | None:
    """Name of the other side's marker ("L.ASIS" <-> "R.ASIS", "LUA1" <-> "RUA1")."""
    swap = {"L": "R", "R": "L"}
    return swap[name[0]] + name[1:] if name[0] in swap else None


@pytest.mark.parametrize("name", SETS)
def test_left_and_right_markers_mirror_each_other(name):
    ms = load_markerset(name)
    for m in ms.markers:
        twin = _twin(m.name)
        if m.name == "RBAK":  # Plug-in Gait's one asymmetric marker: on the right scapula
            assert m.body == "middle_thorax" and m.offset_m[2] > 0.05 and "LBAK" not in ms.names
            continue
        if twin is None:
            assert m.body.startswith("middle_") and abs(m.offset_m[2]) < 1e-9, m.name
            continue
        t = ms.marker(twin)
        side = {"L": ("left_", "right_"), "R": ("right_", "left_")}[m.name[0]]
        assert t.body == m.body.replace(*side)
        mirrored = np.array(t.offset_m) * (1, 1, -1)
        assert np.allclose(m.offset_m, mirrored, atol=1e-3), m.name
        assert (t.weight, t.anatomical) == (m.weight, m.anatomical) or m.name.endswith("Bicep")


def _skin_of(human, placements):
    """body -> world triangles of the skin near it: its own mesh, its meshed parent's and its
    meshed children's (mesh-less links in between skipped); a mesh-less body (clavicle) takes
    its meshed parent's. Other limbs are left out: thigh markers are inside the hanging hand."""
    meshes = load_body_meshes(human.urdf_path)
    model = human.model
    meshed_at = {
        f.parentJoint: f.name for f in model.frames if f.type == pin.BODY and f.name in meshes
    }

    def meshed_parent(body):
        j = model.frames[human.body_frame_id(body)].parentJoint
        while j > 0:
            j = model.parents[j]
            if j in meshed_at:
                return meshed_at[j]
        return None

    world = {}
    for body, parts in meshes.items():
        M = placements[body]
        tri = np.concatenate([m.vertices_m[m.faces] for m in parts])
        world[body] = tri @ M.rotation.T + M.translation

    def skin(body):
        while body not in meshes:
            body = meshed_parent(body)
        near = [b for b in meshes if body in (b, meshed_parent(b)) or b == meshed_parent(body)]
        return np.concatenate([world[b] for b in near])

    return skin


def _inside(tri, p) -> bool:
    # generalised winding number (Jacobson et al. 2013): 1 inside a closed mesh, 0 outside
    a, b, c = (tri[:, i] - p for i in range(3))
    la, lb, lc = (np.linalg.norm(v, axis=1) for v in (a, b, c))
    num = np.einsum("ij,ij->i", a, np.cross(b, c))
    den = la * lb * lc + (a * b).sum(1) * lc + (b * c).sum(1) * la + (c * a).sum(1) * lb
    return abs(np.arctan2(num, den).sum() / (2 * np.pi)) > 0.5


def _distance(tri, p) -> float:
    """Exact point-to-triangles distance: barycentric projection, else the nearest edge."""
    a, e0, e1 = tri[:, 0], tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    d = p - a
    g00, g01, g11 = (e0 * e0).sum(1), (e0 * e1).sum(1), (e1 * e1).sum(1)
    r0, r1 = (d * e0).sum(1), (d * e1).sum(1)
    det = g00 * g11 - g01 * g01
    u, v = (g11 * r0 - g01 * r1) / det, (g00 * r1 - g01 * r0) / det
    on_face = (u >= 0) & (v >= 0) & (u + v <= 1)
    to_plane = np.linalg.norm(d - u[:, None] * e0 - v[:, None] * e1, axis=1)
    best = np.where(on_face, to_plane, np.inf).min()
    for s, e in ((tri[:, 0], e0), (tri[:, 0], e1), (tri[:, 1], tri[:, 2] - tri[:, 1])):
        t = np.clip(((p - s) * e).sum(1) / (e * e).sum(1), 0.0, 1.0)
        best = min(best, np.linalg.norm(s + t[:, None] * e - p, axis=1).min())
    return float(best)


@pytest.mark.parametrize("name", SETS)
def test_markers_sit_just_outside_the_skin_in_the_neutral_pose(name, human, placements, neutral):
    skin = _skin_of(human, placements)
    for m in load_markerset(name).markers:
        tri, p = skin(m.body), neutral(m.body, m.offset_m)
        assert not _inside(tri, p), f"{m.name} is inside the skin"
        d = _distance(tri, p)
        assert 0.005 < d < 0.03, f"{m.name} is {d:.4f} m from the skin"


@pytest.mark.parametrize(
    ("name", "markers", "joint"),
    [
        ("hamner2010", "R.Knee.Lat R.Knee.Med", "right_knee_Z"),
        ("hamner2010", "L.Knee.Lat L.Knee.Med", "left_knee_Z"),
        ("hamner2010", "R.Ankle.Lat R.Ankle.Med", "right_ankle_Z"),
        ("hamner2010", "R.Elbow RMEL", "right_elbow_Z"),
        ("hamner2010", "L.Wrist.Lat L.Wrist.Med", "left_wrist_Z"),
        ("plug_in_gait", "LKNE RKNE", None),
        ("plug_in_gait", "RANK", "right_ankle_Z"),
        ("plug_in_gait", "LELB", "left_elbow_Z"),
        ("plug_in_gait", "RWRA RWRB", "right_wrist_Z"),
    ],
)
def test_joint_markers_are_at_their_joint_height(name, markers, joint, human, neutral):
    data = human.model.createData()
    pin.forwardKinematics(human.model, data, pin.neutral(human.model))
    ms = load_markerset(name)
    for marker in markers.split():
        m = ms.marker(marker)
        j = joint or ("left_knee_Z" if marker[0] == "L" else "right_knee_Z")
        centre = data.oMi[human.joint_id(j)].translation
        p = neutral(m.body, m.offset_m)
        assert abs(p[1] - centre[1]) < 0.03, marker
        assert 0.03 < np.hypot(p[0] - centre[0], p[2] - centre[2]) < 0.08, marker


def test_landmark_order_on_the_body(neutral):
    h = {m.name: neutral(m.body, m.offset_m) for m in load_markerset("hamner2010").markers}
    g = {m.name: neutral(m.body, m.offset_m) for m in load_markerset("plug_in_gait").markers}
    y = {k: v[1] for k, v in {**h, **g}.items()}
    assert y["Top.Head"] > y["R.Temple"] > y["C7"] > y["Clavicle"] > y["Sternum"] > y["T10"]
    assert y["LFHD"] > y["C7"] > y["LSHO"] > y["STRN"] > y["LASI"] > y["LKNE"] > y["LANK"]
    assert h["R.Toe.Tip"][0] > h["R.Ankle.Lat"][0] > h["R.Heel"][0]
    assert h["R.ASIS"][0] > 0 > h["V.Sacral"][0] and g["RASI"][2] > 0 > g["LASI"][2]
    assert abs(y["RHEE"] - y["RTOE"]) < 1e-3  # Plug-in Gait: heel at the toe marker height


@pytest.mark.parametrize("name", SETS)
def test_weights_and_anatomical_flags(name):
    ms = load_markerset(name)
    joint = ("Knee", "Ankle", "Elbow", "MEL", "Wrist", "KNE", "ANK", "ELB", "WRA", "WRB")
    technical = ("Thigh", "Shank", "UA", "FA", "HN", "Bicep", "Midfoot", "THI", "TIB", "UPA")
    # Plug-in Gait: equal IK weights, the heavier ones used in the static fit only, and only
    # the joint landmarks anatomical (docs/markersets.md).
    pig = name == "plug_in_gait"
    for m in ms.markers:
        if any(k in m.name for k in joint):
            assert 20 <= m.static_weight <= 30 and m.anatomical, m.name
            assert m.weight == (10.0 if pig else m.static_weight), m.name
        if any(k in m.name for k in technical) or m.name.endswith(("FRM", "BAK")):
            assert not m.anatomical, m.name
        if any(k in m.name for k in ("ASIS", "Sacral", "Heel", "Toe.Tip", "ASI", "PSI")):
            assert m.static_weight == 50.0 and m.anatomical != pig, m.name


def test_plug_in_gait_limb_factors_of_the_real_static_trial_are_plausible(real_data, neutral):
    """The 1.68 m pycgm subject against the 1.79 m model: limb ratios near 0.94."""
    c3d = ezc3d.c3d(str(real_data / "pycgm" / "Static_trial.c3d"))
    labels = c3d["parameters"]["POINT"]["LABELS"]["value"]
    xyz = {n: c3d["data"]["points"][:3, i, :].mean(axis=1) / 1000.0 for i, n in enumerate(labels)}
    ms = load_markerset("plug_in_gait")
    model = {m.name: neutral(m.body, m.offset_m) for m in ms.markers}
    for meas in ms.measurements:
        if meas.name not in ("thigh", "shank", "foot", "upper_arm", "forearm", "hand"):
            continue  # pelvis, torso, head: see docs/markersets.md
        for a, b in meas.pairs:
            ratio = np.linalg.norm(xyz[a] - xyz[b]) / np.linalg.norm(model[a] - model[b])
            assert 0.8 < ratio < 1.1, (meas.name, a, b, ratio)


@pytest.mark.slow
def test_shipped_files_are_what_the_placement_script_writes():
    run = subprocess.run(
        [sys.executable, str(REPO / "scripts" / "place_markers.py"), "--check"],
        cwd=REPO, capture_output=True, text=True, timeout=300, check=False,
    )  # fmt: skip
    assert run.returncode == 0, run.stdout + run.stderr
