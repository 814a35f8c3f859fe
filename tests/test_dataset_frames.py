"""Frames at chosen indices of synchronised videos: forward decoding, threads or not."""

from __future__ import annotations

import contextlib
import os
import threading
from pathlib import Path

import cv2
import numpy as np
import pytest

from roofing_pipeline.dataset.frames import frames_at, synced_frames
from roofing_pipeline.errors import VideoError

SIZE = (64, 48)


@pytest.fixture(scope="module")
def videos(tmp_path_factory):
    """Two 30-frame videos whose grey level encodes the frame index (and the video)."""
    folder = tmp_path_factory.mktemp("frames")
    paths = []
    for v in range(2):
        path = folder / f"v{v}.avi"
        writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 25.0, SIZE)
        for i in range(30):
            writer.write(np.full((SIZE[1], SIZE[0], 3), 20 + 7 * i + 3 * v, np.uint8))
        writer.release()
        paths.append(path)
    return paths


def _level(frame) -> int:
    return round(float(frame.mean()))


@pytest.mark.parametrize("threads", [True, False])
def test_synced_frames_are_the_wanted_frames_of_every_video(videos, threads):
    wanted = [0, 1, 5, 6, 17, 29]
    got = list(synced_frames(videos, wanted, threads=threads))
    assert [i for i, _ in got] == wanted
    for i, frames in got:
        assert [_level(f) for f in frames] == pytest.approx([20 + 7 * i, 23 + 7 * i], abs=1)


def test_frames_past_the_end_or_backwards_are_errors(videos):
    with pytest.raises(VideoError, match=r"v0\.avi: the video ends before frame 40"):
        list(frames_at(videos[0], [3, 40]))
    with pytest.raises(VideoError, match="frame 2 requested after frame 5"):
        list(frames_at(videos[0], [5, 2]))
    with pytest.raises(VideoError, match=r"v[01]\.avi: the video ends before frame 31"):
        list(synced_frames(videos, [28, 31], threads=True))
    with pytest.raises(VideoError, match="cannot be opened"):
        list(frames_at(videos[0].with_name("missing.avi"), [0]))


def _open_videos(videos) -> list[str]:
    """The videos this process holds open (Linux: its file descriptors' targets)."""
    names = {str(v) for v in videos}
    targets = []
    for fd in Path("/proc/self/fd").iterdir():
        with contextlib.suppress(OSError):  # the descriptor listing the folder itself
            targets.append(os.readlink(fd))
    return sorted(t for t in targets if t in names)


def test_stopping_early_releases_the_readers(videos):
    threads = set(threading.enumerate())
    stream = synced_frames(videos, list(range(30)), threads=True)
    assert next(stream)[0] == 0
    assert _open_videos(videos) == sorted(map(str, videos))  # both being decoded ahead
    # Closed while the next frames are being decoded: it must neither hang nor raise (an
    # exception in the thread fails the test as a warning). Measured: 1.3 ms; 10 s means a
    # deadlock.
    closer = threading.Thread(target=stream.close, daemon=True)
    closer.start()
    closer.join(timeout=10)
    assert not closer.is_alive(), "closing the frame stream hung"
    assert _open_videos(videos) == []  # every capture released
    assert set(threading.enumerate()) - threads == set()  # the decoding threads ended
