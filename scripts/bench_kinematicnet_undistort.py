"""What lens distortion costs the training repository's pinhole triangulation, and what
undistorted frames give back.

For each rig: the dataset's 3D keypoints (taken as the truth) are projected through the
lens (OpenCV model) to the pixels the recorded frames show. The repository's linear
triangulation (DLT on K [R | t], our reimplementation in cameras.triangulation) of
- the recorded pixels ("as recorded", what --no-undistort gives it),
- the same pixels undistorted (cv2.undistortPoints, iterated: where the feature lands in
  the undistorted frames, "undistorted, points"),
- the centroid of a blob drawn at the recorded pixel and carried through the very remap
  to-kinematicnet applies to the frames ("undistorted, remapped images", a subsample),
is compared with the truth: MPJPE (mm). Also the box shift (px) between boxes of the
recorded and of the pinhole projection. Rigs: the dataset's own, and the same with
k1 = -0.3 (k2 = p1 = p2 = k3 = 0), a wide-angle lens.

    PYTHONPATH=. python scripts/bench_kinematicnet_undistort.py out/demo/run/dataset.h5
"""

from __future__ import annotations

import argparse

import cv2
import h5py
import numpy as np

from roofing_pipeline.cameras.projection import project_points, undistort_pixels
from roofing_pipeline.cameras.triangulation import projection_matrix, triangulate_linear
from roofing_pipeline.dataset.kinematicnet_views import pinhole, recording_cameras, undistorter
from roofing_pipeline.dataset.samples import box_tlbr

_BLOB_SIGMA_PX = 2.0


def _blob_centroid(remap, size, point_px):
    """Centroid (px) of a Gaussian blob drawn at point_px and remapped; NaN if cut off."""
    w, h = size
    u, v = np.meshgrid(np.arange(w), np.arange(h))
    image = np.exp(-((u - point_px[0]) ** 2 + (v - point_px[1]) ** 2) / (2 * _BLOB_SIGMA_PX**2))
    out = remap((image * 60000).astype(np.uint16)).astype(float)
    if out.sum() < 1e-3 * image.sum() * 60000:
        return np.full(2, np.nan)
    # A window round the peak keeps the far tails (quantised to 0) from biasing the centroid.
    r, c = np.unravel_index(np.argmax(out), out.shape)
    win = out[max(r - 8, 0) : r + 9, max(c - 8, 0) : c + 9]
    vv, uu = np.mgrid[
        max(r - 8, 0) : max(r - 8, 0) + win.shape[0], max(c - 8, 0) : max(c - 8, 0) + win.shape[1]
    ]
    return np.array([(uu * win).sum(), (vv * win).sum()]) / win.sum()


def _mpjpe(P, pixels, truth_mm):
    """MPJPE (mm) of triangulating (F, V, K, 2) pixels against (F, K, 3) mm truth."""
    points = triangulate_linear(P, np.moveaxis(pixels, 1, 2))  # (F, K, V, 2) -> (F, K, 3)
    error = np.linalg.norm(points - truth_mm, axis=-1)
    return float(np.nanmean(error)), float(np.nanmax(error))


def bench(cameras, keypoints_m, *, margin_px: float, n_image_samples: int, seed: int):
    F, K = keypoints_m.shape[:2]
    truth_mm = keypoints_m * 1000
    P = np.stack(
        [projection_matrix(c.K_px, c.R_cam_world, c.t_cam_world_m * 1000) for c in cameras]
    )
    flat = keypoints_m.reshape(-1, 3)
    recorded = np.stack([project_points(c, flat).points_px.reshape(F, K, 2) for c in cameras], 1)
    points = np.stack(
        [
            undistort_pixels(c, recorded[:, i].reshape(-1, 2)).reshape(F, K, 2)
            for i, c in enumerate(cameras)
        ],
        1,
    )
    ideal = np.stack(
        [project_points(pinhole(c), flat).points_px.reshape(F, K, 2) for c in cameras], 1
    )
    rows = {
        "as recorded (--no-undistort)": _mpjpe(P, recorded, truth_mm),
        "undistorted, points": _mpjpe(P, points, truth_mm),
    }
    rng = np.random.default_rng(seed)
    picks = rng.choice(F, size=min(n_image_samples, F), replace=False)
    remapped = np.full((len(picks), len(cameras), K, 2), np.nan)
    for i, cam in enumerate(cameras):
        remap = undistorter(cam)
        for j, f in enumerate(picks):
            for k in range(K):
                remapped[j, i, k] = _blob_centroid(remap, cam.image_size_px, recorded[f, i, k])
    rows[f"undistorted, remapped images ({len(picks)} samples)"] = _mpjpe(
        P, remapped, truth_mm[picks]
    )
    shifts = []
    for i, cam in enumerate(cameras):
        a = box_tlbr(recorded[:, i], image_size_px=cam.image_size_px, margin_px=margin_px)
        b = box_tlbr(ideal[:, i], image_size_px=cam.image_size_px, margin_px=margin_px)
        shifts.append(np.abs(a - b).max())
    return (
        rows,
        int(max(shifts)),
        float(np.nanmax(np.linalg.norm(remapped - ideal[picks], axis=-1))),
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dataset", help="dataset HDF5 (e.g. out/demo/run/dataset.h5)")
    parser.add_argument("--recording", type=int, default=0)
    parser.add_argument("--image-samples", type=int, default=8)
    args = parser.parse_args()
    with h5py.File(args.dataset, "r") as h5:
        rec = h5["recordings"]
        start, count = (
            int(rec["sample_start"][args.recording]),
            int(rec["sample_count"][args.recording]),
        )
        keypoints = h5["samples/keypoints_lab_m"][start : start + count]
        cameras = recording_cameras(h5, args.recording)
        margin = float(__import__("json").loads(h5.attrs["settings"])["bbox_margin_px"])
    wide = tuple(c.replace(distortion=np.array([-0.3, 0, 0, 0, 0.0])) for c in cameras)
    for title, rig in (("dataset rig", cameras), ("same rig, k1 = -0.3", wide)):
        k = ", ".join(f"{c.name} k1 {c.distortion[0]:+.3f} k2 {c.distortion[1]:+.3f}" for c in rig)
        rows, box_shift, remap_px = bench(
            rig, keypoints, margin_px=margin, n_image_samples=args.image_samples, seed=0
        )
        print(f"{title} ({k}); {len(keypoints)} samples x 14 keypoints, {len(rig)} views")
        for name, (mean, worst) in rows.items():
            print(f"  MPJPE {name}: {mean:.3f} mm (max {worst:.3f} mm)")
        print(f"  boxes of recorded vs pinhole projection differ by up to {box_shift} px")
        print(f"  remapped blob centroids vs pinhole projection: up to {remap_px:.3f} px")


if __name__ == "__main__":
    cv2.setNumThreads(1)
    main()
