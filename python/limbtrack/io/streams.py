"""Opening inputs and outputs: ``"-"`` for standard input and output, open files as they are,
and paths written safely (a temporary file replaces the path only once complete, signals clean
it up).
"""

from __future__ import annotations

import contextlib
import errno
import io as _io
import os
import secrets
import signal
import stat
import sys
import tempfile
import threading
from collections import deque
from collections.abc import Callable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from typing import IO, Any, Union

__all__ = [
    "PathOrFile",
    "open_input",
    "open_seekable_input",
    "open_output",
    "output_path",
    "output_target",
    "output_folder",
    "file_identity",
    "same_file",
    "stdout_stream",
    "Terminated",
    "signals_raise",
    "signals_held",
    "write_behind",
]

PathOrFile = Union[str, "os.PathLike[str]", IO[str]]


@contextlib.contextmanager
def open_input(path_or_file: PathOrFile) -> Iterator[tuple[IO[str], str]]:
    """A text stream of the input and its name for messages."""
    if isinstance(path_or_file, str) and path_or_file == "-":
        yield sys.stdin, "<stdin>"
    elif isinstance(path_or_file, (str, os.PathLike)):
        path = os.fspath(path_or_file)
        # utf-8-sig drops the byte-order mark that spreadsheet programs put in front of the header.
        with open(path, newline="", encoding="utf-8-sig") as f:
            yield f, path
    else:
        stream = path_or_file
        source = _stream_name(stream)
        if isinstance(stream, (_io.RawIOBase, _io.BufferedIOBase)):
            text = _io.TextIOWrapper(stream, encoding="utf-8-sig", newline="")
            try:
                yield text, source
            finally:
                # Hand the caller's binary stream back open.
                text.detach()
        else:
            yield stream, source


@contextlib.contextmanager
def open_seekable_input(path_or_file: PathOrFile) -> Iterator[tuple[IO[bytes], str]]:
    """A binary stream of the input that can be read more than once, and its name.

    A regular file is opened as it is; standard input, a pipe or an open file is copied to a
    temporary file first, so that a reader may go over it again to say where a problem is.
    Text streams are copied as UTF-8.
    """
    if isinstance(path_or_file, str) and path_or_file == "-":
        stream, source = getattr(sys.stdin, "buffer", sys.stdin), "<stdin>"
    elif isinstance(path_or_file, (str, os.PathLike)):
        path = os.fspath(path_or_file)
        with open(path, "rb") as f:
            if f.seekable():
                yield f, path
                return
            with _copy(f) as copy:
                yield copy, path
        return
    else:
        stream, source = path_or_file, _stream_name(path_or_file)
    with _copy(stream) as copy:
        yield copy, source


def _stream_name(stream: IO[str] | IO[bytes]) -> str:
    name = getattr(stream, "name", None)
    return name if isinstance(name, str) else "<stream>"


@contextlib.contextmanager
def _copy(stream: IO[str] | IO[bytes]) -> Iterator[IO[bytes]]:
    with tempfile.TemporaryFile() as copy:
        while chunk := stream.read(1 << 20):
            copy.write(chunk.encode("utf-8") if isinstance(chunk, str) else chunk)
        copy.seek(0)
        yield copy


def _default_mode() -> int:
    # The temporary file is made readable by the owner only; give the output the mode a
    # plain open() would have.
    umask = os.umask(0)
    os.umask(umask)
    return 0o666 & ~umask


def file_identity(path: str | os.PathLike[str]) -> tuple[object, ...]:
    """What tells files apart: the device and inode of a file that exists, so that a hard
    link or another path to it is the same file; else the path with links and ``..``
    resolved, which the file would get."""
    try:
        status = os.stat(path)
    except OSError:
        return ("path", os.path.realpath(path))
    return ("inode", status.st_dev, status.st_ino)


def same_file(a: str | os.PathLike[str], b: str | os.PathLike[str]) -> bool:
    """Whether two paths name one file (see :func:`file_identity`)."""
    return file_identity(a) == file_identity(b)


_SEPARATORS = tuple(sep for sep in (os.sep, os.altsep) if sep)


def output_target(path: str | os.PathLike[str], parents: bool = False) -> str:
    """The file that a write to ``path`` replaces, symbolic links followed.

    ``os.path.realpath`` drops ``sub/..`` whether or not ``sub`` is a folder, where the
    system refuses to open the path: a write by the resolved name would land on a file that
    the path, as the system reads it, does not name. So a path the system would not open as
    a file is an ``OSError`` naming ``path``, the reason and the fix: one that ends in a
    slash, one under a folder that does not exist or under a file, one with ``..`` after
    such a component, and a folder. With ``parents``, the missing folders are allowed, to be
    made as ``os.makedirs`` makes them (see :func:`output_folder`).
    """
    text = os.fspath(path)
    if text.endswith(_SEPARATORS):
        if os.path.isdir(text):
            raise IsADirectoryError(errno.EISDIR, "Is a directory", text)
        raise NotADirectoryError(
            errno.ENOTDIR, "a name ending in a slash is a folder's; give the file's name "
            "without the slash", text)
    folder = os.path.dirname(text)
    if folder and not os.path.isdir(folder):
        _reach(folder, text, parents)
    target = os.path.realpath(text)
    if os.path.isdir(target):
        raise IsADirectoryError(errno.EISDIR, "Is a directory", text)
    return target


def output_folder(path: str | os.PathLike[str]) -> str:
    """The folder ``path`` as ``os.makedirs`` would make it, refused (an ``OSError`` naming
    the path, the reason and the fix) where that is not the folder it reads as: a file on
    the way or at its end, and a ``..`` after a folder that is not there (makedirs would make
    that folder, stray, and go back out of it)."""
    text = os.fspath(path)
    if not os.path.isdir(text):
        _reach(text, text, parents=True)
    return os.path.realpath(text)


def _reach(folder: str, path: str, parents: bool) -> None:
    """Raise why ``folder`` (of the output ``path``) is no folder the system reaches: the
    first of its components that is a file, or that is missing (with ``parents``, only where
    a ``..`` follows it)."""
    prefixes = []
    while folder and folder != os.path.dirname(folder):
        prefixes.append(folder)
        folder = os.path.dirname(folder)
    missing = None
    for prefix in reversed(prefixes):
        if missing is not None:
            if os.path.basename(prefix) == os.pardir:
                raise FileNotFoundError(
                    errno.ENOENT, f"no folder {missing}, and '..' after a folder that does not "
                    "exist leads nowhere; give the path without it", path)
            continue
        try:
            status = os.stat(prefix)
        except FileNotFoundError:
            missing = prefix
            continue
        except OSError as e:
            raise type(e)(e.errno, f"{prefix}: {e.strerror}", path) from None
        if not stat.S_ISDIR(status.st_mode):
            raise NotADirectoryError(
                errno.ENOTDIR, f"{prefix} is a file, not a folder; give a path through folders "
                "only", path)
    if missing is not None and not parents:
        raise FileNotFoundError(
            errno.ENOENT, f"no folder {missing}; make it first, or give a folder that exists",
            path)


def stdout_stream() -> IO[str]:
    """Standard output, or an ``OSError`` saying what to do when it was closed (``>&-``),
    where Python leaves ``sys.stdout`` None."""
    if sys.stdout is None:
        raise OSError(
            errno.EBADF,
            "standard output is closed; write to a file with -o FILE, or discard the output "
            "with -o /dev/null",
            "<stdout>",
        )
    return sys.stdout


@contextlib.contextmanager
def open_output(path_or_file: PathOrFile, binary: bool = False) -> Iterator[IO[Any]]:
    """A text stream for writing a CSV file, or with ``binary`` a binary one (for a path).

    ``"-"`` writes to standard output and an open file is written as is. A path is written
    as :func:`output_path` says: whole or not at all.
    """
    if isinstance(path_or_file, str) and path_or_file == "-":
        stream = stdout_stream()
        yield stream
        stream.flush()
        return
    if not isinstance(path_or_file, (str, os.PathLike)):
        yield path_or_file
        return
    with output_path(path_or_file) as path, _opened(path, binary, os.fspath(path_or_file)) as f:
        yield f


@contextlib.contextmanager
def output_path(path: str | os.PathLike[str]) -> Iterator[str]:
    """Where to write the file ``path`` for a writer that takes a path (rerun's ``save``):
    a temporary file in the same directory that replaces ``path`` only once the block has
    ended without an exception, so a failure leaves any existing file untouched and no
    partial file. A symbolic link is followed: the file it points to is replaced, and the
    link kept. What is not a regular file (``/dev/null``, a named pipe) is written in place,
    as a shell's ``>`` would: replacing it would turn a device into a plain file. A path the
    system would not open as the file it reads as is refused (:func:`output_target`).
    """
    target = output_target(path)
    directory = os.path.dirname(target)
    try:
        status = os.stat(target)
    except FileNotFoundError:
        mode = _default_mode()
    else:
        if not stat.S_ISREG(status.st_mode):
            yield target
            return
        mode = stat.S_IMODE(status.st_mode)
    prefix = os.path.join(directory, f".{os.path.basename(target)}.")
    tmp = ""
    try:
        # Named before it is made, inside the block that removes it: a signal that lands just
        # as the file appears (where a caller that waits for it sends one) still removes it,
        # which it would not between tempfile.mkstemp's making and the block.
        while True:
            tmp = f"{prefix}{secrets.token_hex(4)}.tmp"
            try:
                os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600))
                break
            except FileExistsError:
                continue
            except OSError as e:
                tmp = ""
                raise type(e)(e.errno, e.strerror, os.fspath(path)) from None
        yield tmp
        os.chmod(tmp, mode)
        os.replace(tmp, target)
    except BaseException:
        if tmp:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
        raise


@contextlib.contextmanager
def write_behind(
    write: Callable[..., None], depth: int = 2
) -> Iterator[Callable[..., None]]:
    """``write`` called on a thread of its own, in order and at most ``depth`` calls behind,
    so that the caller goes on meanwhile: pyarrow encodes and writes without the interpreter
    lock. A write's error is raised at a later call or at the end of the block; on an error
    in the block, the writes still queued are dropped, and the one under way is waited for,
    so that nothing writes to the file once the block has ended."""
    pool = ThreadPoolExecutor(1, thread_name_prefix="limbtrack-write")
    pending: deque[Future[None]] = deque()
    failed = threading.Event()

    def guarded(*args: Any) -> None:
        # After a failed write, the ones queued behind it would write past a gap.
        if failed.is_set():
            return
        try:
            write(*args)
        except BaseException:
            failed.set()
            raise

    def behind(*args: Any) -> None:
        pending.append(pool.submit(guarded, *args))
        while len(pending) > depth:
            pending.popleft().result()

    try:
        yield behind
        while pending:
            pending.popleft().result()
    finally:
        for f in pending:
            f.cancel()
        pool.shutdown(wait=True)


def _opened(file: str, binary: bool, shown: str) -> IO[Any]:
    """``file`` opened for writing, its write errors naming ``shown``."""
    buffered = _io.BufferedWriter(_Written(file, shown))
    return buffered if binary else _io.TextIOWrapper(buffered, encoding="utf-8", newline="")


class _Written(_io.FileIO):
    """A file opened for writing whose write errors name the output as it was given: the
    system's name no file (a full disk's ENOSPC), and the file written may be a temporary
    one beside it."""

    def __init__(self, file: str, shown: str) -> None:
        super().__init__(file, "w")
        self.shown = shown

    def write(self, data: Any) -> int | None:
        try:
            return super().write(data)
        except OSError as e:
            raise OSError(e.errno, e.strerror, self.shown) from None


class Terminated(BaseException):
    """SIGTERM or SIGHUP, raised where the program is (see :func:`signals_raise`), so that
    what Ctrl-C cleans up (an unfinished output's temporary file) is cleaned up for these
    too. Not an ``Exception``: no ``except Exception`` swallows it."""

    def __init__(self, signum: int) -> None:
        self.signum = signum
        super().__init__(signal.Signals(signum).name)


#: The signals that end a program and that :func:`signals_raise` turns into exceptions.
_ENDING_SIGNALS = tuple(
    getattr(signal, name) for name in ("SIGTERM", "SIGHUP") if hasattr(signal, name)
)


@contextlib.contextmanager
def signals_raise() -> Iterator[None]:
    """Inside, SIGTERM and SIGHUP raise :class:`Terminated` instead of ending the process
    where it stands. Python can install signal handlers only in the main thread; elsewhere
    this does nothing."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum: int, frame: object) -> None:
        raise Terminated(signum)

    previous = {s: signal.signal(s, handler) for s in _ENDING_SIGNALS}
    try:
        yield
    finally:
        for s, h in previous.items():
            signal.signal(s, h)


@contextlib.contextmanager
def signals_held() -> Iterator[None]:
    """Inside, SIGINT, SIGTERM and SIGHUP wait: each is delivered again, to whatever handles
    it outside, once the block is done, so that steps that must happen together (an estimate
    published and written) are not split by Ctrl-C. Only the main thread gets signals in
    Python; elsewhere this does nothing."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    held: list[int] = []

    def hold(signum: int, frame: object) -> None:
        held.append(signum)

    previous = {s: signal.signal(s, hold) for s in (signal.SIGINT, *_ENDING_SIGNALS)}
    try:
        yield
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
        for s in dict.fromkeys(held):
            signal.raise_signal(s)

