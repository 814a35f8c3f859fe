"""check-kinematicnet's view figures: the written boxes and cameras, projected as the reader.

Per subject and camera: visible views, the fraction of their keypoints whose pinhole
projection (K [R | t], mm, as the reader's Camera) lies inside the box, and the shift the
written dist would make (the reader ignores it). Errors: too few keypoints inside, distortion
above the limit; warnings: sub-limit distortion above 0.5 px.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from roofing_pipeline.cameras.triangulation import projection_matrix
from roofing_pipeline.config.export import KinematicNetCheckSettings
from roofing_pipeline.dataset.kinematicnet_views import distortion_shift_px, image_distortion_px

_WARN_DISTORTION_PX = 0.5


def _pixels(camera: np.void, keypoints_mm: np.ndarray) -> np.ndarray:
    """(N, K, 2) pinhole pixels of (N, K, 3) mm points, as the reader projects them."""
    P = projection_matrix(camera["K"], camera["R"], camera["t"])
    x = np.concatenate([keypoints_mm, np.ones((*keypoints_mm.shape[:-1], 1))], -1) @ P.T
    with np.errstate(divide="ignore", invalid="ignore"):
        return x[..., :2] / x[..., 2:]


def _inside(boxes: np.ndarray, pixels: np.ndarray) -> np.ndarray:
    """(N, K) keypoints inside their (N, 4) TLBR box (bottom/right exclusive, centre pixels)."""
    top, left, bottom, right = (boxes[:, i, None].astype(float) for i in range(4))
    u, v = pixels[..., 0], pixels[..., 1]
    return (u >= left - 0.5) & (u <= right - 0.5) & (v >= top - 0.5) & (v <= bottom - 0.5)


@dataclass(frozen=True)
class ViewFigures:
    """One subject and camera: visible views, fraction of their keypoints inside the boxes,
    largest shift (px) the written dist makes at a keypoint and at the image edge (NaN if
    the image size is not recorded)."""

    n_views: int
    inside_fraction: float
    keypoint_shift_px: float
    edge_shift_px: float


def view_figures(labels: dict) -> dict[tuple[str, str], ViewFigures]:
    """{(subject, camera): ViewFigures} of an annotations dict, projected as the reader."""
    table, cams = labels["table"], labels["cameras"]
    sizes = labels.get("conversion", {}).get("image_size_px")
    out = {}
    for s, subject in enumerate(labels["subject_names"]):
        rows = table[table["subject_idx"] == s]
        for c, camera in enumerate(labels["camera_names"]):
            boxes = rows["bbox_by_camera_tlbr"][:, c]
            seen = boxes.any(axis=1)
            if not seen.any():
                continue
            K, dist = cams[s, c]["K"], cams[s, c]["dist"].astype(float)
            pixels = _pixels(cams[s, c], rows["keypoints"][seen].astype(float))
            edge = np.nan if sizes is None else image_distortion_px(K, dist, tuple(sizes[s, c]))
            out[subject, camera] = ViewFigures(
                n_views=int(seen.sum()),
                inside_fraction=float(_inside(boxes[seen], pixels).mean()),
                keypoint_shift_px=float(distortion_shift_px(K, dist, pixels.reshape(-1, 2)).max()),
                edge_shift_px=float(edge),
            )
    return out


def judge_views(figures, settings: KinematicNetCheckSettings, errors, warnings) -> list[str]:
    """Report lines of view_figures; appends its errors and warnings."""
    lines = ["per subject and camera (pinhole projection, as the reader):"]
    for (subject, camera), f in figures.items():
        edge = "" if np.isnan(f.edge_shift_px) else f", {f.edge_shift_px:.1f} px at the image edge"
        lines.append(
            f"  {subject} {camera}: {f.n_views} views, keypoints inside boxes "
            f"{100 * f.inside_fraction:.2f} %, distortion left {f.keypoint_shift_px:.2f} px at "
            f"the keypoints{edge}"
        )
        if f.inside_fraction < settings.min_inside_fraction:
            errors.append(
                f"{subject} {camera}: only {100 * f.inside_fraction:.2f} % of keypoints inside "
                f"their boxes (limit {100 * settings.min_inside_fraction:.2f} %)"
            )
        bent = f"{subject} {camera}: the images keep lens distortion of up to "
        bent += f"{f.keypoint_shift_px:.1f} px at the keypoints"
        if f.keypoint_shift_px > settings.max_distortion_px:
            errors.append(
                f"{bent} (limit {settings.max_distortion_px:g} px) and the reader ignores "
                "dist: convert with --undistort"
            )
        elif f.keypoint_shift_px > _WARN_DISTORTION_PX:
            warnings.append(f"{bent}; convert with --undistort")
    return lines
