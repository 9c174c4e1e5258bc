"""The command line's error policy, and the checks every subcommand runs before working.

Policy (every ``uncertain-objects`` subcommand):

* An expected failure — bad input file, an output path that is a file where a folder
  is needed (or the reverse), an unwritable or read-only output, an option value out of
  range, a missing extra, no GPU, an unreachable Ray cluster — ends with **one line**
  ``uncertain-objects CMD: error: ...`` on stderr naming the file, option or value and
  what to do, and exit code 2 (3 for a missing extra). A traceback is printed only with
  ``uncertain-objects --debug CMD ...``.
* Ctrl-C ends with ``uncertain-objects CMD: interrupted`` and, where the command can
  continue, how (``sim``: "rerun with --resume"), exit code 130.
* Option ranges, output paths and input files are checked before the first expensive
  step: the argparse ``type=`` helpers below (:func:`output_dir`, :func:`output_file`,
  :func:`input_file`, :func:`int_at_least`, ...) make argparse reject a bad value before
  the command runs at all.
* Outputs are written atomically (:func:`atomic_write_text`, :func:`staged_dir`): a
  command that fails leaves nothing that looks finished.
"""

from __future__ import annotations

import argparse
import contextlib
import errno
import os
import shutil
import socket
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path

__all__ = ["CommandError", "describe_os_error", "output_dir", "output_file", "input_file",
           "input_dir", "int_at_least", "float_in", "atomic_write_text", "atomic_write_bytes",
           "staged_dir", "check_tcp_reachable", "check_writable_dir"]


class CommandError(Exception):
    """A user-facing failure: printed as one line, exit code 2, no traceback."""


_OS_HINTS = {
    errno.EEXIST: "it exists and is a file where a folder is needed; choose another path "
                  "or remove the file",
    errno.ENOTDIR: "a part of the path is a file, not a folder; choose another path",
    errno.EISDIR: "it is a folder where a file is needed; give a file name",
    errno.EACCES: "no permission; choose a writable path",
    errno.EPERM: "not permitted; choose a writable path",
    errno.EROFS: "the file system is read-only; choose a path on a writable one",
    errno.ENOSPC: "no space left on the device; free space or choose another path",
    errno.ENAMETOOLONG: "the name is too long; choose a shorter path",
}


def describe_os_error(exc: OSError) -> str:
    """One line for an OSError: the path, what went wrong, and what to do."""
    where = exc.filename if exc.filename is not None else ""
    if exc.filename2 is not None:
        where = f"{where} -> {exc.filename2}"
    what = exc.strerror or str(exc)
    hint = _OS_HINTS.get(exc.errno or -1)
    if isinstance(exc, FileNotFoundError) and exc.filename is None:
        return str(exc)  # the project's own FileNotFoundError messages name the file
    text = f"{where}: {what}" if where else what
    return f"{text} ({hint})" if hint else text


def _nearest_existing(path: Path) -> Path:
    p = path.absolute()
    while not p.exists():
        if p.parent == p:
            break
        p = p.parent
    return p


def check_writable_dir(folder: Path, what: str) -> None:
    """Raise CommandError unless files can be created in ``folder`` (or, where it does
    not exist yet, in its nearest existing parent): a real write probe, so read-only file
    systems and permissions are caught even for root. ``what`` names the path the user
    gave, for the message."""
    base = _nearest_existing(Path(folder))
    if not base.is_dir():
        raise CommandError(f"{what}: {base} is a file, not a folder; choose another path")
    try:
        with tempfile.TemporaryFile(dir=base):
            pass
    except OSError as exc:
        hint = _OS_HINTS.get(exc.errno or -1, "choose a writable path")
        raise CommandError(f"{what}: cannot write in {base}: {exc.strerror or exc} "
                           f"({hint})") from None


def _argtype(fn: Callable[[str], object], name: str) -> Callable[[str], object]:
    def parse(text: str):
        try:
            return fn(text)
        except (CommandError, ValueError) as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None

    parse.__name__ = name  # argparse names the type in some messages
    return parse


def _output_dir(text: str) -> Path:
    path = Path(text)
    if path.exists() and not path.is_dir():
        raise CommandError(f"{path} exists and is a file; give a folder (or remove the file)")
    check_writable_dir(path, str(path))
    return path


def _output_file(text: str) -> Path:
    path = Path(text)
    if text.endswith(("/", os.sep)) or path.is_dir():
        raise CommandError(f"{path} is a folder; give a file name, e.g. {path / 'out.json'}")
    check_writable_dir(path.parent, str(path))
    return path


def _input_file(text: str) -> Path:
    path = Path(text)
    if not path.exists():
        raise CommandError(f"no such file: {path}")
    if not path.is_file():
        raise CommandError(f"{path} is not a file")
    return path


def _input_dir(text: str) -> Path:
    path = Path(text)
    if not path.is_dir():
        raise CommandError(f"no such folder: {path}")
    return path


output_dir = _argtype(_output_dir, "output folder")
"""argparse ``type=``: a folder to write, checked writable before the command runs."""
output_file = _argtype(_output_file, "output file")
"""argparse ``type=``: a file to write (not a folder), its folder checked writable."""
input_file = _argtype(_input_file, "input file")
"""argparse ``type=``: an existing file."""
input_dir = _argtype(_input_dir, "input folder")
"""argparse ``type=``: an existing folder."""


def int_at_least(lo: int, hi: int | None = None) -> Callable[[str], int]:
    """argparse ``type=``: an integer in ``[lo, hi]``."""
    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if v < lo or (hi is not None and v > hi):
            rng = f">= {lo}" if hi is None else f"in [{lo}, {hi}]"
            raise argparse.ArgumentTypeError(f"must be an integer {rng}, got {v}")
        return v

    parse.__name__ = "integer"
    return parse


def float_in(lo: float, hi: float, lo_open: bool = False, hi_open: bool = False
             ) -> Callable[[str], float]:
    """argparse ``type=``: a finite float in the interval from lo to hi (open ends as
    asked)."""
    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
        below = v <= lo if lo_open else v < lo
        above = v >= hi if hi_open else v > hi
        if v != v or below or above:
            rng = f"{'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"
            raise argparse.ArgumentTypeError(f"must lie in {rng}, got {text}")
        return v

    parse.__name__ = "number"
    return parse


def atomic_write_bytes(path, data: bytes) -> Path:
    """Write ``data`` to a temporary file next to ``path``, then rename it over ``path``:
    a reader sees the old file or the whole new one, never a part."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".partial")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp's 0600 -> what open() would have given
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    return path


def _umask() -> int:
    """The process's umask (read by setting and restoring it)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def atomic_write_text(path, text: str) -> Path:
    """:func:`atomic_write_bytes` of UTF-8 text."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def _merge(src: Path, dst: Path) -> None:
    dst.mkdir(parents=True, exist_ok=True)
    for entry in src.iterdir():
        target = dst / entry.name
        if entry.is_dir() and not entry.is_symlink():
            if target.exists() and not target.is_dir():
                target.unlink()
            _merge(entry, target)
        else:
            if target.is_dir() and not target.is_symlink():
                shutil.rmtree(target)
            os.replace(entry, target)


@contextlib.contextmanager
def staged_dir(dest) -> Iterator[Path]:
    """A hidden staging folder next to ``dest``; on success its contents move into
    ``dest`` (same-named entries replaced, others kept), on any failure (Ctrl-C
    included) it is removed, so ``dest`` never holds a partial result."""
    dest = Path(dest)
    dest.parent.mkdir(parents=True, exist_ok=True)
    stage = Path(tempfile.mkdtemp(dir=dest.parent, prefix=f".{dest.name}.", suffix=".partial"))
    os.chmod(stage, 0o777 & ~_umask())  # mkdtemp's 0700 -> what mkdir would have given
    try:
        yield stage
        _merge(stage, dest)
    finally:
        shutil.rmtree(stage, ignore_errors=True)


def check_tcp_reachable(address: str, option: str, timeout: float = 5.0) -> None:
    """Raise CommandError unless something accepts a TCP connection at ``HOST:PORT``
    (``ray://`` prefix allowed) within ``timeout`` seconds."""
    text = address.split("://", 1)[-1]
    host, sep, port = text.rpartition(":")
    if not sep or not host or not port.isdigit():
        raise CommandError(f"{option} {address!r}: expected HOST:PORT, e.g. 127.0.0.1:6379")
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=timeout):
            pass
    except OSError as exc:
        why = "no answer" if isinstance(exc, TimeoutError) else (exc.strerror or str(exc))
        raise CommandError(f"{option} {address}: no Ray cluster reachable within "
                           f"{timeout:g} s ({why}); start one with 'ray start --head' or "
                           f"leave out {option} for a local Ray") from None
