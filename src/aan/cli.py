"""Command line: ``aan list | show | run | reproduce | bench``."""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path
from typing import List, Optional

import typer
from rich.console import Console
from rich.table import Column, Table

from ._validate import ConfigError

app = typer.Typer(add_completion=False, no_args_is_help=True,
                  help="Assist-as-needed control of rehabilitation robots: run and reproduce paper scenarios.")
err = Console(stderr=True)
out = Console()


def _scenario(scenario_id: str):
    from .scenarios import get

    try:
        return get(scenario_id)
    except KeyError as exc:
        err.print(f"[red]error:[/red] {exc.args[0]}")
        raise typer.Exit(2) from None


def _parse_sets(sets: list[str]) -> dict[str, str]:
    values = {}
    for item in sets:
        if "=" not in item:
            err.print(f"[red]error:[/red] --set expects KEY=VALUE, got {item!r}")
            raise typer.Exit(2)
        k, v = item.split("=", 1)
        values[k.strip()] = v.strip()
    return values


@app.command("list")
def list_cmd():
    """List the registered scenarios."""
    from .scenarios import all_scenarios

    t = Table("id", "version", "title", "runs")
    for sc in all_scenarios():
        t.add_row(sc.id, str(sc.version), sc.title, ", ".join(r.name for r in sc.runs()))
    out.print(t)


@app.command()
def show(scenario_id: str = typer.Argument(..., help="scenario id, e.g. cao2021/3.1")):
    """Show a scenario's settings with units and sources."""
    sc = _scenario(scenario_id)
    out.print(f"[bold]{sc.id}[/bold] v{sc.version}: {sc.title}\n{sc.paper} ({sc.figure})")
    t = Table(Column("setting", no_wrap=True), "default", "unit", "source", "meaning")
    for k, s in sc.settings.items():
        t.add_row(k, json.dumps(s.default), s.unit, s.source, s.doc)
    out.print(t)


@app.command()
def run(scenario_id: str = typer.Argument(..., help="scenario id, e.g. cao2021/3.1"),
        set_: List[str] = typer.Option([], "--set", help="override a setting: KEY=VALUE (JSON values)"),
        as_json: bool = typer.Option(False, "--json", help="print one JSON object on stdout"),
        out_dir: Optional[Path] = typer.Option(None, "--out", help="write tables (Parquet), figure and JSON here")):
    """Run one scenario and print its per-trial metrics."""
    sc = _scenario(scenario_id)
    try:
        settings = sc.resolve(_parse_sets(set_))
        runs = sc.build(settings)
    except ConfigError as exc:
        err.print(f"[red]error:[/red] {exc}")
        raise typer.Exit(2) from None
    results = {}
    show_progress = not as_json and sys.stderr.isatty()
    for r in runs:
        if show_progress:
            from rich.progress import Progress

            with Progress(console=err, transient=True) as prog:
                task = prog.add_task(f"{sc.id} {r.name} (compiling on first use)", total=r.options.trials)
                res = r.execute(progress=lambda i, n: prog.update(task, completed=i))
        else:
            if not as_json:
                err.print(f"running {sc.id} / {r.name} ...")
            res = r.execute()
        results[r.name] = (r, res, sc.trial_metrics(res))
    primary = results[sc.primary][2] if sc.primary in results else next(iter(results.values()))[2]
    payload = {"scenario": sc.id, "version": sc.version, "settings": settings, "trials": primary,
               "runs": {name: {"label": r.label, "trials": m} for name, (r, _, m) in results.items()}}
    extra = sc.run_summary(results) if sc.run_summary is not None else {}
    clash = sorted(set(extra) & set(payload))
    if clash:  # a scenario bug, not a user error
        raise RuntimeError(f"{sc.id}: run_summary may not replace the keys {clash}")
    payload |= extra
    if out_dir is not None:
        from .report.figures import plot_runs

        out_dir.mkdir(parents=True, exist_ok=True)
        for name, (_, res, _) in results.items():
            res.to_parquet(out_dir / f"{name}_trials.parquet")
        fig = plot_runs([res for _, res, _ in results.values()], title=sc.id)
        fig.savefig(out_dir / "figure.png", dpi=110)
        (out_dir / "metrics.json").write_text(json.dumps(payload, indent=1, allow_nan=False))
    if as_json:
        sys.stdout.write(json.dumps(payload, allow_nan=False) + "\n")
        return
    for name, (r, res, metrics) in results.items():
        if metrics and "error_end" not in metrics[0]:
            out.print(_generic_table(metrics, f"{sc.id} — {r.label}"))
        else:
            t = Table("trial", "s(T) [rad]", "mean s [rad]", "mean K [N m/rad]", "mean τ_i [N m]", "w",
                      title=f"{sc.id} — {r.label}")
            for m in metrics:
                K = m.get("stiffness_mean")
                t.add_row(str(m["trial"]), _v(m["error_end"]), _v(m["error_mean"]),
                          "–" if K is None else "[" + "; ".join(_v(row, 3)[1:-1] for row in K) + "]",
                          _v(m["interaction_mean"]), "–" if m["w"] is None else f"{m['w']:.4f}")
            out.print(t)
        events = res.counters.sum(axis=(0, 1))
        if events.any() or res.diverged.any():
            err.print(f"[yellow]safety stage:[/yellow] {dict(zip(res.counter_names, events.tolist()))}; "
                      f"diverged trials: {int(res.diverged.sum())}")
    for key, rows in extra.items():
        if isinstance(rows, list) and rows and all(isinstance(row, dict) for row in rows):
            out.print(_generic_table(rows, f"{sc.id} — {key}"))
    if out_dir is not None:
        err.print(f"wrote {out_dir}/")


def _v(v, nd=4):
    return "[" + ", ".join(f"{x:.{nd}f}" for x in v) + "]"


def _cell(v) -> str:
    if isinstance(v, bool) or isinstance(v, (int, str)):
        return str(v)
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_cell(x) for x in v) + "]"
    return str(v)


def _generic_table(rows: list[dict], title: str) -> Table:
    """One column per key of the rows (the metrics of a scenario without a table of its own); columns that are
    zero or false throughout (event counters, flags) are left out: --json has them all."""
    keys = [k for k in rows[0] if any(not (isinstance(r.get(k), (bool, int)) and not r.get(k)) for r in rows)]
    t = Table(*(Column(k.replace("_", " "), overflow="fold") for k in keys), title=title)
    for row in rows:
        t.add_row(*(_cell(row.get(k, "–")) for k in keys))
    return t


@app.command()
def reproduce(out_dir: Path = typer.Option(Path("results"), "--out", help="output folder"),
              scenario: List[str] = typer.Option([], "--scenario", help="only these scenario ids")):
    """Run every scenario: figures, per-trial tables and report.md (ours vs the paper)."""
    from .report.reproduce import reproduce as _reproduce

    t0 = time.perf_counter()
    err.print(f"reproducing into {out_dir}/ (the first run of each kernel combination compiles, ~10 s)")
    try:
        path = _reproduce(out_dir, scenario_ids=scenario or None)
    except KeyError as exc:
        err.print(f"[red]error:[/red] {exc.args[0]}")
        raise typer.Exit(2) from None
    err.print(f"wrote {path} in {time.perf_counter() - t0:.1f} s")


@app.command()
def bench(as_json: bool = typer.Option(False, "--json", help="print one JSON object"),
          batch: int = typer.Option(1000, help="batch size for the batched measurement")):
    """Measure steps/s of the compiled loop against solve_ivp in this process."""
    from .bench import run_benchmarks

    if not as_json:
        err.print("benchmarking (compiles first; takes ~30 s) ...")
    res = run_benchmarks(batch=batch)
    if as_json:
        keys = ("single_steps_per_s", "batch_steps_per_s", "batch_size", "speedup_vs_solve_ivp")
        sys.stdout.write(json.dumps({k: res[k] for k in keys} | {k: v for k, v in res.items() if k not in keys})
                         + "\n")
        return
    t = Table("measure", "value")
    for k, v in res.items():
        t.add_row(k, f"{v:.4g}" if isinstance(v, float) else str(v))
    out.print(t)


def main():  # pragma: no cover
    app()


if __name__ == "__main__":  # pragma: no cover
    main()
