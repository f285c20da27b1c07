"""Write an output file safely: never over an input, a device, a folder or a FIFO,
never half a file, and nothing left behind.

Every mode that writes a file whole (``--batch --out``, ``--calibrate --out``,
``--allan --out``, ``--simulate --out`` and its sidecar, the TUI's CAL.json and
the recording sidecars) goes through :class:`OutputFile`:

- :func:`check_target` first: a symlink is followed and its target written
  (a symlink to a regular file keeps pointing at the new content); the target
  must be absent or a regular file, and no input of the run (compared by device
  and inode, so a hard link or a second name of an input counts), nor an input's
  sidecar ``INPUT.meta.json`` (by name too, when it does not exist yet: the next
  run would read the output as the input's sidecar); its folder must exist. Each
  refusal is a :class:`~imu_tui.errors.DataError` naming the user's path.
- The data go to a hidden, unique temporary in the target's folder
  (``.NAME.XXXXXXXX.tmp``), which is flushed, fsynced and renamed over the target
  on :meth:`OutputFile.commit`; the folder is fsynced after. A target that exists
  keeps its permission bits; a new one gets ``0o666`` less the umask.
- Every live temporary is listed in this process; :meth:`OutputFile.abort`, an
  exception through ``with``, ``atexit``, and SIGTERM/SIGHUP (after
  :func:`install_signal_cleanup`) remove it. The signal then ends the run with
  :class:`Stopped` (exit code 128 + the signal number).
"""

from __future__ import annotations

import atexit
import contextlib
import os
import signal
import stat
import tempfile
import threading
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import IO, Any

from imu_tui.errors import DataError

StrPath = str | os.PathLike

# temporary path -> the path the user gave (for the message when a signal removes it)
_LIVE: dict[str, str] = {}
_CLEANUP_SIGNALS = (signal.SIGTERM, signal.SIGHUP)
_stopping = False


def _read_umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_UMASK = _read_umask()  # at import, before any thread of ours runs


class Stopped(BaseException):
    """SIGTERM or SIGHUP arrived; the unfinished outputs are already removed.

    A BaseException, so no ``except Exception`` on the way up swallows it;
    ``exit_code`` is 128 + the signal number (143 for SIGTERM, 129 for SIGHUP).
    """

    def __init__(self, signum: int, removed: list[str]):
        self.signum = signum
        self.removed = removed
        self.exit_code = 128 + signum
        name = signal.Signals(signum).name
        lost = f"; not written: {', '.join(removed)}" if removed else ""
        super().__init__(f"stopped by {name}{lost}")


def _kind(mode: int) -> str | None:
    """What a non-regular file is (None for a regular file)."""
    if stat.S_ISREG(mode):
        return None
    for test, name in (
        (stat.S_ISDIR, "a directory"),
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
        (stat.S_ISFIFO, "a FIFO (named pipe)"),
        (stat.S_ISSOCK, "a socket"),
    ):
        if test(mode):
            return name
    return "not a regular file"


def _sidecars(inp: StrPath) -> list[Path]:
    """The sidecar names the readers look up for input ``inp`` (``imu_tui.io.sidecar``:
    ``FILE.meta.json``, and for ``FILE.gz`` also the uncompressed name's); none for
    stdin (``-``)."""
    from imu_tui.io.sidecar import sidecar_path

    name = os.fspath(inp)
    if name == "-":
        return []
    names = [sidecar_path(name)]
    if name.endswith(".gz"):
        names.append(sidecar_path(name[: -len(".gz")]))
    return names


def _refuse_sidecar(user: str, target: Path, st: os.stat_result | None, inp: StrPath) -> None:
    """DataError when ``target`` is (by resolved name, or by device and inode) the
    sidecar of input ``inp``."""
    for side in _sidecars(inp):
        same = os.path.realpath(side) == str(target)
        if not same and st is not None:
            with contextlib.suppress(OSError):
                other = os.stat(side)
                same = (other.st_dev, other.st_ino) == (st.st_dev, st.st_ino)
        if same:
            raise DataError.at(
                user,
                None,
                f"is the sidecar name of input {os.fspath(inp)} (the next run would read it "
                "as its sidecar); refusing to write it",
            )


def _refuse(user: str, target: Path, inputs: Iterable[StrPath]) -> os.stat_result | None:
    """Stat the resolved target; DataError unless it is absent or a regular file that
    is none of ``inputs``. Returns the target's stat (None when absent)."""
    inputs = tuple(inputs)
    try:
        st = os.stat(target)
    except FileNotFoundError:
        for inp in inputs:
            _refuse_sidecar(user, target, None, inp)
        return None
    except OSError as exc:
        raise DataError.at(user, None, f"cannot write: {exc.strerror}") from None
    kind = _kind(st.st_mode)
    if kind is not None:
        via = "" if os.path.abspath(user) == str(target) else f" (a link to {target})"
        raise DataError.at(
            user, None, f"is {kind}{via}, not a regular file; refusing to write to it"
        )
    for inp in inputs:
        try:
            other = os.stat(inp)
        except OSError:
            continue  # an input that is not there is the reader's error to report
        if (other.st_dev, other.st_ino) == (st.st_dev, st.st_ino):
            same = "" if os.fspath(inp) == user else f" ({os.fspath(inp)})"
            raise DataError.at(
                user, None, f"is an input of this run{same}; refusing to overwrite it"
            )
    for inp in inputs:
        _refuse_sidecar(user, target, st, inp)
    return st


def _checked(user: str, inputs: Iterable[StrPath]) -> tuple[Path, os.stat_result | None]:
    target = Path(os.path.realpath(user))
    folder = target.parent
    if not folder.is_dir():
        shown = folder if os.path.islink(user) else Path(user).parent
        raise DataError.at(user, None, f"cannot write: no directory {shown}")
    st = _refuse(user, target, inputs)
    if not os.access(folder, os.W_OK | os.X_OK):
        raise DataError.at(user, None, f"cannot write in {folder} (permission denied)")
    return target, st


def check_target(path: StrPath, inputs: Iterable[StrPath] = (), force: bool = False) -> Path:
    """The file to write for the user's ``path`` (symlinks followed), or DataError.

    Refused: a folder that does not exist or cannot be written, and a target that
    is a directory, a device, a FIFO, a socket or one of ``inputs``, a compressed
    file's name (``.gz``...: the data would be plain text); without
    ``force`` also an existing recording (``existing_recording``). Call it before
    the work, so a run fails at once, not after an hour.
    """
    user = os.fspath(path)
    if user.endswith((".gz", ".bz2", ".xz", ".zst", ".zip")):  # other tools trust the name
        raise DataError.at(
            user,
            None,
            "compressed output is not written (the file would be plain text "
            "under a compressed name); write it without the suffix, then compress it",
        )
    target, st = _checked(user, inputs)
    if not force and st is not None:
        what = existing_recording(target)
        if what is not None:
            raise DataError.at(user, None, f"is {what}; --force overwrites it")
    return target


def existing_recording(target: Path) -> str | None:
    """What makes the existing file ``target`` a recording (a capture would be lost if
    it were replaced), or None: it has a sidecar (``FILE.meta.json``: every
    ``--record``, TUI or ``--simulate`` recording), it is the sidecar of an existing
    file, or its first line names acceleration or gyro columns (another tool's
    capture). Estimates, summaries and calibration files are none of these."""
    from imu_tui.io.sidecar import sidecar_path

    name = str(target)
    if os.path.lexists(sidecar_path(name)):
        return f"an existing recording (it has {os.path.basename(sidecar_path(name))})"
    if name.endswith(".meta.json") and os.path.lexists(name[: -len(".meta.json")]):
        return f"the sidecar of recording {os.path.basename(name[: -len('.meta.json')])}"
    try:
        with open(target, "rb") as fh:
            first = fh.read(65536).split(b"\n", 1)[0]
    except OSError:
        return None
    return "an existing recording (its header names IMU columns)" if _imu_header(first) else None


def _imu_header(line: bytes) -> bool:
    """Whether a file's first line names three accelerometer or gyro axes."""
    from imu_tui.io.columns import recognise
    from imu_tui.io.textstream import split_header

    try:
        text = line.decode("utf-8")
    except UnicodeDecodeError:
        return False
    axes: dict[str, set[int]] = {}
    for cell in split_header(text.rstrip("\r"))[1]:
        r = recognise(cell)
        if r is not None and r.what in ("accel", "gyro"):
            axes.setdefault(r.what, set()).add(r.axis)
    return any(len(v) == 3 for v in axes.values())


@contextlib.contextmanager
def _signals_held() -> Iterator[None]:
    """Defer SIGINT, SIGTERM and SIGHUP (re-raised after), so that creating or renaming
    a temporary, listing it and wrapping its descriptor happen together.

    In the main thread their handlers are swapped for one that only notes the signal:
    a signal that reached the process just before the swap runs its Python handler
    at the next bytecode, which is then the note (blocking alone left it free to
    raise inside mkstemp, leaving an unlisted temporary behind, or inside fdopen,
    whose file object had already closed the descriptor: EBADF). In other threads,
    where handlers cannot be set, SIGTERM/SIGHUP are blocked."""
    if threading.current_thread() is not threading.main_thread():
        old_mask = signal.pthread_sigmask(signal.SIG_BLOCK, _CLEANUP_SIGNALS)
        try:
            yield
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, old_mask)
        return
    deferred: list[int] = []
    sigs = (signal.SIGINT, *_CLEANUP_SIGNALS)
    old = {sig: signal.signal(sig, lambda s, f: deferred.append(s)) for sig in sigs}
    try:
        yield
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)
        for sig in dict.fromkeys(deferred):  # each once, in the order they came
            signal.raise_signal(sig)  # now its own handler (or the default) runs


def _unlink(path: str) -> bool:
    try:
        os.unlink(path)
    except FileNotFoundError:
        return False
    return True


def remove_temporaries() -> list[str]:
    """Delete every live temporary of this process; returns the user paths not written."""
    removed = []
    for tmp, user in list(_LIVE.items()):
        if _unlink(tmp):
            removed.append(user)
        _LIVE.pop(tmp, None)
    return removed


atexit.register(remove_temporaries)


def _on_signal(signum: int, frame: Any) -> None:  # noqa: ARG001
    global _stopping
    if _stopping:  # a second signal while the first unwinds
        return
    _stopping = True
    raise Stopped(signum, remove_temporaries())


def install_signal_cleanup() -> None:
    """SIGTERM and SIGHUP remove the live temporaries and raise :class:`Stopped`.
    Python's handlers live in the main thread: called from another, it does nothing."""
    global _stopping
    if threading.current_thread() is not threading.main_thread():
        return
    _stopping = False
    for sig in _CLEANUP_SIGNALS:
        signal.signal(sig, _on_signal)


def _fsync_dir(folder: Path) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:  # some file systems cannot fsync a folder
        pass
    finally:
        os.close(fd)


class OutputFile:
    """One output file, written to a hidden temporary and renamed when complete.

    ``with OutputFile("est.csv", inputs=["rec.csv"]) as out: out.write(b"...")``
    commits on a clean exit and removes the temporary on an exception.

    Args:
        path: the file the user asked for (errors name it, never the temporary).
        inputs: files this run reads; the target must be none of them.
        encoding: text mode with this encoding (``\\n`` line ends); None: bytes.
    """

    def __init__(
        self, path: StrPath, inputs: Iterable[StrPath] = (), encoding: str | None = None
    ) -> None:
        self.path = os.fspath(path)
        self._inputs = tuple(inputs)
        self.target, st = _checked(self.path, self._inputs)
        mode = stat.S_IMODE(st.st_mode) if st is not None else 0o666 & ~_UMASK
        folder = self.target.parent
        self.file: IO[Any] | None = None
        with _signals_held():
            try:
                fd, self.tmp = tempfile.mkstemp(
                    dir=folder, prefix=f".{self.target.name}.", suffix=".tmp"
                )
            except OSError as exc:
                raise DataError.at(self.path, None, f"cannot write: {exc.strerror}") from None
            _LIVE[self.tmp] = self.path
            try:
                os.fchmod(fd, mode)
                if encoding is None:
                    self.file = os.fdopen(fd, "wb")
                else:
                    self.file = os.fdopen(fd, "w", encoding=encoding, newline="\n")
            except BaseException:
                if self.file is None:
                    with contextlib.suppress(OSError):  # fdopen's object may own it
                        os.close(fd)
                self.abort()
                raise

    def write(self, data: str | bytes) -> None:
        """Append ``data``; an OSError (disk full) becomes a DataError naming the path."""
        assert self.file is not None, "write() after commit() or abort()"
        try:
            self.file.write(data)
        except OSError as exc:
            self.abort()
            raise DataError.at(self.path, None, f"cannot write: {exc.strerror}") from None

    def commit(self) -> None:
        """Flush, fsync, and rename over the target (checked again first). Idempotent."""
        if self.file is None:
            return
        try:
            self.file.flush()
            os.fsync(self.file.fileno())
            self.file.close()
            _refuse(self.path, self.target, self._inputs)  # nothing swapped in meanwhile
            with _signals_held():
                os.replace(self.tmp, self.target)
                _LIVE.pop(self.tmp, None)
        except OSError as exc:
            self.abort()
            raise DataError.at(self.path, None, f"cannot write: {exc.strerror}") from None
        except BaseException:
            self.abort()
            raise
        self.file = None
        _fsync_dir(self.target.parent)

    def abort(self) -> None:
        """Close and delete the temporary; the target is left as it was. Idempotent."""
        if self.file is not None:
            with contextlib.suppress(OSError):
                self.file.close()
            self.file = None
        with _signals_held():
            _unlink(self.tmp)
            _LIVE.pop(self.tmp, None)

    def __enter__(self) -> OutputFile:
        return self

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        if exc_type is None:
            self.commit()
        else:
            self.abort()


def write_atomic(path: StrPath, data: str | bytes, inputs: Iterable[StrPath] = ()) -> None:
    """Write ``data`` (str as UTF-8) to ``path`` through an :class:`OutputFile`."""
    with OutputFile(path, inputs, encoding="utf-8" if isinstance(data, str) else None) as out:
        out.write(data)
