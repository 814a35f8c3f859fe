"""A small OpenSim test model, written in the version-4 and the version-3 layout.

A humanoid tree (import-osim finds the 14 keypoint joints by name) that uses every joint type
the importer supports (CustomJoint, PinJoint, UniversalJoint, BallJoint, GimbalJoint,
PlanarJoint, WeldJoint, SliderJoint, a FreeJoint below the root) and every function type
(Constant, LinearFunction, PolynomialFunction, PiecewiseLinearFunction, SimmSpline,
NaturalCubicSpline, GCVSpline, MultiplierFunction); a CoordinateCouplerConstraint whose
dependent coordinate drives an axis, a disabled coupler, a locked coordinate, a coordinate
OpenSim calls Coupled; offset frames with rotations and translations on both sides of the
joints; markers on most bodies, two of them (version 4) on offset frames: a chain of body
frames, and a joint's frame whose name four joints share. One description renders both
layouts (tests/osim_xml.py), so the two files describe the same model.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from osim_xml import (
    V3,
    V4,
    Axis,
    Body,
    BodyFrame,
    Coord,
    Coupler,
    Joint,
    Marker,
    ModelSpec,
    Offset,
    constant,
    linear,
    model_xml,
    multiplier,
    points,
    polynomial,
)

__all__ = ["MODEL", "V3", "V4", "osim_text", "write_model"]


def _inertia(seed: int, mass: float) -> tuple[float, ...]:
    """A physical inertia about the mass centre (triangle inequality holds), products too.

    Six significant digits: OpenSim 4.6 rounds a version-3 file's inertias (and joint frames)
    to that many, so both layouts hold the same numbers."""
    rng = np.random.default_rng(seed)
    a, b, c = mass * rng.uniform(0.002, 0.02, 3)
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    inertia = Q @ np.diag([b + c, a + c, a + b]) @ Q.T
    values = (*np.diag(inertia), inertia[0, 1], inertia[0, 2], inertia[1, 2])
    return tuple(float(f"{v:.6g}") for v in values)


ID = linear(1.0, 0.0)
_X, _Y, _Z = (1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)
_AXES = ("rotation1", "rotation2", "rotation3", "translation1", "translation2", "translation3")
O = Offset  # keeps the tables below one joint frame per line


def _spatial(*axes: tuple) -> tuple[Axis, ...]:
    """TransformAxes from (axis, coordinate, function) triples in rotation1.. order."""
    return tuple(Axis(n, *a) for n, a in zip(_AXES, axes, strict=False))


def _t(*names: str, limits: tuple[float, float] = (-0.02, 0.02)) -> tuple[Coord, ...]:
    """Translational coordinates (range `limits`, m)."""
    return tuple(Coord(n, limits, motion="translational") for n in names)


# fmt: off
BODIES = tuple(
    Body(name, mass, com, _inertia(seed, mass))
    for seed, (name, mass, com) in enumerate((
        ("pelvis", 10.5, (-0.07, 0.01, 0.002)), ("sacrum", 0.8, (0.01, 0.02, 0.0)),
        ("femur_r", 9.1, (0.003, -0.17, 0.001)), ("tibia_r", 3.7, (-0.002, -0.19, 0.004)),
        ("talus_r", 0.1, (0.0, 0.0, 0.0)), ("calcn_r", 1.2, (0.1, 0.03, -0.002)),
        ("toes_r", 0.2, (0.035, 0.006, -0.017)), ("femur_l", 9.1, (0.003, -0.17, -0.001)),
        ("tibia_l", 3.7, (-0.002, -0.19, -0.004)), ("calcn_l", 1.2, (0.1, 0.03, 0.002)),
        ("torso", 22.5, (-0.03, 0.32, 0.001)), ("humerus_r", 2.0, (0.001, -0.16, 0.002)),
        ("ulna_r", 0.6, (0.0, -0.12, 0.001)), ("hand_r", 0.45, (0.0, -0.07, 0.0)),
        ("humerus_l", 2.0, (0.001, -0.16, -0.002)), ("ulna_l", 0.6, (0.0, -0.12, -0.001)),
        ("hand_l", 0.45, (0.0, -0.07, 0.0)),
    ), start=1)
)

JOINTS = (
    # The free root: six identity axes; the coordinates listed in another order than the axes.
    Joint("ground_pelvis", "CustomJoint", "ground", "pelvis",
          O((0.05, 0.02, -0.03), (0.02, -0.04, 0.03)), O((0.01, -0.02, 0.015), (-0.05, 0.1, 0.02)),
          (Coord("pelvis_tx", (-3.0, 3.0), 0.1, clamped=False, motion="translational"),
           Coord("pelvis_tilt", (-np.pi / 2, np.pi / 2), 0.05),
           Coord("pelvis_ty", (-1.0, 2.0), 0.95, clamped=False, motion="translational"),
           Coord("pelvis_list", (-1.2, 1.2)),
           Coord("pelvis_tz", (-3.0, 3.0), clamped=False, motion="translational"),
           Coord("pelvis_rotation", (-3.0, 3.0), -0.2)),
          _spatial((_Z, "pelvis_tilt", ID), (_X, "pelvis_list", ID), (_Y, "pelvis_rotation", ID),
                   (_X, "pelvis_tx", ID), (_Y, "pelvis_ty", ID), (_Z, "pelvis_tz", ID))),
    Joint("sacrum_weld", "WeldJoint", "pelvis", "sacrum",
          O((-0.1, 0.03, 0.0), (0.1, 0.2, -0.1)), O((0.01, 0.0, 0.02), (0.0, 0.3, 0.0))),
    # Three rotations (the second about an oblique, non-unit axis), three translations (the
    # last oblique), functions of the coordinates; hip_rotation_r moves only through a
    # multiplier (OpenSim: Coupled). The version-3 file calls hip_flexion_r translational.
    Joint("hip_r", "CustomJoint", "pelvis", "femur_r",
          O((-0.056, -0.078, 0.077), (0.05, -0.1, 0.02)), O((0.002, 0.17, -0.003), (0, 0, 0.15)),
          (Coord("hip_flexion_r", (-0.8, 1.6), motion="translational"),
           Coord("hip_adduction_r", (-0.6, 0.5), clamped=False),
           Coord("hip_rotation_r", (-0.7, 0.7), 0.1, motion="coupled")),
          _spatial((_Z, "hip_flexion_r", ID), ((0.3, -0.2, 0.9), "hip_adduction_r", ID),
                   ((0.1, 1.0, -0.2), "hip_rotation_r", multiplier(0.85, linear(1.1, 0.02))),
                   (_X, "hip_flexion_r", points("SimmSpline", (-0.8, -0.2, 0.4, 1.0, 1.6),
                                                (0.004, -0.002, 0.001, 0.006, -0.003))),
                   (_Y, None, constant(0.012)),
                   ((0.0, 0.6, 0.8), "hip_adduction_r", polynomial(0.03, -0.02, 0.01, 0.004)))),
    # A negative identity, a constant rotation, splines of knee_angle_r, and a translation
    # along the dependent coordinate knee_beta_r (COUPLERS).
    Joint("knee_r", "CustomJoint", "femur_r", "tibia_r",
          O((-0.005, -0.40, -0.003), (0.0, 0.05, -0.03)), O((0.0, 0.01, 0.002), (0.02, 0.0, 0.04)),
          (Coord("knee_angle_r", (0.0, 2.2), 0.2),
           Coord("knee_beta_r", (-1.0, 1.0), clamped=False, motion="translational")),
          _spatial((_Z, "knee_angle_r", linear(-1.0, 0.0)), (_X, None, constant(0.05)),
                   (_Y, "knee_angle_r", points("GCVSpline", (0.0, 0.35, 0.8, 1.3, 1.7, 2.0, 2.2),
                                               (0.0, 0.03, 0.08, 0.1, 0.07, 0.04, 0.02),
                                               ("half_order", "3"), ("error_variance", "0"))),
                   (_X, "knee_angle_r", points("NaturalCubicSpline", (0.0, 0.5, 1.1, 1.6, 2.2),
                                               (0.0, -0.003, -0.006, -0.004, 0.002))),
                   (_Y, "knee_angle_r", points("PiecewiseLinearFunction", (0.0, 0.7, 1.5, 2.2),
                                               (0.0, 0.004, 0.002, -0.003))),
                   (_Z, "knee_beta_r", ID))),
    Joint("ankle_r", "PinJoint", "tibia_r", "talus_r",
          None, O((0.01, 0.02, 0.0), (0.1, 0.0, 0.2)), (Coord("ankle_angle_r", (-0.7, 0.5)),)),
    Joint("subtalar_r", "UniversalJoint", "talus_r", "calcn_r",
          O((-0.05, -0.04, 0.008), (-1.7, 0.4, 1.6)), None,
          (Coord("subtalar_x_r", (-0.4, 0.4)), Coord("subtalar_y_r", (-0.3, 0.3)))),
    Joint("mtp_r", "SliderJoint", "calcn_r", "toes_r",
          O((0.18, -0.002, 0.001), (0.0, -0.3, 0.0)), O((0.0, 0.0, -0.01), (0.1, 0.0, 0.0)),
          (Coord("toe_slide_r", (-0.02, 0.03), 0.005, motion="translational"),)),
    Joint("hip_l", "BallJoint", "pelvis", "femur_l",
          O((-0.056, -0.078, -0.077), (-0.05, 0.1, 0.02)), O((0.0, 0.17, 0.0), (0.0, 0.0, -0.1)),
          (Coord("hip_x_l", (-0.8, 0.8)), Coord("hip_y_l", (-0.8, 0.8)),
           Coord("hip_z_l", (-0.8, 0.8), 0.3))),
    Joint("knee_l", "FreeJoint", "femur_l", "tibia_l",
          O((-0.005, -0.40, 0.003), (0.0, -0.05, 0.03)), O((0.0, 0.01, -0.002), (-0.02, 0.0, 0.04)),
          (Coord("knee_rx_l", (-0.3, 0.3)), Coord("knee_ry_l", (-0.3, 0.3)),
           Coord("knee_rz_l", (-2.0, 0.2)), *_t("knee_tx_l", "knee_ty_l", "knee_tz_l"))),
    Joint("ankle_l", "PinJoint", "tibia_l", "calcn_l",
          O((0.0, -0.43, 0.0), (0.0, 0.0, 0.1)), O((-0.04, 0.03, 0.0), (0.2, -0.1, 0.0)),
          (Coord("ankle_angle_l", (-0.7, 0.5), 0.2, locked=True),)),
    # No translation3 axis at all; lumbar_bending also moves translation1 by a polynomial.
    Joint("back", "CustomJoint", "pelvis", "torso",
          O((-0.1, 0.08, 0.0), (0.0, 0.0, -0.05)), O((0.0, -0.02, 0.0), (0.0, 0.04, 0.0)),
          (Coord("lumbar_extension", (-1.0, 0.5)), Coord("lumbar_bending", (-0.6, 0.6)),
           Coord("lumbar_rotation", (-0.6, 0.6))),
          _spatial((_Z, "lumbar_extension", ID), (_X, "lumbar_bending", ID),
                   (_Y, "lumbar_rotation", ID),
                   (_X, "lumbar_bending", polynomial(0.01, 0.02, -0.005)),
                   (_Y, None, constant(0.02)))),
    Joint("acromial_r", "GimbalJoint", "torso", "humerus_r",
          O((0.003, 0.37, 0.17), (0.1, -0.05, 0.0)), None,
          (Coord("arm_x_r", (-1.0, 1.0)), Coord("arm_y_r", (-1.0, 1.0)),
           Coord("arm_z_r", (-1.0, 1.0)))),
    Joint("elbow_r", "PinJoint", "humerus_r", "ulna_r",
          O((0.013, -0.286, -0.009), (-0.02, 0.3, 0.1)), O((0.0, 0.0, 0.0), (0.0, 0.3, 0.0)),
          (Coord("elbow_flex_r", (0.0, 2.4), 0.01),)),
    Joint("radius_hand_r", "UniversalJoint", "ulna_r", "hand_r",
          O((-0.009, -0.235, 0.013), (0.0, 0.0, 0.2)), O((0.0, 0.01, 0.0), (0.0, 0.0, -0.1)),
          (Coord("wrist_flex_r", (-1.2, 1.2)), Coord("wrist_dev_r", (-0.4, 0.6)))),
    # Slope -1 with an intercept, a third rotation axis without a function, no translations.
    Joint("acromial_l", "CustomJoint", "torso", "humerus_l",
          O((0.003, 0.37, -0.17), (-0.1, 0.05, 0.0)), O((0.0, 0.01, 0.0), (0.05, 0.0, 0.0)),
          (Coord("arm_flex_l", (-1.5, 1.5)), Coord("arm_add_l", (-2.0, 1.0), -0.3)),
          _spatial((_Z, "arm_flex_l", ID), (_X, "arm_add_l", linear(-1.0, 0.1)), (_Y, None, None))),
    Joint("elbow_l", "PlanarJoint", "humerus_l", "ulna_l",
          O((0.013, -0.286, 0.009), (0.02, -0.3, 0.1)), O((0.0, 0.005, 0.0), (0.0, 0.0, 0.1)),
          (Coord("elbow_rz_l", (0.0, 2.4)), *_t("elbow_tx_l", "elbow_ty_l", limits=(-0.01, 0.01)))),
    Joint("radius_hand_l", "WeldJoint", "ulna_l", "hand_l",
          O((-0.009, -0.235, -0.013), (0.1, 0.2, 0.3)), O((0.0, 0.02, 0.0), (0.0, -0.2, 0.0))),
)

COUPLERS = (
    Coupler("knee_r_beta", "knee_beta_r", "knee_angle_r",
            points("SimmSpline", (0.0, 0.6, 1.2, 1.8, 2.2), (0.0, 0.01, 0.025, 0.02, 0.03)),
            scale_factor=0.5),
    # Not enforced: subtalar_y_r stays free, as in OpenSim.
    Coupler("subtalar_off", "subtalar_y_r", "subtalar_x_r", linear(0.5, 0.0), enforced=False),
)

BODY_FRAMES = (
    BodyFrame("femur_r_knee", "femur_r", "femur_r", O((0.0, -0.38, 0.0), (0.0, 0.2, 0.1)), True),
    BodyFrame("femur_r_marker", "femur_r", "femur_r_knee", O((0.03, 0.0, 0.02), (0.3, 0.0, -0.2))),
)

MARKERS = (
    Marker("R_ASIS", "pelvis", (0.03, 0.01, 0.13), fixed=True),
    Marker("L_ASIS", "pelvis", (0.03, 0.01, -0.13), fixed=True),
    Marker("PSIS", "pelvis", (-0.15, 0.03, 0.0)),
    Marker("L_HJC", "pelvis", (0.01, 0.02, 0.03), frame="/jointset/hip_l/pelvis_offset"),
    Marker("SACR", "sacrum", (-0.02, 0.01, 0.0)),
    Marker("R_THI", "femur_r", (0.01, -0.2, 0.06)),
    Marker("R_KNE", "femur_r", (0.01, 0.02, 0.03), frame="/bodyset/femur_r/femur_r_marker"),
    Marker("R_TIB", "tibia_r", (0.0, -0.2, 0.05)), Marker("R_TAL", "talus_r", (0.0, 0.0, 0.04)),
    Marker("R_HEE", "calcn_r", (-0.01, 0.02, 0.0), fixed=True),
    Marker("R_TOE", "toes_r", (0.05, 0.0, 0.0)), Marker("L_THI", "femur_l", (0.01, -0.2, -0.06)),
    Marker("L_TIB", "tibia_l", (0.0, -0.2, -0.05)), Marker("L_HEE", "calcn_l", (-0.01, 0.02, 0.0)),
    Marker("C7", "torso", (-0.07, 0.45, 0.0)), Marker("CLAV", "torso", (0.03, 0.4, 0.0)),
    Marker("R_UPA", "humerus_r", (0.0, -0.15, 0.04)),
    Marker("R_FRA", "ulna_r", (0.01, -0.12, 0.03)), Marker("R_FIN", "hand_r", (0.0, -0.08, 0.0)),
    Marker("L_UPA", "humerus_l", (0.0, -0.15, -0.04)),
    Marker("L_FRA", "ulna_l", (0.01, -0.12, -0.03)), Marker("L_FIN", "hand_l", (0.0, -0.08, 0.0)),
)
# fmt: on


MODEL = ModelSpec(BODIES, JOINTS, COUPLERS, BODY_FRAMES, MARKERS)


def osim_text(version: int) -> str:
    """The test model as .osim text (layout `version`: V4 or V3)."""
    return model_xml(MODEL, version, name="roofing_test_model")


def write_model(folder: Path, version: int, *, text: str | None = None) -> Path:
    """Write the test model (layout `version`, or `text`) as folder/test_v{3|4}.osim."""
    path = Path(folder) / f"test_v{version // 10000}.osim"
    path.write_text(osim_text(version) if text is None else text, encoding="utf-8")
    return path
