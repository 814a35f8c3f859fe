"""Where a synthetic session's files go: our own layout, or a capture software's (`synth
--layout`), for `init` to find them there (docs/synthetic_session.md, docs/init.md).

- ours: session.toml, calibration.xcp, S1/static.c3d, S1/shingles_01.c3d,
  S1/shingles_01_cam_0.avi (today's layout, byte for byte).
- nexus: one folder per subject: S1/S1.mp (S2/S2.vsk: .mp and .vsk alternate), and per
  trial NAME.c3d, NAME.xcp (the cameras with Vicon-like device IDs), NAME.Trial.enf
  ([TRIAL_INFO] TYPE=Static or Motion, and the videos' SYNC_OFFSET_S and RATE_RATIO) and
  NAME.<DeviceID>.avi.
- pose2sim: calibration/Calib.toml; S1/Config.toml (participant_mass, participant_height);
  S1/static/static.c3d; S1/shingles_01/shingles_01.c3d and S1/shingles_01/videos/cam_0.avi.
- plain: calibration.xcp; S1_static.c3d, S1_shingles_01.c3d (the subject's mass and height
  in PROCESSING, as Nexus exports them), S1_shingles_01_cam_0.avi.
Outside ours, the generator's own session file is truth/session.toml. Pose2Sim and plain
folders have no place for a video's start: their videos start with the mocap (sync 0).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from roofing_pipeline.atomic import write_text
from roofing_pipeline.cameras.io import write_rig
from roofing_pipeline.cameras.pose2sim import write_pose2sim
from roofing_pipeline.cameras.rig import CameraRig
from roofing_pipeline.cameras.xcp import write_xcp
from roofing_pipeline.errors import ConfigError
from roofing_pipeline.session.synth.video_out import VIDEO_SUFFIX

LAYOUTS = ("ours", "nexus", "pose2sim", "plain")
TRUTH_DIR = "truth"
STATIC = "static"
_MM_PER_M = 1000.0


def nexus_device_id(index: int) -> str:
    """The DEVICEID of the index-th (0-based) camera: as long as Vicon's, never an index."""
    return str(2114250 + 13 * (index + 1))


@dataclass(frozen=True)
class CaptureLayout:
    """The paths of one layout under `out_dir` (module docstring)."""

    name: str
    out_dir: Path

    def __post_init__(self) -> None:
        if self.name not in LAYOUTS:
            raise ConfigError(f"unknown layout {self.name!r} (known: {', '.join(LAYOUTS)})")

    @property
    def videos_start_with_mocap(self) -> bool:
        """Layouts with no place for a video's start write videos at sync 0."""
        return self.name in ("pose2sim", "plain")

    def session_toml(self) -> Path:
        if self.name == "ours":
            return self.out_dir / "session.toml"
        return self.out_dir / TRUTH_DIR / "session.toml"

    def calibration(self) -> Path:
        """The session's one calibration file (nexus: a copy in truth/, trials have theirs)."""
        if self.name == "pose2sim":
            return self.out_dir / "calibration" / "Calib.toml"
        if self.name == "nexus":
            return self.out_dir / TRUTH_DIR / "calibration.xcp"
        return self.out_dir / "calibration.xcp"

    def trial_calibration(self, subject: str, trial: str) -> Path:
        if self.name == "nexus":
            return self.out_dir / subject / f"{trial}.xcp"
        return self.calibration()

    def c3d(self, subject: str, trial: str) -> Path:
        """The marker file of a trial (`trial` STATIC for the static)."""
        if self.name == "pose2sim":
            return self.out_dir / subject / trial / f"{trial}.c3d"
        if self.name == "plain":
            return self.out_dir / f"{subject}_{trial}.c3d"
        return self.out_dir / subject / f"{trial}.c3d"

    def video(self, subject: str, trial: str, camera: str, index: int) -> Path:
        """The video of the index-th camera, called `camera`."""
        if self.name == "pose2sim":
            return self.out_dir / subject / trial / "videos" / f"{camera}{VIDEO_SUFFIX}"
        if self.name == "plain":
            return self.out_dir / f"{subject}_{trial}_{camera}{VIDEO_SUFFIX}"
        if self.name == "nexus":
            return self.out_dir / subject / f"{trial}.{nexus_device_id(index)}{VIDEO_SUFFIX}"
        return self.out_dir / subject / f"{trial}_{camera}{VIDEO_SUFFIX}"

    def c3d_parameters(self, *, mass_kg: float, stature_m: float) -> dict | None:
        """The C3D parameters a layout's marker files carry beyond ours (plain: the subject's
        PROCESSING:Bodymass, kg, and Height, mm, as Nexus exports them)."""
        if self.name != "plain":
            return None
        return {"PROCESSING": {"Bodymass": mass_kg, "Height": round(stature_m * _MM_PER_M, 1)}}

    def write_calibration(self, rig: CameraRig) -> Path:
        path = self.calibration()
        return write_pose2sim(path, rig) if self.name == "pose2sim" else write_rig(path, rig)


def _enf(trial: str, kind: str, sync: tuple[float, float] | None) -> str:
    lines = [
        "[Node Information]",
        "TYPE=TRIAL",
        f"NAME={trial}",
        "",
        "[TRIAL_INFO]",
        f"TYPE={kind}",
        "DESCRIPTION=synthetic roofing trial",
    ]
    if sync is not None:
        lines += [f"SYNC_OFFSET_S={sync[0]!r}", f"RATE_RATIO={sync[1]!r}"]
    return "\n".join(lines) + "\n"


def _subject_file(path: Path, *, mass_kg: float, height_m: float) -> Path:
    height_mm = round(height_m * _MM_PER_M, 1)
    if path.suffix == ".mp":
        return write_text(path, f"$Bodymass = {mass_kg!r}\n$Height = {height_mm!r}\n")
    return write_text(
        path,
        (
            '<?xml version="1.0" encoding="UTF-8" standalone="no" ?>\n'
            '<KinematicModel MODEL="roofing-pipeline synthetic" VERSION="1.0">\n  <Parameters>\n'
            f'    <StaticParameter NAME="Bodymass" VALUE="{mass_kg!r}" QUANTITY="mass"/>\n'
            f'    <StaticParameter NAME="Height" VALUE="{height_mm!r}" QUANTITY="length"/>\n'
            "  </Parameters>\n</KinematicModel>\n"
        ),
    )


def write_nexus_files(layout: CaptureLayout, rig: CameraRig, subjects) -> tuple[Path, ...]:
    """A Nexus session's other files for `subjects` (records.SubjectRecord): each trial's
    .xcp and .Trial.enf, each subject's .mp or .vsk. Returns them."""
    ids = [nexus_device_id(k) for k in range(len(rig))]
    written = []
    for index, subject in enumerate(subjects):
        folder = layout.out_dir / subject.name
        suffix = ".mp" if index % 2 == 0 else ".vsk"
        written.append(
            _subject_file(
                folder / f"{subject.name}{suffix}",
                mass_kg=subject.truth.mass_kg,
                height_m=subject.truth.stature_m,
            )
        )
        trials = [(STATIC, "Static", None)]
        trials += [
            (t.name, "Motion", (t.sync_offset_s, t.rate_ratio) if t.videos else None)
            for t in subject.trials
        ]
        for trial, kind, sync in trials:
            written.append(write_xcp(folder / f"{trial}.xcp", rig, device_ids=ids))
            written.append(write_text(folder / f"{trial}.Trial.enf", _enf(trial, kind, sync)))
    return tuple(written)


def write_pose2sim_files(layout: CaptureLayout, subjects) -> tuple[Path, ...]:
    """Each participant's Config.toml: the [project] mass (kg) and height (m) Pose2Sim reads."""
    return tuple(
        write_text(
            layout.out_dir / s.name / "Config.toml",
            (
                "# Pose2Sim settings of this participant (those init reads)\n[project]\n"
                f"participant_height = {s.truth.stature_m!r} # m\n"
                f"participant_mass = {s.truth.mass_kg!r} # kg\n"
            ),
        )
        for s in subjects
    )
