"""One training at a time in a folder: `FolderLock`, an exclusive `fcntl.flock` on the folder's
`train.lock`, held for the life of a training (docs/robustness.md, "One training a folder").

A second training into a locked folder (`--resume` and `--overwrite` included) is refused at
once, with an error naming the holder: the pid, host, command line and start time the holder
wrote into the lock file when it took the lock. The lock belongs to the open file, not to the
file's existence: a process that dies (SIGKILL, a crash) releases it with its open files, so a
lock file left behind blocks nothing. The file itself is never removed (removing it would let a
process still holding the old file and one creating a new one both hold "the" lock); its content
is cleared on release.

POSIX file locks (Linux, macOS); on a network file system the lock is only as good as the
server's locking.
"""

from __future__ import annotations

import fcntl
import json
import os
import shlex
import socket
import sys
import time
from datetime import datetime, timezone
from pathlib import Path

from atc_env.errors import InputError

LOCK_FILE = "train.lock"
# The holder writes who it is just after taking the lock: a refused process waits this long for it.
HOLDER_WAIT_S = 1.0


class FolderLocked(InputError):
    """The folder is held by another training (the message names it)."""


class FolderLock:
    """`with FolderLock(folder): ...`: the folder's lock, or FolderLocked at once naming its
    holder."""

    def __init__(self, folder: str | Path, what: str = "model folder") -> None:
        self.folder = Path(folder)
        self.path = self.folder / LOCK_FILE
        self.what = what
        self._fd: int | None = None

    def __enter__(self) -> FolderLock:
        self.acquire()
        return self

    def __exit__(self, *exc) -> None:
        self.release()

    def acquire(self) -> None:
        try:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o666)
        except OSError as err:
            raise InputError(
                f"cannot open the lock file {LOCK_FILE} ({err.strerror or err})", self.folder
            ) from err
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = read_holder(fd)
            os.close(fd)
            raise FolderLocked(
                f"another training holds this {self.what} ({describe(holder)}); a second one would "
                "mix its files with that one's, so it is refused (--resume and --overwrite too): "
                "wait for it to end, or stop it",
                self.folder,
            ) from None
        except OSError as err:
            os.close(fd)
            raise InputError(
                f"cannot lock {LOCK_FILE} ({err.strerror or err}): does this file system support "
                "file locks?",
                self.folder,
            ) from err
        record = {
            "pid": os.getpid(),
            "host": socket.gethostname(),
            "command": command_line(),
            "started": datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
        }
        os.ftruncate(fd, 0)
        os.pwrite(fd, (json.dumps(record) + "\n").encode("utf-8"), 0)
        os.fsync(fd)
        self._fd = fd

    def release(self) -> None:
        if self._fd is None:
            return
        fd, self._fd = self._fd, None
        try:
            os.ftruncate(
                fd, 0
            )  # no holder any more (a killed holder's name stays until the next one)
        finally:
            fcntl.flock(fd, fcntl.LOCK_UN)
            os.close(fd)


def command_line() -> str:
    """This process's command line, its program by name (`atc-irl train --out M ...`)."""
    argv = list(sys.argv) or ["python"]
    argv[0] = Path(argv[0]).name or argv[0]
    return shlex.join(argv)


def read_holder(fd: int) -> dict | None:
    """What the holder of a lock wrote into it (waiting up to HOLDER_WAIT_S for it), or None."""
    deadline = time.monotonic() + HOLDER_WAIT_S
    while True:
        try:
            holder = json.loads(os.pread(fd, 4096, 0).decode("utf-8"))
            if isinstance(holder, dict):
                return holder
        except (OSError, UnicodeDecodeError, json.JSONDecodeError):
            pass
        if time.monotonic() >= deadline:
            return None
        time.sleep(0.02)


def describe(holder: dict | None) -> str:
    if holder is None:
        return "a process that has not written its name into the lock file"
    return (
        f"pid {holder.get('pid', '?')} on host {holder.get('host', '?')}, "
        f"started {holder.get('started', '?')}: {holder.get('command', '?')}"
    )
