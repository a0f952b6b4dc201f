"""Atomic file and folder writes, and output checks made before any long computation.

The one home of "a failure leaves the old result intact and says so" (every writer in lfd uses
these functions):

- :func:`write_text` / :func:`write_bytes` / :func:`write_json`: the content goes to a temporary
  file in the target's own folder (same file system), is flushed and ``fsync``-ed, then
  ``os.replace``-d over the target (atomic on POSIX), and the folder is ``fsync``-ed. A failure at
  any point (a full disk, a read-only folder, Ctrl-C) removes the temporary file and raises
  :class:`DataError` naming the target and saying the old file is unchanged.
- :func:`atomic_path`: a context manager yielding a temporary path to hand to a library that
  writes by name (``matplotlib``'s ``savefig``, ``np.savez``, Graphviz), renamed on success.
- :func:`replace_directory`: a folder written aside (``.<name>.new-<pid>`` beside it) and swapped
  in only when complete; an old folder is moved away first and deleted only after the swap, and
  moved back if the swap fails.
- :func:`check_output_file` / :func:`check_output_dir`: what every command calls for its outputs
  BEFORE it computes: the parent exists and is writable, the target is of the right kind, and an
  existing target is refused unless ``overwrite``.
"""
from __future__ import annotations

import contextlib
import json
import os
import pathlib
import shutil
import tempfile
from typing import Any, Callable, Iterator

from lfd_data.model import DataError

PathLike = str | os.PathLike


def _fsync_dir(folder: pathlib.Path) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _why(exc: BaseException) -> str:
    if isinstance(exc, OSError):
        return exc.strerror or str(exc)
    return str(exc) or type(exc).__name__


@contextlib.contextmanager
def atomic_path(path: PathLike, suffix: str | None = None) -> Iterator[pathlib.Path]:
    """Yield a temporary path beside ``path``; on normal exit it replaces ``path`` atomically.

    ``suffix`` (default: ``path``'s own) keeps libraries that choose a format by the file name
    (``savefig``) working. On any exception the temporary file is removed, ``path`` is left as it
    was, and an ``OSError`` becomes a :class:`DataError` saying so.
    """
    target = pathlib.Path(path)
    folder = target.parent if str(target.parent) else pathlib.Path(".")
    sfx = target.suffix if suffix is None else suffix
    try:
        fd, tmp_name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=f".tmp{sfx}", dir=folder)
    except OSError as exc:
        raise DataError(f"cannot write {target}: {_why(exc)}") from exc
    os.close(fd)
    tmp = pathlib.Path(tmp_name)
    try:
        yield tmp
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        if target.is_dir():
            raise DataError(f"cannot write {target}: it is a folder")
        os.replace(tmp, target)
    except BaseException as exc:
        with contextlib.suppress(OSError):
            tmp.unlink()
        if isinstance(exc, OSError):
            kept = " (the old file is unchanged)" if target.exists() else ""
            raise DataError(f"cannot write {target}: {_why(exc)}{kept}") from exc
        raise
    _fsync_dir(folder)


def write_bytes(path: PathLike, data: bytes) -> pathlib.Path:
    """Write ``data`` to ``path`` atomically (see the module docstring)."""
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()
    return pathlib.Path(path)


def write_text(path: PathLike, text: str) -> pathlib.Path:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    return write_bytes(path, text.encode("utf-8"))


def write_json(path: PathLike, data: Any, indent: int | None = 1, **kwargs) -> pathlib.Path:
    """Serialise ``data`` first (a serialisation error never touches the file), then write atomically."""
    return write_text(path, json.dumps(data, indent=indent, **kwargs))


def write_with(path: PathLike, writer: Callable[[pathlib.Path], Any], suffix: str | None = None) -> pathlib.Path:
    """``writer(tmp_path)`` writes the file by name (e.g. ``fig.savefig``); renamed onto ``path``."""
    with atomic_path(path, suffix=suffix) as tmp:
        writer(tmp)
    return pathlib.Path(path)


# -- folders ----------------------------------------------------------------------------------
def staging_directory(path: PathLike) -> pathlib.Path:
    """A new, empty folder beside ``path`` to build its replacement in (hidden name)."""
    target = pathlib.Path(path)
    folder = target.parent if str(target.parent) else pathlib.Path(".")
    try:
        return pathlib.Path(tempfile.mkdtemp(prefix=f".{target.name}.new-", dir=folder))
    except OSError as exc:
        raise DataError(f"cannot write {target}: {_why(exc)}") from exc


def replace_directory(staged: PathLike, path: PathLike) -> pathlib.Path:
    """Swap the complete folder ``staged`` in as ``path`` (the old one, if any, is removed after).

    Both lie in the same parent folder. The old folder is renamed aside, the staged one renamed
    into place, then the old one deleted: at every moment either the old or the new folder is at
    ``path`` (a crash between the two renames leaves the old one beside it under a hidden name).
    """
    staged, target = pathlib.Path(staged), pathlib.Path(path)
    for f in staged.rglob("*"):
        if f.is_file():
            with open(f, "rb") as fh:
                os.fsync(fh.fileno())
    old = None
    try:
        if target.exists() or target.is_symlink():
            if not target.is_dir():
                raise DataError(f"cannot write {target}: it exists and is not a folder")
            old = pathlib.Path(tempfile.mkdtemp(prefix=f".{target.name}.old-", dir=target.parent))
            os.rmdir(old)
            os.replace(target, old)
        os.replace(staged, target)
    except OSError as exc:
        if old is not None and not target.exists():
            os.replace(old, target)
        raise DataError(f"cannot replace {target}: {_why(exc)} (the old one is unchanged)") from exc
    _fsync_dir(target.parent if str(target.parent) else pathlib.Path("."))
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)
    return target


@contextlib.contextmanager
def directory_aside(path: PathLike) -> Iterator[pathlib.Path]:
    """Yield an empty staging folder; on normal exit it replaces ``path`` (:func:`replace_directory`).

    On an exception the staging folder is deleted and ``path`` is untouched.
    """
    staged = staging_directory(path)
    target = pathlib.Path(path)
    try:
        yield staged
        replace_directory(staged, path)
    except (OSError, DataError) as exc:   # e.g. a full disk half-way: say what is kept
        shutil.rmtree(staged, ignore_errors=True)
        why = _why(exc) if isinstance(exc, OSError) else str(exc).replace(str(staged), str(target))
        kept = " (the old one is unchanged)" if target.exists() and "unchanged" not in why else ""
        raise DataError(f"cannot write {target}: {why}{kept}" if isinstance(exc, OSError) else f"{why}{kept}") from exc
    except BaseException:
        shutil.rmtree(staged, ignore_errors=True)
        raise


# -- output checks (before computing) ---------------------------------------------------------
def _check_parent(target: pathlib.Path, what: str) -> None:
    parent = target.parent if str(target.parent) else pathlib.Path(".")
    if not parent.exists():
        raise DataError(f"cannot write {what} {target}: folder {parent} does not exist")
    if not parent.is_dir():
        raise DataError(f"cannot write {what} {target}: {parent} is not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise DataError(f"cannot write {what} {target}: folder {parent} is not writable")


def check_output_file(path: PathLike, overwrite: bool = False, what: str = "output") -> pathlib.Path:
    """Check ``path`` can be written as a file, refusing an existing one unless ``overwrite``."""
    target = pathlib.Path(path)
    if str(path) == "" or target.name in ("", ".", ".."):
        raise DataError(f"{what} {str(path)!r} is not a file name")
    if target.is_dir():
        raise DataError(f"cannot write {what} {target}: it is a folder")
    _check_parent(target, what)
    if target.exists() and not overwrite:
        raise DataError(f"{what} {target} exists already (use --overwrite to replace it)")
    if target.exists() and not os.access(target, os.W_OK) and not os.access(target.parent or ".", os.W_OK):
        raise DataError(f"cannot write {what} {target}: not writable")
    return target


def check_output_dir(path: PathLike, overwrite: bool = False, what: str = "output folder",
                     allow_empty: bool = True) -> pathlib.Path:
    """Check ``path`` can be (re)written as a folder: the nearest existing parent is writable; an
    existing non-empty folder is refused unless ``overwrite`` (an empty one is fine with
    ``allow_empty``); an existing file is always refused."""
    target = pathlib.Path(path)
    if str(path) == "" or target.name in ("", ".", ".."):
        target = target.resolve()
    if target.exists() and not target.is_dir():
        raise DataError(f"cannot write {what} {target}: it is a file, not a folder")
    if not target.exists():  # created with its missing parents: the nearest existing one must be writable
        ancestor = target.absolute().parent
        while not ancestor.exists():
            ancestor = ancestor.parent
        if not ancestor.is_dir():
            raise DataError(f"cannot write {what} {target}: {ancestor} is not a folder")
        if not os.access(ancestor, os.W_OK | os.X_OK):
            raise DataError(f"cannot write {what} {target}: folder {ancestor} is not writable")
        return target
    _check_parent(target, what)
    if target.is_dir():
        if not os.access(target, os.W_OK | os.X_OK):
            raise DataError(f"cannot write {what} {target}: not writable")
        if not overwrite and not (allow_empty and not any(target.iterdir())):
            raise DataError(f"{what} {target} exists already and is not empty (use --overwrite to replace it)")
    return target
