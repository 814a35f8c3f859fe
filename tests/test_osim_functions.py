"""OpenSim Function types (roofing_pipeline.osim.functions) against OpenSim 4.6 itself.

OpenSim runs in a child process (tests/opensim_reference.py): its bundled libcasadi and the
casadi package cannot be loaded into one interpreter.
"""

from __future__ import annotations

import json
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from roofing_pipeline.errors import ModelError
from roofing_pipeline.osim.functions import (
    Composed,
    Multiplier,
    PiecewisePolynomial,
    compose,
    constant,
    find_function,
    linear,
    parse_function,
    split_multiplier,
)

# The shared OpenSim model, read in place (missing data fails the tests, never skips them).
MODEL = (
    Path(__file__).resolve().parents[2] / "shared/data/opensim/pose2sim/Model_Pose2Sim_simple.osim"
)
WHERE = "snippet.osim: joint test_joint rotation1"


def _numbers(values) -> str:
    return " " + " ".join(repr(float(v)) for v in values) + " "


def _grid(n: int, *, seed: int, start: float = -0.8, step: float = 0.35) -> np.ndarray:
    """Increasing knots, spacing jittered by +-30 % as in measured-data splines."""
    rng = np.random.default_rng(seed)
    return start + np.concatenate([[0.0], np.cumsum(step * rng.uniform(0.7, 1.3, n - 1))])


def _xy(tag: str, n: int, *, seed: int, extra: str = "") -> tuple[str, tuple[float, float]]:
    x = _grid(n, seed=seed)
    y = np.random.default_rng(seed + 100).normal(0.0, 0.5, n)
    xml = f'<{tag} name="function">{extra}<x>{_numbers(x)}</x><y>{_numbers(y)}</y></{tag}>'
    return xml, (float(x[0]), float(x[-1]))


def _gcv(half_order: int, n: int, seed: int) -> tuple[str, tuple[float, float]]:
    return _xy("GCVSpline", n, seed=seed, extra=f"<half_order>{half_order}</half_order>")


SPLINE_XML, SPLINE_RANGE = _xy("SimmSpline", 9, seed=1)
CASES = {
    "Constant": ('<Constant name="function"><value>0.37</value></Constant>', (-1.0, 1.0)),
    "LinearFunction": (
        '<LinearFunction name="function"><coefficients> -1.25 0.4</coefficients></LinearFunction>',
        (-1.0, 1.0),
    ),
    "PolynomialFunction": (
        '<PolynomialFunction name="function"><coefficients>0.3 -1.2 0.5 2.0</coefficients>'
        "</PolynomialFunction>",
        (-1.5, 2.0),
    ),
    "PiecewiseLinearFunction": _xy("PiecewiseLinearFunction", 7, seed=2),
    "SimmSpline": (SPLINE_XML, SPLINE_RANGE),
    "SimmSpline_2_points": _xy("SimmSpline", 2, seed=3),
    "SimmSpline_3_points": _xy("SimmSpline", 3, seed=4),
    "SimmSpline_4_points": _xy("SimmSpline", 4, seed=5),
    "NaturalCubicSpline": _xy("NaturalCubicSpline", 8, seed=6),
    "GCVSpline_degree1": _gcv(1, 9, seed=7),
    "GCVSpline_degree3": _gcv(2, 10, seed=8),
    "GCVSpline_degree3_minimum_points": _gcv(2, 4, seed=9),
    "GCVSpline_degree5": _gcv(3, 11, seed=10),
    "GCVSpline_degree7": _gcv(4, 8, seed=11),
    "MultiplierFunction": (
        '<MultiplierFunction name="function"><function>'
        + SPLINE_XML
        + "</function><scale>1.75</scale></MultiplierFunction>",
        SPLINE_RANGE,
    ),
    "MultiplierFunction_nested": (
        '<MultiplierFunction name="function"><function><MultiplierFunction name="function">'
        '<function><PolynomialFunction name="function"><coefficients>2 -1 0.5</coefficients>'
        "</PolynomialFunction></function><scale>-0.6</scale></MultiplierFunction></function>"
        "<scale>3</scale></MultiplierFunction>",
        (-1.0, 1.0),
    ),
}


REFERENCE_SCRIPT = Path(__file__).with_name("opensim_reference.py")


def _opensim(requests: list[dict], folder: Path) -> list[dict]:
    """OpenSim's class name, values and slopes for each request (see opensim_reference.py)."""
    requests_path, results_path = folder / "requests.json", folder / "results.json"
    requests_path.write_text(json.dumps(requests))
    command = [sys.executable, str(REFERENCE_SCRIPT), str(requests_path), str(results_path)]
    run = subprocess.run(command, check=False, capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    return json.loads(results_path.read_text())


def _ours(xml: str, where: str = WHERE):
    return parse_function(ET.fromstring(xml), where=where)


def _samples(lo: float, hi: float, *, seed: int) -> np.ndarray:
    """200 points inside [lo, hi] and 50 beyond each end (extrapolation)."""
    rng = np.random.default_rng(seed)
    span = hi - lo
    return np.concatenate(
        [
            rng.uniform(lo, hi, 200),
            rng.uniform(lo - span, lo, 50),
            rng.uniform(hi, hi + span, 50),
        ]
    )


def _case_points(case: str) -> np.ndarray:
    lo, hi = CASES[case][1]
    return _samples(lo, hi, seed=sum(map(ord, case)))


@pytest.fixture(scope="module")
def opensim_cases(tmp_path_factory: pytest.TempPathFactory) -> dict[str, dict]:
    names = sorted(CASES)
    requests = [{"xml": CASES[c][0], "x": _case_points(c).tolist()} for c in names]
    return dict(zip(names, _opensim(requests, tmp_path_factory.mktemp("opensim")), strict=True))


@pytest.mark.parametrize("case", sorted(CASES))
def test_matches_opensim_inside_and_outside_the_range(case: str, opensim_cases: dict) -> None:
    x = _case_points(case)
    reference = opensim_cases[case]
    ours = _ours(CASES[case][0])
    # Measured max |ours - OpenSim|: GCVSpline degree 7 value 3.2e-11, slope 3.9e-11, degree 5
    # 6.8e-13, degree 3 3.9e-14 (OpenSim's GCVSPL keeps a smoothing parameter of 1e-15 / el and
    # its banded solve loses digits at high degree); SimmSpline 3.6e-15; Multiplier 8.0e-15;
    # Constant, Linear, Polynomial, PiecewiseLinear exactly 0.
    np.testing.assert_allclose(ours.value(x), reference["value"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(ours.derivative(x), reference["slope"], rtol=0, atol=1e-9)


def test_natural_cubic_spline_is_read_as_simm_spline(opensim_cases: dict) -> None:
    """OpenSim 4 renames NaturalCubicSpline (never a natural spline) to SimmSpline on reading."""
    assert opensim_cases["NaturalCubicSpline"]["class"] == "SimmSpline"
    xml = CASES["NaturalCubicSpline"][0]
    as_simm = xml.replace("NaturalCubicSpline", "SimmSpline")
    assert _ours(xml).key() == _ours(as_simm).key()


def test_extrapolation_conventions() -> None:
    """SimmSpline: end slope; GCVSpline of half order m: degree m-1 polynomial."""
    beyond = np.array([-5.0, -3.0, 10.0, 12.0])
    simm = _ours(CASES["SimmSpline"][0])
    assert np.ptp(simm.derivative(beyond[:2])) == 0.0 and np.ptp(simm.derivative(beyond[2:])) == 0
    degree1 = _ours(CASES["GCVSpline_degree1"][0])
    assert np.all(degree1.derivative(beyond) == 0.0)
    degree3 = _ours(CASES["GCVSpline_degree3"][0])
    assert np.ptp(degree3.derivative(beyond[:2])) < 1e-15
    degree5 = _ours(CASES["GCVSpline_degree5"][0])
    slope = degree5.derivative(beyond[2:])
    assert abs(slope[1] - slope[0]) > 1e-6  # quadratic beyond the end: the slope moves


def _transform_axes(root: ET.Element):
    for joint in root.iter("CustomJoint"):
        for axis in joint.iter("TransformAxis"):
            yield joint.get("name"), axis


def test_shared_model_functions_match_opensim(tmp_path: Path) -> None:
    knee_angle = np.linspace(-0.5, 3.0, 351)  # the data cover 0 .. 2.0944 rad
    root = ET.parse(MODEL).getroot()
    ours, requests = [], []
    for joint_name, axis in _transform_axes(root):
        where = f"{MODEL.name}: joint {joint_name} {axis.get('name')}"
        element = find_function(axis, "function", where=where)
        ours.append((element.tag, parse_function(element, where=where)))
        requests.append(
            {
                "model": str(MODEL),
                "joint": joint_name,
                "axis": axis.get("name"),
                "x": knee_angle.tolist(),
            }
        )
    worst = 0.0
    for (tag, function), reference in zip(ours, _opensim(requests, tmp_path), strict=True):
        assert reference["class"] == tag
        worst = max(
            worst,
            np.abs(function.value(knee_angle) - reference["value"]).max(),
            np.abs(function.derivative(knee_angle) - reference["slope"]).max(),
        )
    # Measured: 5.6e-17 (walker-knee SimmSplines, one ulp); every other function is exact.
    assert worst < 1e-14
    tags = [tag for tag, _ in ours]
    assert tags.count("SimmSpline") == 8 and tags.count("MultiplierFunction") == 3


def _sx_pair(function):
    x = ca.SX.sym("x")
    expression = function.sx(x)
    return ca.Function("f", [x], [expression, ca.jacobian(expression, x)])


def _breakpoint_probes(function) -> np.ndarray:
    _, inner = split_multiplier(function)
    knots = np.array(inner.breakpoints if isinstance(inner, PiecewisePolynomial) else [0.0])
    offsets = np.array([0.0, -1e-12, 1e-12, -1e-7, 1e-7, -0.05, 0.05])
    return (knots[:, None] + offsets[None, :]).ravel()


@pytest.mark.parametrize("case", sorted(CASES))
def test_sx_equals_numpy_at_and_next_to_breakpoints(case: str) -> None:
    xml, (lo, hi) = CASES[case]
    ours = _ours(xml)
    x = np.concatenate([_breakpoint_probes(ours), _samples(lo, hi, seed=3)])
    pair = _sx_pair(ours)
    value = np.array([float(pair(v)[0]) for v in x])
    slope = np.array([float(pair(v)[1]) for v in x])
    # Measured max: value 7.1e-15 (nested scales multiplied in another order), slope 2.3e-13 on
    # |slope| up to 731 (GCVSpline degree 7): ca.jacobian differentiates the Horner form while
    # derivative() evaluates the derived polynomial, both correct to 3e-16 relative.
    np.testing.assert_allclose(value, ours.value(x), rtol=0, atol=1e-12)
    np.testing.assert_allclose(slope, ours.derivative(x), rtol=0, atol=1e-12)


def test_multiplier_nesting_and_split() -> None:
    nested = _ours(CASES["MultiplierFunction_nested"][0])
    assert isinstance(nested, Multiplier) and isinstance(nested.inner, Multiplier)
    scale, inner = split_multiplier(nested)
    assert scale == pytest.approx(-1.8, abs=1e-15)
    assert isinstance(inner, PiecewisePolynomial)
    x = np.linspace(-2.0, 2.0, 41)
    np.testing.assert_allclose(nested.value(x), -1.8 * (2 * x**2 - x + 0.5), rtol=0, atol=1e-14)
    np.testing.assert_allclose(nested.derivative(x), -1.8 * (4 * x - 1), rtol=0, atol=1e-14)
    spline = _ours(SPLINE_XML)
    assert split_multiplier(spline) == (1.0, spline)
    single = _ours(CASES["MultiplierFunction"][0])
    assert split_multiplier(single) == (1.75, spline)
    zero = Multiplier(0.0, spline)
    assert zero.is_constant() and not single.is_constant()


def test_compose_chain_rule() -> None:
    outer = _ours(SPLINE_XML)
    inner = Multiplier(0.8, _ours(CASES["PolynomialFunction"][0]))
    both = compose(outer, inner)
    assert isinstance(both, Composed)
    x = np.random.default_rng(11).uniform(-1.2, 1.2, 200)
    np.testing.assert_array_equal(both.value(x), outer.value(inner.value(x)))
    step = 1e-6
    central = (both.value(x + step) - both.value(x - step)) / (2 * step)
    # Measured max |chain rule - central difference|: 1.6e-9 (truncation + rounding at 1e-6).
    np.testing.assert_allclose(both.derivative(x), central, rtol=0, atol=5e-9)
    pair = _sx_pair(both)
    np.testing.assert_allclose([float(pair(v)[1]) for v in x], both.derivative(x), atol=1e-12)
    assert both.key() == compose(outer, inner).key()
    assert both.key() != compose(inner, outer).key()
    assert compose(constant(2.0), outer).is_constant() and not both.is_constant()


def test_convenience_constructors_and_keys() -> None:
    assert linear(2.0, -1.0).value(3.0) == 5.0 and linear(2.0, -1.0).derivative(3.0) == 2.0
    assert constant(0.5).is_constant() and not linear(1.0, 0.0).is_constant()
    assert (
        linear(0.0, 0.5).key()
        == constant(0.5).key()
        == _ours('<Constant name="function"><value>0.5</value></Constant>').key()
    )
    flat = _ours('<SimmSpline name="function"><x>0 1 2 3</x><y>0.5 0.5 0.5 0.5</y></SimmSpline>')
    assert flat.is_constant() and flat.key() == constant(0.5).key()
    assert hash(_ours(SPLINE_XML).key()) == hash(_ours(SPLINE_XML).key())
    shifted = ET.fromstring(SPLINE_XML)
    y = shifted.find("y").text.split()
    shifted.find("y").text = " ".join([*y[:3], repr(float(y[3]) + 1e-9), *y[4:]])
    assert parse_function(shifted, where=WHERE).key() != _ours(SPLINE_XML).key()
    defaults = _ours('<LinearFunction name="function"></LinearFunction>')
    assert defaults.key() == linear(1.0, 0.0).key()  # OpenSim's default coefficients "1 0"


V4_AXIS = (
    '<TransformAxis name="rotation2"><coordinates>knee_angle_r</coordinates><axis>0 0 1</axis>'
    "{function}</TransformAxis>"
)
V3_AXIS = (
    '<TransformAxis name="rotation2"><function>{function}</function>'
    "<coordinates>knee_angle_r</coordinates><axis>0 0 1</axis></TransformAxis>"
)


@pytest.mark.parametrize(
    "case", ["SimmSpline", "LinearFunction", "Constant", "GCVSpline_degree5", "MultiplierFunction"]
)
def test_v3_and_v4_layouts_give_the_same_function(case: str) -> None:
    v4_function = CASES[case][0]
    v3_function = v4_function.replace(' name="function"', ' name=""')
    v4 = ET.fromstring(V4_AXIS.format(function=v4_function))
    v3 = ET.fromstring(V3_AXIS.format(function=v3_function))
    from_v4 = parse_function(find_function(v4, "function", where=WHERE), where=WHERE)
    from_v3 = parse_function(find_function(v3, "function", where=WHERE), where=WHERE)
    assert from_v3.key() == from_v4.key()
    assert from_v4.key() != constant(12345.0).key()


def test_coupler_layouts_and_absent_property() -> None:
    body = SPLINE_XML.replace(' name="function"', "")
    v4 = ET.fromstring(
        '<CoordinateCouplerConstraint name="c">'
        + SPLINE_XML.replace('name="function"', 'name="coupled_coordinates_function"')
        + "</CoordinateCouplerConstraint>"
    )
    v3 = ET.fromstring(
        '<CoordinateCouplerConstraint name="c"><coupled_coordinates_function>'
        + body
        + "</coupled_coordinates_function></CoordinateCouplerConstraint>"
    )
    found = [find_function(e, "coupled_coordinates_function", where=WHERE) for e in (v4, v3)]
    assert [parse_function(f, where=WHERE).key() for f in found] == [_ours(SPLINE_XML).key()] * 2
    assert find_function(v4, "function", where=WHERE) is None
    assert (
        find_function(
            ET.fromstring("<TransformAxis><function/></TransformAxis>"), "function", where=WHERE
        )
        is None
    )
    two = ET.fromstring("<T><function><Constant/><Constant/></function></T>")
    with pytest.raises(ModelError, match="several functions"):
        find_function(two, "function", where=WHERE)


BAD = [  # (case, element type the message must name, element)
    (
        "PiecewiseConstantFunction",
        "PiecewiseConstantFunction",
        "<PiecewiseConstantFunction><x>0 1</x><y>0 1</y></PiecewiseConstantFunction>",
    ),
    (
        "StepFunction",
        "StepFunction",
        "<StepFunction><transition_start_time>0</transition_start_time></StepFunction>",
    ),
    ("Sine", "Sine", "<Sine><amplitude>1</amplitude></Sine>"),
    (
        "MultivariatePolynomial",
        "MultivariatePolynomialFunction",
        "<MultivariatePolynomialFunction/>",
    ),
    (
        "ExpressionBased",
        "ExpressionBasedFunction",
        "<ExpressionBasedFunction><expression>x</expression></ExpressionBasedFunction>",
    ),
    ("x_y_lengths", "SimmSpline", "<SimmSpline><x>0 1 2</x><y>0 1</y></SimmSpline>"),
    ("not_a_number", "SimmSpline", "<SimmSpline><x>0 one 2</x><y>0 1 2</y></SimmSpline>"),
    ("one_point", "SimmSpline", "<SimmSpline><x>0</x><y>1</y></SimmSpline>"),
    ("repeated_x", "SimmSpline", "<SimmSpline><x>0 1 1 2</x><y>0 1 2 3</y></SimmSpline>"),
    ("decreasing_x", "SimmSpline", "<SimmSpline><x>0 2 1</x><y>0 1 2</y></SimmSpline>"),
    ("nan", "SimmSpline", "<SimmSpline><x>0 nan 2</x><y>0 1 2</y></SimmSpline>"),
    ("no_data", "SimmSpline", "<SimmSpline/>"),
    (
        "linear_one_point",
        "PiecewiseLinearFunction",
        "<PiecewiseLinearFunction><x>0</x><y>1</y></PiecewiseLinearFunction>",
    ),
    (
        "natural_lengths",
        "NaturalCubicSpline",
        "<NaturalCubicSpline><x>0 1</x><y>0 1 2</y></NaturalCubicSpline>",
    ),
    (
        "gcv_too_few",
        "GCVSpline",
        "<GCVSpline><half_order>2</half_order><x>0 1 2</x><y>0 1 2</y></GCVSpline>",
    ),
    ("gcv_no_half_order", "GCVSpline", "<GCVSpline><x>0 1 2 3</x><y>0 1 2 3</y></GCVSpline>"),
    (
        "gcv_fractional_order",
        "GCVSpline",
        "<GCVSpline><half_order>1.5</half_order><x>0 1 2</x><y>0 1 2</y></GCVSpline>",
    ),
    (
        "gcv_smoothing",
        "GCVSpline",
        "<GCVSpline><half_order>1</half_order><error_variance>0.1</error_variance>"
        "<x>0 1 2</x><y>0 1 2</y></GCVSpline>",
    ),
    (
        "linear_3_coefficients",
        "LinearFunction",
        "<LinearFunction><coefficients>1 2 3</coefficients></LinearFunction>",
    ),
    (
        "polynomial_empty",
        "PolynomialFunction",
        "<PolynomialFunction><coefficients> </coefficients></PolynomialFunction>",
    ),
    ("constant_word", "Constant", "<Constant><value>abc</value></Constant>"),
    ("constant_two", "Constant", "<Constant><value>1 2</value></Constant>"),
    (
        "multiplier_empty",
        "MultiplierFunction",
        "<MultiplierFunction><function/><scale>2</scale></MultiplierFunction>",
    ),
    (
        "multiplier_scale",
        "MultiplierFunction",
        "<MultiplierFunction><scale>x</scale></MultiplierFunction>",
    ),
    (
        "multiplier_unsupported_inner",
        "StepFunction",
        "<MultiplierFunction><function><StepFunction/></function></MultiplierFunction>",
    ),
]


@pytest.mark.parametrize(("case", "tag", "xml"), BAD, ids=[case for case, _, _ in BAD])
def test_malformed_or_unsupported_is_one_line_model_error(case: str, tag: str, xml: str) -> None:
    with pytest.raises(ModelError) as error:
        _ours(xml)
    message = str(error.value)
    assert "\n" not in message
    assert WHERE in message and tag in message


def test_module_imports_without_casadi() -> None:
    code = (
        "import sys, roofing_pipeline.osim.functions; sys.exit(1 if 'casadi' in sys.modules else 0)"
    )
    assert subprocess.run([sys.executable, "-c", code], check=False).returncode == 0
