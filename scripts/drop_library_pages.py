#!/usr/bin/env python3
"""Advise the kernel to drop a directory's shared libraries from the page cache (``posix_fadvise(DONTNEED)``).

A process's peak RSS counts the file-backed pages of the libraries it maps, and how many the kernel maps at each
page fault depends on whether the files' pages are in the page cache: right after ``.venv`` is installed they all
are, and numpy + OpenCV + Open3D imported take RssFile 112 MB instead of 54 (RssAnon 32 MB either way). Run this
before ``ocular bench speed`` to measure the skill's RSS without that state: ``python scripts/drop_library_pages.py
.venv``. Pages still mapped by a running process or dirty stay; nothing is written.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path


def drop(root: Path) -> tuple[int, int]:
    """(files advised, their bytes) of the ``*.so*`` files under ``root``."""
    count = size = 0
    for path in root.rglob("*.so*"):
        if not path.is_file():
            continue
        try:
            fd = os.open(path, os.O_RDONLY)
        except OSError:
            continue
        try:
            os.posix_fadvise(fd, 0, 0, os.POSIX_FADV_DONTNEED)
            count, size = count + 1, size + os.fstat(fd).st_size
        finally:
            os.close(fd)
    return count, size


def main(argv: list[str]) -> int:
    if len(argv) != 1 or not Path(argv[0]).is_dir():
        print("usage: drop_library_pages.py DIRECTORY (e.g. .venv)", file=sys.stderr)
        return 2
    count, size = drop(Path(argv[0]))
    print(f"advised {count} shared libraries ({size / 2**20:.0f} MB) out of the page cache")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
