"""File-writing helpers: nothing partial is ever left at an output path."""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from muas.errors import MuasInputError


def _prepare_parent(path: Path) -> None:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise MuasInputError(f"cannot create the folder for {path}: {exc.strerror or exc}") from exc
    if not os.access(path.parent, os.W_OK):
        raise MuasInputError(f"cannot write {path}: folder {path.parent} is not writable")


def _prepare_file(path: Path) -> None:
    _prepare_parent(path)
    if path.is_dir():
        raise MuasInputError(f"cannot write {path}: it is a folder")


def _default_mode(base: int = 0o666) -> int:
    """The mode a plain ``open(path, "w")`` (0o666) or ``mkdir`` (0o777) would give."""
    umask = os.umask(0o022)
    os.umask(umask)
    return base & ~umask


def _temporary_file(path: Path) -> Path:
    try:
        fd, name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as exc:
        raise MuasInputError(f"cannot write {path}: {exc.strerror or exc}") from exc
    # mkstemp makes the file private (0600); the result is an ordinary output file.
    os.fchmod(fd, _default_mode())
    os.close(fd)
    return Path(name)


def ensure_writable(path: Path) -> None:
    """Fail now, before any long work, if the file ``path`` cannot be written.

    Creates the parent folder if needed and a probe file beside ``path``
    (removed at once); raises :class:`MuasInputError` naming the path.
    """
    path = Path(path)
    _prepare_file(path)
    _temporary_file(path).unlink()


@contextmanager
def atomic_path(path: Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it onto ``path`` on success.

    On any exception the temporary file is removed and ``path`` is untouched.
    """
    path = Path(path)
    _prepare_file(path)
    tmp = _temporary_file(path)
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def check_output_directory(path: Path, marker: str) -> None:
    """Fail now if ``path`` cannot become an output folder (see :func:`atomic_directory`)."""
    path = Path(path)
    _prepare_parent(path)
    if path.exists() and not path.is_dir():
        raise MuasInputError(f"cannot write the folder {path}: a file is in the way")
    if path.is_dir() and any(path.iterdir()) and not (path / marker).exists():
        raise MuasInputError(
            f"{path} exists and is not a folder muas wrote (no {marker}); "
            "give a new or empty folder"
        )


@contextmanager
def atomic_directory(path: Path, marker: str) -> Iterator[Path]:
    """Yield a temporary folder beside ``path``; it replaces ``path`` on success.

    An existing ``path`` is replaced whole only once the new content is
    complete, and only if it is empty or holds ``marker`` (a file muas writes
    there): a user's folder of other files is never replaced. On failure the
    temporary folder is removed and ``path`` is untouched.
    """
    path = Path(path)
    check_output_directory(path, marker)
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent))
    # mkdtemp makes the folder private (0700); the result is an ordinary output folder.
    tmp.chmod(_default_mode(0o777))
    try:
        yield tmp
        if path.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{path.name}.", suffix=".old", dir=path.parent))
            os.replace(path, old / path.name)
            os.replace(tmp, path)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, path)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
