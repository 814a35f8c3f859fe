"""Atomic file output: write to a temporary sibling, rename on success, remove on failure."""

from __future__ import annotations

import contextlib
import os
import shutil
import stat
import tempfile
from collections.abc import Iterator
from pathlib import Path

ASIDE_SUFFIX = ".aside.tmp"  # a replaced folder while its successor is renamed in


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside `path`; rename it onto `path` only if the block succeeds.

    The temporary file keeps the final suffix so that libraries choosing a format by
    extension (ezc3d, OpenCV) behave as they would on the final name.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(
        prefix=f".{path.stem}.", suffix=f".tmp{path.suffix}", dir=path.parent
    )
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        yield tmp
        _default_mode(tmp, directory=False)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def remove_temporaries_of(path: str | Path) -> None:
    """Delete the temporaries that killed atomic_path writes of `path` left beside it (only
    where no other process is writing `path`)."""
    path = Path(path)
    for stale in path.parent.glob(f".{path.stem}.*.tmp{path.suffix}"):
        stale.unlink(missing_ok=True)


def aside_path(path: str | Path) -> Path:
    """Where atomic_dir keeps the folder it replaces until the new one is in place."""
    path = Path(path)
    return path.with_name(f".{path.name}{ASIDE_SUFFIX}")


def recover_dir(path: str | Path) -> None:
    """Undo what a killed atomic_dir left at `path`: the target is then the old folder or
    the complete new one, never neither.

    A kill between the two renames leaves no `path` and the old folder aside: it is moved
    back. With `path` present, the new folder made it in and the aside is deleted.
    """
    path = Path(path)
    aside = aside_path(path)
    if not (aside.exists() or aside.is_symlink()):
        return
    if path.exists() or path.is_symlink():
        _remove(aside)
    else:
        os.replace(aside, path)


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path, ignore_errors=True)
    else:
        path.unlink(missing_ok=True)


@contextlib.contextmanager
def atomic_dir(path: str | Path) -> Iterator[Path]:
    """Yield a temporary directory beside `path`; move it onto `path` only on success.

    A folder already at `path` is renamed aside, the new one renamed in, then the old one
    deleted: a kill at any moment leaves the old folder or the new one (after recover_dir,
    which the next atomic_dir on `path` runs first), never a mix nor nothing. A symlink swap
    would make `path` a link, which copies, archives and `rm -r` treat differently.
    One writer per `path` at a time.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    recover_dir(path)
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent))
    try:
        yield tmp
        _default_mode(tmp, directory=True)
        if path.exists() or path.is_symlink():
            aside = aside_path(path)
            os.replace(path, aside)
            os.replace(tmp, path)
            _remove(aside)
        else:
            os.replace(tmp, path)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        recover_dir(path)  # failed between the renames: the old folder back in place
        raise


def _default_mode(path: Path, *, directory: bool) -> None:
    """Give a temporary output the permissions a plain open() would (mkstemp uses 0600)."""
    umask = os.umask(0)
    os.umask(umask)
    if not path.exists():
        return
    base = 0o777 if directory else 0o666
    os.chmod(path, base & ~umask)
    if directory:
        for child in path.rglob("*"):
            if child.is_file() and stat.S_IMODE(child.stat().st_mode) == 0o600:
                os.chmod(child, 0o666 & ~umask)


def remove_stale_temporaries(folder: Path) -> list[Path]:
    """Delete the temporaries that killed atomic writes left below `folder`; returns them.

    Folders a killed atomic_dir had set aside are first moved back where their successor
    is missing (recover_dir). Only for a folder no other process is writing to (a session
    run owns its run folder).
    """
    folder = Path(folder)
    for aside in sorted(folder.rglob(f".*{ASIDE_SUFFIX}")):
        recover_dir(aside.with_name(aside.name[1 : -len(ASIDE_SUFFIX)]))
    stale = [p for p in folder.rglob(".*.tmp*") if p.exists()]
    for path in stale:
        _remove(path)
    return stale
