"""A full disk on demand: a small tmpfs (needs root) and a file that fills it to ENOSPC."""

from __future__ import annotations

import errno
import subprocess
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path


@contextmanager
def small_tmpfs(path: Path, size: str = "4m") -> Iterator[Path]:
    """Mount a ``size`` tmpfs on ``path`` (needs root); unmounted afterwards.

    Raises:
        RuntimeError: mounting failed (not root, no mount permission in this container).
    """
    path.mkdir(parents=True, exist_ok=True)
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)],
                          capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise RuntimeError(f"cannot mount a tmpfs on {path} (needs root): "
                           f"{(done.stderr or done.stdout).strip()}")
    try:
        yield path
    finally:
        subprocess.run(["umount", "-l", str(path)], capture_output=True, check=False)


def fill_disk(directory: Path, name: str = "filler") -> int:
    """Write ``directory/name`` until the file system is full (ENOSPC); returns its bytes."""
    block = b"\0" * 65536
    written = 0
    with open(directory / name, "wb", buffering=0) as f:
        while True:
            try:
                n = f.write(block)
            except OSError as err:
                if err.errno != errno.ENOSPC:
                    raise
                return written
            written += n or 0
