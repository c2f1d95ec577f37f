"""Build and run the native OpenImageIO harness (``oiio_bench.cpp`` beside this file).

Used by ``benchmarks/sampler_vs_oiio.py``; nothing in fourtex or its tests needs it.
The harness is compiled on first use into ``build/`` here (rebuilt when the source
is newer) with Debian's ``g++`` and ``libopenimageio-dev``.
"""

from __future__ import annotations

import json
import shutil
import struct
import subprocess
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
SOURCE = HERE / "oiio_bench.cpp"
BUILD = HERE / "build"
EXE = BUILD / "oiio_bench"
INSTALL_HINT = "apt-get install -y libopenimageio-dev g++"
MAGIC = b"FTXROWS1"


def missing() -> str | None:
    """Why the harness cannot be built here (None when it can)."""
    if shutil.which("g++") is None:
        return f"g++ not found (install with: {INSTALL_HINT})"
    probe = subprocess.run(["g++", "-std=c++20", "-E", "-x", "c++", "-", "-o", "/dev/null"],
                           input="#include <OpenImageIO/texture.h>\n", capture_output=True, text=True)
    if probe.returncode != 0:
        return f"OpenImageIO C++ headers not found (install with: {INSTALL_HINT})"
    return None


def build() -> Path:
    """Compile the harness if needed; returns the executable's path."""
    if EXE.is_file() and EXE.stat().st_mtime >= SOURCE.stat().st_mtime:
        return EXE
    why = missing()
    if why:
        raise RuntimeError(why)
    BUILD.mkdir(exist_ok=True)
    tmp = EXE.with_suffix(".tmp")
    cmd = ["g++", "-O2", "-std=c++20", "-pthread", str(SOURCE), "-o", str(tmp),
           "-lOpenImageIO", "-lOpenImageIO_Util"]
    run = subprocess.run(cmd, capture_output=True, text=True)
    if run.returncode != 0:
        raise RuntimeError(f"building the native harness failed:\n{' '.join(cmd)}\n{run.stderr}")
    tmp.replace(EXE)
    return EXE


def write_rows(path, ok, args, channels: int) -> None:
    """Write the FTXROWS1 file the harness reads (format in ``oiio_bench.cpp``).

    ``ok`` (N,) bool and ``args`` six (N,) arrays ``s, t, dsdx, dtdx, dsdy, dtdy`` as
    :func:`fourtex.sampling.oiio_peer.oiio_arguments` returns them; stored as float32,
    the precision OpenImageIO's ``texture()`` takes.
    """
    n = int(ok.shape[0])
    with open(path, "wb") as f:
        f.write(MAGIC + struct.pack("<IIQ", int(channels), 0, n))
        for a in args:
            f.write(np.ascontiguousarray(a, dtype="<f4").tobytes())
        f.write(np.ascontiguousarray(ok, dtype=np.uint8).tobytes())


def run(rows_path, tx_path, mode: str, *, threads: int = 1, repeats: int = 5, anisotropic: int = 16,
        out_path=None, channels: int = 3, n: int | None = None):
    """Run the harness; returns (its JSON result as a dict, results (N, C) float32 or None)."""
    cmd = [str(build()), str(rows_path), str(tx_path), mode, "--threads", str(threads),
           "--repeats", str(repeats), "--anisotropic", str(anisotropic)]
    if out_path is not None:
        cmd += ["--out", str(out_path)]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed: {proc.stderr.strip()}")
    res = json.loads(proc.stdout)
    values = None
    if out_path is not None:
        values = np.fromfile(out_path, dtype="<f4").reshape(res["lookups"], channels)
    return res, values
