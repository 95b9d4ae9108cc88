"""An exclusive advisory lock on a run directory (``fcntl.flock`` on ``RUN_DIR/.jaxrl-lock``).

The training process holds it for its whole life and writes its PID into the file. The kernel
drops the lock when the process ends, however it ends (SIGKILL included), so a stale lock file
never blocks a resume; the file itself is left in place (deleting a lock file races with a
process about to lock it).
"""

from __future__ import annotations

import fcntl
import os
import socket
from pathlib import Path


class RunLocked(ValueError):
    """Another process holds the run directory's lock."""


class RunLock:
    """``with RunLock(path): ...`` or :meth:`acquire` / :meth:`release`."""

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        self._fd: int | None = None

    def holder(self) -> str:
        """What the lock file says about its holder (``"PID 123 on host"``)."""
        try:
            text = self.path.read_text().strip()
        except OSError:
            return "an unknown process"
        return text or "an unknown process"

    def acquire(self) -> None:
        """Take the lock without waiting; :class:`RunLocked` names the holder's PID."""
        if self._fd is not None:
            return
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise RunLocked(
                f"{self.path.parent} is in use by {self.holder()} (lock {self.path}); wait for "
                "it to finish or stop that process"
            ) from None
        except BaseException:
            os.close(fd)
            raise
        os.ftruncate(fd, 0)
        os.write(fd, f"PID {os.getpid()} on {socket.gethostname()}\n".encode())
        os.fsync(fd)
        self._fd = fd

    def release(self) -> None:
        if self._fd is not None:
            fd, self._fd = self._fd, None
            fcntl.flock(fd, fcntl.LOCK_UN)
            os.close(fd)

    @property
    def held(self) -> bool:
        return self._fd is not None

    def __enter__(self) -> RunLock:
        self.acquire()
        return self

    def __exit__(self, *exc) -> None:
        self.release()


__all__ = ["RunLock", "RunLocked"]
