"""``fourtex reconstruct`` and ``fourtex inspect``: look inside bundles."""

from __future__ import annotations

import json
from pathlib import Path

import click
import numpy as np

from fourtex.analysis.reconstruct import reconstruct as rebuild
from fourtex.cli.common import IMAGE_OUTPUT_EXTENSIONS, check_extension, check_output_file, fail, handle_errors
from fourtex.core.errors import FourtexError, show_path
from fourtex.formats.bundle import load_bundle
from fourtex.formats.integrity import verify_bundle, verify_sbm
from fourtex.formats.sbmfile import read_sbm_header
from fourtex.io.hashing import sha256_file
from fourtex.io.images import check_storable, read_image, write_image


@click.command("reconstruct")
@click.argument("bundle", type=click.Path(exists=True, file_okay=False))
@click.option("--level", "-l", type=click.IntRange(0), required=True, help="MIP level L to start from.")
@click.option("-o", "--output", "out", required=True, type=click.Path(dir_okay=False),
              help="Output image (EXR keeps linear float; PNG is sRGB 8-bit).")
@handle_errors
def reconstruct(bundle, level, out):
    """Rebuild a texture from level L plus every stored frequency of L's bins.

    Prints the RMSE against the source texture (linear light). With a bundle
    made with --frequencies all this gives back the source: the decomposition
    is lossless.

    \b
    Example:
      fourtex reconstruct out/brick.ftex --level 3 -o brick_L3.exr

    Exit status: 0 ok, 1 damaged or unreadable bundle or a failed write (the
    message names the file), 2 usage error (a --level the bundle does not have,
    an unsupported extension), 130 interrupted (SIGINT, SIGTERM; no output
    written).
    """
    check_extension(out, IMAGE_OUTPUT_EXTENSIONS, "'-o' / '--output'")
    check_output_file(out)
    b = load_bundle(bundle)
    if level >= len(b.levels):
        raise ValueError(f"--level must be below {len(b.levels)} for this bundle")
    check_storable(out, b.channels, b.alpha_channel)  # before the work: a U, V bundle cannot go to PNG
    src = b.manifest["source"]
    ref, why = _source_pixels(src, b.levels[0].shape)  # before writing: a changed source is only not compared
    img = rebuild(b, level)
    write_image(out, img, alpha_channel=b.alpha_channel)
    if ref is None:
        click.echo(f"wrote {show_path(out)} (source not compared: {why})")
        return
    rmse = float(np.sqrt(np.mean((img - ref) ** 2)))
    rel = rmse / max(float(np.sqrt(np.mean(ref ** 2))), 1e-300)
    kx_count = sum(int(b.sets.count[r]) for r, (_, L, _) in enumerate(b.sets.bins) if L == level)
    click.echo(f"level {level}: rmse {rmse:.3e} (relative {rel:.3e}) against {show_path(src['path'])}"
               f" [{kx_count} stored entries] -> {show_path(out)}")


def _source_pixels(src: dict, shape) -> tuple:
    """``(pixels, None)`` of the bundle's source when it is still the file the bundle was made from, else
    ``(None, why)``: moved, unreadable, or changed since (another SHA-256 or size)."""
    path = src.get("path")
    if not isinstance(path, str):
        return None, "the manifest names no source"
    try:
        if sha256_file(path) != src.get("sha256"):
            return None, f"{show_path(path)} changed since the bundle was made"
        cs = src.get("colorspace")
        ref = read_image(path, colorspace=cs if cs in ("srgb", "linear") else "auto", data=cs == "data").pixels
    except FourtexError as e:
        return None, str(e)
    if ref.shape != tuple(shape):
        return None, f"{show_path(path)} is {ref.shape[1]}x{ref.shape[0]}x{ref.shape[2]}, the bundle " \
                     f"{shape[1]}x{shape[0]}x{shape[2]}"
    return ref, None


@click.command("inspect")
@click.argument("bundle", metavar="BUNDLE|FILE.sbm", type=click.Path(exists=True))
@click.option("--json", "as_json", is_flag=True,
              help="Print the manifest (or SBM header) as JSON, with the integrity check's result under 'check'.")
@handle_errors
def inspect(bundle, as_json):
    """Summarise a bundle or an SBM file: levels, bins, bytes and memory multiples; verify its files.

    Every file is checked against the size and SHA-256 the manifest (or the SBM
    header) records. Exit status: 0 intact, 1 damaged (the summary is still printed)
    or unreadable, 2 usage error (neither a bundle folder nor an .sbm file), 130
    interrupted (SIGINT, SIGTERM).

    \b
    Examples:
      fourtex inspect out/brick.ftex
      fourtex inspect sbm_out/grid_normal.sbm --json
    """
    if not Path(bundle).is_dir():
        if Path(bundle).suffix.lower() != ".sbm":
            raise click.BadParameter(f"{show_path(bundle)} is a file: give a bundle folder (*.ftex) or an SBM file "
                                     f"(*.sbm)", param_hint="'BUNDLE|FILE.sbm'")
        _inspect_sbm(bundle, as_json)
        return
    check = verify_bundle(bundle)  # the loader's own check (issue 23)
    if check.header is None:
        check.raise_first()  # no manifest that follows the schema: nothing to summarise
    m = check.header
    if as_json:
        click.echo(json.dumps({**m, "check": _check_json(check)}, indent=1))
        _exit_if_damaged(bundle, check)
        return
    p = m["params"]
    src = m["source"]
    click.echo(f"{show_path(bundle)}: {m['format']} v{m['format_version']} ({m.get('tool', 'no tool recorded')})")
    click.echo(f"  source     {show_path(src.get('path', '?'))}  sha256 {src.get('sha256', '')[:16]}…")
    click.echo(f"  size       {m['width']}x{m['height']}, {m['channels']} channel(s), "
               f"colour {src.get('colorspace')}, alpha {src.get('alpha')}")
    click.echo("  params     " + ", ".join(f"{k}={v}" for k, v in p.items()))
    click.echo("  levels     " + " ".join(f"{lv['width']}x{lv['height']}" for lv in m["levels"]))
    fs = m["freqsets"]
    bins = fs["bins"]
    per_level = {}
    for b in bins:
        per_level.setdefault(b["level"], []).append(b["count"])
    if "spline" in m:
        _echo_spline(m)
    else:
        click.echo(f"  bins       {len(bins)} rows x {fs['capacity']} entries "
                   f"({_texels(fs['texels_per_frequency'])} each); image {fs['image_size'][0]}x{fs['image_size'][1]}")
    for level, counts in sorted(per_level.items()):
        click.echo(f"    level {level:2d}: {len(counts)} bins, {min(counts)}..{max(counts)} entries"
                   + (f", {sum(counts)} in all" if "spline" in m else ""))
    mem = m["memory"]
    click.echo(f"  memory     original {mem['original_bytes']:,} B; MIP {mem['mip_bytes']:,} B "
               f"({mem['mip_multiple']:.3f}x); sets {mem['sets_bytes']:,} B ({mem['sets_multiple']:.3f}x); "
               f"total {mem['total_multiple']:.3f}x (as float32)")
    for line in _part_lines(m):
        click.echo(line)
    if "normals" in m["files"]:
        try:
            hdr = read_sbm_header(Path(bundle) / m["files"]["normals"])
        except FourtexError as e:
            hdr = None
            click.echo(f"  normals    unreadable ({e.reason})")
    if "normals" in m["files"] and hdr is not None:
        ks = " ".join(f"{lv['width']}x{lv['height']}:k={lv['k']}" for lv in hdr["levels"])
        click.echo(f"  normals    SBM v{hdr['version']} {m['files']['normals']} "
                   f"(vectors={(hdr.get('params') or {}).get('vectors')}, "
                   f"replaced normals {(hdr.get('source') or {}).get('replaced_normals')})")
        click.echo(f"    levels   {ks}")
    records = m.get("integrity") or {}
    if check.ok and check.verified:
        click.echo(f"  integrity  intact: {len(records)} files, {sum(r['size'] for r in records.values()):,} B "
                   f"(sizes and SHA-256 as recorded)")
    elif check.ok:
        click.echo(f"  integrity  unverified: {check.unverified}")
    else:
        click.echo(f"  integrity  DAMAGED: {check.describe()}")
    _exit_if_damaged(bundle, check)


def _echo_spline(m: dict) -> None:
    """The spline scheme's resolved parameters and packed sets (docs/formats.md, "Spline bundles")."""
    sp, fs = m["spline"], m["freqsets"]
    gammas = sp["gammas"]
    g = f"gamma0 {gammas[0]:g}" + (f", gamma {gammas[1]:g}" if len(gammas) > 1 else "")
    chose = [f"{k}={v['chosen']}" for k, v in sp.get("auto", {}).items() if "chosen" in v]
    click.echo(f"  spline     {g}, lod_shift {sp['lod_shift']:g}, probes {sp['probes']} (anisotropy "
               f"{sp['anisotropy']:g}), budget {sp['budget']}, terms {sp['terms']}"
               + (f"; auto chose {', '.join(chose)}" if chose else ""))
    click.echo(f"  bins       {len(fs['bins'])} (angle sector, level, elongation), {fs['entries']} entries packed "
               f"{fs['entries_per_row']} a row ({_texels(fs['texels_per_frequency'])} each); "
               f"image {fs['image_size'][0]}x{fs['image_size'][1]}")


def _texels(n: int) -> str:
    """``"1 texel"``, ``"2 texels"``."""
    return f"{n} texel" if n == 1 else f"{n} texels"


def _part_lines(m: dict) -> list[str]:
    """Per part: how its numbers are stored, its bytes on disk (integrity records) and as stored in memory."""
    store = m.get("storage") or {}
    records = m.get("integrity") or {}
    mem = m["memory"]
    rows = []
    for part, file_key, float_bytes in (("mip", "mip", mem["mip_bytes"]), ("freqsets", "freqsets", mem["sets_bytes"])):
        rec = store.get(part) or {"type": "float", "significant_bits": 24, "bytes": float_bytes}
        kind = "half" if rec["type"] == "half" else "float32"
        bits = rec.get("significant_bits", 24)
        detail = kind if (kind, bits) in (("half", 11), ("float32", 24)) else f"{kind}, {bits} significant bits"
        if "level0_significant_bits" in rec:
            detail += f" (level 0: {rec['level0_significant_bits']})"
        name = m["files"][file_key]
        disk = (records.get(name) or {}).get("size")
        rows.append((name, detail, f"{disk:,} B on disk" if disk is not None else "size not recorded",
                     f"{rec.get('bytes', float_bytes):,} B in memory"))
        res = rec.get("residual")
        if res:  # a split pyramid: the bits past mip.exr's halfs
            name = m["files"][res["file"]]
            disk = (records.get(name) or {}).get("size")
            rows.append((name, f"half, the residual of levels {res['from_level']} on",
                         f"{disk:,} B on disk" if disk is not None else "size not recorded",
                         f"{res['bytes']:,} B in memory"))
    sbm = m["files"].get("normals")
    if sbm:
        disk = (records.get(sbm) or {}).get("size")
        rows.append((sbm, "SBM file", f"{disk:,} B on disk" if disk is not None else "size not recorded", ""))
    widths = [max(len(r[i]) for r in rows) for i in range(3)]
    option = store.get("option", "float")
    out = []
    for k, r in enumerate(rows):
        head = f"  storage    {option:5s} " if k == 0 else " " * 19
        cells = (c.ljust(wd) if i < 2 else c.rjust(wd) for i, (c, wd) in enumerate(zip(r[:3], widths, strict=True)))
        out.append((head + "  ".join(cells) + ("  " + r[3] if r[3] else "")).rstrip())
    return out


def _exit_if_damaged(bundle, check) -> None:
    if not check.ok:
        what, command = ("SBM file", "sbm") if check.kind == "sbm" else ("bundle", "preprocess")
        fail(f"{show_path(bundle)}: damaged {what} ({check.describe()}); run fourtex {command} again to rebuild it")


def _check_json(check) -> dict:
    """The integrity check's result as ``inspect --json`` prints it (the fields of ``verify --json``)."""
    return {"status": check.status, "problems": check.problems, "unverified": check.unverified or None}


def _inspect_sbm(path, as_json: bool) -> None:
    """``inspect`` of an SBM file: its header summarised (or as JSON) and its integrity check."""
    check = verify_sbm(path)  # what load_sbm and verify check: header, digest, size, arrays' hash
    if check.header is None:
        check.raise_first()  # not an SBM file, or a header that does not follow the format
    h = check.header
    if as_json:
        click.echo(json.dumps({**h, "check": _check_json(check)}, indent=1))
        _exit_if_damaged(path, check)
        return
    src, params = h.get("source") or {}, h.get("params") or {}
    click.echo(f"{show_path(path)}: {h['format']} v{h['version']} (fourtex {h.get('fourtex_version', '?')})")
    click.echo(f"  source     {src.get('name', '?')} ({src.get('kind')}, {src.get('channels')} channel(s), "
               f"{src.get('format')})  sha256 {str(src.get('sha256', ''))[:16]}…")
    click.echo(f"  size       {h['width']}x{h['height']}; replaced normals {src.get('replaced_normals')}")
    click.echo("  params     " + ", ".join(f"{k}={v}" for k, v in params.items()))
    click.echo("  levels     " + " ".join(f"{lv['width']}x{lv['height']}:k={lv['k']}" for lv in h["levels"]))
    for st in h.get("learning") or []:
        click.echo(f"    level {st['level']:2d}: {st['cycles_mean']:.2f} cycles on average, at most "
                   f"{st['cycles_max']}; {st['capped']} texels stopped by max_cycles")
    size = Path(path).stat().st_size
    arrays = sum(a["nbytes"] for lv in h["levels"] for a in lv["arrays"].values())
    click.echo(f"  bytes      {size:,} on disk ({arrays:,} of arrays, float32)")
    if check.ok and check.verified:
        click.echo("  integrity  intact (size, header and arrays' SHA-256 as recorded)")
    elif check.ok:
        click.echo(f"  integrity  unverified: {check.unverified}")
    else:
        click.echo(f"  integrity  DAMAGED: {check.describe()}")
    _exit_if_damaged(path, check)
