"""Segment scale factors from marker-pair distances, as OpenSim's Scale Tool measures them.

For each measurement, s = mean over its pairs of d_experimental / d_virtual, where
d_experimental is the pair's distance averaged over the static frames where both markers are
present (NaN-aware) and d_virtual the same pair's distance on the generic model in its standing
pose. A segment without a usable measurement takes its marker set fallback's factor, or, with no
fallback, the mean of all measured factors; every such decision is recorded, never silent.

A pair can span two segments (ASIS on the pelvis, knee on the thigh), so its model distance
depends on both factors. OpenSim takes the ratio on the generic model once, and so does the
default here. With `iterations` > 0 the ratio is iterated to a fixed point, d_virtual measured
on the model scaled by the current factors (s <- s * d_experimental / d_virtual(s)), so that no
segment inherits another's factor: exact when the subject really is the model scaled segment
by segment (synthetic subjects; one-shot ratios are 1-2 % off there), but on real subjects a
pelvis whose width and depth disagree (pycgm: 1.42 vs 1.17) then drags the thigh factor with
it (standing height 1597 mm against 1654 mm one-shot, 1679 mm recorded). Pairs within one
segment give the same factor either way.
"""

from __future__ import annotations

import dataclasses
import warnings
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from roofing_pipeline.errors import MarkerError
from roofing_pipeline.markers.trajectories import MarkerTrajectories
from roofing_pipeline.model.human import HumanModel
from roofing_pipeline.model.markerset import MarkerSet


@dataclass(frozen=True)
class PairMeasurement:
    """One marker pair of one measurement: distances in metres, frames where both were seen."""

    measurement: str
    segment: str
    marker_a: str
    marker_b: str
    experimental_m: float
    virtual_m: float
    frames_used: int

    @property
    def ratio(self) -> float:
        return self.experimental_m / self.virtual_m


@dataclass(frozen=True)
class ScaleFactors:
    """Factor per segment (dimensionless) and how each was obtained.

    sources: segment -> "measured", "manual", "fallback:<segment>" or "mean_of_measured".
    missing_pairs: (measurement, marker_a, marker_b) pairs seen in no static frame.
    """

    factors: dict[str, float]
    sources: dict[str, str]
    pairs: tuple[PairMeasurement, ...]
    missing_pairs: tuple[tuple[str, str, str], ...]


def model_marker_positions(human: HumanModel, markerset: MarkerSet, q: np.ndarray) -> dict:
    """Lab positions (m) of every marker of the set on the model at configuration q."""
    data = human.model.createData()
    pin.framesForwardKinematics(human.model, data, q)
    return {
        m.name: data.oMf[human.body_frame_id(m.body)].act(np.asarray(m.offset_m, float))
        for m in markerset.markers
    }


def experimental_distance(static: MarkerTrajectories, a: str, b: str) -> tuple[float, int]:
    """Mean distance (m) between markers a and b over the frames that see both, and how many
    frames those are (nan, 0 when none does)."""
    if a not in static.labels or b not in static.labels:
        return float("nan"), 0
    d = np.linalg.norm(static.marker(a) - static.marker(b), axis=1)
    ok = np.isfinite(d)
    return (float(d[ok].mean()) if ok.any() else float("nan")), int(ok.sum())


def _pair_segments(markerset: MarkerSet, human: HumanModel, segments, a, b, pooled: bool):
    if pooled or len(segments) == 1:
        return segments
    seg_of = human.definition.segment_of_body
    own = {seg_of(markerset.marker(a).body), seg_of(markerset.marker(b).body)}
    return tuple(s for s in segments if s in own) or segments


def measurement_pairs(static: MarkerTrajectories, measurement, virtual: dict):
    """The marker pairs of one scale measurement, experimental against virtual distance:
    (PairMeasurement per pair seen in the static, segment = the measurement's name;
    (measurement, a, b) per pair never seen together). virtual: marker -> model position (m)."""
    found, missing = [], []
    for a, b in measurement.pairs:
        d_exp, n = experimental_distance(static, a, b)
        if n == 0:
            missing.append((measurement.name, a, b))
            continue
        d_virt = float(np.linalg.norm(virtual[a] - virtual[b]))
        found.append(PairMeasurement(measurement.name, measurement.name, a, b, d_exp, d_virt, n))
    return found, missing


def _measured_pairs(static, human, markerset, *, pooled: bool, virtual: dict):
    pairs, missing = [], []
    for meas in markerset.measurements:
        found, lost = measurement_pairs(static, meas, virtual)
        missing += lost
        for pair in found:
            a, b = pair.marker_a, pair.marker_b
            for seg in _pair_segments(markerset, human, meas.segments, a, b, pooled):
                pairs.append(dataclasses.replace(pair, segment=seg))
    return pairs, missing


def _scaled_virtual(human: HumanModel, markerset: MarkerSet, factors: dict[str, float]) -> dict:
    from roofing_pipeline.model.apply_scale import scale_markerset, scale_urdf
    from roofing_pipeline.model.build import build_human_model

    definition = human.definition
    xml = scale_urdf(human.urdf_path, definition, factors)
    scaled = build_human_model(definition, urdf_path=human.urdf_path, urdf_xml=xml)
    return model_marker_positions(
        scaled, scale_markerset(markerset, definition, factors), scaled.neutral_q()
    )


def measure_scale_factors(
    static: MarkerTrajectories,
    human: HumanModel,
    markerset: MarkerSet,
    *,
    pooled: bool = True,
    manual: dict[str, float] | None = None,
    iterations: int = 0,
) -> ScaleFactors:
    """Scale factors of every model segment from a static trial (markers in metres).

    human: the generic model. pooled: one factor for left and right (OpenSim's Hamner setup)
        or, False, one per side from the pairs whose markers lie on that side's segment.
    manual: segment -> factor, overriding what was measured.
    iterations: fixed-point refinements of cross-segment pairs (0 = OpenSim's single ratio).
    The reported pairs carry d_virtual on the generic model.
    """
    virtual = model_marker_positions(human, markerset, human.neutral_q())
    pairs, missing = _measured_pairs(static, human, markerset, pooled=pooled, virtual=virtual)
    factors, sources = {}, {}
    for seg in human.definition.segments:
        ratios = [p.ratio for p in pairs if p.segment == seg]
        if ratios:
            factors[seg], sources[seg] = float(np.mean(ratios)), "measured"
    if not factors and not manual:
        raise MarkerError(
            f"{static.metadata.source_file}: no scale measurement pair of marker set "
            f"{markerset.name!r} is present in the static trial"
        )
    _apply_fallbacks(factors, sources, human, markerset)
    _apply_manual(factors, sources, human, manual)
    for _ in range(iterations):
        scaled = _scaled_virtual(human, markerset, factors)
        refined, _ = _measured_pairs(static, human, markerset, pooled=pooled, virtual=scaled)
        for seg in [k for k, v in sources.items() if v == "measured"]:
            factors[seg] *= float(np.mean([p.ratio for p in refined if p.segment == seg]))
        _apply_fallbacks(factors, sources, human, markerset, refresh=True)
    return ScaleFactors(factors, sources, tuple(pairs), tuple(missing))


def _apply_manual(factors, sources, human: HumanModel, manual) -> None:
    for seg, value in (manual or {}).items():
        if seg not in human.definition.segments:
            raise MarkerError(f"manual scale factor for unknown segment {seg!r}")
        factors[seg], sources[seg] = float(value), "manual"


def _apply_fallbacks(factors, sources, human, markerset, *, refresh: bool = False) -> None:
    """Fill segments without a measurement; with refresh, recompute those already filled."""
    measured = [v for k, v in factors.items() if sources[k] == "measured"]
    mean = float(np.mean(measured)) if measured else 1.0
    for seg in human.definition.segments:
        if seg in factors and not (refresh and sources[seg].startswith(("fallback", "mean"))):
            continue
        chain, fallback = [seg], markerset.fallbacks.get(seg)
        while fallback is not None and fallback not in factors and fallback not in chain:
            chain.append(fallback)
            fallback = markerset.fallbacks.get(fallback)
        if fallback is not None and fallback in factors:
            factors[seg], sources[seg] = factors[fallback], f"fallback:{fallback}"
        elif refresh:
            factors[seg] = mean
        else:
            factors[seg], sources[seg] = mean, "mean_of_measured"
            warnings.warn(
                f"segment {seg} has no usable measurement nor fallback: it takes the mean "
                f"measured factor {mean:.3f}",
                stacklevel=2,
            )
