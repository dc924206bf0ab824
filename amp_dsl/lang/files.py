"""Reading the files a skill names: regular files only, up to a size cap, symbolic link loops reported.

A FIFO, a device such as `/dev/zero` or a file of gigabytes would make a
plain `read_bytes` block or exhaust memory; every file the front end reads
(skills, used skills, world files, demonstrations) goes through `read_bytes`.
"""

from __future__ import annotations

import errno
import stat
from pathlib import Path
from typing import Optional

#: the largest file the front end reads (a skill, world file or demonstration)
MAX_FILE_BYTES = 10 * 1024 * 1024


class FileProblem(Exception):
    """Why a file cannot be read, as a phrase that completes "`FILE` ...": "does not exist"."""


def resolved(path: Path) -> Path:
    """The absolute path with symbolic links followed; FileProblem on a link loop or a NUL in the name."""
    try:
        return path.resolve()
    except (RuntimeError, OSError, ValueError) as error:  # Python 3.11 raises RuntimeError on loops, later ones OSError
        raise FileProblem(_reason(error)) from None


def same_file(a: Path, b: Path) -> bool:
    """Whether two paths name the same file (False when either cannot be resolved)."""
    try:
        return resolved(a) == resolved(b)
    except FileProblem:
        return False


def problem(path: Path, limit: int = MAX_FILE_BYTES) -> Optional[str]:
    """Why `path` is not a readable regular file of at most `limit` bytes, or None if it is one."""
    try:
        info = path.stat()
    except (OSError, ValueError) as error:  # ValueError: a NUL character in the name
        return _reason(error)
    if not stat.S_ISREG(info.st_mode):
        return "is a folder" if stat.S_ISDIR(info.st_mode) else "is not a regular file (a device or a pipe)"
    if info.st_size > limit:
        return _too_large(limit)
    return None


def _too_large(limit: int) -> str:
    return f"is larger than {limit // (1024 * 1024)} MB"


def read_bytes(path: Path) -> bytes:
    """The file's content; FileProblem unless it is a regular file of at most MAX_FILE_BYTES."""
    reason = problem(path)
    if reason is not None:
        raise FileProblem(reason)
    try:
        with open(path, "rb") as handle:
            data = handle.read(MAX_FILE_BYTES + 1)
    except OSError as error:
        raise FileProblem(_reason(error)) from None
    if len(data) > MAX_FILE_BYTES:  # it grew after the check
        raise FileProblem(_too_large(MAX_FILE_BYTES))
    return data


def _reason(error: BaseException) -> str:
    if isinstance(error, FileNotFoundError):
        return "does not exist"
    if isinstance(error, OSError) and error.errno == errno.ELOOP or isinstance(error, RuntimeError):
        return "is a symbolic link loop"
    if isinstance(error, ValueError):
        return "is not a file name (it holds a NUL character)"
    if isinstance(error, OSError) and error.strerror:
        return f"cannot be read ({error.strerror.lower()})"
    return f"cannot be read ({error})"
