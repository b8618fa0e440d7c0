"""One way to write a file: atomically (a temporary file in the same folder, then a rename), removed on failure.

Readers never see a half-written file, and a failed write (an exception, Ctrl-C) leaves neither a partial target
nor a stray temporary file. The file gets the mode a plain ``open()`` would give (0o666 less the umask), not
mkstemp's private 0o600.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path


def _umask_mode() -> int:
    """0o666 less the process umask."""
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


@contextmanager
def atomic_path(path: str | os.PathLike[str], *, suffix: str = ".tmp") -> Iterator[Path]:
    """Yield a temporary path next to ``path`` (its parent folders are created); write to it inside the block.
    On a normal exit it replaces ``path``; on any exception it is removed and the exception propagates.
    ``suffix``: the temporary file's suffix (writers that infer the format from it, e.g. matplotlib or PyAV,
    need the target's own suffix)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=suffix)
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        os.chmod(tmp_path, _umask_mode())
        os.replace(tmp_path, path)
    except BaseException:
        tmp_path.unlink(missing_ok=True)
        raise


def write_bytes(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically; returns the path."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def write_text(path: str | os.PathLike[str], text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically; returns the path."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(path)


# ---- probes: is an output writable? (checked before any work, so a long run never fails at its last write) ----
def _reason(exc: OSError) -> str:
    return exc.strerror or str(exc) or type(exc).__name__


def _existing_folder(path: Path, what: str) -> Path:
    """The nearest existing ancestor folder of ``path`` (which does not exist); refuses an ancestor that is a file."""
    from fjr_mujoco.errors import OutputError
    for parent in path.parents:
        if parent.exists() or parent.is_symlink():
            if not parent.is_dir():
                raise OutputError(f"{what} {path}: cannot be written: '{parent}' is a file, not a folder")
            return parent
    return Path(".")  # not reached for absolute or relative paths: '.' exists


def _probe(folder: Path, path: Path, what: str) -> None:
    """Create and remove a temporary file in the existing ``folder``: write permission, a read-only file system."""
    from fjr_mujoco.errors import OutputError
    try:
        fd, tmp = tempfile.mkstemp(dir=folder, prefix=".fjr-write-test-")
    except OSError as exc:
        where = "" if folder == path else f" (in '{folder}')"
        raise OutputError(f"{what} {path}: cannot be written{where}: {_reason(exc)}") from None
    os.close(fd)
    os.unlink(tmp)


def check_file_target(path: str | os.PathLike[str], *, what: str = "output") -> Path:
    """Refuse, before any work, a file ``path`` that could not be written atomically: it is a folder, one of its
    parents is a file, or the nearest existing folder is not writable (permission, read-only file system). Creates
    nothing. ``what``: how the message names it (an option such as ``--video``). Raises OutputError (a ValueError)."""
    from fjr_mujoco.errors import OutputError
    path = Path(path)
    if path.is_dir():
        raise OutputError(f"{what} {path}: is a folder; expected a file name")
    if path.exists() or path.is_symlink():
        _probe(path.parent, path, what)  # replaced by a rename in its folder: the folder must be writable
        return path
    _probe(_existing_folder(path, what), path, what)
    return path


def check_dir_target(path: str | os.PathLike[str], *, what: str = "output folder",
                     files: tuple[str, ...] = ()) -> Path:
    """Refuse, before any work, a folder ``path`` that could not be created or written: it is a file, one of its
    parents is a file, or the nearest existing folder is not writable; also each of ``files`` (names inside it)
    that is a folder. Creates nothing. Raises OutputError (a ValueError)."""
    from fjr_mujoco.errors import OutputError
    path = Path(path)
    if path.exists() or path.is_symlink():
        if not path.is_dir():
            raise OutputError(f"{what} {path}: is a file; expected a folder")
        for name in files:
            if (path / name).is_dir():
                raise OutputError(f"{what} {path}: '{path / name}' is a folder where a file is to be written")
        _probe(path, path, what)
        return path
    _probe(_existing_folder(path, what), path, what)
    return path
