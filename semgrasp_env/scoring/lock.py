"""One scoring run per output folder at a time: a lock file with its holder's name.

``DIR/run.lock`` is locked (``flock``) for as long as a run uses ``DIR``, and holds who
holds it (pid, host, start time, command). A second run on the same folder fails at once
with a message naming the holder. The kernel releases the lock when its holder dies,
however it dies (``kill -9`` included), so a lock left by a dead run is simply taken over
(:attr:`FolderLock.stale` says whose it was). The file stays in the folder (removing it
would let two runs lock two different files); when no run holds it, it is empty or names
a run that has ended.

Where the filesystem has no ``flock`` (some network filesystems), the holder's pid is
checked instead: a holder on this host that is no longer running is taken over, one
that still runs (or one on another host) refuses the folder.
"""

from __future__ import annotations

import datetime as _dt
import errno
import json
import os
import socket
import sys
import time
from pathlib import Path
from typing import Any

from semgrasp_env.scoring.results import ResultsError, os_error_message

__all__ = ["LOCK_NAME", "FolderLock", "FolderLockedError"]

LOCK_NAME = "run.lock"

#: How long a second run waits for the holder to have written its name (s).
_NAME_WAIT_S = 2.0


class FolderLockedError(ResultsError):
    """Another run holds the output folder.

    Attributes:
        holder: What the lock file says about the holder (pid, host, started, command),
            or {} if it could not be read.
    """

    def __init__(self, message: str, holder: dict[str, Any]) -> None:
        super().__init__(message)
        self.holder = holder


def _describe(holder: dict[str, Any]) -> str:
    if not holder:
        return "a process that has not written its name yet"
    parts = [f"pid {holder.get('pid', '?')} on {holder.get('host', '?')}"]
    if holder.get("started"):
        parts.append(f"started {holder['started']}")
    text = ", ".join(parts)
    if holder.get("command"):
        text += f": {holder['command']}"
    return text


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


class FolderLock:
    """The lock of one output folder; use :meth:`acquire` and :meth:`release` (or ``with``).

    Attributes:
        path: The lock file.
        stale: What the lock file said about an earlier holder that is gone (its lock
            was taken over), or None.
    """

    def __init__(self, path: Path, fd: int, stale: dict[str, Any] | None, kernel: bool) -> None:
        self.path = path
        self.stale = stale
        self._fd: int | None = fd
        self._kernel = kernel

    @classmethod
    def acquire(cls, out_dir: str | os.PathLike, command: str | None = None) -> FolderLock:
        """Lock ``out_dir`` (which must exist) for this process.

        Raises:
            FolderLockedError: Another run holds it (the message names it).
            ResultsError: The lock file cannot be created or written (a read-only folder,
                a full disk).
        """
        path = Path(out_dir) / LOCK_NAME
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
        except OSError as exc:
            raise ResultsError(
                f"cannot use the output folder: {os_error_message(exc, path)}"
            ) from None
        try:
            kernel = _flock(fd)
            if kernel is False:  # held by another process
                holder = _read(fd, wait=_NAME_WAIT_S)
                raise FolderLockedError(
                    f"{Path(out_dir)} is in use by another scoring run ({_describe(holder)}); "
                    "wait for it to finish, or pass another --out folder",
                    holder,
                )
            previous = _read(fd)
            if not kernel and previous and not cls._gone(previous):
                raise FolderLockedError(
                    f"{Path(out_dir)} is in use by another scoring run ({_describe(previous)}; "
                    "the folder's filesystem has no file locks, so this is what its lock "
                    f"file says: delete {path} if that run is over); or pass another --out",
                    previous,
                )
            stale = previous if previous and previous.get("state") != "released" else None
            me = {
                "pid": os.getpid(),
                "host": socket.gethostname(),
                "started": _dt.datetime.now().astimezone().isoformat(timespec="seconds"),
                "command": command or " ".join(sys.argv),
            }
            _write(fd, me)
        except BaseException as exc:
            os.close(fd)
            if isinstance(exc, OSError):
                raise ResultsError(
                    f"cannot use the output folder: {os_error_message(exc, path)}"
                ) from None
            raise
        return cls(path, fd, stale, bool(kernel))

    @staticmethod
    def _gone(holder: dict[str, Any]) -> bool:
        if holder.get("state") == "released":
            return True
        pid = holder.get("pid")
        if holder.get("host") != socket.gethostname() or not isinstance(pid, int):
            return False  # cannot tell: assume it runs
        return pid == os.getpid() or not _pid_alive(pid)

    def release(self) -> None:
        """Mark the lock released and unlock it (idempotent; never raises)."""
        if self._fd is None:
            return
        try:
            _write(self._fd, {"state": "released", "pid": os.getpid()})
        except OSError:
            pass  # a full disk: the kernel lock going away is what counts
        finally:
            os.close(self._fd)  # closing releases the flock
            self._fd = None

    def __enter__(self) -> FolderLock:
        return self

    def __exit__(self, *exc) -> None:
        self.release()


def _flock(fd: int) -> bool | None:
    """True: locked; False: another process holds it; None: no flock on this filesystem."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        return None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return False
    except OSError as exc:
        if exc.errno in (errno.ENOLCK, errno.EOPNOTSUPP, errno.ENOSYS, errno.EINVAL):
            return None
        raise
    return True


def _read(fd: int, wait: float = 0.0) -> dict[str, Any]:
    """The holder named in the lock file ({} if none); waits up to ``wait`` s for a holder
    that has just taken the lock to write its name."""
    end = time.monotonic() + wait
    while True:
        try:
            os.lseek(fd, 0, os.SEEK_SET)
            data = os.read(fd, 4096)
            holder = json.loads(data) if data.strip() else {}
        except (OSError, ValueError):
            holder = {}
        if not isinstance(holder, dict):
            holder = {}
        if holder or time.monotonic() >= end:
            return holder
        time.sleep(0.05)


def _write(fd: int, holder: dict[str, Any]) -> None:
    data = (json.dumps(holder) + "\n").encode("utf-8")
    os.ftruncate(fd, 0)
    os.lseek(fd, 0, os.SEEK_SET)
    os.write(fd, data)
    os.fsync(fd)
