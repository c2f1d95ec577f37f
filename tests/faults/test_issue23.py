"""Issue 23's hostile inputs and faults, command by command: no hang, no traceback, the right exit status,
a message naming the file, and nothing partial left behind.

Cases that can hang or need a process of their own (FIFOs, signals, rlimits, deep trees)
run the installed command in a subprocess with a timeout; the rest run in-process.
"""

import json
import os
import resource
import shutil
import signal
import socket
import subprocess
import tempfile
import threading
import time
import warnings
from pathlib import Path

import numpy as np
import psutil
import pytest
from click.testing import CliRunner

import fourtex
from fourtex.batch import preprocess_job
from fourtex.batch.discover import Task
from fourtex.cli.main import main
from fourtex.formats.integrity import verify_bundle
from fourtex.io.files import walk
from fourtex.io.images import read_image, write_image
from helpers import FOURTEX, SAMPLES, plane_scene, reseal_bundle, run_fourtex, tmpfs

BRICK = SAMPLES / "textures" / "brick.png"
NORMAL = SAMPLES / "normals" / "grid_normal.png"
SLOPE = SAMPLES / "scenes" / "slope.toml"
#: Wall-clock limit of a faulty run on a contended machine (a quiet one takes 1-3 s).
LIMIT = 120


def invoke(args):
    return CliRunner().invoke(main, [str(a) for a in args])


def files_under(folder):
    """Every file and folder under ``folder``, temporaries (hidden names) included."""
    return sorted(p.relative_to(folder).as_posix() for p in Path(folder).rglob("*")) if Path(folder).exists() else []


@pytest.fixture
def small(tmp_path, rng):
    """A 16x16 RGB PNG and its bundle."""
    src = tmp_path / "t.png"
    write_image(src, rng.random((16, 16, 3)))
    r = run_fourtex(["preprocess", src, "-o", tmp_path / "out", "-q"])
    assert r.returncode == 0, r.stderr
    return src, tmp_path / "out" / "t.ftex"


# --------------------------------------------------------------------------- #4 hangs


@pytest.mark.parametrize("what", ["fifo", "dev-zero"])
def test_a_fifo_or_dev_zero_at_manifest_json_fails_at_once(small, what):
    src, b = small
    (b / "manifest.json").unlink()
    if what == "fifo":
        os.mkfifo(b / "manifest.json")
    else:
        os.symlink("/dev/zero", b / "manifest.json")
    for args in (["verify", b.parent], ["preprocess", src, "-o", b.parent]):
        r = run_fourtex(args, timeout=60)  # both used to hang (SIGINT and SIGTERM ignored) or fill memory
        assert "Traceback" not in r.stderr and r.seconds < 60
        assert "manifest.json: not a regular file" in r.stderr, r.stderr
        assert r.returncode == (1 if args[0] == "verify" else 0), r.stderr
    assert verify_bundle(b).status == "valid"  # preprocess rebuilt it ("damaged: ...")


def test_a_fifo_at_the_text_export_fails_naming_it(tmp_path):
    out = tmp_path / "o"
    assert run_fourtex(["sbm", NORMAL, "-o", out, "-q"]).returncode == 0
    os.mkfifo(out / "grid_normal.sbm.txt")
    r = run_fourtex(["sbm", NORMAL, "-o", out, "--text"], timeout=60)  # 'sbm --text' used to hang here
    assert r.returncode == 1 and r.seconds < 60, r.stderr
    assert f"{out / 'grid_normal.sbm.txt'}: exists and is not a regular file (a FIFO)" in r.stderr, r.stderr


@pytest.mark.parametrize("command", ["render-preview", "compare"])
def test_a_fifo_or_device_as_the_scene_is_a_usage_error(tmp_path, command):
    os.mkfifo(tmp_path / "s.toml")
    for scene in (tmp_path / "s.toml", "/dev/zero"):
        out = tmp_path / ("x.png" if command == "render-preview" else "o")
        r = run_fourtex([command, scene, "-o", out], timeout=60)  # read_bytes() blocked on the FIFO
        assert r.returncode == 2 and r.seconds < 60, r.stderr
        assert r.stderr.startswith(f"error: {scene}: not a regular file"), r.stderr
        assert not out.exists()


# --------------------------------------------------------------------------- #5 corrupt EXR headers


def test_a_corrupt_exr_header_names_the_file(small, tmp_path):
    src, b = small
    raw = bytearray((b / "mip.exr").read_bytes())
    raw[8:48] = b"\xff" * 40  # the first attribute's name runs into bytes that are not text
    (b / "mip.exr").write_bytes(bytes(raw))
    reseal_bundle(b)  # records that agree, so that OpenImageIO reads the header (else the hash refuses it)
    with pytest.raises(fourtex.FourtexError) as e:  # was UnicodeDecodeError from OpenImageIO's error text
        fourtex.load_bundle(b)
    assert e.value.path == str(b / "mip.exr") and "unreadable" in e.value.reason
    r = invoke(["reconstruct", b, "-l", "1", "-o", tmp_path / "r.exr"])
    assert r.exit_code == 1 and r.output.startswith(f"error: {b / 'mip.exr'}: unreadable"), r.output
    shutil.copy(b / "mip.exr", tmp_path / "in.exr")
    with pytest.raises(fourtex.FourtexError, match="not a readable image"):
        read_image(tmp_path / "in.exr")


# --------------------------------------------------------------------------- #6 names that are not UTF-8


def test_names_that_are_not_utf8_work_everywhere(tmp_path):
    d = os.fsencode(tmp_path)
    shutil.copy(os.fsencode(BRICK), d + b"/t\xff.png")
    scene = d + b"/s\xfc.toml"
    with open(scene, "wb") as f:
        f.write(plane_scene(camera={"size": (16, 16)}, texture=BRICK).encode())
    out = d + b"/o\xe9"
    for args in ([b"preprocess", d + b"/t\xff.png", b"-o", out, b"-q"],
                 [b"verify", out, b"-q"],
                 [b"inspect", out + b"/t\xff.ftex"],
                 [b"reconstruct", out + b"/t\xff.ftex", b"-l", b"2", b"-o", d + b"/r\xfe.exr"],
                 [b"render-preview", scene, b"-o", d + b"/x\xfd.png"]):
        r = run_fourtex(args)
        assert r.returncode == 0 and "Traceback" not in r.stderr and "internal error" not in r.stderr, (args, r.stderr)
    names = sorted(os.listdir(d))
    assert {b"r\xfe.exr", b"x\xfd.png", b"o\xe9"} <= set(names), names
    assert not [n for n in names + os.listdir(out) if n.startswith(b".")]  # no temporary left


def test_an_odd_name_stays_on_one_quoted_line(tmp_path):
    bad = tmp_path / "a\nb.png"
    bad.write_bytes(b"not a png")
    r = run_fourtex(["preprocess", bad, "-o", tmp_path / "o"])
    assert r.returncode == 1
    errors = [ln for ln in r.stderr.splitlines() if ln.startswith("error:")]
    assert len(errors) == 1 and '"' + str(tmp_path) + '/a\\nb.png": ' in errors[0], r.stderr


# --------------------------------------------------------------------------- #7 deep trees


def test_a_1100_folder_deep_tree_is_walked():
    # Outside pytest's temporary folders: its clean-up (shutil.rmtree) recurses and would fail on this tree.
    top = Path(tempfile.mkdtemp(prefix="fourtex-deep-"))
    deep, out = top / "lib", top / "out"
    try:
        here = deep
        deep.mkdir()
        for _ in range(1100):  # os.makedirs recurses too; one level at a time
            here = here / "d"
            here.mkdir()
        shutil.copy(BRICK, here / "b.png")
        assert sum(1 for _ in walk(deep)) == 1101
        r = run_fourtex(["preprocess", deep, "-o", out, "-q"], timeout=LIMIT)
        assert r.returncode == 0 and "RecursionError" not in r.stderr, r.stderr[-2000:]
        r = run_fourtex(["verify", out], timeout=LIMIT)
        assert r.returncode == 0 and "1 valid" in r.stderr, r.stderr[-2000:]
    finally:
        subprocess.run(["rm", "-rf", str(top)], check=True)


# --------------------------------------------------------------------------- #9 inspect


def test_inspect_a_manifest_without_tool(small):
    _, b = small
    m = json.loads((b / "manifest.json").read_text())
    del m["tool"]
    (b / "manifest.json").write_text(json.dumps(m))
    r = invoke(["inspect", b])  # was KeyError: 'tool'
    assert r.exit_code == 1 and "no tool recorded" in r.output and "DAMAGED: manifest.json" in r.output, r.output
    reseal_bundle(b)
    r = invoke(["inspect", b])
    assert r.exit_code == 0 and "no tool recorded" in r.output and "integrity  intact" in r.output, r.output


# --------------------------------------------------------------------------- #10 full disk at --report


@pytest.mark.parametrize("command, src", [("preprocess", BRICK), ("sbm", NORMAL)])
def test_a_full_disk_at_the_report_still_gives_the_summary(tmp_path, command, src):
    with tmpfs(tmp_path / "full", "8k") as full:
        (full / "filler").write_bytes(b"\0" * 8192)  # full; creating an empty file still works
        r = run_fourtex([command, src, "-o", tmp_path / "out", "--report", full / "r.json"])
        assert r.returncode == 1 and "Traceback" not in r.stderr, r.stderr
        lines = r.stderr.splitlines()
        assert lines[-2].startswith(f"{command}: 1 ok"), r.stderr
        assert lines[-1].startswith(f"error: {full / 'r.json'}: cannot write the report"), r.stderr
        assert files_under(full) == ["filler"]
    assert (tmp_path / "out").is_dir() and any((tmp_path / "out").iterdir())


# --------------------------------------------------------------------------- #11 Dask


@pytest.fixture
def junk_server():
    """A TCP server that answers every connection with HTTP bytes (not Dask's protocol)."""
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    s.listen(8)
    stop = threading.Event()

    def serve():
        s.settimeout(0.2)
        while not stop.is_set():
            try:
                c, _ = s.accept()
            except OSError:
                continue
            try:
                c.sendall(b"HTTP/1.1 200 OK\r\nContent-Length: 5\r\n\r\nhello" * 4)
            except OSError:
                pass
            c.close()

    t = threading.Thread(target=serve, daemon=True)
    t.start()
    yield f"tcp://127.0.0.1:{s.getsockname()[1]}"
    stop.set()
    t.join(5)
    s.close()


@pytest.mark.parametrize("address, words", [(None, "not as a Dask scheduler"),
                                            ("http://[::1", "unknown address scheme 'http'"),
                                            ("tcp://[::1", "invalid address"),
                                            ("tcp://host:99999", "port 99999 is not in 1..65535")])
def test_a_bad_dask_address_fails_fast_without_a_traceback(tmp_path, junk_server, address, words):
    pytest.importorskip("distributed")
    r = run_fourtex(["preprocess", BRICK, "-o", tmp_path / "o", "--executor", "dask",
                     "--scheduler", address or junk_server], timeout=60)
    assert r.returncode == 2 and words in r.stderr, r.stderr
    assert "Traceback" not in r.stderr and "EiB" not in r.stderr and r.seconds < 30, (r.seconds, r.stderr)
    assert len(r.stderr.strip().splitlines()) == 1, r.stderr


# --------------------------------------------------------------------------- #12 the Python API


@pytest.mark.parametrize("image, kwargs, words", [
    (np.zeros((8, 8, 3)), {"harshness": 2}, "harshness must be in"),
    (np.zeros((8, 8, 3)), {"frequencies": 0}, "frequencies must be in"),
    (np.full((8, 8, 3), np.nan), {}, "non-finite"),
    (np.zeros((8, 8, 5)), {}, "C in 1..4"),
])
def test_the_api_raises_fourtex_error_for_bad_input(image, kwargs, words):
    with pytest.raises(fourtex.FourtexError, match=words) as e:
        fourtex.preprocess_image(image, **kwargs)
    assert isinstance(e.value, ValueError)  # and what callers caught before still catches it


# --------------------------------------------------------------------------- #14 signals


def _startup_cpu(command) -> float:
    """CPU seconds a run of ``fourtex <command> --help`` takes: imports, before any work."""
    p = psutil.Popen([FOURTEX, command, "--help"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    t = p.cpu_times()
    while p.poll() is None:
        try:
            t = p.cpu_times()
        except psutil.NoSuchProcess:
            break
        time.sleep(0.02)
    return t.user + t.system


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
@pytest.mark.parametrize("name", ["render-preview", "compare", "approximate"])
def test_signals_exit_130_with_no_partial_output(tmp_path, name, sig):
    out = tmp_path / "out"
    out.mkdir()
    counts = ",".join(str(n) for n in range(1, 257))  # the most counts one run takes
    args = {"render-preview": ["render-preview", SLOPE, "-o", out / "x.png", "--size", "3000x3000", "--filter", "ewa"],
            "compare": ["compare", SLOPE, "-o", out, "--size", "256x256"],
            "approximate": ["approximate", BRICK, "-o", out, "--images", "--frequencies", counts]}[name]
    warm = _startup_cpu(name) + 0.5  # past the imports: working
    # A shell without job control starts background jobs with SIGINT ignored, and Python keeps an
    # inherited "ignore" (no KeyboardInterrupt); the command must be as a terminal starts it.
    p = psutil.Popen([FOURTEX, *map(str, args)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                     preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    t0 = time.monotonic()
    while time.monotonic() - t0 < LIMIT:
        t = p.cpu_times()
        if t.user + t.system > warm or p.poll() is not None:
            break
        time.sleep(0.05)
    assert p.poll() is None, "the command ended before the signal"
    p.send_signal(sig)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 130, err  # render-preview and compare: 1 'Aborted!' on SIGINT, -15 on SIGTERM
    assert err.strip().endswith(f"{name}: interrupted by {sig.name}; nothing partial was written"), err
    assert files_under(out) == []  # no output, no .approx_*.tmp.png


# --------------------------------------------------------------------------- #15 messages and exit codes


@pytest.mark.parametrize("length", [237, 245, 250])
def test_long_stems_fit_their_temporaries(tmp_path, length):
    src = tmp_path / ("s" * length + ".png")
    shutil.copy(BRICK, src)
    r = run_fourtex(["preprocess", src, "-o", tmp_path / "o", "-q"])
    assert r.returncode == 0, r.stderr  # failed on '.<stem>.ftex.XXXXXXXX.tmp' (> 255 bytes)
    assert verify_bundle(tmp_path / "o" / ("s" * length + ".ftex")).status == "valid"
    assert [p.name for p in (tmp_path / "o").iterdir()] == ["s" * length + ".ftex"]


def test_reconstruct_after_the_source_changed_size(small, tmp_path, rng):
    src, b = small
    write_image(src, rng.random((20, 24, 3)))
    r = invoke(["reconstruct", b, "-l", "1", "-o", tmp_path / "r.exr"])
    assert r.exit_code == 0, r.output  # it wrote r.exr, then exited 2 with a numpy broadcast error
    assert f"source not compared: {src} changed since the bundle was made" in r.output, r.output
    assert read_image(tmp_path / "r.exr").pixels.shape == (16, 16, 3)


def test_a_bad_max_pixels_variable_is_a_usage_error_up_front(tmp_path):
    for args in (["preprocess", BRICK, "-o", tmp_path / "o"], ["spectrum", BRICK, "-o", tmp_path / "s"]):
        r = run_fourtex(args, env={**os.environ, "FOURTEX_MAX_PIXELS": "lots"})
        assert r.returncode == 2, r.stderr  # every texture failed with 'ValueError' instead
        assert r.stderr == "error: $FOURTEX_MAX_PIXELS must be a positive integer, got 'lots'\n", r.stderr
    assert not (tmp_path / "o").exists() and not (tmp_path / "s").exists()


def test_a_texture_that_cannot_fit_under_ulimit_v_is_refused_before_work(tmp_path, rng):
    big = tmp_path / "big.png"
    write_image(big, rng.random((2048, 2048, 4)))
    limit = 1_200_000_000

    def cap():
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))

    r = run_fourtex(["preprocess", big, "-o", tmp_path / "o", "-j", "1"], preexec_fn=cap)
    assert r.returncode == 1 and "MemoryError" not in r.stderr, r.stderr  # was MemoryError half-way
    assert "big.png: pre-processing a 2048x2048 texture with these parameters needs about 1.0 GiB, more than" \
        in r.stderr, r.stderr
    assert files_under(tmp_path / "o") == []


def test_only_the_text_export_is_blamed_when_only_it_fails(tmp_path):
    out = tmp_path / "o"
    assert run_fourtex(["sbm", NORMAL, "-o", out, "--text", "-q"]).returncode == 0
    sbm_size = (out / "grid_normal.sbm").stat().st_size
    txt_size = (out / "grid_normal.sbm.txt").stat().st_size
    assert sbm_size < txt_size
    shutil.rmtree(out)
    limit = (sbm_size + txt_size) // 2

    def cap():
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    r = run_fourtex(["sbm", NORMAL, "-o", out, "--text"], preexec_fn=cap)
    assert r.returncode == 1, r.stderr
    assert f"error: {out / 'grid_normal.sbm.txt'}: cannot write (File too large)" in r.stderr, r.stderr


def test_no_class_names_or_codec_text_in_user_errors(tmp_path):
    bad = tmp_path / "x.png"
    bad.write_bytes(BRICK.read_bytes()[:300])  # a truncated PNG: libpng prints its own 'libpng error:'
    for args in (["preprocess", bad, "-o", tmp_path / "o"], ["spectrum", bad, "-o", tmp_path / "s"]):
        r = run_fourtex(args)
        assert r.returncode == 1, r.stderr
        assert "libpng error" not in r.stderr and "Error:" not in r.stderr and "Traceback" not in r.stderr, r.stderr
        assert r.stderr.startswith(f"error: {bad}: "), r.stderr


def test_no_codec_text_when_a_png_write_fails(tmp_path):
    with tmpfs(tmp_path / "small", "20k") as small:
        r = run_fourtex(["render-preview", SLOPE, "-o", small / "x.png", "--size", "256x256", "--filter", "trilinear"])
        assert r.returncode == 1, r.stderr
        assert "libpng error" not in r.stderr, r.stderr  # libpng printed it to fd 2 while the PNG was read back
        assert r.stderr.startswith(f"error: cannot write {small / 'x.png'}: ") and len(r.stderr.splitlines()) == 1
        assert files_under(small) == []


def test_warnings_print_on_one_line(tmp_path, monkeypatch):
    def noisy(*a, **k):
        warnings.warn("overflow encountered in exp", RuntimeWarning, stacklevel=1)
        raise fourtex.FourtexError("stop here", "x")

    monkeypatch.setattr("fourtex.cli.spectrum.read_image", noisy)
    r = invoke(["spectrum", BRICK, "-o", tmp_path / "s"])
    assert r.exit_code == 1
    assert r.output == "warning: overflow encountered in exp\nerror: x: stop here\n", r.output


def test_warnings_in_batch_jobs_go_to_their_row(tmp_path, monkeypatch):
    def noisy(task, params, **kwargs):
        warnings.warn("invalid value encountered in divide", RuntimeWarning, stacklevel=1)
        return {"status": "ok", "warnings": []}

    monkeypatch.setattr(preprocess_job, "preprocess_job", noisy)
    row = preprocess_job.preprocess_task(Task("a\nb.png", str(tmp_path / "a.ftex")), 1, params={})
    assert row["warnings"] == ['"a\\nb.png": invalid value encountered in divide']


def test_warnings_of_jobs_in_threads_reach_their_own_rows(tmp_path, monkeypatch):
    """The thread executor runs jobs concurrently: each row gets its own warnings (the same code
    line warning in every job, not only the first), none of another job's, and the process's
    warning filters and showwarning hook are as before afterwards."""
    import threading

    barrier = threading.Barrier(4)

    def noisy(task, params, **kwargs):
        barrier.wait(timeout=30)  # all four jobs inside their capture at once
        warnings.warn(f"warned by {task.output}", RuntimeWarning, stacklevel=1)
        barrier.wait(timeout=30)
        return {"status": "ok", "warnings": []}

    monkeypatch.setattr(preprocess_job, "preprocess_job", noisy)
    filters, shown = list(warnings.filters), warnings.showwarning
    rows = {}

    def run(i):
        rows[i] = preprocess_job.preprocess_task(Task(f"s{i}.png", f"o{i}"), 1, params={})

    threads = [threading.Thread(target=run, args=(i,)) for i in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert {i: r["warnings"] for i, r in rows.items()} == {i: [f"s{i}.png: warned by o{i}"] for i in range(4)}
    assert warnings.filters == filters and warnings.showwarning is shown


def test_verify_names_the_bad_key_of_a_present_sbm_file(tmp_path):
    out = tmp_path / "o"
    assert run_fourtex(["sbm", NORMAL, "-o", out, "-q"]).returncode == 0
    p = out / "grid_normal.sbm"
    raw = p.read_bytes()
    i = raw.index(b'"format":"fourtex-sbm"')
    p.write_bytes(raw[:i] + b'"formxt"' + raw[i + 8:])
    r = invoke(["verify", out])
    assert r.exit_code == 1 and f"damaged: {p}: header: format: missing" in r.output, r.output


def test_a_reader_that_stops_early_ends_the_command_quietly(small):
    # `fourtex inspect b | head -1`: the pipe's reader goes away; no "error: Broken pipe", exit 1.
    _, b = small
    read, write = os.pipe()
    os.close(read)  # every write to the pipe now fails with EPIPE
    try:
        r = subprocess.run([FOURTEX, "inspect", str(b)], stdout=write, stderr=subprocess.PIPE, text=True,
                           timeout=120)
    finally:
        os.close(write)
    assert r.returncode == 1 and r.stderr == "", r.stderr
