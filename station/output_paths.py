"""Output folders and files of the CLI jobs: checked before any work, written atomically.

:func:`check_output_dir` and :func:`check_output_file` refuse, in one line, an output that
cannot be written (a file where a folder is wanted, a read-only folder, a parent that is a
file), so a job fails before it simulates anything. :func:`staged_dir` writes a job's folder
into a temporary sibling and swaps it in only when the job succeeds.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path

from station.errors import StationError


class OutputPathError(StationError, ValueError):
    """An output folder or file cannot be created or written."""


def _nearest_existing(path: Path) -> Path:
    p = path
    while not p.exists() and not p.is_symlink():
        p = p.parent
    return p


def _check_creatable(path: Path, flag: str, kind: str) -> None:
    """``path`` does not exist: its nearest existing ancestor must be a writable folder."""
    base = _nearest_existing(path.absolute())
    if not base.is_dir():
        raise OutputPathError(
            f"{flag} {str(path)!r} cannot be created: {str(base)!r} is a file, not a folder; "
            f"give a {kind} path under an existing folder"
        )
    if not os.access(base, os.W_OK | os.X_OK):
        raise OutputPathError(
            f"{flag} {str(path)!r} cannot be created: folder {str(base)!r} is not writable; "
            f"give a {kind} path in a folder you can write to"
        )


def check_output_dir(
    path: str | Path,
    flag: str = "--out",
    replaceable: Callable[[Path], bool] | None = None,
    what: str = "",
) -> Path:
    """Refuse an output folder that cannot be written; return it as a Path.

    Valid: a path that does not exist yet under a writable folder, or an existing writable
    folder. With ``replaceable`` (the folder will be replaced as a whole), an existing
    non-empty folder must also satisfy it; ``what`` names what it must hold.
    """
    path = Path(path)
    if path.exists() or path.is_symlink():
        if not path.is_dir():
            raise OutputPathError(
                f"{flag} {str(path)!r} is an existing file, not a folder; give a folder path "
                "(new, or an existing folder to write into)"
            )
        if not os.access(path, os.W_OK | os.X_OK):
            raise OutputPathError(
                f"{flag} {str(path)!r} is a folder that is not writable; give a writable "
                "folder or a new path"
            )
        if replaceable is not None:
            parent = path.absolute().parent
            if not os.access(parent, os.W_OK | os.X_OK):
                raise OutputPathError(
                    f"{flag} {str(path)!r} cannot be replaced: its parent folder "
                    f"{str(parent)!r} is not writable"
                )
            if any(path.iterdir()) and not replaceable(path):
                raise OutputPathError(
                    f"{flag} {str(path)!r} is a non-empty folder that is not {what}; it would "
                    "be replaced: give a new or empty folder, or a previous output"
                )
        return path
    _check_creatable(path, flag, "folder")
    return path


def check_output_file(path: str | Path, flag: str) -> Path:
    """Refuse an output file path that cannot be written (a folder, a read-only file or
    folder, a parent that is a file); return it as a Path."""
    path = Path(path)
    if path.is_dir():
        raise OutputPathError(f"{flag} {str(path)!r} is a folder; give a file path")
    if path.exists():
        if not os.access(path, os.W_OK):
            raise OutputPathError(f"{flag} {str(path)!r} is a file that is not writable")
        return path
    _check_creatable(path, flag, "file")
    return path


@contextlib.contextmanager
def staged_dir(path: str | Path) -> Iterator[Path]:
    """Yield a new temporary folder beside ``path``; on success it replaces ``path`` (an
    existing folder there is removed as a whole), on error it is removed and ``path`` is
    left as it was (folders created for it are removed again)."""
    path = Path(path).absolute()
    if path.is_symlink():  # replace the folder it points to, not the link
        path = path.resolve()
    created = []  # missing ancestors this call creates, deepest first
    p = path.parent
    while not p.exists():
        created.append(p)
        p = p.parent
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.new-", dir=path.parent))
    try:
        yield tmp
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        for d in created:
            with contextlib.suppress(OSError):
                d.rmdir()
        raise
    os.chmod(tmp, 0o777 & ~_umask())  # mkdtemp makes it 0700; a folder made by mkdir is not
    if path.exists():
        old = Path(tempfile.mkdtemp(prefix=f".{path.name}.old-", dir=path.parent))
        os.rename(path, old / path.name)
        os.rename(tmp, path)
        shutil.rmtree(old, ignore_errors=True)
    else:
        os.rename(tmp, path)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask
