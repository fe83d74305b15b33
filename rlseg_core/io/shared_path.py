"""Folders that every worker of a cluster must reach under the same path."""

from __future__ import annotations

import os
import socket
from pathlib import Path

from rlseg_core.errors import CacheError


def check_reachable(folder: str | Path, what: str, writable: bool = False) -> Path:
    """``folder`` as a path if this process can read it (and write it with ``writable``), else a
    :class:`CacheError` that names the folder, the host and what to do."""
    folder = Path(folder)
    mode = os.R_OK | os.X_OK | (os.W_OK if writable else 0)
    if not folder.is_dir() or not os.access(folder, mode):
        access = "read and write" if writable else "read"
        raise CacheError(
            f"{folder}: the {what} is not reachable from this worker ({socket.gethostname()}); "
            f"on a cluster it must be a shared folder every worker can {access} under the same "
            "path"
        )
    return folder
