"""Type aliases the public API's annotations share (checked by mypy, tests/test_lint.py)."""

from __future__ import annotations

import os
from typing import TypeAlias

#: A file or folder as the API takes it: a string or any ``os.PathLike`` (``pathlib.Path``).
PathLike: TypeAlias = str | os.PathLike[str]

#: An image size ``(width, height)`` in pixels.
Size: TypeAlias = tuple[int, int]
