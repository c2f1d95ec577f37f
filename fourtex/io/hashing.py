"""File hashing: what incremental batch runs compare to decide a source is unchanged."""

from __future__ import annotations

import hashlib

from fourtex.io.files import open_regular


def sha256_file(path) -> str:
    """SHA-256 (hex) of a regular file's bytes, read in 1 MiB chunks.

    Raises
    ------
    FourtexError
        Missing, unreadable, or not a regular file (a FIFO or ``/dev/zero`` would never end).
    """
    h = hashlib.sha256()
    with open_regular(path) as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()
