"""What ``fourtex preprocess`` and ``fourtex sbm`` share: batch options, the run, its output and exit codes.

Output conventions (docs/batch.md): a progress bar only on a terminal; ``error:`` and
``warning:`` lines always; one summary line on stderr at the end of every run unless
``-q``. Exit status: 0 every texture done, 1 some texture failed (the others are
written), 2 a usage error found before any work (bad option, no inputs, an output
claimed twice, an unusable executor), 130 stopped by SIGINT/SIGTERM after the textures
in progress.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import click

from fourtex.batch.discover import find_inputs, parse_shard, shard
from fourtex.batch.engine import run_batch
from fourtex.batch.executors import EXECUTORS, ExecutorUnavailable
from fourtex.batch.prune import find_orphans
from fourtex.batch.prune import prune as remove_orphans
from fourtex.batch.report import ignored_text, interrupted_line, report_document, summary_line, write_report
from fourtex.cli.common import check_report_path, fail, interactive
from fourtex.core.errors import FourtexError, show_path

#: Exit status of a run stopped by a signal (after the textures in progress).
EXIT_INTERRUPTED = 130


def _shard(ctx, param, value):
    if value is None:
        return None
    try:
        return parse_shard(value)
    except ValueError as e:
        raise click.BadParameter(str(e)) from None


def batch_options(fn):
    """The options every batch command has (applied below the command's own)."""
    options = [
        click.option("-j", "--jobs", type=click.IntRange(1), default=None,
                     help="Textures processed at once (threads, or worker processes) [default: all cores]; "
                          "the output does not depend on it."),
        click.option("--force", is_flag=True, help="Redo textures whose output is up to date."),
        click.option("--keep-extension", is_flag=True,
                     help="Name outputs <name>.<ext><suffix> (gravel.png.ftex), so that gravel.png and "
                          "gravel.jpg can share a folder."),
        click.option("--executor", type=click.Choice(EXECUTORS.names()), default="local", show_default=True,
                     help="local: threads of this process (no start-up); processes: worker processes "
                          "(isolation: a texture whose worker dies is retried on a fresh one); dask: tasks "
                          "on a Dask cluster (--scheduler; the workers must share the file system)."),
        click.option("--scheduler", metavar="tcp://HOST:PORT", default=None,
                     help="The Dask scheduler's address (with --executor dask)."),
        click.option("--connect-timeout", type=click.FloatRange(0, 3600, min_open=True), default=None,
                     metavar="SECONDS",
                     help="With --executor dask: how long to wait for the scheduler to answer [default: 5; a "
                          "refused connection fails at once]."),
        click.option("--shard", callback=_shard, metavar="I/N", default=None,
                     help="Process only shard I of N: a deterministic split of the inputs by output path "
                          "(for CI matrices; the union of 1/N..N/N is the whole batch)."),
        click.option("-q", "--quiet", is_flag=True, help="No progress bar and no summary line."),
        click.option("--prune", is_flag=True,
                     help="Remove fourtex outputs under OUT that none of this run's inputs maps to (a source "
                          "deleted or renamed); without it the summary only counts them. With --shard, each "
                          "shard prunes its own share (docs/batch.md)."),
        click.option("--report", type=click.Path(dir_okay=False), multiple=True, metavar="FILE.json|FILE.html",
                     help="Write a report, by extension: .json one row per texture (status, reason, seconds, "
                          "...); .html the same rows as one self-contained page with thumbnails. Repeatable."),
    ]
    for option in reversed(options):
        fn = option(fn)
    return fn


# long: what every batch command passes, keyword by keyword (the options click parsed); one call
# per command turns them into a run, so no command repeats the plan-execute-report sequence.
def run_command(command: str, paths, out, *, suffix: str, job, plan, params: dict, normal_globs=(),
                keep_extension: bool, jobs, force: bool, quiet: bool, report, executor: str, scheduler,
                shard_spec, prune: bool = False, connect_timeout: float | None = None, prepare=None):
    """Discover, run, report (and prune) and exit (never returns).

    ``prepare(count)``, if given, is called with the number of textures found (after the
    shard split) before they run, when they run in this process (``--executor local``).
    """
    for path in report:
        check_report_path(path)
    if scheduler and executor != "dask":
        fail("--scheduler needs --executor dask", 2)
    if connect_timeout is not None and executor != "dask":
        fail("--connect-timeout needs --executor dask", 2)
    try:
        found = find_inputs(paths, out, suffix=suffix, keep_extension=keep_extension, normal_globs=normal_globs)
    except FourtexError as e:
        fail(str(e), 2)
    tasks = found.tasks
    outputs = [t.output for t in tasks]  # all of this run's inputs, before the shard split: not orphans
    if not tasks:
        why = f" (ignored: {ignored_text(found.ignored)})" if found.ignored else ""
        fail("no images found in " + ", ".join(map(str, paths)) + why, 2)
    if shard_spec:
        tasks = shard(tasks, *shard_spec)
    if prepare is not None and executor == "local":
        prepare(len(tasks))
    err = _private_stderr()
    bar = _progress_bar(len(tasks), shown=not quiet and interactive(), err=err)

    def say(text):
        bar.write(text, file=err)

    def progress(row):
        bar.update(1)
        if row["status"] == "failed":
            say(f"error: {row['error'].splitlines()[0]}")
        elif row["status"] == "rebuilt":
            say(f"warning: {row['output']} was {row['reason']}; rebuilt")
        for w in row.get("warnings") or ():
            say(f"warning: {w}")

    try:
        result = run_batch(command, tasks, job, plan, force=force, executor=executor, jobs=jobs,
                           scheduler=scheduler, out_dir=out, progress=progress,
                           executor_options={} if connect_timeout is None else {"connect_timeout": connect_timeout})
    except (ValueError, ExecutorUnavailable) as e:  # a bad option or an executor that cannot start
        fail(str(e), 2)
    except FourtexError as e:
        fail(str(e), 1)
    finally:
        bar.close()
    orphans, prune_error = _orphans(out, outputs, suffix=suffix, shard_spec=shard_spec,
                                    prune=prune and not result.interrupted)
    report_error = _write_report(report, result, params=params, output=out, executor=executor, shard=shard_spec,
                                 ignored=found.ignored, orphans=orphans)
    if result.interrupted:
        click.echo(f"{command}: {interrupted_line(result)}", file=err)
    if not quiet:
        click.echo(summary_line(result, out, shard=shard_spec, ignored=found.ignored, orphans=orphans), file=err)
    for error in (prune_error, report_error):  # after the summary: the outputs are written
        if error:
            click.echo(f"error: {error}", file=err)
    report_error = report_error or prune_error
    err.flush()
    if result.interrupted:
        sys.exit(EXIT_INTERRUPTED)
    sys.exit(1 if result.failed or report_error else 0)


def _orphans(out, outputs, *, suffix: str, shard_spec, prune: bool) -> tuple[list, str | None]:
    """The orphans under ``out`` as report entries (removed first with ``prune``), and why a removal failed."""
    found = find_orphans(out, outputs, suffix=suffix, shard=shard_spec)
    removed, failed = remove_orphans(found) if prune else ([], [])
    error = "\n".join(f"{show_path(p)}: cannot prune ({why}); the outputs were written" for p, why in failed)
    return [{"output": o, "pruned": o in set(removed)} for o in found], error or None


def _write_report(reports, result, **fields) -> str | None:
    """Write each report asked for (JSON or, for ``*.html``, the page); why one could not be written, or None."""
    errors = []
    for path in reports:
        try:
            if Path(path).suffix.lower() == ".html":
                import importlib  # deferred: fourtex.analysis loads the compare suites; only a page needs them

                write_batch_page = importlib.import_module("fourtex.analysis.batch_page").write_batch_page
                write_batch_page(path, report_document(result, **fields))
            else:
                write_report(path, result, **fields)
        except FourtexError as e:
            errors.append(f"{e}; the report was not written (the outputs were)")
        except OSError as e:
            errors.append(f"{show_path(path)}: cannot write the report ({e.strerror or e}); the outputs were written")
    return "\n".join(errors) or None


class _NoBar:
    """What the run asks of a progress bar, where none is shown (piped, as in CI, or ``-q``)."""

    def update(self, n=1):
        pass

    def write(self, text, file):
        file.write(text + "\n")
        file.flush()

    def close(self):
        pass


def _progress_bar(total: int, *, shown: bool, err):
    """A tqdm bar on ``err`` if ``shown``, else a :class:`_NoBar`: tqdm's import (10-20 ms: it loads
    importlib.metadata) is paid only on a terminal."""
    if not shown:
        return _NoBar()
    import importlib  # deferred: tqdm only for a bar on a terminal

    return importlib.import_module("tqdm").tqdm(total=total, unit="tex", dynamic_ncols=True, file=err)


def _private_stderr():
    """A stream on a duplicate of descriptor 2, for what the run prints while jobs run.

    A job reading an image points descriptor 2 at a temporary file for a moment, to catch
    what codec libraries print there (:mod:`fourtex.io.quiet`); with jobs on threads of
    this process, the run's own ``error:`` lines would land in it. A duplicate keeps
    pointing at the real stderr. Falls back to ``sys.stderr`` where it has no descriptor
    (click's test runner).
    """
    try:
        fd = sys.stderr.fileno()
    except (AttributeError, ValueError, OSError):
        return sys.stderr
    return os.fdopen(os.dup(fd), "w", buffering=1, encoding=sys.stderr.encoding or "utf-8", errors="replace",
                     closefd=True)

