"""Our joint centres and flexion angles against Vicon Nexus' own Plug-in Gait outputs.

An accuracy reference that is not our own model (issue 13): scale on the static trial and solve
IK on the movement trial with our CLI, then compare, frame by frame, our hip / knee / ankle
keypoints (ik.h5 `keypoints_lab_m`) with the joint centres Nexus wrote into the movement C3D,
and our hip and knee flexion with Nexus' LHipAngles / LKneeAngles / ... flexion.

    .venv/bin/python scripts/compare_nexus.py [--static S.c3d] [--trial T.c3d]
        [--model human36] [--workdir DIR]

Our flexion is the first ZXY angle of the keypoint's local rotation (ik.h5
`rotations/zxy_deg`, stored (z, x, y), the rotation the dataset exports). The model's axes are
ISB (X forward, Y up, Z to the subject's right on both sides), so a positive rotation about Z
swings a distal segment's long axis (-Y) forward: that is hip flexion, and knee extension. Hence
hip flexion = +z and knee flexion = -z, the PiG sense on both sides (flexion positive); the
URDF agrees (hip_Z axis +Z; knee_Z axis -Z with limits [0, 180] deg, i.e. positive = flexion).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from roofing_pipeline.cli import main as cli_main
from roofing_pipeline.errors import InputFileError, RoofingError
from roofing_pipeline.markers.nexus_outputs import (
    JOINTS,
    NexusOutputs,
    read_nexus_outputs,
    read_segment_frames,
)
from roofing_pipeline.provenance import sha256_file

DEFAULT_REAL = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "real"
# The Nexus segment each joint centre is fixed in: hip centres in the pelvis, the knee centre
# is the femur origin, the ankle centre the tibia origin.
SEGMENT_OF = {"hip": "PEL", "knee": "FE", "ankle": "TI"}
FLEXION_SIGN = {"hip": 1.0, "knee": -1.0}  # PiG flexion = sign * our first ZXY angle
FLEXION_JOINTS = ("l_hip", "l_knee", "r_hip", "r_knee")
MASS_KG = 85.0  # PROCESSING:Bodymass of the pycgm recordings


@dataclass(frozen=True)
class JointDistance:
    """Our keypoint against Nexus' joint centre over the frames both have (m).

    mean_m, max_m: of the distance. offset_m: trial mean of ours - Nexus in the Nexus segment
    the centre is fixed in (SEGMENT_OF: pelvis, femur, tibia), axes (anterior, +Y = subject's
    left, proximal); the two models place the joint differently, so this is constant but for
    noise. spread_m: RMS distance of the per-frame offset from that mean.
    """

    joint: str
    mean_m: float
    max_m: float
    frames: int
    offset_m: tuple[float, float, float]
    spread_m: float


@dataclass(frozen=True)
class FlexionAgreement:
    """Our flexion against Nexus' over the trial: Pearson r, mean and spread of ours - Nexus."""

    joint: str
    correlation: float
    offset_deg: float
    residual_rms_deg: float


def run_pipeline(static: Path, trial: Path, workdir: Path, *, model: str = "human36") -> Path:
    """Scale on `static` and solve IK on `trial` with our CLI; the trial folder (ik.h5)."""
    subject, trial_dir = workdir / "subject", workdir / "trial"
    scale = ["scale", str(static), "--markerset", "plug_in_gait", "--mass", str(MASS_KG)]
    if cli_main([*scale, "--model", model, "-o", str(subject)]) != 0:
        raise RoofingError(f"scale failed on {static}")
    ik = ["ik", str(trial), "--subject", str(subject), "-o", str(trial_dir), "--no-progress"]
    if cli_main(ik) != 0:
        raise RoofingError(f"ik failed on {trial}")
    return trial_dir


def check_frames(ik_h5: Path, nexus: NexusOutputs) -> None:
    """InputFileError unless ik.h5 was solved from Nexus' file, frame for frame."""
    with h5py.File(ik_h5, "r") as h5:
        n_frames = h5["time_s"].shape[0]
        first, rate = int(h5.attrs["first_frame"]), float(h5.attrs["rate_hz"])
        digest = str(h5.attrs.get("input_sha256", ""))
    ours = f"{n_frames} frames from frame {first} at {rate:g} Hz"
    theirs = f"{nexus.n_frames} from frame {nexus.first_frame} at {nexus.rate_hz:g} Hz"
    if (n_frames, first, rate) != (nexus.n_frames, nexus.first_frame, nexus.rate_hz):
        raise InputFileError(ik_h5, f"{ours} do not match {nexus.source_file} ({theirs})")
    if digest and digest != sha256_file(nexus.source_file):
        raise InputFileError(ik_h5, f"solved from another file than {nexus.source_file}")


def our_keypoints_m(ik_h5: Path, joints: tuple[str, ...] = JOINTS) -> np.ndarray:
    """(frames, joints, 3) our keypoints of `joints` in the lab frame (m)."""
    with h5py.File(ik_h5, "r") as h5:
        names = [n.decode() for n in h5["keypoint_names"][()]]
        missing = [j for j in joints if j not in names]
        if missing:
            raise InputFileError(ik_h5, f"no keypoint {missing[0]} in keypoint_names")
        keypoints = h5["keypoints_lab_m"][()].astype(np.float64)
    return keypoints[:, [names.index(j) for j in joints]]


def our_flexion_deg(ik_h5: Path, joints: tuple[str, ...] = FLEXION_JOINTS) -> np.ndarray:
    """(frames, joints) our hip / knee flexion in PiG's sense (deg, flexion positive)."""
    with h5py.File(ik_h5, "r") as h5:
        names = [n.decode() for n in h5["keypoint_names"][()]]
        zxy = h5["rotations/zxy_deg"][()].astype(np.float64)
    signs = np.array([FLEXION_SIGN[j.split("_")[1]] for j in joints])
    return zxy[:, [names.index(j) for j in joints], 0] * signs


def segment_of(joint: str) -> str:
    """The PiG segment code the centre of `joint` is fixed in ("l_knee" -> "LFE")."""
    side, kind = joint.split("_")
    code = SEGMENT_OF[kind]
    return code if code == "PEL" else side.upper() + code


def joint_distances(
    ours_m: np.ndarray, nexus_m: np.ndarray, R_lab_seg: np.ndarray, joints: tuple[str, ...]
) -> tuple[JointDistance, ...]:
    """Per joint distance figures and segment-frame offset over frames where all are finite.

    ours_m, nexus_m: (frames, joints, 3) lab positions (m); R_lab_seg: (frames, joints, 3, 3)
    the Nexus segment of each joint (see segment_of).
    """
    diff = ours_m - nexus_m
    local = np.einsum("fjki,fjk->fji", R_lab_seg, diff)
    out = []
    for j, joint in enumerate(joints):
        ok = np.isfinite(local[:, j]).all(axis=1)
        dist = np.linalg.norm(diff[ok, j], axis=1)
        offset = local[ok, j].mean(axis=0)
        spread = np.sqrt(np.mean(np.sum((local[ok, j] - offset) ** 2, axis=1)))
        offset_m = (float(offset[0]), float(offset[1]), float(offset[2]))
        out.append(
            JointDistance(
                joint, float(dist.mean()), float(dist.max()), int(ok.sum()), offset_m, float(spread)
            )
        )
    return tuple(out)


def flexion_agreement(
    ours_deg: np.ndarray, nexus_deg: np.ndarray, joints: tuple[str, ...]
) -> tuple[FlexionAgreement, ...]:
    """Per joint Pearson r and mean offset (ours - Nexus, deg) over frames both have."""
    out = []
    for j, joint in enumerate(joints):
        a, b = ours_deg[:, j], nexus_deg[:, j]
        ok = np.isfinite(a) & np.isfinite(b)
        diff = a[ok] - b[ok]
        r = float(np.corrcoef(a[ok], b[ok])[0, 1])
        out.append(FlexionAgreement(joint, r, float(diff.mean()), float(diff.std())))
    return tuple(out)


def compare(
    ik_h5: Path, nexus: NexusOutputs
) -> tuple[tuple[JointDistance, ...], tuple[FlexionAgreement, ...]]:
    """Keypoint distances (hips, knees, ankles) and flexion agreement (hips, knees)."""
    check_frames(ik_h5, nexus)
    segments = [segment_of(j) for j in JOINTS]
    R_lab_seg = read_segment_frames(nexus.source_file, segments)
    distances = joint_distances(our_keypoints_m(ik_h5), nexus.centres_lab_m, R_lab_seg, JOINTS)
    theirs = np.stack([nexus.angles(j)[:, 0] for j in FLEXION_JOINTS], axis=1)
    return distances, flexion_agreement(our_flexion_deg(ik_h5), theirs, FLEXION_JOINTS)


def format_report(
    distances: tuple[JointDistance, ...], flexion: tuple[FlexionAgreement, ...]
) -> str:
    lines = [
        f"{'joint':<8}{'mean mm':>9}{'max mm':>9}{'frames':>8}  {'offset mm (A, +Y, P)':<21}"
        f"{'in':>4}{'spread mm':>11}"
    ]
    for d in distances:
        offset = " ".join(f"{x * 1e3:6.1f}" for x in d.offset_m)
        lines.append(
            f"{d.joint:<8}{d.mean_m * 1e3:9.1f}{d.max_m * 1e3:9.1f}{d.frames:8d}  {offset:<21}"
            f"{segment_of(d.joint):>4}{d.spread_m * 1e3:11.1f}"
        )
    lines.append(f"{'flexion':<8}{'r':>9}{'offset':>9}{'rms':>8}   (deg, ours - Nexus)")
    for f in flexion:
        lines.append(
            f"{f.joint:<8}{f.correlation:9.4f}{f.offset_deg:9.1f}{f.residual_rms_deg:8.1f}"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--static", type=Path, default=DEFAULT_REAL / "pycgm/Static_trial.c3d")
    parser.add_argument("--trial", type=Path, default=DEFAULT_REAL / "pycgm/Movement_trial.c3d")
    parser.add_argument("--model", default="human36", help="model definition passed to scale")
    parser.add_argument("--workdir", type=Path, help="keep the subject and trial folders here")
    args = parser.parse_args(argv)
    try:
        nexus = read_nexus_outputs(args.trial)
        with tempfile.TemporaryDirectory() as tmp:
            workdir = args.workdir or Path(tmp)
            trial_dir = run_pipeline(args.static, args.trial, workdir, model=args.model)
            distances, flexion = compare(trial_dir / "ik.h5", nexus)
    except RoofingError as exc:
        print(f"compare_nexus: error: {exc}", file=sys.stderr)
        return 2
    print(format_report(distances, flexion))
    return 0


if __name__ == "__main__":
    sys.exit(main())
