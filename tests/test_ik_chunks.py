"""How a trial is cut into chunks, and how solved chunks are batched for the outputs."""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
import pytest

from roofing_pipeline.ik.chunks import chunk_bounds
from roofing_pipeline.ik.trial import batched


@pytest.mark.parametrize(
    ("n_frames", "chunk_frames", "bounds"),
    [
        (6000, 250, (*range(0, 5500, 250), 5500, 5625, 5750, 5875, 6000)),
        (1000, 250, (0, 250, 500, 625, 750, 875, 1000)),
        (999, 250, (0, 250, 500, 625, 750, 874, 999)),
        (751, 250, (0, 250, 500, 625, 750, 751)),  # a 1-frame chunk is not cut
        (750, 250, (0, 250, 500, 750)),  # under 4 chunks: as they were
        (300, 250, (0, 250, 300)),
        (10, 250, (0, 10)),
    ],
)
def test_chunks_are_whole_but_for_the_last_two_halves(n_frames, chunk_frames, bounds):
    assert chunk_bounds(n_frames, chunk_frames) == bounds


def test_chunks_cover_the_trial_once_in_order():
    for n_frames in range(1, 400, 7):
        for chunk_frames in (1, 2, 3, 20, 250):
            b = np.array(chunk_bounds(n_frames, chunk_frames))
            assert b[0] == 0 and b[-1] == n_frames
            assert np.all(np.diff(b) >= 1) and np.all(np.diff(b) <= chunk_frames)


@dataclass(frozen=True)
class _Record:
    flags: np.ndarray


def _chunks(bounds):
    return [(a, _Record(np.full(b - a, a))) for a, b in itertools.pairwise(bounds)]


def test_batches_hold_enough_frames_and_keep_frame_order():
    bounds = chunk_bounds(6000, 250)
    batches = list(batched(iter(_chunks(bounds)), min_frames=1000))
    assert [start for start, _ in batches] == [0, 1000, 2000, 3000, 4000, 5000]
    joined = np.concatenate([record.flags for _, record in batches])
    np.testing.assert_array_equal(joined, np.repeat(bounds[:-1], np.diff(bounds)))


def test_chunks_from_alone_from_come_alone():
    """In parallel the last chunks end in any order: after the last, only its own outputs."""
    bounds = chunk_bounds(6000, 250)
    alone = bounds[-4]  # the last three
    batches = list(batched(iter(_chunks(bounds)), min_frames=1000, alone_from=alone))
    starts = [start for start, _ in batches]
    assert starts == [0, 1000, 2000, 3000, 4000, 5000, 5625, 5750, 5875]
    assert [len(r.flags) for _, r in batches][-4:] == [625, 125, 125, 125]
