"""File hashing: what incremental batch runs compare to decide a source is unchanged."""

from __future__ import annotations

import hashlib


def sha256_file(path) -> str:
    """SHA-256 (hex) of a file's bytes, read in 1 MiB chunks."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()
