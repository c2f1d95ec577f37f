"""Library noise on file descriptor 2 is captured, not printed."""

import os
import subprocess
import sys
import threading

from fourtex.io.quiet import captured_stderr


def test_fd2_writes_are_captured_and_stderr_restored(capfd):
    with captured_stderr() as outer:
        os.write(2, b"libpng error: bad header\n")
        with captured_stderr() as inner:
            os.write(2, b"libjpeg: premature end\n")
    os.write(2, b"after\n")
    assert outer.text == "libpng error: bad header\nlibjpeg: premature end"
    assert inner.text == "libjpeg: premature end"
    assert capfd.readouterr().err == "after\n"


def test_threads_share_one_capture(capfd):
    texts = {}

    def read(k):
        with captured_stderr() as c:
            os.write(2, f"noise {k}\n".encode())
        texts[k] = c.text

    threads = [threading.Thread(target=read, args=(k,)) for k in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert all(f"noise {k}" in texts[k] for k in range(8))
    assert capfd.readouterr().err == ""


def test_a_corrupt_png_read_prints_nothing_raw(tmp_path):
    bad = tmp_path / "bad.png"
    bad.write_bytes(b"\x89PNG\r\n\x1a\n" + b"\0" * 20)
    code = ("import sys\nfrom fourtex.io.images import read_image\nfrom fourtex.core.errors import FourtexError\n"
            "try:\n    read_image(sys.argv[1])\nexcept FourtexError as e:\n    print(e)\n")
    p = subprocess.run([sys.executable, "-c", code, str(bad)], capture_output=True, text=True, timeout=120)
    assert p.stderr == ""
    assert p.stdout.startswith(f"{bad}: not a readable image (") and "bad header" in p.stdout
