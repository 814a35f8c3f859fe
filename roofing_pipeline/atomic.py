"""Atomic file output: write to a temporary sibling, rename on success, remove on failure."""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import stat
import tempfile
from collections.abc import Iterator
from pathlib import Path

from roofing_pipeline.errors import OutputError

ASIDE_SUFFIX = ".aside.tmp"  # a replaced folder while its successor is renamed in
COMMIT_SUFFIX = ".commit.tmp.json"  # the renames of an atomic_files commit, until all done


def _problem(exc: OSError) -> str:
    return exc.strerror or str(exc) or type(exc).__name__


def prepare_output(path: Path, *, folder: bool) -> None:
    """Create the parents of output `path`; OutputError (one line) when `path` is a folder
    and a file is wanted (or the reverse), a parent is a file, or the folder is not writable.
    """
    if path.is_dir() and not folder:
        raise OutputError(path, "is a folder; the output is a file (give a file name)")
    if path.exists() and not path.is_dir() and folder:
        raise OutputError(path, "is a file; the output is a folder (give a folder name)")
    for parent in path.parents:
        if parent.exists():
            if not parent.is_dir():
                raise OutputError(parent, f"is a file, not a folder: cannot write {path}")
            break
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(path.parent, f"cannot create the output folder: {_problem(exc)}") from exc


def _temporary(path: Path, *, folder: bool) -> Path:
    """A new hidden temporary beside `path` (mkstemp/mkdtemp), OutputError when refused."""
    try:
        if folder:
            return Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent))
        fd, name = tempfile.mkstemp(
            prefix=f".{path.stem}.", suffix=f".tmp{path.suffix}", dir=path.parent
        )
    except OSError as exc:
        raise OutputError(path.parent, f"cannot write in this folder: {_problem(exc)}") from exc
    os.close(fd)
    return Path(name)


def _replace(tmp: Path, path: Path) -> None:
    try:
        os.replace(tmp, path)
    except OSError as exc:
        raise OutputError(path, f"cannot write: {_problem(exc)}") from exc


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside `path`; rename it onto `path` only if the block succeeds.

    The temporary file keeps the final suffix so that libraries choosing a format by
    extension (ezc3d, OpenCV) behave as they would on the final name.
    """
    path = Path(path)
    prepare_output(path, folder=False)
    tmp = _temporary(path, folder=False)
    try:
        yield tmp
        _default_mode(tmp, directory=False)
        _replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_text(path: str | Path, text: str) -> Path:
    """`text` written to `path` as UTF-8 through atomic_path: the old file or the new one,
    never half of one. Returns the path."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(path)


@contextlib.contextmanager
def atomic_files(*paths: str | Path) -> Iterator[tuple[Path, ...]]:
    """Temporary paths for files that belong together (markers and their report); on
    success all are renamed in, as one commit.

    Each temporary has its target's name, in a hidden folder beside the target (writers that
    name the file inside it, as TRC does, or pick a format by suffix see the final name).
    Before the first rename a journal beside the first path lists the renames; it is deleted
    after the last. A process killed between the renames leaves the journal, and
    recover_files (run by the next atomic_files of the same first path, and by
    remove_stale_temporaries) finishes them: the files are then all old or all new. A
    process killed before leaves only hidden temporaries, removed by the next atomic_files.
    """
    targets = [Path(p) for p in paths]
    recover_files(targets[0])
    for path in targets:
        prepare_output(path, folder=False)
        for stale in path.parent.glob(f".{path.name}.*.tmp"):
            _remove(stale)
        remove_temporaries_of(path)  # what a killed atomic_path of the same file left
    folders: list[Path] = []
    try:
        for path in targets:
            folders.append(_temporary(path, folder=True))
        temps = tuple(f / p.name for f, p in zip(folders, targets, strict=True))
        yield temps
        for tmp in temps:
            _default_mode(tmp, directory=False)
        journal = _journal_of(targets[0])
        pairs = [[str(t.resolve()), str(p.resolve())] for t, p in zip(temps, targets, strict=True)]
        _write_journal(journal, pairs)
        for tmp, path in zip(temps, targets, strict=True):
            _replace(tmp, path)
        journal.unlink()
    finally:
        for folder in folders:
            shutil.rmtree(folder, ignore_errors=True)


def _journal_of(path: Path) -> Path:
    return path.with_name(f".{path.name}{COMMIT_SUFFIX}")


def _write_journal(journal: Path, pairs: list[list[str]]) -> None:
    """Write the journal itself atomically: it exists only once it is complete."""
    tmp = journal.with_name(journal.name + ".part")
    try:
        tmp.write_text(json.dumps(pairs), encoding="utf-8")
        _replace(tmp, journal)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def recover_files(path: str | Path) -> None:
    """Finish the renames of an atomic_files commit of `path` that a kill interrupted (its
    temporaries were complete before the journal was written)."""
    journal = _journal_of(Path(path))
    if not journal.exists():
        return
    try:
        pairs = json.loads(journal.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        pairs = []
    for tmp, target in pairs:
        if Path(tmp).exists():
            os.replace(tmp, target)
    journal.unlink(missing_ok=True)
    journal.with_name(journal.name + ".part").unlink(missing_ok=True)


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
    recover_dir(path)
    prepare_output(path, folder=True)
    tmp = _temporary(path, folder=True)
    try:
        yield tmp
        _default_mode(tmp, directory=True)
        if path.exists() or path.is_symlink():
            aside = aside_path(path)
            _replace(path, aside)
            _replace(tmp, path)
            _remove(aside)
        else:
            _replace(tmp, path)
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
    for journal in sorted(folder.rglob(f".*{COMMIT_SUFFIX}")):
        recover_files(journal.with_name(journal.name[1 : -len(COMMIT_SUFFIX)]))
    stale = [p for p in folder.rglob(".*.tmp*") if p.exists()]
    for path in stale:
        _remove(path)
    return stale
