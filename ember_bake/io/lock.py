"""The bake directory's lock: one bake (or ``--overwrite``, or ``--resume``) at a time per directory.

The lock is an exclusive :func:`fcntl.flock` on ``BAKE_DIR/.ember-bake.lock``, taken before the baker looks
at the directory and held until it is done. The file holds JSON naming the holder (host, pid, start time in
UTC, the command) so that a refused bake can say who holds it. The file itself is never removed: the lock is
the flock, not the file's existence, so an unlocked file left behind means nothing.

The kernel releases a flock when its process dies (``kill -9`` included), so on a local filesystem a lock
cannot go stale. On a network filesystem (NFS) a lock of a host that died may be kept by the server; then
``break_stale=True`` (``--break-lock``) removes the lock file and locks a new one. It refuses when the holder
is on this host and its pid is alive, since breaking a live bake's lock would let two bakes mix their frames.
"""
from __future__ import annotations

import datetime
import errno
import fcntl
import json
import os
import shlex
import socket
import sys
import time
from pathlib import Path

from ember_bake.errors import CacheError

LOCK_NAME = ".ember-bake.lock"
# A holder writes its record right after it takes the flock; a refused bake waits this long for it.
_RECORD_WAIT_S = 0.5


def describe_holder(record: dict | None) -> str:
    """``host H, pid P, started T (command: C)`` for a lock record; ``an unknown process`` without one."""
    if not record:
        return "an unknown process (the lock file names no holder)"
    text = f"host {record.get('host')!r}, pid {record.get('pid')}, started {record.get('started_utc')}"
    if record.get("command"):
        text += f" (command: {record['command']})"
    return text


def read_record(path: Path) -> dict | None:
    """The holder record in the lock file at ``path`` (None: empty, absent or not a record)."""
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8") or "null")
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def _pid_alive(pid) -> bool:
    try:
        os.kill(int(pid), 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's live process
        return True
    except (TypeError, ValueError, OverflowError):
        return False
    return True


class BakeLock:
    """``with BakeLock(directory, command=...):`` holds the directory's lock; CacheError (exit 3) when held.

    ``command`` is recorded for whoever is refused (default: this process's command line).
    """

    def __init__(self, directory, *, command: str | None = None, break_stale: bool = False):
        self.directory = Path(directory)
        self.path = self.directory / LOCK_NAME
        self.command = command if command is not None else shlex.join(sys.argv)
        self.break_stale = break_stale
        self._handle = None
        self.record: dict | None = None

    def acquire(self) -> "BakeLock":
        if self._handle is not None:
            return self
        handle = self._lock_current()
        if handle is None:
            holder = self._holder_record()
            if holder is None:  # an empty record: perhaps the holder has just finished (release empties it)
                handle = self._lock_current()
        if handle is None:
            if not self.break_stale:
                raise CacheError(
                    f"{self.directory}: another bake is using this directory: {describe_holder(holder)}. "
                    f"Wait for it to finish. If that process no longer runs (a network filesystem may keep "
                    f"the lock of a host that died), pass --break-lock to take the lock from it "
                    f"(lock file {self.path})")
            handle = self._break(holder)
        record = {"host": socket.gethostname(), "pid": os.getpid(),
                  "started_utc": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
                  "command": self.command}
        try:
            handle.seek(0)
            handle.truncate()
            handle.write(json.dumps(record) + "\n")
            handle.flush()
            os.fsync(handle.fileno())
        except OSError as error:
            handle.close()
            raise CacheError(f"{self.path}: cannot write the lock file ({error.strerror or error})") from None
        self._handle = handle
        self.record = record
        return self

    def _open(self):
        try:
            return open(self.path, "a+", encoding="utf-8")
        except OSError as error:
            raise CacheError(f"{self.path}: cannot open the bake directory's lock file "
                             f"({error.strerror or error})") from None

    def _lock_current(self):
        """A handle holding the flock of the file now at the path; None when another process holds it.

        A --break-lock elsewhere may replace the file between our open and our flock: then the new one is tried.
        """
        for _ in range(20):
            handle = self._open()
            state = self._try_lock(handle)
            if state == "locked":
                return handle
            handle.close()
            if state == "held":
                return None
        raise CacheError(f"{self.path}: the lock file keeps being replaced; is something removing it in a loop?")

    def _try_lock(self, handle) -> str:
        """``locked``, ``held`` (by another process) or ``replaced`` (locked a file no longer at the path)."""
        try:
            fcntl.flock(handle.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            return "held"
        except OSError as error:
            handle.close()
            if error.errno in (errno.ENOLCK, errno.EOPNOTSUPP, errno.EINVAL):
                raise CacheError(
                    f"{self.directory}: the filesystem does not support file locks (flock: {error.strerror}); "
                    "bake into a directory on a local filesystem, or one whose mount supports locks") from None
            raise CacheError(f"{self.path}: cannot lock the bake directory ({error.strerror or error})") from None
        try:
            same = os.fstat(handle.fileno()).st_ino == os.stat(self.path).st_ino
        except FileNotFoundError:
            same = False
        return "locked" if same else "replaced"

    def _holder_record(self) -> dict | None:
        deadline = time.monotonic() + _RECORD_WAIT_S
        while True:  # the holder may have the flock and not have written its record yet
            record = read_record(self.path)
            if record is not None or time.monotonic() > deadline:
                return record
            time.sleep(0.05)

    def _break(self, holder: dict | None):
        """--break-lock: the holder must not be a live process on this host; then a fresh lock file."""
        if holder and holder.get("host") == socket.gethostname() and _pid_alive(holder.get("pid")):
            raise CacheError(
                f"{self.directory}: --break-lock refused: the lock's holder is running on this host: "
                f"{describe_holder(holder)}; stop it (it saves its state at the next frame) or wait for it")
        try:
            os.unlink(self.path)
        except FileNotFoundError:
            pass
        except OSError as error:
            raise CacheError(f"{self.path}: cannot remove the stale lock file ({error.strerror})") from None
        handle = self._lock_current()
        if handle is None:  # a third bake took the new file first
            holder = self._holder_record()
            raise CacheError(f"{self.directory}: another bake took the lock while it was broken: "
                             f"{describe_holder(holder)}")
        return handle

    def release(self) -> None:
        """Empty the record and drop the flock (the file stays: see the module's docstring)."""
        handle, self._handle = self._handle, None
        if handle is None:
            return
        try:
            handle.seek(0)
            handle.truncate()
            handle.flush()
        except OSError:
            pass  # the lock goes with the descriptor anyway
        finally:
            handle.close()

    def __enter__(self) -> "BakeLock":
        return self.acquire()

    def __exit__(self, *exc) -> bool:
        self.release()
        return False
