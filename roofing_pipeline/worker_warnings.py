"""Warnings raised in worker processes, carried back and raised again in the caller.

A warning in a spawned process (a process pool, a Dask worker) only reaches that process's
stderr, if anything: the caller's filters (shown once, ignored, an error under pytest's
`-W error`) never see it. Run the work through `recording_warnings` in the worker and pass
what comes back through `reraise` in the caller.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import dataclass


@dataclass(frozen=True)
class WorkerWarning:
    """One warning as the worker saw it (picklable: the message as text)."""

    category: type[Warning]
    message: str
    filename: str
    lineno: int


def recording_warnings(fn: Callable, *args):
    """fn(*args) -> (its result, the warnings it raised). Every warning is kept ("always"):
    the caller's filters decide what they do when `reraise` raises them again."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = fn(*args)
    return result, tuple(
        WorkerWarning(w.category, str(w.message), w.filename, w.lineno) for w in caught
    )


def reraise(outcome):
    """The result of a recording_warnings call, after raising its warnings here, in order,
    under this process's filters."""
    result, caught = outcome
    for w in caught:
        warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    return result
