"""Imported OpenSim models (import-osim) against OpenSim 4.6's own forward kinematics.

Models: the shared Pose2Sim model imported with its LSTM markers, the shipped models/pose2sim,
and the test model of tests/osim_models.py (every joint and function type) in both document
layouts. OpenSim runs in a child process (the `opensim` fixture); its FK is asked with
"exact": the given coordinates are kept exactly and OpenSim's own constraint errors are
zeroed by the dependent coordinates alone (its assemble() moves every coordinate by up to
3e-7 on the coupled test model). Positions compare in OpenSim's ground (the model world):
v_model = R_model_lab @ v_lab.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest
from conftest import SHARED
from osim_models import MODEL, V3, V4, osim_text, write_model
from osim_xml import Offset, model_xml

from roofing_pipeline.cli import main
from roofing_pipeline.model.build import build_human_model
from roofing_pipeline.model.definition import load_model_definition
from roofing_pipeline.model.human import HumanModel
from roofing_pipeline.model.markerset_io import markerset_for

SHIPPED = Path(__file__).resolve().parents[1] / "models" / "pose2sim"
RAJAGOPAL = SHARED / "opensim" / "rajagopal2016" / "Rajagopal2016.osim"
N_POSES = 200
ROTATIONAL, TRANSLATIONAL = 1, 2  # OpenSim's Coordinate::MotionType (3 = Coupled)


def _jittered_v3(folder: Path) -> Path:
    """The test model in the version-3 layout with full-precision joint frames (OpenSim 4.6
    rounds version-3 joint frames to six significant digits)."""
    rng = np.random.default_rng(7)

    def jitter(offset: Offset | None) -> Offset | None:
        if offset is None:
            return None
        t, o = (
            tuple(np.add(v, rng.uniform(-1e-3, 1e-3, 3)).tolist())
            for v in (offset.translation, offset.orientation)
        )
        return Offset(t, o)

    joints = tuple(
        dataclasses.replace(
            j, parent_offset=jitter(j.parent_offset), child_offset=jitter(j.child_offset)
        )
        for j in MODEL.joints
    )
    text = model_xml(dataclasses.replace(MODEL, joints=joints), V3, name="jittered")
    return write_model(folder, V3, text=text)


def _import(model: Path, out: Path, *extra: str) -> Path:
    assert main(["import-osim", str(model), *extra, "-o", str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def folders(tmp_path_factory, opensim_data) -> dict[str, Path]:
    """Model folders by case name."""
    tmp = tmp_path_factory.mktemp("osim_fk")
    shared = opensim_data / "Model_Pose2Sim_simple.osim"
    markers = opensim_data / "Markers_LSTM.xml"
    for sub in ("v4", "v3", "v2", "jittered"):
        (tmp / sub).mkdir()
    return {
        "pose2sim_import": _import(shared, tmp / "pose2sim", "--markers", str(markers)),
        "pose2sim_shipped": SHIPPED,
        "test_v4": _import(write_model(tmp / "v4", V4), tmp / "test_v4"),
        "test_v3": _import(write_model(tmp / "v3", V3), tmp / "test_v3"),
        # An OpenSim 2.x document: the version-3 layout under Version 20302 (as Gait2354's
        # marker set and scale setup are), which OpenSim 4.6 upgrades as it reads it.
        "test_v2": _import(
            write_model(
                tmp / "v2", V3, text=osim_text(V3).replace('Version="30000"', 'Version="20302"')
            ),
            tmp / "test_v2",
        ),
        "test_v3_full_precision": _import(_jittered_v3(tmp / "jittered"), tmp / "jittered_v3"),
        "rajagopal2016": _import(RAJAGOPAL, tmp / "rajagopal2016"),
    }


@pytest.fixture(scope="module")
def humans(folders) -> dict[str, HumanModel]:
    return {k: build_human_model(load_model_definition(v)) for k, v in folders.items()}


def _poses(human: HumanModel, info: dict, *, seed: int) -> dict[str, np.ndarray]:
    """N_POSES values of the root and free coordinates, uniform within their ranges
    (root translations within +-1 m)."""
    rng = np.random.default_rng(seed)
    wanted = set(human.root.names) | {c.name for c in human.free_coordinates}
    out = {}
    for c in info["coordinates"]:
        if c["name"] in wanted:
            lo, hi = c["range"]
            if c["name"] in human.root.names and c["motion_type"] == TRANSLATIONAL:
                lo, hi = max(lo, -1.0), min(hi, 1.0)
            out[c["name"]] = rng.uniform(lo, hi, N_POSES)
    return out


@pytest.fixture(scope="module")
def reference(humans, opensim) -> dict[str, dict]:
    """Per case: OpenSim's info, the poses and OpenSim's FK of them (one child process)."""
    names = sorted(humans)
    infos = opensim([{"op": "info", "model": str(humans[n].source_path)} for n in names])
    poses = {
        n: _poses(humans[n], info, seed=k)
        for k, (n, info) in enumerate(zip(names, infos, strict=True))
    }
    requests = [
        {
            "op": "fk",
            "model": str(humans[n].source_path),
            "coordinates": {k: v.tolist() for k, v in poses[n].items()},
            "bodies": True,
            "exact": True,
        }
        for n in names
    ]
    fks = opensim(requests)
    return {
        n: {"info": i, "poses": poses[n], "fk": f}
        for n, i, f in zip(names, infos, fks, strict=True)
    }


def _q(human: HumanModel, poses: dict[str, np.ndarray], f: int) -> np.ndarray:
    p_lab, R_lab = human.root.pose(
        np.array([poses[n][f] for n in human.root.names]), human.definition.R_model_lab
    )
    free = np.array([poses[c.name][f] for c in human.free_coordinates])
    return human.q_of(p_lab, R_lab, free)


def _our_fk(human: HumanModel, poses: dict[str, np.ndarray], joints: list[str]) -> dict:
    """Our markers, joint frame origins and body poses in the model world, as the oracle's."""
    R = human.definition.R_model_lab
    markers = markerset_for(None, human).markers
    data = human.model.createData()
    out = {"markers": {}, "joints": {}, "bodies": {}}
    for f in range(N_POSES):
        pin.framesForwardKinematics(human.model, data, _q(human, poses, f))
        for m in markers:
            x = data.oMf[human.body_frame_id(m.body)].act(np.array(m.offset_m))
            out["markers"].setdefault(m.name, []).append(R @ x)
        for j in joints:
            parent = f"{j}:parent"
            if human.model.existFrame(parent, pin.FrameType.OP_FRAME):
                p = R @ data.oMf[human.model.getFrameId(parent, pin.FrameType.OP_FRAME)].translation
            else:  # the root joint's parent frame is fixed in ground
                p = human.root.p_ground_F
            entry = out["joints"].setdefault(j, {"parent": [], "child": []})
            entry["parent"].append(p)
            entry["child"].append(R @ data.oMf[human.joint_frame_id(j)].translation)
        for b in human.model.frames:
            if b.type == pin.FrameType.BODY:
                M = data.oMf[human.body_frame_id(b.name)]
                entry = out["bodies"].setdefault(b.name, {"p": [], "R": []})
                entry["p"].append(R @ M.translation)
                entry["R"].append(R @ M.rotation)
    return out


def _max_error(ours: dict, theirs: dict, *keys: str) -> float:
    worst = 0.0
    for name, value in theirs.items():
        a, b = ours[name], value
        for key in keys:
            a, b = a[key], b[key]
        worst = max(worst, float(np.abs(np.asarray(a) - np.asarray(b)).max()))
    return worst


CASES = ["pose2sim_import", "pose2sim_shipped", "test_v4", "test_v3", "test_v2", "rajagopal2016"]


@pytest.mark.parametrize("case", CASES)
def test_markers_joint_centres_and_bodies_equal_opensim(case, humans, reference) -> None:
    ref = reference[case]
    fk = ref["fk"]
    ours = _our_fk(humans[case], ref["poses"], list(fk["joints"]))
    assert set(ours["markers"]) == set(fk["markers"]) and set(ours["bodies"]) == set(fk["bodies"])
    # Measured max over 200 poses: 6.7e-15 m (test model), 1.1e-15 m (Pose2Sim); rotation
    # matrix entries 1.7e-15. Everything agrees to rounding (0.1 mm / 1e-6 was the brief's).
    assert _max_error(ours["markers"], fk["markers"]) < 1e-12
    assert _max_error(ours["joints"], fk["joints"], "child") < 1e-12
    assert _max_error(ours["joints"], fk["joints"], "parent") < 1e-12
    assert _max_error(ours["bodies"], fk["bodies"], "p") < 1e-12
    assert _max_error(ours["bodies"], fk["bodies"], "R") < 1e-12


@pytest.mark.parametrize("case", ["test_v4", "test_v3"])
def test_coupled_and_locked_coordinates_follow_opensim(case, humans, reference) -> None:
    human, ref = humans[case], reference[case]
    names = [c.name for c in human.coordinates]
    free = np.array(
        [[ref["poses"][c.name][f] for c in human.free_coordinates] for f in range(N_POSES)]
    )
    full = human.coordinate_map.full(free)
    # OpenSim's constraint errors at the poses it measured: 7.3e-15 max (the coupler's spline).
    assert max(ref["fk"]["constraint_error"]) < 1e-12
    assert set(ref["fk"]["dependents"]) == {"knee_beta_r"}
    np.testing.assert_allclose(
        full[:, names.index("knee_beta_r")], ref["fk"]["dependents"]["knee_beta_r"], atol=1e-12
    )
    locked = names.index("ankle_angle_l")
    assert human.coordinates[locked].locked and np.all(full[:, locked] == 0.2)
    # The coupler that is not enforced leaves subtalar_y_r free, as in OpenSim.
    assert "subtalar_y_r" in [c.name for c in human.free_coordinates]


def test_rajagopal_patella_couplers_follow_opensim(humans, reference) -> None:
    """Rajagopal 2016's two CoordinateCouplerConstraints (patella angle = knee angle): its
    dependent coordinates where OpenSim's constraints put them, at 200 random poses."""
    human, ref = humans["rajagopal2016"], reference["rajagopal2016"]
    names = [c.name for c in human.coordinates]
    free = np.array(
        [[ref["poses"][c.name][f] for c in human.free_coordinates] for f in range(N_POSES)]
    )
    full = human.coordinate_map.full(free)
    assert set(ref["fk"]["dependents"]) == {"knee_angle_r_beta", "knee_angle_l_beta"}
    assert max(ref["fk"]["constraint_error"]) < 1e-12
    for name, values in ref["fk"]["dependents"].items():
        np.testing.assert_allclose(full[:, names.index(name)], values, atol=1e-12)


@pytest.mark.parametrize("case", CASES)
def test_coordinates_equal_opensim(case, humans, reference) -> None:
    """Kind (OpenSim's Rotational = ours rotational; Translational and Coupled are not, as
    OpenSim writes only Rotational ones in degrees), default, range, locked, clamped."""
    human = humans[case]
    ours = {c.name: c for c in human.coordinates}
    root_kinds = dict(zip(human.root.names, human.root.rotational(), strict=True))
    root_defaults = dict(zip(human.root.names, human.root.defaults, strict=True))
    theirs = reference[case]["info"]["coordinates"]
    assert {c["name"] for c in theirs} == set(ours) | set(root_kinds)
    for c in theirs:
        name = c["name"]
        if name in root_kinds:
            assert root_kinds[name] == (c["motion_type"] == ROTATIONAL), name
            assert root_defaults[name] == c["default"], name
            continue
        o = ours[name]
        assert o.rotational == (c["motion_type"] == ROTATIONAL), name
        assert (o.default, o.range, o.locked, o.clamped) == (
            c["default"], tuple(c["range"]), c["locked"], c["clamped"],
        ), name  # fmt: skip
    if case.startswith("test_"):  # the test model holds the kinds OpenSim distinguishes
        kinds = {c["name"]: c["motion_type"] for c in theirs}
        assert kinds["hip_rotation_r"] == 3 and not ours["hip_rotation_r"].rotational
        assert kinds["hip_flexion_r"] == ROTATIONAL  # whatever the version-3 file says
        assert kinds["knee_beta_r"] == TRANSLATIONAL and not ours["knee_beta_r"].rotational


def _spatial_inertia(mass: float, com, inertia) -> pin.Inertia:
    xx, yy, zz, xy, xz, yz = inertia
    I = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
    return pin.Inertia(mass, np.asarray(com, float), I)


@pytest.mark.parametrize("case", CASES)
def test_masses_and_inertias_equal_opensim(case, humans, reference) -> None:
    """Per body alone on its Pinocchio joint: mass, mass centre and inertia about it in the
    body frame; per joint (welded bodies share one): the sum in ground at the first pose."""
    human, ref = humans[case], reference[case]
    bodies, fk = ref["info"]["bodies"], ref["fk"]["bodies"]
    by_joint: dict[int, list[str]] = {}
    for name in bodies:
        by_joint.setdefault(human.model.frames[human.body_frame_id(name)].parentJoint, []).append(
            name
        )
    data = human.model.createData()
    pin.forwardKinematics(human.model, data, _q(human, ref["poses"], 0))
    model_lab = pin.SE3(human.definition.R_model_lab, np.zeros(3))
    alone = 0
    for joint, names in by_joint.items():
        ours = model_lab.act(data.oMi[joint].act(human.model.inertias[joint]))
        theirs = pin.Inertia.Zero()
        for name in names:
            b = bodies[name]
            X = pin.SE3(np.array(fk[name]["R"][0]), np.array(fk[name]["p"][0]))
            theirs += X.act(_spatial_inertia(b["mass"], b["mass_center"], b["inertia"]))
        # Measured: 1.4e-14 (entries of the 6x6 matrix, kg, kg m, kg m^2); 1.9e-16 per body.
        np.testing.assert_allclose(ours.matrix(), theirs.matrix(), rtol=0, atol=1e-12)
        if len(names) == 1:
            alone += 1
            b = bodies[names[0]]
            frame = human.model.frames[human.body_frame_id(names[0])]
            own = frame.placement.actInv(human.model.inertias[joint])
            assert abs(own.mass - b["mass"]) < 1e-12
            np.testing.assert_allclose(own.lever, b["mass_center"], rtol=0, atol=1e-14)
            expected = _spatial_inertia(b["mass"], b["mass_center"], b["inertia"]).inertia
            np.testing.assert_allclose(own.inertia, expected, rtol=0, atol=1e-14)
    assert alone >= len(by_joint) - 2  # welded bodies share a joint: pelvis, ulna_l


@pytest.mark.parametrize("case", CASES)
def test_root_coordinates_round_trip(case, humans, reference) -> None:
    """h.root.coordinates(pose) returns the six values that built the pose."""
    human, poses = humans[case], reference[case]["poses"]
    values = np.column_stack([poses[n] for n in human.root.names])
    R_model_lab = human.definition.R_model_lab
    p_lab, R_lab = human.root.pose(values, R_model_lab)
    back = human.root.coordinates(p_lab, R_lab, R_model_lab)
    # Measured: 2.2e-14 (rad or m) over 200 poses, the middle angle up to 1.2 or pi/2 rad.
    np.testing.assert_allclose(back, values, rtol=0, atol=1e-12)
    # The IK's root coordinate tasks use the CasADi copy of the same map: equal values.
    p, R = ca.SX.sym("p", 3), ca.SX.sym("R", 3, 3)
    fn = ca.Function("root", [p, R], [ca.vertcat(*human.root.coordinates_sx(p, R, R_model_lab))])
    symbolic = np.array([np.asarray(fn(p_lab[f], R_lab[f])).ravel() for f in range(len(values))])
    np.testing.assert_allclose(symbolic, values, rtol=0, atol=1e-12)


def test_v3_and_v4_layouts_give_identical_models(humans, reference) -> None:
    v4, v3 = humans["test_v4"], humans["test_v3"]
    assert v4.coordinates == v3.coordinates  # kinds, ranges, defaults, couplings' functions
    assert v4.coordinate_map.key() == v3.coordinate_map.key()
    assert v4.joint_names == v3.joint_names
    assert [f.name for f in v4.model.frames] == [f.name for f in v3.model.frames]
    m4, m3 = markerset_for(None, v4).markers, markerset_for(None, v3).markers
    assert [(m.name, m.body, m.anatomical) for m in m4] == [
        (m.name, m.body, m.anatomical) for m in m3
    ]
    # Measured 6.9e-18 m: the version-3 file holds the offset-frame markers' body locations.
    offsets = np.array([m.offset_m for m in m4]) - np.array([m.offset_m for m in m3])
    assert np.abs(offsets).max() < 1e-15
    poses = reference["test_v4"]["poses"]
    d4, d3 = v4.model.createData(), v3.model.createData()
    worst = 0.0
    for f in range(N_POSES):
        pin.framesForwardKinematics(v4.model, d4, _q(v4, poses, f))
        pin.framesForwardKinematics(v3.model, d3, _q(v3, poses, f))
        for a, b in zip(d4.oMf, d3.oMf, strict=True):
            worst = max(worst, float(np.abs(a.homogeneous - b.homogeneous).max()))
    assert worst < 1e-14  # measured 0: the same numbers, the same tree


def test_full_precision_version_3_frames_agree_within_rounding(humans, reference) -> None:
    """OpenSim 4.6 rounds a version-3 file's joint frames (and inertias) to six significant
    digits as it converts them; we read them as written. With 15-digit frames on the test
    model the two kinematics differ by 8.2e-7 m at most (measured); six digits of a frame
    angle near 1.7 rad are worth 5e-6 rad, 2.5e-6 m at half a metre."""
    case = "test_v3_full_precision"
    ref = reference[case]
    fk = ref["fk"]
    ours = _our_fk(humans[case], ref["poses"], list(fk["joints"]))
    worst = max(
        _max_error(ours["markers"], fk["markers"]),
        _max_error(ours["joints"], fk["joints"], "child"),
    )
    assert 1e-9 < worst < 3e-6
