"""Who owns a stage or variant folder while it is written: one lock file per folder.

A stage key (``.stages/<stage>/.<key>.lock``) or a variant (``<recipe>/.<variant-id>.lock``) is
written by whoever holds its lock *exclusively*; a run that re-uses a finished stage holds it
*shared* until its variant folder is assembled, so nobody replaces a stage while it is read.
The lock is a ``flock`` on the lock file: the kernel (or, on NFS, the file server through its
lock protocol) releases it when its holder dies, however it dies, so "the owner is dead" is
decided by the lock itself, on this host and on others. A lock is never broken because it is
old: a long solve on another host is indistinguishable from a dead one by age, and NFSv4
already drops the locks of a client that stopped renewing its lease (about 90 s). The holder
writes ``{host, boot, pid, start, since}`` into the lock file (and into its temporary folder,
:data:`OWNER`): used to say whom a run waits for, and, on the same host, as a second check
(pid alive and started at that time) before removing a temporary.

Two threads of one process (a Dask worker with several threads) are kept apart by an
in-process reader/writer guard as well, since POSIX locks (what flock becomes on NFS) do not
exclude each other within one process. On a file system without working locks a warning is
logged once and folders are written unlocked (the pre-lock behaviour).
"""
from __future__ import annotations

import errno
import json
import logging
import os
import socket
import threading
import time
from pathlib import Path

try:
    import fcntl
except ImportError:            # Windows: no flock; folders are written unlocked (warned)
    fcntl = None  # type: ignore[assignment]

log = logging.getLogger("foldgen")

OWNER = ".owner.json"
HOST = socket.gethostname()


def _boot_id() -> str | None:
    try:
        return Path("/proc/sys/kernel/random/boot_id").read_text().strip()
    except OSError:
        return None


BOOT = _boot_id()


def _start_time(pid: int) -> str | None:
    """The process's start time in clock ticks since boot (tells a reused pid apart), or None."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    return stat.rsplit(")", 1)[1].split()[19]


def owner_record() -> dict:
    """This process as an owner: host, boot id, pid, process start time, wall-clock time."""
    pid = os.getpid()
    return {"host": HOST, "boot": BOOT, "pid": pid, "start": _start_time(pid),
            "since": round(time.time(), 3)}


def read_owner(path: Path) -> dict | None:
    """An owner record written by :func:`owner_record` (lock file or OWNER file), or None."""
    try:
        data = json.loads(Path(path).read_text() or "null")
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) and "pid" in data else None


def owner_alive(owner: dict | None) -> bool | None:
    """True / False when ``owner`` is a process of this host (running / gone), None when that
    cannot be told here (another host, or no record)."""
    if not owner or owner.get("host") != HOST or (owner.get("boot") and BOOT
                                                  and owner["boot"] != BOOT):
        if owner and owner.get("host") == HOST:
            return False        # same host name, another boot: the process is gone
        return None
    pid = int(owner.get("pid", 0))
    if pid <= 0:
        return None
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        pass                    # exists, another user's
    start = _start_time(pid)
    if owner.get("start") and start and owner["start"] != start:
        return False            # the pid was reused
    return True


def describe(owner: dict | None) -> str:
    if not owner:
        return "another run"
    since = time.strftime("%H:%M:%S", time.localtime(owner.get("since", 0)))
    return f"pid {owner.get('pid')} on {owner.get('host')} (since {since})"


class _Guard:
    """Reader/writer exclusion between threads of this process, per lock path."""

    def __init__(self):
        self.cond = threading.Condition()
        self.readers = 0
        self.writer = False

    def acquire(self, shared: bool, blocking: bool) -> bool:
        with self.cond:
            while self.writer or (not shared and self.readers):
                if not blocking:
                    return False
                self.cond.wait()
            if shared:
                self.readers += 1
            else:
                self.writer = True
            return True

    def release(self, shared: bool) -> None:
        with self.cond:
            if shared:
                self.readers -= 1
            else:
                self.writer = False
            self.cond.notify_all()

    def downgrade(self) -> None:
        with self.cond:
            self.writer = False
            self.readers += 1
            self.cond.notify_all()


_GUARDS: dict[str, _Guard] = {}
_GUARDS_LOCK = threading.Lock()
_UNSUPPORTED_WARNED: set[str] = set()
_NO_LOCK_ERRNOS = {errno.ENOLCK, errno.EOPNOTSUPP, errno.ENOSYS, errno.EINVAL}


def _guard(path: Path) -> _Guard:
    key = os.path.abspath(path)
    with _GUARDS_LOCK:
        return _GUARDS.setdefault(key, _Guard())


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


class FolderLock:
    """The lock of one stage key or variant: ``acquire(shared=...)``, ``downgrade``, ``release``.

    ``release(remove=True)`` also deletes the lock file when nobody else holds or waits on it
    (safe: an acquirer checks that the file it locked is still the one at the path).
    """

    def __init__(self, path: Path, what: str = ""):
        self.path = Path(path)
        self.what = what or self.path.name
        self.fd: int | None = None
        self.shared: bool | None = None

    def acquire(self, *, shared: bool = False, blocking: bool = True) -> bool:
        assert self.fd is None, "lock already held"
        guard = _guard(self.path)
        if not guard.acquire(shared, blocking=False):
            if not blocking:
                return False
            log.info("%s: waiting for another thread of this process", self.what)
            guard.acquire(shared, blocking=True)
        try:
            got = self._flock(shared, blocking)
        except BaseException:
            guard.release(shared)
            raise
        if not got:
            guard.release(shared)
            return False
        self.shared = shared
        if not shared:
            self._write_owner()
        return True

    def _flock(self, shared: bool, blocking: bool) -> bool:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        if fcntl is None:
            return self._unlocked("no fcntl on this platform")
        op = fcntl.LOCK_SH if shared else fcntl.LOCK_EX
        waited = False
        while True:
            try:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o666 & ~_umask())
            except PermissionError:
                fd = os.open(self.path, os.O_RDONLY)
            except FileNotFoundError:
                # A failed run's clean-up removed the (empty) folder just now: make it again.
                # Once the lock file is in it, nobody removes that folder.
                self.path.parent.mkdir(parents=True, exist_ok=True)
                continue
            try:
                try:
                    fcntl.flock(fd, op | fcntl.LOCK_NB)
                except BlockingIOError:
                    if not blocking:
                        os.close(fd)
                        return False
                    if not waited:
                        log.info("%s: waiting for %s", self.what, describe(read_owner(self.path)))
                        waited = True
                    fcntl.flock(fd, op)
            except OSError as exc:
                os.close(fd)
                if exc.errno not in _NO_LOCK_ERRNOS:
                    raise
                return self._unlocked(f"the file system refuses locks ({exc})")
            except BaseException:
                os.close(fd)
                raise
            try:
                same = os.path.samestat(os.fstat(fd), os.stat(self.path))
            except FileNotFoundError:
                same = False
            if same:
                self.fd = fd
                return True
            os.close(fd)           # removed (or replaced) while we waited: lock the new one

    def _unlocked(self, why: str) -> bool:
        if str(self.path.parent) not in _UNSUPPORTED_WARNED:
            _UNSUPPORTED_WARNED.add(str(self.path.parent))
            log.warning("%s: %s; concurrent runs into this output folder are not kept apart",
                        self.path.parent, why)
        self.fd = -1
        return True

    def _write_owner(self) -> None:
        if self.fd is None or self.fd < 0:
            return
        try:
            data = json.dumps(owner_record()).encode()
            os.ftruncate(self.fd, 0)
            os.pwrite(self.fd, data, 0)
        except OSError:
            pass                   # read-only lock file: the lock still holds, unnamed

    def downgrade(self) -> None:
        """Exclusive → shared (the stage is finished; others may read it alongside)."""
        if self.fd is None or self.shared:
            return
        if self.fd >= 0:
            fcntl.flock(self.fd, fcntl.LOCK_SH)
        _guard(self.path).downgrade()
        self.shared = True

    def release(self, *, remove: bool = False) -> None:
        if self.fd is None:
            return
        fd, shared = self.fd, self.shared
        self.fd = self.shared = None
        guard = _guard(self.path)
        with guard.cond:      # another thread here holds it too: leave the file to that one
            alone = guard.readers == (1 if shared else 0)
        if fd >= 0:
            if remove and alone:
                try:
                    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                    if os.path.samestat(os.fstat(fd), os.stat(self.path)):
                        os.unlink(self.path)
                except OSError:
                    pass           # someone else holds or waits: they will remove it
            os.close(fd)
        guard.release(bool(shared))

    @property
    def held(self) -> bool:
        return self.fd is not None

    def __enter__(self):
        if not self.held:
            self.acquire()
        return self

    def __exit__(self, *exc):
        self.release(remove=True)


def stage_lock_path(recipe_root: Path, stage: str, key: str) -> Path:
    return Path(recipe_root) / ".stages" / stage / f".{key}.lock"


def variant_lock_path(recipe_root: Path, variant_id: str) -> Path:
    return Path(recipe_root) / f".{variant_id}.lock"
