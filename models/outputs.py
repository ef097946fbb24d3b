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


def atomic_output(path, write, suffix=".tmp", flag="--output"):
    """Create ``path`` through ``write(tmp_path)``; errors name the file and the flag."""
    path = os.fspath(path)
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


def write_text(path, text: str, flag="--output"):
    def w(tmp):
        with open(tmp, "w", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
    return atomic_output(path, w, flag=flag)
