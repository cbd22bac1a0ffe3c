"""The one file writer of psrverify: atomic, through symlinks, honouring the umask.

Every file the package writes (``--json``, ``--out``, ``export -o``, the
report folders, ``cassandra.dump``) goes through :func:`write_atomic`:

- ``-`` is standard output;
- a regular file is replaced atomically: a temporary file in the same folder,
  ``fsync``, then ``os.replace``, so a reader (or an interrupted run) sees the
  old file or the new one, never half of one;
- a symlink is written *through*: its target is replaced, the link stays;
- character devices, FIFOs and sockets (``/dev/stdout``, ``/dev/null``, a
  pipe) and the ``/proc/self/fd/N`` links behind ``/dev/stdout`` are written
  directly, as a shell redirection would;
- a new file gets mode ``0666 & ~umask`` (an existing file keeps its mode),
  as a plain ``open()`` would; the umask is read without changing it;
- a missing parent folder is refused, not created (as ``cp`` and ``tee`` do);
  :func:`make_folder` creates a report folder on purpose.

Every refusal is a :class:`~psrverify.errors.PsrVerifyError` naming the path
and what was expected:

>>> write_atomic("", "x")
Traceback (most recent call last):
...
psrverify.errors.PsrVerifyError: output path: is empty; expected a file name or '-' for standard output
"""

from __future__ import annotations

import errno
import json
import os
import re
import stat
import sys
import tempfile
from collections.abc import Callable

from psrverify.errors import PsrVerifyError

__all__ = [
    "write_atomic",
    "check_output",
    "check_folder",
    "make_folder",
    "current_umask",
    "read_bounded",
    "check_input",
    "read_json",
    "file_kind",
    "STDOUT",
    "MAX_JSON_BYTES",
    "MAX_NPZ_BYTES",
    "MAX_POMDP_BYTES",
    "MAX_SPEC_BYTES",
]

#: The path that means standard output.
STDOUT = "-"
#: The largest JSON file psrverify reads (a saved PSR): 64 MiB.
MAX_JSON_BYTES = 64 << 20
#: The largest ``.npz`` file psrverify reads (a saved PSR's float arrays): 256 MiB.
MAX_NPZ_BYTES = 256 << 20
#: The largest ``.POMDP`` file psrverify reads: 256 MiB (``--max-entries``' 20 million entries fit).
MAX_POMDP_BYTES = 256 << 20
#: The largest YAML spec psrverify reads: 16 MiB (the shipped specs are a few KB).
MAX_SPEC_BYTES = 16 << 20

_FD_LINK = re.compile(r"^/(?:proc/(?P<pid>[^/]+)(?:/task/[^/]+)?|dev)/fd/(?P<fd>\d+)$")
_KERNEL_FILESYSTEMS = ("/proc", "/sys")
_REASONS = {
    errno.ENOSPC: "no space left on device",
    errno.EDQUOT: "disk quota exceeded",
    errno.EROFS: "the file system is read-only",
    errno.EACCES: "permission denied",
    errno.EPERM: "operation not permitted",
    errno.ENOTDIR: "a part of the path is not a folder",
    errno.EISDIR: "is a directory",
    errno.ENAMETOOLONG: "the file name is too long",
    errno.ELOOP: "too many levels of symbolic links",
}


def current_umask() -> int:
    """The process umask, read from ``/proc/self/status`` (falls back to setting it back at once).

    >>> 0 <= current_umask() <= 0o777
    True
    """
    try:
        with open("/proc/self/status", encoding="ascii") as status:
            for line in status:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    umask = os.umask(0o022)  # no /proc (macOS...): the only portable way, briefly racy with threads
    os.umask(umask)
    return umask


def _refuse(where: str, what: str) -> PsrVerifyError:
    return PsrVerifyError(what, where=where)


def _reason(exc: OSError) -> str:
    return _REASONS.get(exc.errno or 0) or exc.strerror or str(exc) or type(exc).__name__


def _label(path: str, flag: str | None) -> str:
    return f"{flag} {path}" if flag else path


def _chain(path: str) -> list[str]:
    """Every path a symlink chain passes through, parents resolved at each step."""
    seen = []
    current = os.path.abspath(path)
    for _ in range(40):
        parent, name = os.path.split(current)
        current = os.path.join(os.path.realpath(parent), name)
        seen.append(current)
        if not os.path.islink(current):
            return seen
        current = os.path.normpath(os.path.join(os.path.dirname(current), os.readlink(current)))
    return seen


def _kernel_filesystem(target: str) -> str | None:
    return next((fs for fs in _KERNEL_FILESYSTEMS if target == fs or target.startswith(fs + "/")), None)


def _write_stdout(payload: bytes) -> None:
    stream = sys.stdout
    buffer = getattr(stream, "buffer", None)
    if buffer is not None:
        stream.flush()
        buffer.write(payload)
        buffer.flush()
    else:  # a replaced sys.stdout (tests, notebooks) takes text
        stream.write(payload.decode("utf-8"))
        stream.flush()


def _write_direct(path: str, payload: bytes, label: str) -> None:
    try:
        with open(path, "wb") as handle:
            handle.write(payload)
    except OSError as exc:
        raise _refuse(label, f"cannot write: {_reason(exc)}") from None


def _own_descriptor(chain: list[str]) -> int | None:
    """The descriptor N when the path is this process's ``/proc/self/fd/N`` (``/dev/stdout``...)."""
    for p in chain:
        match = _FD_LINK.match(p)
        if match and match["pid"] in (None, "self", "thread-self", str(os.getpid())):
            return int(match["fd"])
    return None


def _write_descriptor(fd: int, payload: bytes, label: str) -> None:
    for stream in (sys.stdout, sys.stderr):
        try:
            if stream.fileno() == fd:
                stream.flush()
        except (AttributeError, OSError, ValueError):
            pass
    try:
        view = memoryview(payload)
        while view:
            view = view[os.write(fd, view):]
    except OSError as exc:
        if exc.errno == errno.EPIPE:
            raise BrokenPipeError(exc.errno, exc.strerror) from None
        raise _refuse(label, f"cannot write: {_reason(exc)}") from None


def _check_parent(target: str, label: str) -> str:
    parent = os.path.dirname(target) or "."
    if os.path.isdir(parent):
        return parent
    ancestor = parent
    while ancestor and not os.path.exists(ancestor):
        ancestor = os.path.dirname(ancestor)
    if ancestor and not os.path.isdir(ancestor):
        raise _refuse(label, f"{ancestor} is a file, not a folder; expected a path inside a folder")
    raise _refuse(
        label, f"the folder {parent} does not exist; expected an existing folder (psrverify does not create it)"
    )


def _output_stat(text: str, chain: list[str], label: str) -> os.stat_result | None:
    """The output path's ``stat`` (None if it does not exist yet); a folder, or a path
    that cannot be examined, is refused (a missing parent folder by :func:`_check_parent`)."""
    try:
        info = os.stat(text)
    except FileNotFoundError:
        return None
    except OSError as exc:
        if exc.errno == errno.ENOTDIR:
            _check_parent(chain[-1], label)
        raise _refuse(label, f"cannot write: {_reason(exc)}") from None
    if stat.S_ISDIR(info.st_mode):
        raise _refuse(label, "is a directory; expected a file name")
    return info


def _output_parent(target: str, label: str) -> str:
    """The folder that will hold ``target`` (the end of the link chain); refused under a
    kernel file system or when :func:`_check_parent` refuses it."""
    kernel = _kernel_filesystem(target)
    if kernel:
        raise _refuse(label, f"is under {kernel}, a kernel file system; expected a path to a regular file")
    return _check_parent(target, label)


def write_atomic(path: str | os.PathLike[str], data: str | bytes, *, flag: str | None = None) -> None:
    """Write ``data`` (text is UTF-8) to ``path``; ``flag`` (e.g. ``"--json"``) prefixes messages.

    See the module docstring for what happens to ``-``, symlinks, devices, the
    file mode and which paths are refused.
    """
    text = os.fspath(path)
    payload = data.encode("utf-8") if isinstance(data, str) else bytes(data)
    if text == "":
        raise _refuse(flag or "output path", "is empty; expected a file name or '-' for standard output")
    if text == STDOUT:
        _write_stdout(payload)
        return
    label = _label(text, flag)
    chain = _chain(text)
    info = _output_stat(text, chain, label)
    if info is not None and not stat.S_ISREG(info.st_mode):
        _write_direct(text, payload, label)  # /dev/null, /dev/full, a FIFO, a terminal
        return
    own_fd = _own_descriptor(chain)
    if own_fd is not None:  # /dev/stdout redirected to a file: go on writing the shell's stream
        _write_descriptor(own_fd, payload, label)
        return
    if any(_FD_LINK.match(p) for p in chain):
        _write_direct(text, payload, label)  # another process's descriptor
        return
    target = chain[-1]
    parent = _output_parent(target, label)
    mode = stat.S_IMODE(info.st_mode) if info is not None else 0o666 & ~current_umask()
    try:
        fd, tmp = tempfile.mkstemp(dir=parent, prefix=f".{os.path.basename(target)}.", suffix=".tmp")
    except OSError as exc:
        raise _refuse(label, f"cannot write in {parent}: {_reason(exc)}") from None
    try:
        with os.fdopen(fd, "wb") as handle:
            os.fchmod(handle.fileno(), mode)
            handle.write(payload)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, target)
    except BaseException as exc:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        if isinstance(exc, OSError):
            raise _refuse(label, f"cannot write: {_reason(exc)}") from None
        raise


def check_output(path: str | os.PathLike[str], *, flag: str | None = None) -> None:
    """Refuse an unusable output path before any work is done (the checks of :func:`write_atomic`)."""
    text = os.fspath(path)
    if text == "":
        raise _refuse(flag or "output path", "is empty; expected a file name or '-' for standard output")
    if text == STDOUT:
        return
    label = _label(text, flag)
    chain = _chain(text)
    info = _output_stat(text, chain, label)
    if info is not None and (stat.S_ISFIFO(info.st_mode) or stat.S_ISSOCK(info.st_mode)) and _own_descriptor(chain) is None:
        raise _refuse(label, f"is {file_kind(info.st_mode)}, which blocks until another process reads it; "
                      "expected a file name or '-' for standard output (then pipe it: '| ...')")
    if (info is not None and not stat.S_ISREG(info.st_mode)) or any(_FD_LINK.match(p) for p in chain):
        return
    target = chain[-1]
    parent = _output_parent(target, label)
    if not os.access(parent, os.W_OK):
        raise _refuse(label, f"cannot write in {parent}: the folder is read-only or not writable")


def check_folder(path: str | os.PathLike[str], *, parents: bool = False, flag: str | None = None) -> None:
    """Refuse an unusable report folder before any work is done (the checks of :func:`make_folder`)."""
    text = os.fspath(path)
    label = _label(text, flag)
    if text == "":
        raise _refuse(flag or "output folder", "is empty; expected a folder name")
    if os.path.isdir(text):
        return
    if os.path.lexists(text):
        raise _refuse(label, "is a file; expected a folder")
    target = os.path.realpath(text)
    kernel = _kernel_filesystem(target)
    if kernel:
        raise _refuse(label, f"is under {kernel}, a kernel file system; expected a folder for the report")
    if not parents:
        _check_parent(target, label)


def make_folder(path: str | os.PathLike[str], *, parents: bool = False, flag: str | None = None) -> None:
    """Create the report folder ``path`` if missing (its parent must exist unless ``parents``)."""
    text = os.fspath(path)
    label = _label(text, flag)
    check_folder(text, parents=parents, flag=flag)
    if os.path.isdir(text):
        return
    target = os.path.realpath(text)
    try:
        os.makedirs(text, exist_ok=True)
    except OSError as exc:
        if exc.errno == errno.ENOTDIR:
            _check_parent(target, label)
        raise _refuse(label, f"cannot create the folder: {_reason(exc)}") from None


# ----------------------------------------------------------------- reading
_KINDS = (
    (stat.S_ISDIR, "a directory"),
    (stat.S_ISFIFO, "a FIFO (named pipe)"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISSOCK, "a socket"),
)


def file_kind(mode: int) -> str:
    """What ``stat``'s ``st_mode`` says a path is, for messages: ``"a FIFO (named pipe)"``...

    >>> file_kind(stat.S_IFCHR)
    'a character device'
    """
    return next((name for test, name in _KINDS if test(mode)), "a regular file" if stat.S_ISREG(mode) else "not a file")


def _regular(info: os.stat_result, label: str, limit: int, error: type[PsrVerifyError]) -> None:
    if not stat.S_ISREG(info.st_mode):
        raise error(f"is {file_kind(info.st_mode)}; expected a regular file", where=label)
    if info.st_size > limit:
        raise error(f"has {info.st_size} bytes, more than the {limit} bytes psrverify reads", where=label)


def check_input(
    path: str | os.PathLike[str], *, limit: int, flag: str | None = None, error: type[PsrVerifyError] = PsrVerifyError
) -> None:
    """Refuse an input that :func:`read_bounded` would refuse (not a regular file after symlinks,
    missing, over ``limit`` bytes), without reading it: for a reader that reads the file itself."""
    text = os.fspath(path)
    if text == "":
        raise error("is empty; expected a file name", where=flag or "input path")
    label = _label(text, flag)
    try:
        _regular(os.stat(text), label, limit, error)
    except FileNotFoundError:
        raise error("cannot read: no such file", where=label) from None
    except OSError as exc:
        raise error(f"cannot read: {_reason(exc)}", where=label) from None


def read_bounded(
    path: str | os.PathLike[str], *, limit: int, flag: str | None = None, error: type[PsrVerifyError] = PsrVerifyError
) -> bytes:
    """The bytes of a regular file (after following symlinks) of at most ``limit`` bytes.

    The path is examined with ``stat`` before it is opened (a device or a FIFO is never
    opened), opened with ``O_NONBLOCK`` (a FIFO swapped in meanwhile cannot block), examined
    again on the open descriptor, and read only up to ``limit + 1`` bytes (a file that grows
    meanwhile is refused).  Every refusal is an ``error`` (a
    :class:`~psrverify.errors.PsrVerifyError`) naming ``flag`` and the path.
    """
    text = os.fspath(path)
    label = _label(text, flag)
    if text == "":
        raise error("is empty; expected a file name", where=flag or "input path")
    try:
        _regular(os.stat(text), label, limit, error)
        fd = os.open(text, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except FileNotFoundError:
        raise error("cannot read: no such file", where=label) from None
    except OSError as exc:
        raise error(f"cannot read: {_reason(exc)}", where=label) from None
    try:
        _regular(os.fstat(fd), label, limit, error)
        chunks, size = [], 0
        while size <= limit:
            chunk = os.read(fd, min(1 << 20, limit + 1 - size))
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
    except OSError as exc:
        raise error(f"cannot read: {_reason(exc)}", where=label) from None
    finally:
        os.close(fd)
    if size > limit:
        raise error(f"grew past the {limit} bytes psrverify reads while it was read", where=label)
    return b"".join(chunks)


def _no_constant(name: str) -> object:
    raise ValueError(f"{name} is not a JSON number")


def read_json(
    path: str | os.PathLike[str],
    *,
    limit: int = MAX_JSON_BYTES,
    flag: str | None = None,
    error: type[PsrVerifyError] = PsrVerifyError,
    before: Callable[[str], None] | None = None,
) -> object:
    """The JSON value of a file read by :func:`read_bounded`: UTF-8 text (a BOM is refused, as
    JSON says), no ``NaN``/``Infinity``; malformed or too deeply nested JSON is a
    :class:`~psrverify.errors.PsrVerifyError` naming ``flag`` and the path, never a traceback.
    ``before(text)`` runs on the text before it is parsed (a cheap look at a header, which may
    refuse the file before the whole of it is parsed)."""
    label = _label(os.fspath(path), flag)
    data = read_bounded(path, limit=limit, flag=flag, error=error)
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as err:
        raise error(f"is not UTF-8 text ({err.reason} at byte {err.start}); expected JSON", where=label) from None
    if before is not None:
        before(text)
    try:
        return json.loads(text, parse_constant=_no_constant)
    except RecursionError:
        raise error("is JSON nested too deeply", where=label) from None
    except ValueError as err:  # json.JSONDecodeError and the constants refused above
        raise error(f"is not JSON ({_shorten(str(err), 120)})", where=label) from None


def _shorten(text: str, limit: int) -> str:
    return text if len(text) <= limit else text[: limit - 3] + "..."
