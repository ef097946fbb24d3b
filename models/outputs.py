"""Writing a user's output file: atomically (a temporary file renamed over the target, so a
kill never leaves half a plan) and with the mode a normal file gets, 0644 under the umask
(``tempfile`` alone gives 0600, which other users and a robot controller's share cannot read)."""
from __future__ import annotations

import os
import tempfile

from .errors import InputError


def _umask() -> int:
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    old = os.umask(0o022)      # no /proc: read it the classic way
    os.umask(old)
    return old


def file_mode() -> int:
    return 0o644 & ~_umask()


def _same_file(a: str, b) -> bool:
    try:
        return os.path.samefile(a, os.fspath(b))
    except OSError:
        return os.path.abspath(a) == os.path.abspath(os.fspath(b))


def _special(path: str) -> bool:
    """An existing target that is not a regular file or a folder (a pipe, a character device)."""
    import stat

    try:
        mode = os.stat(path).st_mode
    except OSError:
        return False
    return not (stat.S_ISREG(mode) or stat.S_ISDIR(mode))


def moved_aside(path: str) -> str:
    """``path`` renamed to the first free ``path.1``, ``path.2``, ... (the run folders' rule);
    returns the new name."""
    k = 1
    while os.path.lexists(f"{path}.{k}"):
        k += 1
    os.replace(path, f"{path}.{k}")
    return f"{path}.{k}"


def _refusals(path: str, inputs, force: bool, flag: str) -> None:
    """What no output may do, whether checked early or when written: replace an input, be a
    folder, or replace an existing file without ``force``."""
    for src in inputs:
        if os.path.exists(path) and _same_file(path, src):
            raise InputError(path, flag, "is an input of this command: write the output to another file")
    if os.path.isdir(path):
        raise InputError(path, flag, "is a directory: name a file")
    if os.path.lexists(path) and not force:
        raise InputError(path, flag, "exists: name another file, or give --force to move it aside")


def guard_output(path, inputs=(), force=False, flag="--output"):
    """What a user's output may replace: never one of the command's ``inputs`` (a drawing, a
    curve, a measured table: --force or not), and an existing file only with ``force``, which
    moves it aside (``path.1``, ...) instead of overwriting it. Errors name the file and the flag."""
    path = os.fspath(path)
    if _special(path):
        return path
    _refusals(path, inputs, force, flag)
    if os.path.lexists(path):
        try:
            moved_aside(path)
        except OSError as e:
            raise InputError(path, flag, f"cannot move the old file aside: {e.strerror}") from None
    return path


def precheck_output(path, inputs=(), force=False, flag="--output"):
    """What ``guard_output`` would refuse, said before a long computation instead of after it,
    and a folder that does not exist; moves nothing (the old file is moved aside only when the
    new one is written)."""
    path = os.fspath(path)
    if not path:
        raise InputError(path, flag, "an empty file name")
    if _special(path):
        return path
    _refusals(path, inputs, force, flag)
    d = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(d):
        raise InputError(path, flag, f"the folder {d} does not exist")
    if not os.access(d, os.W_OK):
        raise InputError(path, flag, f"cannot write into {d}")
    return path


def atomic_output(path, write, suffix=".tmp", flag="--output", inputs=None, force=False):
    """Create ``path`` through ``write(tmp_path)``; errors name the file and the flag. With
    ``inputs`` (the command's input paths) the output is first checked by ``guard_output``:
    never over an input, over an existing file only with ``force`` (moved aside)."""
    path = os.fspath(path)
    if not path:
        raise InputError(path, flag, "an empty file name")
    if _special(path):           # a FIFO, /dev/stdout, /dev/null: written through, never replaced by a file
        try:
            write(path)
        except OSError as e:
            raise InputError(path, flag, f"cannot write: {e.strerror}") from None
        return path
    if inputs is not None:
        guard_output(path, inputs, force, flag)
    d = os.path.dirname(os.path.abspath(path))
    try:
        fd, tmp = tempfile.mkstemp(suffix=suffix, prefix=f".{os.path.basename(path)}.", dir=d)
    except OSError as e:
        raise InputError(path, flag, f"cannot write: {e.strerror}") from None
    os.close(fd)
    try:
        write(tmp)
        os.chmod(tmp, file_mode())
        os.replace(tmp, path)
    except OSError as e:
        raise InputError(path, flag, f"cannot write: {e.strerror}") from None
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path


def write_text(path, text: str, flag="--output", inputs=None, force=False):
    def w(tmp):
        with open(tmp, "w", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            try:
                os.fsync(f.fileno())
            except OSError:
                if not _special(tmp):      # a pipe or a device cannot be synced; a file must be
                    raise
    return atomic_output(path, w, flag=flag, inputs=inputs, force=force)
