"""Run the KinematicNet training repository's own code, unedited, on a to-kinematicnet folder.

Not a test (it needs torch and the repository's source, which CI has neither of): the figures
behind the README's KinematicNet paragraph. With its train_roofing.setup_human36m_dataloaders
and one of its configs (only the data paths and num_workers changed), it builds its training
and validation sets, loads every validation batch through its own collate_fn and
prepare_batch, and projects each batch's keypoints through its own Camera (after its crop and
resize) into the 256 x 256 crops. With --iterations N it also trains the global/ and local/
6d models (backbone not pretrained: nothing is downloaded) for N steps on one fixed batch.

    python -m venv /tmp/kn && /tmp/kn/bin/pip install torch easydict pyyaml  # plus numpy,
    # scipy, opencv-python: or a .pth file pointing at this project's environment
    /tmp/kn/bin/python scripts/try_kinematicnet.py OUT_DIR --repository ../shared/data/kinematicnet
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np


def _config(repository: Path, mode: str, out_dir: Path):
    from utils import cfg  # the repository's

    yaml = repository / f"experiments/roofing/l2/{mode}/resnet50_256x256_vol_6d.yaml"
    config = cfg.load_config(str(yaml))
    for part in (config.dataset.train, config.dataset.val):
        part.h36m_root, part.labels_path = str(out_dir / "images"), str(out_dir / "annotations.npy")
        part.num_workers = 0
    config.model.backbone.pretrained = False
    return config


def _inside(batch) -> tuple[int, int]:
    """(joint-views inside the 256 x 256 crop, joint-views) of a batch, projected by the
    repository's Camera as its model sees it (after crop and resize)."""
    from utils.multiview import project_3d_points_to_image_plane_without_distortion as project

    inside = total = 0
    for views in batch["cameras"]:
        for i, camera in enumerate(views):
            px = project(camera.projection, np.asarray(batch["keypoints_3d"][i])[:, :3])
            inside += int(((px >= 0) & (px < 256)).all(axis=1).sum())
            total += len(px)
    return inside, total


def _train(repository: Path, out_dir: Path, mode: str, iterations: int) -> list[float]:
    import torch
    from dataset import roofing_utils
    from models.kinematic_net_vol import KinematicNet
    from train_roofing import setup_human36m_dataloaders

    torch.manual_seed(0)
    config = _config(repository, mode, out_dir)
    config.opt.batch_size = 4
    loader = setup_human36m_dataloaders(config, True, False)[0]
    batch = next(iter(loader))
    model = KinematicNet(config)
    opt = torch.optim.Adam(model.parameters(), lr=config.opt.lr)
    losses = []
    for _ in range(iterations):
        images, proj, rotations = roofing_utils.prepare_batch(batch, "cpu")
        loss = torch.nn.MSELoss()(model(images, proj, batch), rotations)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(float(loss))
    return losses


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out_dir", type=Path, help="folder written by to-kinematicnet")
    parser.add_argument("--repository", type=Path, default=Path("../shared/data/kinematicnet"))
    parser.add_argument("--iterations", type=int, default=0, help="training steps per config")
    args = parser.parse_args()
    repository, out_dir = args.repository.resolve(), args.out_dir.resolve()
    sys.path.insert(0, str(repository))
    os.chdir(repository)
    from dataset import roofing_utils
    from train_roofing import setup_human36m_dataloaders

    config = _config(repository, "global", out_dir)
    train, val, _ = setup_human36m_dataloaders(config, True, False)
    for name, loader in (("train", train), ("validation", val)):
        labels = loader.dataset.labels
        subjects = sorted({labels["subject_names"][s] for s in labels["table"]["subject_idx"]})
        n = len(loader.dataset)
        print(f"{name}: {n} samples of {', '.join(subjects)}, {len(loader)} batches")
    inside = total = 0
    for batch in val:
        roofing_utils.prepare_batch(batch, "cpu")
        counts = _inside(batch)
        inside, total = inside + counts[0], total + counts[1]
    print(
        "validation batches through collate_fn and prepare_batch: "
        f"{inside} of {total} joint-views inside the crops"
    )
    for mode in ("global", "local") if args.iterations else ():
        losses = _train(repository, out_dir, mode, args.iterations)
        steps = f"{args.iterations} steps on one batch of 4"
        print(f"{mode}/ 6d, {steps}: loss {losses[0]:.3f} -> {losses[-1]:.3f}")


if __name__ == "__main__":
    main()
