"""``aan sweep run TARGET ...`` (also ``aan sweep TARGET ...``) and ``aan sweep summarize DIR``.

Mounted by ``aan.cli``: ``app.add_typer(sweep_app, name="sweep")``. Importing this module imports typer only.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import List, Optional

import typer
from typer.core import TyperGroup

EXIT_USAGE = 2
#: some shard failed twice (recorded in the manifest; the others are complete)
EXIT_FAILED_SHARDS = 3
EXIT_INTERRUPTED = 130


class _RunByDefault(TyperGroup):
    """``aan sweep TARGET ...`` means ``aan sweep run TARGET ...`` (a first word that is no subcommand)."""

    def parse_args(self, ctx, args):
        if args and args[0] not in self.commands and not args[0].startswith("-"):
            args = ["run", *args]
        return super().parse_args(ctx, args)


sweep_app = typer.Typer(cls=_RunByDefault, add_completion=False, no_args_is_help=True,
                        help="Cohort studies on dask.distributed: a grid of settings x a cohort x seeds, in "
                             "resumable shards (docs/sweeps.md). 'aan sweep TARGET ...' is 'aan sweep run'.")


def _err():
    from ..cli import _error, err

    return _error, err


@sweep_app.command("run")
def run_cmd(target: str = typer.Argument(..., help="a scenario id (aan list), or compare:METHOD (a cohort study: "
                                          "cao, cao-gm, mAAN, han, xu, admittance, impedance, zero, full)"),
            grid: List[str] = typer.Option([], "--grid", help="sweep a setting: KEY=V1,V2,... (the grid is the "
                                           "product of every --grid)"),
            set_: List[str] = typer.Option([], "--set", help="fix a setting: KEY=VALUE"),
            cohort: int = typer.Option(1, "--cohort", help="robots per grid point and seed (compare:: seeded "
                                       "virtual patients; a scenario: replicas of its robot)"),
            seeds: Optional[str] = typer.Option(None, "--seeds", help="A:B: seeds A … B−1 of the target's seed "
                                                "setting (compare:: the cohort's seed)"),
            shard_size: Optional[int] = typer.Option(None, "--shard-size", help="robots per shard (one batched "
                                                     "simulate call; default the whole cohort)"),
            workers: Optional[int] = typer.Option(None, "--workers", help="local worker processes, one thread "
                                                  "each (default: the CPU count)"),
            scheduler: str = typer.Option("local", "--scheduler", help="local (a LocalCluster) or the address of "
                                          "a running scheduler, e.g. tcp://host:8786"),
            out: Path = typer.Option(..., "--out", help="the sweep folder: new, empty, or this sweep's (resumes)"),
            as_json: bool = typer.Option(False, "--json", help="print one JSON object on stdout")):
    """Run (or resume) a sweep into --out.

    Exit codes: 0 every shard complete; 2 bad input (nothing ran); 3 some shard failed twice (recorded in
    sweep.json, the others complete: rerun the same command to retry it); 130 interrupted (rerun to resume).
    """
    from .._validate import ConfigError

    _error, err = _err()
    try:
        from ..cli import _parse_sets
        from .driver import require_distributed
        from .plan import check_sweep_dir, make_plan, parse_grid, parse_seeds

        require_distributed()
        if workers is not None and workers < 1:
            raise ConfigError(f"--workers must be >= 1, got {workers}")
        if scheduler != "local" and workers is not None:
            raise ConfigError("--workers sizes a local cluster; a --scheduler has its own workers")
        plan = make_plan(target, grid=parse_grid(grid), sets=_parse_sets(set_), cohort=cohort,
                         seeds=parse_seeds(seeds), shard_size=shard_size)
        check_sweep_dir(out, plan)
    except ConfigError as exc:
        _error(exc)
        raise typer.Exit(EXIT_USAGE) from None
    from .driver import run_sweep

    quiet = as_json
    log = (lambda s: None) if quiet else (lambda s: err.print(s, markup=False, highlight=False))
    bar = None
    try:
        if not quiet and sys.stderr.isatty():
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

            bar = Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                           TimeElapsedColumn(), console=err, transient=True)
            bar.start()
            task = bar.add_task(f"{plan.target.id} shards", total=len(plan.shards))

            def progress(done, total, failed):
                bar.update(task, completed=done + failed,
                           description=f"{plan.target.id} shards" + (f" ({failed} failed)" if failed else ""))
        else:
            progress = None
        summary = run_sweep(plan, out, workers=workers, scheduler=scheduler, progress=progress, log=log)
    except KeyboardInterrupt:
        if bar is not None:
            bar.stop()
        err.print(f"interrupted: complete shards are kept in {out}; rerun the same command to resume")
        raise typer.Exit(EXIT_INTERRUPTED) from None
    except ConfigError as exc:
        if bar is not None:
            bar.stop()
        _error(exc)
        raise typer.Exit(EXIT_USAGE) from None
    if bar is not None:
        bar.stop()
    if as_json:
        sys.stdout.write(json.dumps(summary, allow_nan=False) + "\n")
    else:
        err.print(f"{summary['done']} of {summary['shards']} shards complete ({summary['ran']} run now, "
                  f"{summary['skipped']} skipped) in {summary['seconds']:.1f} s: {out}/", markup=False)
        for f in summary["failed"][:20]:
            err.print(f"shard {f['index']} failed: {f['error']}", markup=False, highlight=False)
    if summary["failed"]:
        if not as_json:
            err.print(f"{len(summary['failed'])} shard(s) failed twice (recorded in {out}/sweep.json); rerun the "
                      "same command to retry them", markup=False)
        raise typer.Exit(EXIT_FAILED_SHARDS)


@sweep_app.command("summarize")
def summarize_cmd(folder: Path = typer.Argument(..., help="a sweep folder (the --out of aan sweep run)"),
                  as_json: bool = typer.Option(False, "--json", help="print one JSON object on stdout")):
    """Per grid point: the median and IQR over patients of each metric; plots against each swept setting."""
    from .._validate import ConfigError

    _error, err = _err()
    try:
        from .read import summarize

        s = summarize(folder)
    except ConfigError as exc:
        _error(exc)
        raise typer.Exit(EXIT_USAGE) from None
    if as_json:
        sys.stdout.write(json.dumps(s, allow_nan=False) + "\n")
        return
    from rich.table import Table

    from ..cli import out as stdout

    def cell(m):
        return "-" if m["median"] is None else f"{m['median']:.4g} [{m['q25']:.4g}, {m['q75']:.4g}]"

    c = s["counts"]
    stdout.print(f"{s['target']}: {c.get('done', 0)} shards done, {c.get('failed', 0)} failed, "
                 f"{c.get('pending', 0)} pending; median [25 %, 75 %] over patients of each patient's mean over "
                 "trials")
    for k in s["metrics"]:
        t = Table("point", "run", *s["swept"], "patients", "failed", k, title=k)
        for p in s["points"]:
            t.add_row(str(p["point"]), p["run"], *[json.dumps(p["values"][x]) for x in s["swept"]],
                      str(p["patients"]), str(p["failed_patients"]), cell(p["metrics"][k]))
        stdout.print(t)
    for f in s["figures"]:
        err.print(f"wrote {Path(folder) / f}", markup=False)
