"""The scratch folder of a script's run: the --work folder given (kept), or a temporary one."""

from __future__ import annotations

import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path


@contextmanager
def work_folder(path: Path | None, *, prefix: str) -> Iterator[Path]:
    """`path`, made if missing and kept; or (None) a new temporary folder named from
    `prefix`, removed once the run is done (left for a look when the run raised)."""
    work = path or Path(tempfile.mkdtemp(prefix=prefix))
    work.mkdir(parents=True, exist_ok=True)
    yield work
    if path is None:
        shutil.rmtree(work, ignore_errors=True)
