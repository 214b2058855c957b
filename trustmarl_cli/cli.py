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
    from trustmarl_cli.run.executor import JobStatus, RunSummary
    from trustmarl_cli.run.job import EpisodeFn
    from trustmarl_cli.run.verify import FolderCheck
    from trustmarl_cli.spec.models import JobSpec

_FAILURES_SHOWN = 10  # failed jobs listed after a run; the rest are in the failure records
_REPAIRS_SHOWN = 10  # repaired jobs listed after a run
EXIT_INTERRUPTED = 130  # the shell's code for a command stopped by SIGINT
SCHEDULER_ENV = "TRUSTMARL_SCHEDULER"

app = typer.Typer(
    help="Reproducible SUMO experiments for Trust-MARL on-ramp merging control.",
    no_args_is_help=True,
    add_completion=False,
)


def _print_version(asked: bool) -> None:
    if asked:
        from trustmarl_cli import __version__

        typer.echo(f"trustmarl {__version__}")
        raise typer.Exit()


@app.callback()
def _main(
    version: bool = typer.Option(False, "--version", help="print the version and exit", is_eager=True,
                                 callback=_print_version),
) -> None:
    """Reproducible SUMO experiments for Trust-MARL on-ramp merging control."""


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


def _duration(seconds: float) -> str:
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 90 * 60:
        return f"{seconds / 60:.0f} min"
    return f"{seconds / 3600:.1f} h"


def _state(status: JobStatus) -> str:
    """finished | to run | damaged (its tables: a run reruns it) | to repair (its spec or failure record)."""
    if status.damaged:
        return "to repair" if status.finished else "damaged"
    return "finished" if status.finished else "to run"


def _job_table(statuses: list[JobStatus]) -> Table:
    from trustmarl_cli.plan.cost import estimate_cpu_s

    table = Table(title="jobs")
    table.add_column("job_id", no_wrap=True, min_width=16)
    labels = [status.job.variant for status in statuses if status.job.variant is not None]
    if labels:  # a variant's label is what tells its jobs apart: never cut short
        table.add_column("variant", no_wrap=True, min_width=max(len(label) for label in labels))
    with_variants = bool(labels)
    for column in ("method", "pen. %", "veh/h", "seed", "state", "est. CPU"):
        table.add_column(column, justify="left" if column in ("method", "state") else "right", no_wrap=True)
    for status in statuses:
        job = status.job
        variant = (job.variant or "",) if with_variants else ()
        table.add_row(job.job_id, *variant, job.method, format(job.penetration, "g"), format(job.density, "g"),
                      str(job.seed), _state(status), _duration(estimate_cpu_s(job)))
    return table


def _dry_run_summary(console: Console, statuses: list[JobStatus], out_dir: Path, n_workers: int) -> None:
    """Job counts per variant (if any), method, penetration and density, what is already there, and the
    estimated CPU time."""
    from trustmarl_cli.plan.cost import estimate_cpu_s, estimate_wall_s

    table = Table(title=f"jobs of the matrix in {out_dir}")
    for column in ("", "value", "jobs", "finished", "damaged", "to run", "CPU to run"):
        table.add_column(column, justify="left" if column in ("", "value") else "right", no_wrap=column == "value")
    axes = (("method", lambda job: job.method, ""), ("penetration", lambda job: job.penetration, " %"),
            ("density", lambda job: job.density, " veh/h"))
    if any(status.job.variant is not None for status in statuses):
        axes = (("variant", lambda job: job.variant or "", ""), *axes)
    for axis, key, unit in axes:
        values = sorted({key(status.job) for status in statuses}, key=lambda v: (isinstance(v, str), v))
        for index, value in enumerate(values):
            group = [status for status in statuses if key(status.job) == value]
            to_run = [status.job for status in group if not status.finished]
            table.add_row(axis if index == 0 else "", f"{format(value, 'g') if unit else value}{unit}",
                          str(len(group)), str(sum(status.finished for status in group)),
                          str(sum(status.damaged for status in group)), str(len(to_run)),
                          _duration(sum(estimate_cpu_s(job) for job in to_run)))
        table.add_section()
    console.print(table)
    finished = sum(status.finished for status in statuses)
    damaged = [status for status in statuses if status.damaged]
    rerun = sum(not status.finished for status in damaged)
    cpu_s = sum(estimate_cpu_s(status.job) for status in statuses if not status.finished)
    repairs = f" (the next run repairs them; {rerun} rerun)" if damaged else ""
    console.print(
        f"{len(statuses)} jobs: {finished} finished, {len(damaged)} damaged{repairs}, "
        f"{len(statuses) - finished} to run; estimated CPU time {_duration(cpu_s)}, about "
        f"{_duration(estimate_wall_s(cpu_s, n_workers))} on {n_workers} worker(s) "
        "(cost model: trustmarl_cli/plan/cost.py)",
        highlight=False, soft_wrap=True,
    )
    console.print("nothing run (dry run); --list prints every job", highlight=False)


@app.command()
def run(
    matrix: Annotated[Path, typer.Argument(help="experiment matrix YAML, e.g. experiments/quick.yaml")],
    out: Annotated[Path | None, typer.Option("--out", help="results folder [default: results/<name>]")] = None,
    jobs: Annotated[
        int | None, typer.Option("--jobs", "-j", min=1, help="local worker processes [default: available CPUs]")
    ] = None,
    dry_run: Annotated[
        bool,
        typer.Option("--dry-run", help="print job counts, what is finished and the estimated CPU time; run nothing"),
    ] = False,
    list_jobs: Annotated[
        bool, typer.Option("--list", help="print every job and its state, then the dry-run summary; runs nothing")
    ] = False,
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
    """Run every unfinished job of a matrix; a rerun skips finished jobs and repairs damaged ones."""
    import trustmarl_cli
    from trustmarl_cli.errors import UnknownMethodError
    from trustmarl_cli.control import available_methods
    from trustmarl_cli.plan import expand_matrix
    from trustmarl_cli.plan.jobs import method_aliases
    from trustmarl_cli.run.inputs import check_inputs, resolve_policies
    from trustmarl_cli.run.executor import EPISODE_FN_ENV, failed_jobs, job_status, resolve_episode_fn
    from trustmarl_cli.run.store import ensure_writable, failures_dir
    from trustmarl_cli.spec.load import load_matrix

    console = Console()
    with _user_errors():
        spec = load_matrix(matrix)
        try:
            job_list = expand_matrix(spec, trustmarl_cli.__version__, known_methods=available_methods(),
                                     policies=resolve_policies(spec.methods, spec.policies,
                                                               method_aliases(spec)))
        except UnknownMethodError as exc:
            raise UnknownMethodError(f"{matrix}: {exc}") from None
        out_dir = out if out is not None else Path("results") / spec.name
        if retry_failed:
            job_list = failed_jobs(out_dir)
            if not job_list:
                console.print(f"no failure records in {out_dir}; nothing to retry", highlight=False)
                return
        check_inputs(job_list)
        if dry_run or list_jobs:
            statuses = [job_status(out_dir, job) for job in job_list]  # reads only
            if list_jobs:
                console.print(_job_table(statuses))
            _dry_run_summary(console, statuses, out_dir, 1 if scheduler else jobs or _default_workers())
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
    repaired = f", {len(summary.repairs)} repaired" if summary.repairs else ""
    console.print(
        f"{summary.total} jobs: {summary.done} done, {summary.skipped} already finished, "
        f"{summary.failed} failed{retried}{repaired}; results in {out_dir}",
        highlight=False, soft_wrap=True,
    )
    _print_repairs(console, summary, out_dir)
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


def _print_repairs(console: Console, summary: RunSummary, out_dir: Path) -> None:
    """One line per repaired job: what was wrong and where its damaged files went."""
    from trustmarl_cli.run.store import quarantine_dir

    if not summary.repairs:
        return
    for repair in summary.repairs[:_REPAIRS_SHOWN]:
        action = "rerun" if repair.rerun else "fixed in place"
        moved = f"; damaged files moved to {repair.moved_to}" if repair.moved_to is not None else ""
        console.print(f"[yellow]repaired[/yellow] {repair.job_id} ({action}): "
                      f"{escape('; '.join(repair.problems))}{escape(moved)}", highlight=False, soft_wrap=True)
    if len(summary.repairs) > _REPAIRS_SHOWN:
        console.print(f"... and {len(summary.repairs) - _REPAIRS_SHOWN} more", highlight=False)
    if any(repair.moved_to is not None for repair in summary.repairs):
        console.print(f"damaged files are kept, never deleted, in {quarantine_dir(out_dir)}", highlight=False)


def _run_with_progress(
    console: Console, job_list: list[JobSpec], out_dir: Path, n_workers: int, *,
    scheduler: str | None, retries: int, job_timeout: float | None, episode_fn: EpisodeFn | None,
) -> RunSummary:
    """Run the jobs under a progress bar of episodes done / total, time left and failures."""
    from trustmarl_cli.run.executor import EpisodeJobs, JobOutcome, RunHooks, RunOptions, RunPlan, run_jobs

    failed = 0
    with Progress(
        TextColumn("episodes"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeRemainingColumn(),
        TextColumn("failures: {task.fields[failed]}"),
        console=console,
    ) as progress:
        task = None

        def on_plan(plan: RunPlan) -> None:
            # Finished jobs start the bar filled in, so they do not inflate the speed behind the time estimate.
            nonlocal task
            task = progress.add_task("episodes", total=plan.total, completed=plan.finished, failed=0)

        def on_outcome(outcome: JobOutcome) -> None:
            nonlocal failed
            if outcome.skipped or task is None:
                return
            failed += not outcome.ok
            progress.update(task, advance=1, failed=failed)

        def on_notice(message: str) -> None:
            progress.console.print(f"[yellow]notice:[/yellow] {escape(message)}", highlight=False, soft_wrap=True)

        summary = run_jobs(
            job_list, out_dir, EpisodeJobs(episode_fn),
            RunOptions(n_workers, backend="dask" if scheduler else "loky", scheduler=scheduler, retries=retries,
                       wall_budget_s=job_timeout),
            RunHooks(on_outcome=on_outcome, on_plan=on_plan, on_notice=on_notice),
        )
        if task is not None:
            progress.update(task, completed=len(job_list))
    return summary


@app.command()
def verify(
    results_dir: Annotated[Path, typer.Argument(help="results folder written by `trustmarl run`")],
) -> None:
    """Check every job of a results folder without running anything; exit 0 only when all is sound.

    Each job's four files must be there, readable and consistent, its spec in
    _jobs/ must hash to its id, and no file may be an orphan. One line per
    problem names the file; `trustmarl run` on the matrix repairs them.
    """
    from trustmarl_cli.run.lock import holder_is_running, recorded_holder
    from trustmarl_cli.run.verify import verify_folder

    console, err = Console(), Console(stderr=True)
    with _user_errors():
        holder = recorded_holder(results_dir)
        result = verify_folder(results_dir)
    if holder is not None and holder_is_running(holder) is not False:
        err.print(f"[yellow]notice:[/yellow] a run holds this folder ({escape(holder.describe())}); "
                  "jobs it is writing may show as damaged", highlight=False, soft_wrap=True)
    console.print(_verify_table(result))
    for problem in result.problems:
        err.print(f"[red]problem[/red] {escape(_relative_to(problem.path, results_dir))}: {escape(problem.detail)}",
                  highlight=False, soft_wrap=True)
    quarantined = f"; {result.quarantined} job(s) with files in _quarantine/" if result.quarantined else ""
    console.print(
        f"{result.jobs} jobs: {result.finished} finished, {result.damaged} damaged, {result.failed} failed, "
        f"{result.started} started but not finished{quarantined}; "
        + ("sound" if result.sound else f"{len(result.problems)} problem(s)"),
        highlight=False, soft_wrap=True,
    )
    if not result.sound:
        err.print("run `trustmarl run <matrix> --out " + escape(str(results_dir))
                  + "` again to repair: damaged jobs are moved to _quarantine/ and rerun",
                  highlight=False, soft_wrap=True)
        raise typer.Exit(code=1)


def _relative_to(path: Path, root: Path) -> str:
    try:
        return Path(path).relative_to(root).as_posix()
    except ValueError:
        return str(path)


def _verify_table(result: FolderCheck) -> Table:
    from trustmarl_cli.run.verify import AREAS

    table = Table(title=f"verify {result.out_dir}")
    for column in ("", "files", "problems"):
        table.add_column(column, justify="left" if not column else "right")
    for area in (*AREAS, "other"):
        found, bad = result.files.get(area, 0), result.bad_files.get(area, 0)
        if area != "other" or bad:
            table.add_row(area, str(found), str(bad))
    return table


@app.command()
def report(
    paths: Annotated[list[Path], typer.Argument(
        help="results folders written by `trustmarl run` (merged; a job in several counts once), "
             "and optionally training-curve files (*.parquet)")],
    out: Annotated[Path | None, typer.Option("--out", help="report folder [default: first RESULTS_DIR/report]")] = None,
    paired_against: Annotated[list[str] | None, typer.Option(
        "--paired-against", help="a method to pair every other method with, seed by seed (several: a comma list "
                                 "or the option repeated) [default: rule-based, and human where the results hold it]")
    ] = None,
) -> None:
    """Build report.md, a self-contained report.html, their figures and CSV tables from results folders.

    Training folders (`trustmarl train`) and curve files add Figure 4; given alone, they make a training report.
    """
    from trustmarl_cli.report import build_report
    from trustmarl_cli.report.build import build_training_report, method_list
    from trustmarl_cli.report.load import is_training_folder

    with _user_errors():
        training = [p for p in paths if (p.suffix == ".parquet" and p.is_file()) or is_training_folder(p)]
        dirs = [p for p in paths if p not in training]
        if not dirs:
            report_md = build_training_report(training, out if out is not None else paths[0] / "report")
        else:
            report_md = build_report(dirs, out if out is not None else dirs[0] / "report", training=training,
                                     paired_baselines=method_list(paired_against) or None)
    Console().print(str(report_md), highlight=False, soft_wrap=True)


@app.command()
def train(
    matrix: Annotated[Path | None, typer.Argument(
        help="training matrix YAML, e.g. experiments/train/figure4.yaml; without it, the flags below "
             "make a one-job matrix")] = None,
    out: Annotated[Path | None, typer.Option(
        "--out", help="output folder [default: training/<name> for a matrix, policies/<method> for one job]")] = None,
    jobs: Annotated[
        int | None, typer.Option("--jobs", "-j", min=1, help="local worker processes [default: available CPUs]")
    ] = None,
    scheduler: Annotated[str | None, typer.Option(
        "--scheduler", envvar=SCHEDULER_ENV, help="Dask scheduler address (tcp://HOST:8786): train there")] = None,
    dry_run: Annotated[bool, typer.Option("--dry-run", help="print the jobs and what is finished; run nothing")] = False,
    retries: Annotated[int, typer.Option("--retries", min=0, help="resubmit a failed training up to N times")] = 0,
    stage: Annotated[str | None, typer.Option(
        "--stage", help="one-job shortcut: curriculum (all stages in order) or one stage: 1-5")] = None,
    algo: Annotated[str | None, typer.Option("--algo", help="one-job shortcut: masac, maddpg, mappo or maa2c")] = None,
    method: Annotated[str | None, typer.Option(
        "--method", help="one-job shortcut: trust-marl, marl, marl-gt or noncoop-marl")] = None,
    seed: Annotated[int | None, typer.Option("--seed", min=0, help="one-job shortcut: training seed")] = None,
    steps: Annotated[int | None, typer.Option("--steps", min=1, help="one-job shortcut: decision steps per stage")] = None,
    episode_s: Annotated[float | None, typer.Option(
        "--episode-s", min=10.0, help="one-job shortcut: simulated seconds of each episode after its warm-up")] = None,
    warmup_s: Annotated[float | None, typer.Option(
        "--warmup-s", min=0.0, help="one-job shortcut: simulated warm-up of each episode")] = None,
) -> None:
    """Train learned policies (Section 5.2): a training matrix, or one job from the flags; rerun to resume."""
    import trustmarl_cli
    from trustmarl_cli.errors import SpecError
    from trustmarl_cli.plan.training import expand_training
    from trustmarl_cli.run.store import ensure_writable
    from trustmarl_cli.spec.load import load_training_matrix
    from trustmarl_cli.train.jobs import (
        TrainingJobs,
        check_learner_overrides,
        check_recorded_jobs,
        one_job_matrix,
        recorded_curves,
    )

    console = Console()
    shortcut = {"--stage": stage, "--algo": algo, "--method": method, "--seed": seed, "--steps": steps,
                "--episode-s": episode_s, "--warmup-s": warmup_s}
    with _user_errors():
        if matrix is not None:
            given = [flag for flag, value in shortcut.items() if value is not None]
            if given:
                raise SpecError(f"{', '.join(given)}: the one-job flags cannot be combined with a matrix file; "
                                "set them in the matrix")
            spec = load_training_matrix(matrix)
            out_dir = out if out is not None else Path("training") / spec.name
            recorded = recorded_curves(Path(spec.curves_to) if spec.curves_to else None)
            kind = TrainingJobs(publish_to=Path(spec.publish_to) if spec.publish_to else None,
                                recorded=frozenset(recorded["job_id"]) if recorded is not None else frozenset())
        else:
            spec = one_job_matrix(stage=stage, algorithm=algo, method=method, seed=seed, steps=steps,
                                  episode_s=episode_s, warmup_s=warmup_s)
            out_dir = out if out is not None else Path("policies") / spec.expanded_lines()[0].method
            kind, recorded = TrainingJobs(single_folder=True), None
        job_list = expand_training(spec, trustmarl_cli.__version__)
        check_learner_overrides(job_list)
        check_recorded_jobs(recorded, job_list, spec.curves_to)  # one-job matrices record nothing
        if dry_run:
            _training_dry_run(console, job_list, kind, out_dir, recorded)
            return
        ensure_writable(out_dir)
        if matrix is not None and spec.curves_to:
            ensure_writable(Path(spec.curves_to).parent)
        # A matrix's curves are rewritten after every finished training: a figure that spans sessions is
        # shipped as far as it got, whenever the command stops.
        write_curves = ((lambda: _write_matrix_curves(job_list, kind, out_dir, spec.curves_to, recorded))
                        if matrix is not None else None)
        try:
            summary = _train_with_progress(console, job_list, kind, out_dir, jobs or _default_workers(),
                                           scheduler=scheduler or None, retries=retries,
                                           after_each_success=write_curves)
        except KeyboardInterrupt:
            Console(stderr=True).print(
                f"[yellow]interrupted:[/yellow] finished trainings and the last checkpoint of each unfinished one "
                f"are kept in {escape(str(out_dir))}; rerun the same command to resume",
                highlight=False, soft_wrap=True)
            raise typer.Exit(code=EXIT_INTERRUPTED) from None
    console.print(f"{summary.total} trainings: {summary.done} done, {summary.skipped} already finished, "
                  f"{summary.failed} failed; results in {out_dir}", highlight=False, soft_wrap=True)
    if write_curves is not None:
        with _user_errors():
            written = write_curves()
        if written:
            console.print(written, highlight=False, soft_wrap=True)
    if summary.failed:
        err = Console(stderr=True)
        for outcome in summary.failures[:_FAILURES_SHOWN]:
            err.print(f"[red]failed[/red] {outcome.job_id}: {escape(outcome.error or '')}", highlight=False,
                      soft_wrap=True)
        err.print("failure records (with tracebacks) are in " + escape(str(out_dir / "_failures")) +
                  "; rerun the same command to retry them", highlight=False, soft_wrap=True)
        raise typer.Exit(code=1)


def _write_matrix_curves(job_list: list, kind, out_dir: Path, curves_to: str | None, recorded) -> str | None:
    """One Parquet file of every finished training's curves (trained in the folder, or already in `curves_to`
    when the run began), in the folder and at the matrix's `curves_to`; the line saying so, or None while no
    training is finished."""
    from trustmarl_cli.train.jobs import CURVES_FILE, finished_curves, write_curves

    curves = finished_curves(out_dir, job_list, kind, recorded)
    if curves is None:
        return None
    targets = [out_dir / CURVES_FILE, *([Path(curves_to)] if curves_to else [])]
    write_curves(curves, targets)
    return (f"curves of {curves['job_id'].nunique()} finished trainings ({len(curves)} episodes): "
            + ", ".join(str(t) for t in targets))


def _training_dry_run(console: Console, job_list: list, kind, out_dir: Path, recorded=None) -> None:
    """The jobs and their state; a job finished only in `curves_to` (`recorded`) counts that file's episodes."""
    table = Table(title=f"training jobs in {out_dir}")
    shipped_episodes = recorded["job_id"].value_counts() if recorded is not None else {}
    with_variants = any(job.variant is not None for job in job_list)
    for column in ("job_id", *(("variant",) if with_variants else ()), "method", "algorithm", "seed", "stage",
                   "steps/stage", "state", "episodes"):
        table.add_column(column, no_wrap=True)
    finished = 0
    for job in job_list:
        done = kind.is_finished(out_dir, job)
        finished += done
        try:
            progress = kind.progress(out_dir, job)
        except TrustmarlError:  # an unreadable progress file: the run records it as the job's failure
            progress, state = None, "unreadable"
        else:
            state = (("finished" if kind.trained_here(out_dir, job) else "in curves_to") if done
                     else ("started" if progress is not None else "to run"))
        episodes = (progress.total_episodes if progress is not None
                    else int(shipped_episodes.get(job.job_id, 0)) if state == "in curves_to" else 0)
        table.add_row(job.job_id, *((job.variant or "",) if with_variants else ()), job.method, job.algorithm,
                      str(job.seed), job.stage, str(job.steps), state,
                      str(episodes))
    console.print(table)
    console.print(f"{len(job_list)} trainings: {finished} finished, {len(job_list) - finished} to run or resume; "
                  "nothing run (dry run)", highlight=False, soft_wrap=True)


def _train_with_progress(console: Console, job_list: list, kind, out_dir: Path, n_workers: int, *,
                         scheduler: str | None, retries: int, after_each_success=None):
    """Run the trainings under a bar of jobs done / total, with the episodes trained so far;
    `after_each_success()` runs in this process after every training that finishes."""
    import threading

    from trustmarl_cli.errors import CheckpointError
    from trustmarl_cli.run.executor import RunHooks, RunOptions, run_jobs

    def episodes() -> int:
        total = 0
        for job in job_list:
            try:
                progress = kind.progress(out_dir, job)
            except CheckpointError:
                continue
            total += progress.total_episodes if progress is not None else 0
        return total

    failed = 0
    stop = threading.Event()
    with Progress(TextColumn("trainings"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(),
                  TextColumn("episodes: {task.fields[episodes]}  failures: {task.fields[failed]}"),
                  console=console) as progress:
        task = progress.add_task("trainings", total=len(job_list), episodes=episodes(), failed=0)

        def watch() -> None:  # workers write progress.json after every episode; read it once a second
            while not stop.wait(1.0):
                progress.update(task, episodes=episodes())

        def on_outcome(outcome) -> None:
            nonlocal failed
            failed += not outcome.ok
            progress.update(task, advance=1, failed=failed, episodes=episodes())
            if outcome.ok and not outcome.skipped and after_each_success is not None:
                after_each_success()

        def on_notice(message: str) -> None:
            progress.console.print(f"[yellow]notice:[/yellow] {escape(message)}", highlight=False, soft_wrap=True)

        watcher = threading.Thread(target=watch, daemon=True)
        watcher.start()
        try:
            return run_jobs(job_list, out_dir, kind,
                            RunOptions(n_workers, backend="dask" if scheduler else "loky", scheduler=scheduler,
                                       retries=retries),
                            RunHooks(on_outcome=on_outcome, on_notice=on_notice))
        finally:
            stop.set()
            watcher.join()


@app.command()
def methods() -> None:
    """List the registered methods."""
    from trustmarl_cli.control import available_methods

    console = Console()
    for name in available_methods():
        console.print(name, highlight=False)
