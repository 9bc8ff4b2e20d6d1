"""Files that are whole or absent, and directories one process writes at a time.

``atomic_path`` is the one way robolab writes a file that a reader may see: the writer
fills a temporary name beside the target (same directory, so the rename cannot cross a
file system), the data is flushed to disk, and ``os.replace`` moves it into place. If the
writer fails, or the disk is full, the temporary file is removed and the target keeps its
old content (or stays absent). A full disk becomes :class:`DiskFullError`, whose message
names the directory, instead of a bare ``[Errno 28]``.

:func:`check_output` is the one check of an output path that every command makes before
it starts work, so that a bad ``--out`` fails at once with what to change.

``DirectoryLock`` is an advisory ``flock`` on ``<dir>/.lock``: the kernel drops it when the
process ends, however it ends (``kill -9`` included), so a crashed run is never left locked.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import os
from collections.abc import Iterator
from pathlib import Path

__all__ = [
    "OUTPUT_KINDS",
    "DirectoryLock",
    "DirectoryLockedError",
    "DiskFullError",
    "atomic_path",
    "atomic_write_bytes",
    "atomic_write_text",
    "check_output",
    "disk_full_error",
    "input_file_problem",
    "is_disk_full",
]


class DiskFullError(OSError):
    """No space left on the device that a file was being written to."""


class DirectoryLockedError(RuntimeError):
    """Another process holds the directory's lock."""


def is_disk_full(exc: BaseException) -> bool:
    """Whether ``exc`` (or an error it was raised from) is ENOSPC or EDQUOT."""
    seen: set[int] = set()
    while exc is not None and id(exc) not in seen:
        seen.add(id(exc))
        if isinstance(exc, DiskFullError) or (
            isinstance(exc, OSError) and exc.errno in (errno.ENOSPC, errno.EDQUOT)
        ):
            return True
        exc = exc.__cause__ or exc.__context__  # type: ignore[assignment]
    return False


def disk_full_error(path: str | Path) -> DiskFullError:
    """The error to raise when writing ``path`` ran out of space."""
    where = Path(path).resolve().parent
    return DiskFullError(
        errno.ENOSPC,
        f"no space left on {where} while writing {Path(path).name}: free some space "
        "(or choose another directory) and run the command again",
    )


OUTPUT_KINDS = ("file", "directory")


def check_output(
    path: str | Path,
    kind: str = "file",
    flag: str = "--out",
    suffixes: tuple[str, ...] = (),
) -> Path:
    """``path`` if a command can write its output there, else a ValueError that says why, to
    be raised before any work: a directory where a file goes (or a file where a directory
    goes), a parent that is a file, a place that cannot be written (permissions, a read-only
    file system), or a file name without one of ``suffixes``. Missing directories are fine:
    the writers make them."""
    if kind not in OUTPUT_KINDS:
        raise ValueError(f"kind must be one of {OUTPUT_KINDS}, got {kind!r}")
    path = Path(path)
    if kind == "file":
        if path.is_dir():
            name = f"name{suffixes[0]}" if suffixes else "a file name"
            raise ValueError(
                f"{flag} {path} is a directory: give a file to write, e.g. {path / name}"
            )
        if suffixes and path.suffix.lower() not in suffixes:
            raise ValueError(f"{flag} {path}: the file name must end in {' or '.join(suffixes)}")
    elif path.exists() and not path.is_dir():
        raise ValueError(
            f"{flag} {path} is a file, not a directory: give a directory (it is made if "
            "missing), or remove the file"
        )
    # The nearest existing directory is where the writers make what is missing.
    base = path if kind == "directory" else path.parent
    while not base.exists() and base != base.parent:
        base = base.parent
    if not base.is_dir():
        raise ValueError(f"{flag} {path}: {base} is a file, not a directory; choose another place")
    if not os.access(base, os.W_OK | os.X_OK):
        raise ValueError(
            f"{flag} {path}: {base} cannot be written (permissions or a read-only file "
            "system); choose another place"
        )
    return path


def input_file_problem(path: str | Path, what: str) -> str | None:
    """What is wrong with ``path`` as a file to read (``what``: "sweep spec", "config file"),
    or None: it does not exist, or it is a directory (with the files it holds that could be
    meant, so the message says which to give)."""
    path = Path(path)
    if path.is_file():
        return None
    if path.is_dir():
        inside = sorted(p.name for p in path.iterdir() if p.suffix in (".yaml", ".yml"))
        hint = f" (it holds {', '.join(inside[:5])}{' ...' if len(inside) > 5 else ''})"
        return (
            f"{what} {str(path)!r} is a directory, not a file{hint if inside else ''}; "
            "give the YAML file itself"
        )
    if path.exists():
        return f"{what} {str(path)!r} is not a regular file; give a YAML file"
    return f"{what} {str(path)!r} does not exist"


def _part_name(path: Path) -> Path:
    # Keep the suffix: np.savez and SB3's save append theirs when it is missing.
    return path.with_name(f".{path.stem}.part{path.suffix}")


@contextlib.contextmanager
def atomic_path(path: str | Path, *, fsync: bool = True) -> Iterator[Path]:
    """Yield a temporary path to write; on success it replaces ``path`` in one step.

    ::

        with atomic_path(run / "q_table.npz") as tmp:
            np.savez(tmp, q=q)

    On any exception the temporary file is removed and the exception propagates (a full
    disk as :class:`DiskFullError`); ``path`` is untouched.
    """
    path = Path(path)
    tmp = _part_name(path)
    try:
        yield tmp
        if fsync and tmp.is_file():
            fd = os.open(tmp, os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)
        os.replace(tmp, path)
    except BaseException as exc:
        with contextlib.suppress(OSError):
            tmp.unlink()
        if is_disk_full(exc) and not isinstance(exc, DiskFullError):
            raise disk_full_error(path) from exc
        raise


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (see :func:`atomic_path`)."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def atomic_write_text(path: str | Path, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically (see :func:`atomic_path`)."""
    atomic_write_bytes(path, text.encode("utf-8"))


class DirectoryLock:
    """An exclusive lock on a directory for as long as one process writes it.

    ::

        with DirectoryLock(run, what="run"):
            ...  # nobody else writes run/ meanwhile

    A second process gets :class:`DirectoryLockedError` at once (it does not wait), with
    the holder's pid when the holder wrote it.
    """

    FILE = ".lock"

    def __init__(self, directory: str | Path, what: str = "directory") -> None:
        self.directory = Path(directory)
        self.what = what
        self._fd: int | None = None

    @property
    def locked(self) -> bool:
        return self._fd is not None

    def acquire(self) -> DirectoryLock:
        if self._fd is not None:
            return self
        path = self.directory / self.FILE
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.read(fd, 64).decode("ascii", "replace").strip()
            os.close(fd)
            by = f" (pid {holder})" if holder.isdigit() else ""
            raise DirectoryLockedError(
                f"{self.directory} is in use by another robolab process{by}: wait for it "
                f"to finish or stop it, then try again; one process writes a {self.what} "
                "at a time"
            ) from None
        os.ftruncate(fd, 0)
        os.write(fd, str(os.getpid()).encode("ascii"))
        self._fd = fd
        return self

    def release(self) -> None:
        if self._fd is None:
            return
        fd, self._fd = self._fd, None
        with contextlib.suppress(OSError):
            os.ftruncate(fd, 0)
        fcntl.flock(fd, fcntl.LOCK_UN)
        os.close(fd)

    def __enter__(self) -> DirectoryLock:
        return self.acquire()

    def __exit__(self, *exc: object) -> None:
        self.release()
