"""The run directory's lock (``.lock``, ``fcntl.flock``): one process writes a run at a time."""

from __future__ import annotations

import contextlib
import errno
import os
from pathlib import Path


from mechatron.experiments.config import LOCK, RunInUseError


class _RunLock:
    """``fcntl.flock`` (exclusive, non-blocking) on ``out_dir/.lock`` for a ``with`` block."""

    def __init__(self, out_dir: Path):
        self.path = out_dir / LOCK
        self.fd: int | None = None

    def __enter__(self) -> "_RunLock":
        import fcntl

        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as error:
            os.close(fd)
            if error.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                raise RunInUseError(_in_use_message(self.path.parent)) from None
            raise
        with contextlib.suppress(OSError):  # who holds it, for the message above (rewritten only if it changed)
            pid = f"{os.getpid()}\n".encode()
            if os.pread(fd, 64, 0) != pid:
                os.ftruncate(fd, 0)
                os.pwrite(fd, pid, 0)
        self.fd = fd
        return self

    def __exit__(self, *exc) -> None:
        import fcntl

        if self.fd is not None:
            with contextlib.suppress(OSError):
                fcntl.flock(self.fd, fcntl.LOCK_UN)
            os.close(self.fd)
            self.fd = None


def _in_use_message(out_dir: Path) -> str:
    holder = ""
    with contextlib.suppress(OSError, ValueError):
        pid = int((out_dir / LOCK).read_text().strip())
        holder = f" (process {pid})"
    return f"run directory {out_dir} is in use by another process{holder}; wait for it to finish or stop it first"


def _refuse_if_locked(out_dir: Path) -> None:
    """Raise :class:`RunInUseError` if ``out_dir/.lock`` is held, without creating anything."""
    import fcntl

    path = out_dir / LOCK
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError as error:
        if error.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
            raise RunInUseError(_in_use_message(out_dir)) from None
        raise
    else:
        fcntl.flock(fd, fcntl.LOCK_UN)
    finally:
        os.close(fd)
