"""A trial's calibration and the videos of its cameras, matched by what the video's name says
of its camera: a device ID (Nexus NAME.2114263.avi), a serial number (QTM) or the camera's
name (NAME_cam_0.avi, Pose2Sim videos/cam_0.avi); never by their order."""

from __future__ import annotations

import re
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from roofing_pipeline.cameras.io import camera_keys, read_rig
from roofing_pipeline.cameras.rig import CameraRig
from roofing_pipeline.errors import RoofingError
from roofing_pipeline.session.capture.conventions import SEPARATORS
from roofing_pipeline.session.capture.files import calibrations_in, has_suffix, relative
from roofing_pipeline.session.capture.records import AMBIGUOUS, CHOICE, MISSING, Note


@dataclass(frozen=True)
class Calibration:
    """A calibration file, its rig, and the names each camera goes by ({camera: {key: what
    the key is}}, cameras.io.camera_keys)."""

    path: Path
    rig: CameraRig
    keys: Mapping[str, Mapping[str, str]]


class Calibrations:
    """The calibration files read so far (each read once)."""

    def __init__(self) -> None:
        self._read: dict[Path, Calibration | None] = {}

    def get(self, path: Path, *, strict: bool = False) -> Calibration | None:
        """The calibration at `path`; None for a .toml that holds no cameras (a session or
        Pose2Sim Config.toml) unless `strict`; a broken .xcp or .qca is an error naming it."""
        if path not in self._read:
            try:
                rig = read_rig(path)
            except RoofingError:
                if strict or not has_suffix(path, (".toml",)):
                    raise
                self._read[path] = None
            else:
                self._read[path] = Calibration(path, rig, camera_keys(path, rig))
        return self._read[path]


def nearest_calibration(
    folder: Path,
    root: Path,
    files: Sequence[Path],
    calibrations: Calibrations,
    *,
    exclude: Iterable[Path] = (),
    within: Callable[[Path], Path | None] = lambda here: here,
    strict: bool = False,
) -> tuple[Path | None, tuple[Note, ...]]:
    """The calibration in `folder` or the nearest folder above it, up to `root`; of several
    in one folder, the last by name (QTM and Nexus name them by date), said as ambiguous.
    within: where a folder keeps its calibrations (Pose2Sim: its calibration/ sub-folder;
    None: nowhere); strict: every file there is read as a calibration (Calibrations.get)."""
    exclude = tuple(exclude)
    for here in (folder, *folder.parents):
        where = within(here)
        candidates = calibrations_in(where, files, exclude=exclude) if where else []
        found = [p for p in candidates if calibrations.get(p, strict=strict)]
        if len(found) > 1:
            names = ", ".join(relative(p, root) for p in found)
            note = Note(
                AMBIGUOUS,
                f"{len(found)} calibrations in one folder ({names}): the "
                f"trials below it take {relative(found[-1], root)}, the last by name",
            )
            return found[-1], (note,)
        if found:
            return found[0], ()
        if here == root:
            break
    return None, ()


def _alnum(text: str) -> str:
    return re.sub(r"[^0-9a-z]", "", text.lower())


# How a video's name (after its trial's) may name a camera's key, strictest first: the whole
# of it, its last part after a separator (QTM's NAME_Miqus_3_28503), or the whole but for
# separators and case (Pose2Sim's cam01.mp4 for camera cam_01).
_TIERS = (
    lambda rest, key: rest.lower() == key.lower(),
    lambda rest, key: any(rest.lower().endswith(sep + key.lower()) for sep in SEPARATORS),
    lambda rest, key: bool(_alnum(key)) and _alnum(rest) == _alnum(key),
)


def _cameras_named(rest: str, calibration: Calibration) -> list[tuple[str, str]]:
    """[(camera, what named it)] of the cameras whose keys `rest` names in the strictest
    way any does (so "cam_1" is camera cam_1, not the camera of device ID 1)."""
    for names in _TIERS:
        found = []
        for camera, keys in calibration.keys.items():
            kinds = [kind for key, kind in keys.items() if names(rest, key)]
            if kinds:
                found.append((camera, kinds[0]))
        if found:
            return found
    return []


@dataclass(frozen=True)
class VideoMatch:
    """A trial's videos by camera, and the notes of the matching."""

    videos: Mapping[str, Path]
    notes: tuple[Note, ...]


def match_videos(
    videos: Sequence[Path],
    prefix: str,
    calibration: Calibration,
    *,
    root: Path,
    subject: str,
    trial: str,
) -> VideoMatch:
    """Each video to the one camera its name names (after `prefix` and a separator)."""
    where = {"subject": subject, "trial": trial}
    by_camera: dict[str, list[tuple[Path, str]]] = {c: [] for c in calibration.rig.names}
    notes = []
    for video in videos:
        rest = video.stem[len(prefix) + 1 :] if prefix else video.stem
        named = _cameras_named(rest, calibration)
        if len(named) == 1:
            by_camera[named[0][0]].append((video, named[0][1]))
        elif named:
            cams = " or ".join(c for c, _ in named)
            notes.append(
                Note(
                    AMBIGUOUS,
                    f"{subject}/{trial}: video {relative(video, root)} "
                    f"names camera {cams}: left out",
                    **where,
                )
            )
        else:
            notes.append(
                Note(
                    MISSING,
                    f"{subject}/{trial}: video {relative(video, root)} has no "
                    f"camera in {relative(calibration.path, root)}",
                    **where,
                )
            )
    chosen, how = {}, []
    for camera, found in by_camera.items():
        if not found:
            notes.append(Note(MISSING, f"{subject}/{trial}: camera {camera} has no video", **where))
            continue
        if len(found) > 1:
            names = ", ".join(relative(v, root) for v, _ in found)
            notes.append(
                Note(
                    AMBIGUOUS,
                    f"{subject}/{trial}: camera {camera} has {len(found)} "
                    f"videos ({names}): took the first",
                    **where,
                )
            )
        chosen[camera] = found[0][0]
        how.append(f"{found[0][0].name} -> {camera} (by {found[0][1]})")
    if how:
        notes.insert(0, Note(CHOICE, f"{subject}/{trial}: videos {'; '.join(how)}", **where))
    return VideoMatch(chosen, tuple(notes))
