"""Who writes a file: lock files of writers, and the writer flags HDF5 keeps in a file.

Lock files.  A run writing ``OUT.h5`` holds ``OUT.h5.lock`` beside it, a study
holds ``DIR/study.lock``: a small JSON file (pid, host, start, what) created
atomically and whole (written under a name of its own, made with ``O_CREAT |
O_EXCL``, then hard-linked to its name, which fails if that exists) and held
with an exclusive ``flock(2)`` while the writer lives.  The kernel drops the flock when the
process ends, however it ends (SIGKILL too), so a lock whose flock is free is
stale: its writer is gone, and the next writer takes it over (with a log
message).  Where the file system has no flock, the lock's pid (and, on Linux,
its start time) tells whether the writer still runs.  A second writer while the
first lives is refused with :class:`~granular_fv.errors.InputError` (exit 2).

HDF5 writer flags.  A file open for (SWMR) writing has flags set in its
superblock; a killed writer leaves them set, and HDF5 then opens the file only
in SWMR mode, which retries damaged metadata for ever.  :func:`open_hdf5` uses
SWMR only while a live writer writes the file; otherwise it checks the
superblock (checksum, size against end-of-file address) and opens the file
without SWMR (with flags set: through :class:`FlagsClearedView`), so that a
damaged file fails at once.
"""

from __future__ import annotations

import datetime as _dt
import errno
import io
import json
import logging
import os
import socket
import time
from dataclasses import dataclass
from pathlib import Path

import h5py

from granular_fv.errors import InputError

try:  # POSIX
    import fcntl
except ImportError:  # pragma: no cover - Windows: pid checks only
    fcntl = None

log = logging.getLogger(__name__)

GRACE = 5.0  # [s] a lock file without content younger than this is being created
_HELD: set[Path] = set()  # lock files this process holds (it is not "another writer")
_NO_FLOCK = (errno.ENOLCK, errno.EOPNOTSUPP, errno.ENOSYS, errno.EINVAL)


def lock_path(path) -> Path:
    """The lock file of a snapshot file: ``OUT.h5.lock`` beside it."""
    path = Path(path)
    return path.with_name(path.name + ".lock")


@dataclass(frozen=True)
class Holder:
    """The writer named in a lock file."""

    pid: int
    host: str
    started: str  # ISO 8601, UTC
    what: str  # "run", "study"
    ticks: int | None = None  # Linux: the process's start time (clock ticks after boot)

    def __str__(self) -> str:
        return (f"a {self.what} that is starting" if self.pid < 0 else
                f"{self.what} (pid {self.pid} on host {self.host}, started {self.started})")


def _start_ticks(pid: int) -> int | None:
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = text[text.rindex(")") + 2:].split()
    return None if fields[0] in "ZX" else int(fields[19])


def pid_alive(pid: int, ticks: int | None = None) -> bool:
    """True when process ``pid`` of this host runs (not a zombie; the same process as the
    one that started at ``ticks``, when known)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        pass
    if not Path("/proc/self/stat").exists():
        return True
    now = _start_ticks(pid)
    return now is not None and (ticks is None or now == ticks)


def _read_holder(fd: int) -> Holder | None:
    try:
        raw = json.loads(os.pread(fd, 4096, 0).decode())
        return Holder(int(raw["pid"]), str(raw["host"]), str(raw["started"]),
                      str(raw.get("what", "run")), raw.get("ticks"))
    except (ValueError, KeyError, TypeError, UnicodeDecodeError, OSError):
        return None


def _flock(fd: int, how: int) -> bool | None:
    """Try a flock without waiting: True taken, False held by another, None unsupported."""
    if fcntl is None:
        return None
    try:
        fcntl.flock(fd, how | fcntl.LOCK_NB)
        return True
    except BlockingIOError:
        return False
    except OSError as err:
        if err.errno in _NO_FLOCK:
            return None
        raise


def _alive(fd: int, holder: Holder | None, locked: bool | None) -> bool:
    """Does the writer of a lock file still run?  ``locked``: our try of its flock."""
    if locked is False:
        return True
    if holder is None:  # no content yet (being created), or garbage left by a crash
        return time.time() - os.fstat(fd).st_mtime < GRACE
    if locked:
        return False
    if holder.host != socket.gethostname():  # no flock to tell: assume it runs
        return True
    return pid_alive(holder.pid, holder.ticks)


def writer_of(path) -> Holder | None:
    """The live writer of ``path`` (a snapshot file) other than this process, from its
    lock file, or None."""
    if lock_path(path).resolve() in _HELD:
        return None
    try:
        fd = os.open(lock_path(path), os.O_RDONLY | os.O_CLOEXEC)
    except OSError:
        return None
    try:
        locked = _flock(fd, fcntl.LOCK_SH if fcntl else 0)
        holder = _read_holder(fd)
        if not _alive(fd, holder, locked):
            return None
        return holder or Holder(-1, "?", "now", "run")
    finally:
        os.close(fd)  # drops our shared flock, if taken


class FileLock:
    """An exclusive lock file (see the module doc).  ``with FileLock(lock_file): ...``"""

    def __init__(self, lock_file, target=None, what: str = "run"):
        self.file = Path(lock_file)
        self.target = Path(target) if target is not None else self.file
        self.what = what
        self.fd: int | None = None

    def _content(self) -> bytes:
        return json.dumps(dict(pid=os.getpid(), host=socket.gethostname(),
                               started=_dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
                               what=self.what, ticks=_start_ticks(os.getpid()))).encode()

    def _busy(self, holder: Holder | None) -> InputError:
        who = f"another {holder}" if holder else "another writer (starting now)"
        hint = ("choose another directory (-o)" if self.what == "study"
                else "choose another output file (-o)")
        return InputError(f"{self.target}: in use: {who} is writing it; wait for it to end "
                          f"or {hint}")

    def acquire(self) -> FileLock:
        for _ in range(20):
            try:
                if self._create():
                    return self
            except FileExistsError:
                if self._take_over():
                    return self
                continue
            except OSError as err:
                raise InputError(f"{self.file.parent}: cannot write here ({err.strerror})") \
                    from None
        raise self._busy(None)

    def _create(self) -> bool:
        """Create the lock file whole: written and flocked under a name of its own, then
        hard-linked to its name (which fails if that exists), so that it is never seen
        empty; where there are no hard links, created in place with O_CREAT | O_EXCL."""
        flags = os.O_RDWR | os.O_CREAT | os.O_EXCL | os.O_CLOEXEC
        tmp = self.file.with_name(f".{self.file.name}.{os.getpid()}.{time.time_ns()}")
        fd = os.open(tmp, flags, 0o644)
        try:
            self._fill(fd)
            try:
                os.link(tmp, self.file)
            except FileExistsError:
                raise
            except OSError:  # no hard links here
                os.close(fd)
                fd = -1
                fd = os.open(self.file, flags, 0o644)
                try:
                    self._fill(fd)
                except BaseException:
                    self.file.unlink(missing_ok=True)
                    raise
        except BaseException:
            if fd >= 0:
                os.close(fd)
            raise
        finally:
            tmp.unlink(missing_ok=True)
        self._own(fd)
        return True

    def _fill(self, fd: int) -> None:
        """Take the flock of a lock file that is ours to take and write our content."""
        deadline = time.monotonic() + 2.0
        while _flock(fd, fcntl.LOCK_EX if fcntl else 0) is False:  # a reader's brief probe
            if time.monotonic() > deadline:
                raise self._busy(None)
            time.sleep(0.01)
        try:
            os.ftruncate(fd, 0)
            os.pwrite(fd, self._content(), 0)
        except OSError as err:
            raise InputError(f"{self.file.parent}: cannot write here ({err.strerror})") from None

    def _own(self, fd: int) -> None:
        self.fd = fd
        _HELD.add(self.file.resolve())

    def _take_over(self) -> bool:
        """The lock file exists: take it over if its writer is gone (True), raise if it
        runs, False to try again (the file went away meanwhile)."""
        try:
            fd = os.open(self.file, os.O_RDWR | os.O_CLOEXEC)
        except FileNotFoundError:
            return False
        except OSError as err:
            raise InputError(f"{self.file}: cannot open the lock file ({err.strerror})") \
                from None
        locked = _flock(fd, fcntl.LOCK_EX if fcntl else 0)
        holder = _read_holder(fd)
        if _alive(fd, holder, locked):
            os.close(fd)  # (and our flock, if taken: let its writer take it)
            raise self._busy(holder)
        try:
            same = os.path.samestat(os.fstat(fd), os.stat(self.file))
        except FileNotFoundError:
            same = False
        if not same:  # released and removed while we looked: start again
            os.close(fd)
            return False
        log.warning("%s: taking over the lock of %s, which no longer runs", self.target,
                    holder or "a writer")
        try:
            self._fill(fd)
        except BaseException:
            os.close(fd)
            raise
        self._own(fd)
        return True

    def release(self) -> None:
        if self.fd is None:
            return
        try:
            if os.path.samestat(os.fstat(self.fd), os.stat(self.file)):
                self.file.unlink()
        except FileNotFoundError:
            pass
        os.close(self.fd)
        self.fd = None
        _HELD.discard(self.file.resolve())

    def __enter__(self) -> FileLock:
        return self.acquire() if self.fd is None else self

    def __exit__(self, *exc) -> None:
        self.release()


# --- HDF5 writer flags ---------------------------------------------------------------

SIGNATURE = b"\x89HDF\r\n\x1a\n"


def superblock(path) -> dict | None:
    """The version, writer flags and end-of-file address of a version 2/3 superblock at
    the start of the file (None for other superblocks, which HDF5 checks itself)."""
    with open(path, "rb") as f:
        head = f.read(48)
    if len(head) < 12 or head[:8] != SIGNATURE or head[8] not in (2, 3) or head[9] != 8:
        return None
    if len(head) < 48:
        return {"version": head[8], "flags": 0, "eof": None, "head": head}
    return {"version": head[8], "flags": head[11], "eof": int.from_bytes(head[28:36], "little"),
            "base": int.from_bytes(head[12:20], "little"), "head": head,
            "checksum_ok": lookup3(head[:44]) == int.from_bytes(head[44:48], "little")}


def lookup3(data: bytes, initval: int = 0) -> int:
    """Bob Jenkins' lookup3 hash (hashlittle), HDF5's metadata checksum."""
    m = 0xFFFFFFFF

    def rot(x, k):
        return ((x << k) | (x >> (32 - k))) & m

    n = len(data)
    a = b = c = (0xDEADBEEF + n + initval) & m
    words = [int.from_bytes(data[i:i + 4].ljust(4, b"\0"), "little") for i in range(0, n, 4)]
    words += [0] * (-len(words) % 3)
    i = 0
    while n > 12:
        a, b, c = (a + words[i]) & m, (b + words[i + 1]) & m, (c + words[i + 2]) & m
        a = ((a - c) & m) ^ rot(c, 4); c = (c + b) & m  # noqa: E702
        b = ((b - a) & m) ^ rot(a, 6); a = (a + c) & m  # noqa: E702
        c = ((c - b) & m) ^ rot(b, 8); b = (b + a) & m  # noqa: E702
        a = ((a - c) & m) ^ rot(c, 16); c = (c + b) & m  # noqa: E702
        b = ((b - a) & m) ^ rot(a, 19); a = (a + c) & m  # noqa: E702
        c = ((c - b) & m) ^ rot(b, 4); b = (b + a) & m  # noqa: E702
        n, i = n - 12, i + 3
    if n == 0:
        return c
    a, b, c = (a + words[i]) & m, (b + words[i + 1]) & m, (c + words[i + 2]) & m
    c = (c ^ b) - rot(b, 14) & m
    a = (a ^ c) - rot(c, 11) & m
    b = (b ^ a) - rot(a, 25) & m
    c = (c ^ b) - rot(b, 16) & m
    a = (a ^ c) - rot(c, 4) & m
    b = (b ^ a) - rot(a, 14) & m
    c = (c ^ b) - rot(b, 24) & m
    return c


class FlagsClearedView(io.FileIO):
    """``path`` read-only, its superblock with the writer flags cleared (and its checksum
    recomputed): HDF5 opens it without SWMR.  The file itself is not changed."""

    def __init__(self, path, sb: dict):
        super().__init__(path, "rb")
        head = bytearray(sb["head"])
        head[11] = 0
        head[44:48] = lookup3(bytes(head[:44])).to_bytes(4, "little")
        self._head = bytes(head)

    def readinto(self, buffer):
        pos = self.tell()
        n = super().readinto(buffer)
        if n and pos < len(self._head):
            k = min(n, len(self._head) - pos)
            memoryview(buffer).cast("B")[:k] = self._head[pos:pos + k]
        return n

    def read(self, size=-1):
        if self.tell() >= len(self._head):
            return super().read(size)
        buffer = bytearray(size if size >= 0 else os.fstat(self.fileno()).st_size)
        return bytes(buffer[:self.readinto(buffer)])


def unreadable(path: Path) -> str | None:
    """Why ``path`` cannot be a snapshot file to read before opening it, or None."""
    if not path.is_file():
        return "not a file" if path.exists() else "no such file"
    if not os.access(path, os.R_OK):
        return "cannot read it (permission denied)"
    return "damaged snapshot file: the file is empty" if path.stat().st_size == 0 else None


def open_hdf5(path: Path, live: bool) -> tuple[h5py.File, io.RawIOBase | None]:
    """(h5py file, view to close after it, or None) for reading ``path``: SWMR only while
    a live writer (``live``) has it open.  ValueError (or h5py's error): damaged."""
    sb = superblock(path)
    if live and (sb is None or sb["flags"]):
        return h5py.File(path, "r", libver="latest", swmr=True), None
    if sb is not None and sb["eof"] is not None:
        if not sb["checksum_ok"]:
            raise ValueError("the checksum of its superblock is wrong")
        size, end = path.stat().st_size, sb["base"] + sb["eof"]
        if size < end:
            raise ValueError(f"truncated: {size} of its {end} bytes")
    elif sb is None and not h5py.is_hdf5(path):
        raise ValueError("not an HDF5 file")
    if sb is None or not sb["flags"]:
        return h5py.File(path, "r", libver="latest"), None
    view = FlagsClearedView(path, sb)  # left by a killed writer: read without SWMR
    try:
        return h5py.File(view, "r"), view
    except BaseException:
        view.close()
        raise
