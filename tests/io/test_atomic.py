"""Atomic writes: an output appears complete or not at all."""

import pytest

from fourtex.io.atomic import atomic_open


def test_atomic_write_leaves_old_file_on_failure(tmp_path):
    p = tmp_path / "a.sbm"
    p.write_bytes(b"old")
    with pytest.raises(RuntimeError):
        with atomic_open(p) as f:
            f.write(b"partial")
            raise RuntimeError("disk full")
    assert p.read_bytes() == b"old"
    assert sorted(x.name for x in tmp_path.iterdir()) == ["a.sbm"]
