"""Writing the tool's files: to a temporary file beside the target, synced, then renamed over it.

A reader never sees a half-written file, and a write that fails (a full disk,
a file-size limit, an interruption) leaves the previous version in place.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import stat
import tempfile
from pathlib import Path
from typing import IO, Iterator, Optional


class WriteError(Exception):
    """A file the tool was asked to write cannot be written (a usage or I/O problem: exit 2)."""


def check_writable(path: Path, folders: bool = False) -> None:
    """Raise WriteError unless `path` can be written: it is not a folder or a read-only file, and
    its folder accepts files (with `folders`, the folder may also be missing and creatable).
    Write bits are honoured even for root, who could otherwise replace a file its owner made
    read-only."""
    path = Path(path)
    if is_stream(path):  # `/dev/stdout` too: a link to a pipe has no folder to judge
        if not os.access(path, os.W_OK):
            raise WriteError(f"{path}: cannot be written (permission denied)")
        return
    if path.is_symlink():  # the write replaces the link's target (`replacing`): judge that
        target = Path(os.path.realpath(path))
        if target.is_symlink():
            raise WriteError(f"{path}: is a link that leads round in a loop")
        try:
            check_writable(target, folders)
        except WriteError as error:
            raise WriteError(f"{path} is a link to {error}")
        return
    if path.is_dir():
        raise WriteError(f"{path}: is a folder; name a file")
    if path.exists() and not _may_write(path):
        raise WriteError(f"{path}: the file is read-only")
    if folders:
        check_folder(path.parent, path)
    elif not path.parent.is_dir():
        found = "is a file, not a folder" if path.parent.exists() else "does not exist"
        raise WriteError(f"{path}: the folder {path.parent} {found}")
    elif not _may_write(path.parent):
        raise WriteError(f"{path}: the folder {path.parent} is read-only")


def is_stream(path: Path) -> bool:
    """Whether `path` is written in place, not replaced: a device or a pipe (a FIFO), or a link under
    /dev or /proc (`/dev/stdout`, whatever the shell made of it: replacing the file it was redirected to
    would drop what the shell appended there before)."""
    path = Path(path)
    if path.is_symlink() and str(path.absolute()).startswith(("/dev/", "/proc/")):
        return path.exists()
    return path.exists() and not path.is_file() and not path.is_dir()


def suffix_of(path: Path) -> str:
    """The suffix of the name that is written: a link's target (`/dev/stdout` redirected to a file), lower
    case; a device's or a pipe's none."""
    return Path(os.path.realpath(path)).suffix.lower()


def check_folder(folder: Path, subject: Optional[Path] = None) -> None:
    """Raise WriteError, naming `subject` (default: the folder), unless `folder` accepts files or
    can be created: its nearest existing ancestor is a folder that accepts them."""
    folder = Path(folder)
    subject = folder if subject is None else subject
    existing = folder
    while not existing.exists() and existing != existing.parent:
        if existing.is_symlink():  # mkdir would meet it as a file that exists
            raise WriteError(f"{subject}: " + ("" if existing == subject else f"{existing} ")
                             + "is a link to nothing (or a loop of links), not a folder")
        existing = existing.parent
    if not existing.is_dir():
        raise WriteError(f"{subject}: " + ("" if existing == subject else f"{existing} ") + "is a file, not a folder")
    if not _may_write(existing):
        raise WriteError(f"{subject}: the folder {existing} is read-only")


def _may_write(path: Path) -> bool:
    return os.access(path, os.W_OK) and bool(path.stat().st_mode & 0o222)


#: how much of a file's name its temporary file's name keeps: the rest (a dot, eight random characters and the
#: suffix) must fit too, however close to the 255-byte limit the name is
NAME_IN_TEMPORARY = 64


@contextlib.contextmanager
def replacing(path: Path, suffix: str = ".tmp", together: Optional[list] = None) -> Iterator[Path]:
    """A temporary path in `path`'s folder to write under any name-taking writer; when the block
    ends, the file is synced to disk and renamed over `path` (or, with `together`, staged there for
    `writing_together` to rename). On any failure the temporary file is removed and `path` is
    untouched. `suffix` ends the temporary name (for writers that choose the format by it); by
    default it is `.tmp`, so that no tool takes a leftover for a real file."""
    path = Path(path)
    if is_stream(path):  # nothing to replace
        try:
            yield path
        except BrokenPipeError:  # its reader stopped reading (`| head`): the command ends quietly
            raise
        except OSError as error:
            raise _write_error(path, error)
        return
    path = Path(os.path.realpath(path)) if path.is_symlink() else path  # the link stays, its target is replaced
    try:
        handle, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name[:NAME_IN_TEMPORARY]}.", suffix=suffix)
    except OSError as error:
        raise _write_error(path, error)
    os.close(handle)
    temporary = Path(name)
    try:
        yield temporary
        _sync(temporary)
        _keep_attributes(temporary, path)
        if together is None:
            _rename(temporary, path)
        else:
            together.append((temporary, path))
    except BaseException as error:  # an interruption too: no temporary file is left behind
        temporary.unlink(missing_ok=True)
        raise _write_error(path, error)


@contextlib.contextmanager
def writing_together() -> Iterator[list]:
    """Several files, each written through `replacing(..., together=staged)`, renamed over theirs in
    the order written once all are written: a failure on any leaves every previous version."""
    staged: list[tuple[Path, Path]] = []
    try:
        yield staged
        while staged:
            _rename(*staged[0])
            staged.pop(0)
    finally:
        for temporary, _ in staged:
            temporary.unlink(missing_ok=True)


@contextlib.contextmanager
def open_replacing(path: Path, mode: str = "w", together: Optional[list] = None, **kwargs) -> Iterator[IO]:
    """`open(path, mode)` for writing through `replacing`; a stream (`is_stream`) is appended to, as the
    shell's `>>` asks and as its `>` has already emptied it."""
    if is_stream(path):
        mode = mode.replace("w", "a")
    with replacing(path, together=together) as temporary, open(temporary, mode, **kwargs) as handle:
        yield handle


def write_text(path: Path, text: str, together: Optional[list] = None) -> None:
    with open_replacing(path, "w", together, encoding="utf-8", newline="") as handle:
        handle.write(text)


def save_png(figure, target) -> None:
    """A matplotlib figure as PNG into `target`: a file (replaced whole) or an open binary stream."""
    if isinstance(target, (str, Path)):
        with open_replacing(Path(target), "wb") as handle:
            figure.savefig(handle, format="png")
    else:
        figure.savefig(target, format="png")


def copy(source: Path, target: Path) -> None:
    """Copy `source` to `target` through `replacing`."""
    with replacing(target) as temporary:
        shutil.copyfile(source, temporary)


def _rename(temporary: Path, path: Path) -> None:
    try:
        os.replace(temporary, path)
    except OSError as error:
        temporary.unlink(missing_ok=True)
        raise _write_error(path, error)
    with contextlib.suppress(OSError):  # the rename itself survives a crash once the folder is synced
        _sync(path.parent)


def _write_error(path: Path, error: BaseException) -> BaseException:
    """An OSError as the WriteError that names `path`; anything else as it is."""
    if isinstance(error, OSError):
        return WriteError(f"{path}: cannot write: {error.strerror or error}")
    return error


def _sync(path: Path) -> None:
    handle = os.open(path, os.O_RDONLY)
    try:
        os.fsync(handle)
    finally:
        os.close(handle)


def _keep_attributes(temporary: Path, path: Path) -> None:
    """Give `temporary` the permissions and, where this process may, the owner of the file it replaces
    (root rewriting another user's skill left it root's), or a new file's permissions under the umask."""
    try:
        replaced = path.stat()
    except FileNotFoundError:
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(temporary, 0o666 & ~umask)
        return
    if (replaced.st_uid, replaced.st_gid) != (os.geteuid(), os.getegid()):
        with contextlib.suppress(OSError):  # only root may give a file away; the rest keep what they can
            os.chown(temporary, replaced.st_uid, replaced.st_gid)
    os.chmod(temporary, stat.S_IMODE(replaced.st_mode))  # after the owner: a chown clears setuid and setgid


__all__ = ["WriteError", "check_folder", "check_writable", "copy", "is_stream", "open_replacing", "replacing",
           "suffix_of", "write_text", "writing_together"]
