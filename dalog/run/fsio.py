"""Atomic outputs and the lock of a live recording: every writer of dalog uses these.

* :func:`atomic_output` (a file object) and :func:`atomic_path` (a path, for libraries
  that write by name) write to a temporary file in the output's folder, with an
  unpredictable name, created exclusively and not through a symlink
  (``O_CREAT | O_EXCL | O_NOFOLLOW``); when the block ends normally the file is flushed,
  synced and renamed into place (then the folder is synced). Anything else (an error,
  Ctrl-C, SIGTERM) removes the temporary file: the old output, if any, is intact, and
  nothing that looks finished is ever left half-written. SIGKILL leaves at most a
  ``.NAME.*.part`` file beside the old output.
* :func:`check_output`, done first: the folder exists; the output is not a directory; it
  is none of the command's ``inputs`` (same file: same device and inode, so hard links
  and symlinks count, not only the same path); it exists only if ``overwrite``
  (``--force``); it is not a recording being written (locked).
* :class:`LiveFile` (a live recording's file) and :func:`lock_recording`: an exclusive
  ``flock`` on the recording's own file, held by a live writer for its whole life. A
  second writer is refused, with or without ``--force``, naming the holder's pid (from
  ``/proc/locks``); ``--force`` onto a closed recording replaces it atomically once the
  new one's first group is written (the old file is never emptied in place). The lock
  dies with its process, so a crash leaves no stale lock.
* :func:`sha256_of`: a file's SHA-256 (a replay's and a dataset's record of its sources).

Every failure is one line (:class:`~dalog.errors.OutputError`,
:class:`~dalog.errors.OutputExistsError`, :class:`~dalog.errors.LockedError`): a missing
folder, no space left (ENOSPC), a file too large (EFBIG), an I/O error (EIO).
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import hashlib
import os
import secrets
import stat
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import IO

from dalog.errors import LockedError, OutputError, OutputExistsError
from dalog.run.signals import deferred

PathLike = str | os.PathLike[str]


def output_error(path: PathLike, exc: OSError) -> OutputError:
    """The one-line error of an OSError while writing ``path``."""
    reason = exc.strerror or str(exc)
    # (a library's own OSError may carry the errno only in its text: polars, pyarrow)
    if exc.errno == errno.ENOSPC or f"os error {errno.ENOSPC})" in reason:
        reason = "no space left on the device"
    elif exc.errno == errno.EROFS or f"os error {errno.EROFS})" in reason:
        reason = "Read-only file system"
    elif exc.errno == errno.EFBIG:
        reason = "file too large (a file size limit of this process or file system)"
    return OutputError(f"{os.fspath(path)}: cannot write: {reason}")


def _same_file(a: Path, b: Path) -> bool:
    try:
        sa, sb = a.stat(), b.stat()
    except OSError:
        return a.absolute() == b.absolute()
    return (sa.st_dev, sa.st_ino) == (sb.st_dev, sb.st_ino)


def check_output(path: PathLike, *, overwrite: bool = False,
                 inputs: Sequence[PathLike] = ()) -> None:
    """Refuse, in one line, an output that cannot or must not be written (module doc)."""
    out = Path(path)
    folder = out.parent
    if not folder.is_dir():
        raise OutputError(f"{out}: the folder {folder} does not exist" if not folder.exists()
                          else f"{out}: {folder} is not a folder")
    if out.is_dir():
        raise OutputExistsError(f"{out}: is a directory")
    for source in inputs:
        if _same_file(out, Path(source)) or out.absolute() == Path(source).absolute():
            raise OutputExistsError(f"{out}: is the input {source}; refusing to write over it")
    if out.exists() or out.is_symlink():
        holder = locked_by(out)
        if holder is not None:
            raise _locked(out, holder)
        if not overwrite:
            raise OutputExistsError(f"{out}: file exists; refusing to overwrite it "
                                    "(use --force)")


def _locked(path: Path, holder: int) -> LockedError:
    who = f"pid {holder}" if holder > 0 else "another process"
    return LockedError(f"{path}: is being recorded by {who}; refusing to write to it "
                       "(with or without --force)")


def holder_pid(path: PathLike) -> int:
    """The pid holding an flock on ``path`` (from ``/proc/locks``), or -1 if unknown.

    Looked up a few times over about 0.1 s: a writer replacing the file (``--force``)
    moves its lock from the old file to the new one, and a lookup that stats the old
    file and reads the lock table after the move would otherwise find nobody."""
    for _ in range(20):
        pid = _holder_once(path)
        if pid > 0:
            return pid
        time.sleep(0.005)
    return -1


def _holder_once(path: PathLike) -> int:
    try:
        st = os.stat(path)
        with open("/proc/locks") as f:
            lines = f.read().splitlines()
    except OSError:
        return -1
    inode = f"{os.major(st.st_dev):02x}:{os.minor(st.st_dev):02x}:{st.st_ino}"
    for line in lines:
        fields = line.split()
        if "FLOCK" in fields and inode in fields:
            try:
                return int(fields[fields.index(inode) - 1])
            except ValueError:
                return -1
    return -1


def locked_by(path: PathLike) -> int | None:
    """None if no process holds ``path``'s lock; else its pid (-1 if unknown)."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_CLOEXEC | os.O_NONBLOCK)
    except OSError:
        return None
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except BlockingIOError:
        return holder_pid(path)
    except OSError:
        return None
    finally:
        os.close(fd)
    return None


def lock_recording(fd: int, path: PathLike) -> None:
    """Take the exclusive lock of the recording open on ``fd``, or refuse (LockedError)."""
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        raise _locked(Path(path), holder_pid(path)) from None


def _open_locked(path: Path, flags: int) -> int:
    """``path`` opened with ``flags`` and exclusively locked, or LockedError naming the
    holder. The lock is taken on the file the path names once it is held: if the path was
    replaced meanwhile (a writer with ``--force`` renamed its file over it), the new file
    is opened instead, so nobody ever records into a file that is no longer there."""
    for _ in range(8):
        fd = os.open(path, flags, 0o666)
        try:
            lock_recording(fd, path)
            held = os.fstat(fd)
            try:
                now = os.stat(path)
            except FileNotFoundError:
                now = None
            if now is not None and (now.st_dev, now.st_ino) == (held.st_dev, held.st_ino):
                return fd
        except BaseException:
            os.close(fd)
            raise
        os.close(fd)  # replaced while we locked it: take the one that is there now
    raise _locked(path, holder_pid(path))  # pragma: no cover - replaced 8 times over


class LiveFile:
    """The file of a live recording, locked (:func:`lock_recording`) for its writer's
    whole life; write to :attr:`fd`.

    * A new path is created exclusively and locked.
    * An existing path is refused (:class:`~dalog.errors.OutputExistsError`) unless
      ``overwrite``; one being recorded by another process is refused either way
      (:class:`~dalog.errors.LockedError`, naming its pid) and never touched.
    * ``overwrite`` of an existing regular file replaces it atomically: the old file is
      locked (so no other writer can start on it), the new recording goes to a temporary
      file beside it (as :func:`atomic_output` makes them), and :meth:`commit`, called
      by the writer once the recording's first group (its session start) is written,
      syncs it and renames it over the old one. Until then the old file is untouched (a
      hard link to it, a reader that has it open, keep it whole); a writer that fails or
      is interrupted before its first group leaves the old file as it was and no
      temporary file. Not a regular file (a device such as ``/dev/full``): written as it
      is.

    :meth:`close` releases everything (and removes a temporary file never committed).
    Failures to create or open are the OSError, for the caller to word.
    """

    def __init__(self, path: PathLike, *, overwrite: bool = False) -> None:
        self.path = Path(path)
        self._tmp: Path | None = None
        self._old = -1  # the file being replaced, locked until the commit
        create = os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_CLOEXEC
        try:
            self.fd = _open_locked(self.path, create)
            return
        except FileExistsError:
            pass
        if not overwrite:
            holder = locked_by(self.path)
            if holder is not None:
                raise _locked(self.path, holder) from None
            raise OutputExistsError(f"{self.path}: file exists; refusing to overwrite it "
                                    "(use --force)") from None
        old = _open_locked(self.path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
        try:
            mode = os.fstat(old).st_mode
            if stat.S_ISDIR(mode):
                raise OutputExistsError(f"{self.path}: is a directory")
            if not stat.S_ISREG(mode):  # a device or a pipe: written as it is
                self.fd = os.open(self.path, os.O_WRONLY | os.O_CLOEXEC)
                os.close(old)
                return
            self._tmp, self.fd = _temporary(self.path)
            lock_recording(self.fd, self._tmp)
        except BaseException:
            os.close(old)
            self._discard()
            raise
        self._old = old

    def commit(self) -> None:
        """Put the new recording in place of the file it replaces (idempotent; nothing to
        do for a new path)."""
        if self._tmp is None:
            return
        os.fsync(self.fd)
        os.replace(self._tmp, self.path)
        self._tmp = None
        _sync_folder(self.path.parent)
        os.close(self._old)
        self._old = -1

    def _discard(self) -> None:
        if self._tmp is not None:
            with contextlib.suppress(OSError):
                os.unlink(self._tmp)
            self._tmp = None

    def close(self) -> None:
        """Release the file and its lock (idempotent); a replacement never committed is
        removed and the old file stays."""
        self._discard()
        for fd in (self.fd, self._old):
            if fd >= 0:
                with contextlib.suppress(OSError):
                    os.close(fd)
        self.fd = self._old = -1


def _temporary(out: Path) -> tuple[Path, int]:
    """A new, exclusive temporary file beside ``out`` (name unpredictable, no symlink;
    created with the umask's permissions, as ``out`` itself would be, not
    ``tempfile.mkstemp``'s 0600)."""
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW | os.O_CLOEXEC
    for _ in range(16):
        tmp = out.with_name(f".{out.name}.{secrets.token_hex(8)}.part")
        try:
            return tmp, os.open(tmp, flags, 0o666)
        except FileExistsError:
            continue
        except OSError as exc:
            raise output_error(out, exc) from None
    raise OutputError(f"{out}: cannot create a temporary file beside it")  # pragma: no cover


def sha256_of(path: str | Path) -> str:
    """The SHA-256 of a regular file's bytes (hex), read a block at a time up to its size
    at open; FileFormatError in one line for anything else (``/dev/zero`` would never
    end)."""
    from dalog.errors import FileFormatError
    from dalog.run.inputs import open_regular

    digest = hashlib.sha256()
    with open_regular(path, FileFormatError) as f:
        while block := f.read(1 << 20):
            digest.update(block)
    return digest.hexdigest()


def _sync_folder(folder: Path) -> None:
    with contextlib.suppress(OSError):
        fd = os.open(folder, os.O_RDONLY | os.O_CLOEXEC)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def _commit(tmp: Path, out: Path, overwrite: bool, inputs: Sequence[PathLike]) -> None:
    """Rename ``tmp`` into place (checked again: an input or a lock may have appeared)."""
    check_output(out, overwrite=True, inputs=inputs)
    if overwrite:
        os.replace(tmp, out)
    else:
        try:
            os.link(tmp, out)  # fails if the output appeared meanwhile: never clobbered
        except FileExistsError:
            raise OutputExistsError(f"{out}: file exists; refusing to overwrite it "
                                    "(use --force)") from None
        os.unlink(tmp)
    _sync_folder(out.parent)


@contextlib.contextmanager
def atomic_output(path: PathLike, *, overwrite: bool = False,
                  inputs: Sequence[PathLike] = ()) -> Iterator[IO[bytes]]:
    """A binary file that becomes ``path`` only when the block ends normally."""
    out = Path(path)
    check_output(out, overwrite=overwrite, inputs=inputs)
    tmp: Path | None = None
    try:
        with deferred():  # (a signal lands once the finally below knows the file)
            tmp, fd = _temporary(out)
        with os.fdopen(fd, "wb") as stream:
            yield stream
            stream.flush()
            os.fsync(stream.fileno())
        _commit(tmp, out, overwrite, inputs)
    except OSError as exc:
        raise output_error(out, exc) from None
    finally:
        if tmp is not None:
            with contextlib.suppress(OSError):
                os.unlink(tmp)


@contextlib.contextmanager
def atomic_path(path: PathLike, *, overwrite: bool = False,
                inputs: Sequence[PathLike] = ()) -> Iterator[Path]:
    """A temporary path (an empty file, created as :func:`atomic_output` does) for a
    library that writes by name; it becomes ``path`` when the block ends normally."""
    out = Path(path)
    check_output(out, overwrite=overwrite, inputs=inputs)
    tmp: Path | None = None
    try:
        with deferred():  # (a signal lands once the finally below knows the file)
            tmp, fd = _temporary(out)
            os.close(fd)
        yield tmp
        with open(tmp, "rb+") as written:
            os.fsync(written.fileno())
        _commit(tmp, out, overwrite, inputs)
    except OSError as exc:
        raise output_error(out, exc) from None
    finally:
        if tmp is not None:
            with contextlib.suppress(OSError):
                os.unlink(tmp)


class AtomicFile:
    """:func:`atomic_output` as an object, for writers that outlive one block: write to
    :attr:`stream`, then :meth:`commit` or :meth:`abort` (removes the temporary file).
    Create it inside :func:`dalog.run.signals.deferred` together with whatever will abort it,
    so that no signal lands between the two."""

    def __init__(self, path: PathLike, *, overwrite: bool = False,
                 inputs: Sequence[PathLike] = ()) -> None:
        self.path = Path(path)
        self._overwrite, self._inputs = overwrite, tuple(inputs)
        check_output(self.path, overwrite=overwrite, inputs=self._inputs)
        created: Path | None = None
        try:  # made whole or not at all: a signal held here lands where the file goes
            with deferred():
                self.tmp, fd = _temporary(self.path)
                created = self.tmp
                self.stream: IO[bytes] = os.fdopen(fd, "wb")
        except BaseException:
            if created is not None:
                with contextlib.suppress(OSError):
                    os.unlink(created)
            raise
        self.done = False

    def commit(self) -> None:
        """Flush, sync, rename into place."""
        if self.done:
            return
        self.done = True
        try:
            try:
                self.stream.flush()
                os.fsync(self.stream.fileno())
            finally:
                self.stream.close()
            _commit(self.tmp, self.path, self._overwrite, self._inputs)
        except OSError as exc:
            raise output_error(self.path, exc) from None
        finally:
            with contextlib.suppress(OSError):
                os.unlink(self.tmp)

    def abort(self) -> None:
        """Discard what was written (the old output, if any, stays as it was)."""
        if self.done:
            return
        self.done = True
        with contextlib.suppress(OSError):
            self.stream.close()
        with contextlib.suppress(OSError):
            os.unlink(self.tmp)
