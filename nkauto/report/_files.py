"""Temporary sibling files for atomic publication (write, then ``os.replace``)."""
from __future__ import annotations

import os
import secrets


def temp_sibling(path: str) -> str:
    """Create an empty, uniquely named file next to ``path`` and return its name.

    Unlike ``tempfile.mkstemp`` (mode 0600) the file gets the usual umask-derived mode, so the
    published file is as readable as one written directly.
    """
    directory = os.path.dirname(os.path.abspath(path))
    os.makedirs(directory, exist_ok=True)
    base = os.path.basename(path)
    while True:
        tmp = os.path.join(directory, f".{base}.{os.getpid()}.{secrets.token_hex(4)}.tmp")
        try:
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        except FileExistsError:
            continue
        os.close(fd)
        return tmp
