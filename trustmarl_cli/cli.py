"""The `trustmarl` command: parse options, load a validated spec, call one function, map errors to exit codes.

This is the only module that imports typer and rich; everything below it
reports through return values and callbacks.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer
from rich.console import Console
from rich.markup import escape
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn
from rich.table import Table

from trustmarl_cli.errors import TrustmarlError

if TYPE_CHECKING:
    from trustmarl_cli.run.executor import EpisodeFn, RunSummary
    from trustmarl_cli.spec.models import JobSpec

_FAILURES_SHOWN = 10  # failed jobs listed after a run; the rest are in the failure records
EXIT_INTERRUPTED = 130  # the shell's code for a command stopped by SIGINT
SCHEDULER_ENV = "TRUSTMARL_SCHEDULER"

app = typer.Typer(
    help="Reproducible SUMO experiments for Trust-MARL on-ramp merging control.",
    no_args_is_help=True,
    add_completion=False,
)


@contextmanager
def _user_errors() -> Iterator[None]:
    """Print a project error as its one red line on stderr and exit with its code."""
    try:
        yield
    except TrustmarlError as exc:
        Console(stderr=True).print(f"[red]error:[/red] {escape(str(exc))}", highlight=False, soft_wrap=True)
        raise typer.Exit(code=exc.exit_code) from None


def _default_workers() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def _job_table(jobs: list[JobSpec]) -> Table:
    table = Table(title="jobs")
    for column in ("job_id", "method", "penetration", "density", "seed"):
        table.add_column(column, justify="left" if column in ("job_id", "method") else "right")
    for job in jobs:
        table.add_row(job.job_id, job.method, format(job.penetration, "g"), format(job.density, "g"), str(job.seed))
    return table


@app.command()
def run(
    matrix: Annotated[Path, typer.Argument(help="experiment matrix YAML, e.g. experiments/quick.yaml")],
    out: Annotated[Path | None, typer.Option("--out", help="results folder [default: results/<name>]")] = None,
    jobs: Annotated[
        int | None, typer.Option("--jobs", "-j", min=1, help="local worker processes [default: available CPUs]")
    ] = None,
    dry_run: Annotated[bool, typer.Option("--dry-run", help="print the jobs and their count; run nothing")] = False,
    scheduler: Annotated[
        str | None,
        typer.Option(
            "--scheduler", envvar=SCHEDULER_ENV,
            help="Dask scheduler address (tcp://HOST:8786): run the jobs on that cluster instead of locally",
        ),
    ] = None,
    retries: Annotated[
        int, typer.Option("--retries", min=0, help="resubmit a failed job up to N times")
    ] = 0,
    retry_failed: Annotated[
        bool, typer.Option("--retry-failed", help="rerun only the jobs with a failure record in the results folder")
    ] = False,
    job_timeout: Annotated[
        float | None,
        typer.Option("--job-timeout", min=0.001, help="wall-clock budget of one job [s]; past it the job fails"),
    ] = None,
) -> None:
    """Run every unfinished job of a matrix; a rerun skips finished jobs."""
    import trustmarl_cli
    from trustmarl_cli.errors import UnknownMethodError
    from trustmarl_cli.plan import check_inputs, expand_matrix
    from trustmarl_cli.run.executor import EPISODE_FN_ENV, failed_jobs, resolve_episode_fn
    from trustmarl_cli.run.store import ensure_writable, failures_dir
    from trustmarl_cli.spec.load import load_matrix

    console = Console()
    with _user_errors():
        spec = load_matrix(matrix)
        try:
            job_list = expand_matrix(spec, trustmarl_cli.__version__)
        except UnknownMethodError as exc:
            raise UnknownMethodError(f"{matrix}: {exc}") from None
        out_dir = out if out is not None else Path("results") / spec.name
        if retry_failed:
            job_list = failed_jobs(out_dir)
            if not job_list:
                console.print(f"no failure records in {out_dir}; nothing to retry", highlight=False)
                return
        check_inputs(job_list)
        if dry_run:
            console.print(_job_table(job_list))
            console.print(f"{len(job_list)} jobs; nothing run (dry run)")
            return
        episode_fn = resolve_episode_fn(os.environ.get(EPISODE_FN_ENV))
        ensure_writable(out_dir)
        try:
            summary = _run_with_progress(
                console, job_list, out_dir, jobs or _default_workers(),
                scheduler=scheduler or None, retries=retries, job_timeout=job_timeout, episode_fn=episode_fn,
            )
        except KeyboardInterrupt:
            Console(stderr=True).print(
                f"[yellow]interrupted:[/yellow] finished jobs are kept in {escape(str(out_dir))} and no partial "
                "file is left; rerun the same command to resume",
                highlight=False, soft_wrap=True,
            )
            raise typer.Exit(code=EXIT_INTERRUPTED) from None

    retried = f", {summary.retried} retries" if summary.retried else ""
    console.print(
        f"{summary.total} jobs: {summary.done} done, {summary.skipped} already finished, "
        f"{summary.failed} failed{retried}; results in {out_dir}",
        highlight=False,
    )
    if summary.failed:
        err = Console(stderr=True)
        shown = summary.failures[:_FAILURES_SHOWN]
        for outcome in shown:
            message = f"[red]failed[/red] {outcome.job_id}: {escape(outcome.error or '')}"
            err.print(message, highlight=False, soft_wrap=True)
        if len(summary.failures) > len(shown):
            err.print(f"... and {len(summary.failures) - len(shown)} more", highlight=False)
        err.print(f"failure records (with tracebacks): {failures_dir(out_dir)}", highlight=False)
        err.print("rerun the same command with --retry-failed to run only these jobs again", highlight=False)
        raise typer.Exit(code=1)


def _run_with_progress(
    console: Console, job_list: list[JobSpec], out_dir: Path, n_workers: int, *,
    scheduler: str | None, retries: int, job_timeout: float | None, episode_fn: EpisodeFn | None,
) -> RunSummary:
    """Run the jobs under a progress bar of episodes done / total, time left and failures."""
    from trustmarl_cli.run.executor import JobOutcome, run_jobs
    from trustmarl_cli.run.store import is_complete

    # Finished jobs start the bar filled in, so they do not inflate the speed behind the time estimate.
    already = sum(is_complete(out_dir, job) for job in job_list)
    failed = 0
    with Progress(
        TextColumn("episodes"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeRemainingColumn(),
        TextColumn("failures: {task.fields[failed]}"),
        console=console,
    ) as progress:
        task = progress.add_task("episodes", total=len(job_list), completed=already, failed=0)

        def on_outcome(outcome: JobOutcome) -> None:
            nonlocal failed
            if outcome.skipped:
                return
            failed += not outcome.ok
            progress.update(task, advance=1, failed=failed)

        summary = run_jobs(
            job_list, out_dir, n_workers, on_outcome=on_outcome, episode_fn=episode_fn,
            backend="dask" if scheduler else "loky", scheduler=scheduler, retries=retries,
            wall_budget_s=job_timeout,
        )
        progress.update(task, completed=len(job_list))
    return summary


@app.command()
def report(
    results_dir: Annotated[Path, typer.Argument(help="results folder written by `trustmarl run`")],
    out: Annotated[Path | None, typer.Option("--out", help="report folder [default: RESULTS_DIR/report]")] = None,
) -> None:
    """Build report.md, its figures and the cell table from a results folder."""
    from trustmarl_cli.report import build_report

    with _user_errors():
        report_md = build_report(results_dir, out if out is not None else results_dir / "report")
    Console().print(str(report_md), highlight=False, soft_wrap=True)


@app.command()
def methods() -> None:
    """List the registered methods."""
    from trustmarl_cli.control import available_methods

    console = Console()
    for name in available_methods():
        console.print(name, highlight=False)
