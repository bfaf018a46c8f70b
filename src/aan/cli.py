"""Command line: ``aan list | show | run | reproduce | compare | bench | rt | sweep``."""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path
from typing import List, Optional

import typer
from rich.console import Console
from rich.table import Column, Table
from rich.text import Text

from ._validate import ConfigError, excerpt

app = typer.Typer(add_completion=False, no_args_is_help=True,
                  help="Assist-as-needed control of rehabilitation robots: run and reproduce paper scenarios.")
err = Console(stderr=True, soft_wrap=True)  # an error is one line, however long


class _Out:
    """stdout's console, made when first printed to: the terminal's width, or 200 columns when stdout is a file
    or a pipe (rich would assume 80 and fold a table of many metrics into unreadable headers)."""

    def print(self, *args, **kwargs):
        tty = sys.stdout.isatty()
        Console(width=None if tty else 200).print(*args, **kwargs)


out = _Out()


def _scenario(scenario_id: str):
    from .scenarios import get

    try:
        return get(scenario_id)
    except KeyError as exc:
        _error(exc.args[0])
        raise typer.Exit(2) from None


def _parse_sets(sets: list[str]) -> dict[str, str]:
    """``--set KEY=VALUE`` items as {KEY: VALUE} (values parsed later, per setting); a missing '=', an
    empty KEY or a KEY given twice exits 2 naming it."""
    values = {}
    for item in sets:
        k, eq, v = item.partition("=")
        k, v = k.strip(), v.strip()
        if not eq or not k:
            _error(f"--set expects KEY=VALUE, got {excerpt(item)}")
            raise typer.Exit(2)
        if k in values:
            _error(f"--set {excerpt(k)} given twice ({excerpt(values[k])} and {excerpt(v)}); give each setting once")
            raise typer.Exit(2)
        values[k] = v
    return values


@app.command("list")
def list_cmd():
    """List the registered scenarios."""
    from .scenarios import all_scenarios

    t = Table(Column("id", no_wrap=True), "version", "title", "variants (aan reproduce)")
    for sc in all_scenarios():  # the registry is lazy: builds and imports nothing heavy (no numba, scipy, MuJoCo)
        t.add_row(sc.id, str(sc.version), sc.title, "; ".join(sc.expected.get("variants", {})))
    out.print(t)


@app.command()
def show(scenario_id: str = typer.Argument(..., help="scenario id, e.g. cao2021/3.1")):
    """Show a scenario's settings with units and sources."""
    sc = _scenario(scenario_id)
    out.print(f"[bold]{sc.id}[/bold] v{sc.version}: {sc.title}\n{sc.paper} ({sc.figure})")
    t = Table(Column("setting", no_wrap=True), "default", "unit", "source", "meaning")
    for k, s in sc.settings.items():
        when = "; ".join(f"{m}={'|'.join(json.dumps(a) if isinstance(a, bool) else a for a in v)}"
                         for m, v in s.applies.items())
        only = f" [only with {when}]" if when and when not in s.doc else ""  # the doc may already say so
        t.add_row(k, json.dumps(s.default), s.unit, s.source, Text(s.doc + only))
    out.print(t)


#: exit codes of ``aan run`` (also in the README): 0 every robot ok, 2 bad input (nothing ran),
#: 3 some robot diverged, left its workspace or was held by the safety stage (its numbers are null),
#: unless --allow-diverged; 130 interrupted (no output folder written)
EXIT_OK, EXIT_USAGE, EXIT_FAILED_ROBOTS, EXIT_INTERRUPTED = 0, 2, 3, 130
#: with --record auto, a run of more trials than this keeps the time series of this many (first and
#: last included): memory does not grow with trials
RECORD_AUTO_MAX = 10


def _record_trials(choice: str, n_trials: int, own):
    """SimOptions.record_trials for a --record choice (``own``: the scenario's)."""
    if choice == "all":
        return "all"
    if choice == "none":
        return "none"
    if choice == "ends":
        return tuple(sorted({0, n_trials - 1}))
    # auto: the scenario's own choice for a few trials; otherwise evenly spaced ones, first and last
    if own != "all" or n_trials <= 2 * RECORD_AUTO_MAX:
        return own
    import numpy as np

    return tuple(sorted({int(round(x)) for x in np.linspace(0, n_trials - 1, RECORD_AUTO_MAX)}))


def _status_counts(results) -> dict:
    return {name: res.summary_counts() for name, (_, res, _) in results.items()}


def _failures(results) -> list[str]:
    """One line per failed robot: run, robot, status, trial and time of the stop."""
    lines = []
    for name, (_, res, _) in results.items():
        for b in range(res.batch_size):
            f = res.fault(b)
            if f is not None:
                when = f"trial {f['trial']}" + ("" if f["time"] is None else f", t = {f['time']:.4g} s")
                lines.append(f"{name}: robot {b}: {f['status'].upper().replace('_', ' ')} in {when}")
    return lines


@app.command()
def run(scenario_id: str = typer.Argument(..., help="scenario id, e.g. cao2021/3.1"),
        set_: List[str] = typer.Option([], "--set", help="override a setting: KEY=VALUE (JSON values)"),
        as_json: bool = typer.Option(False, "--json", help="print one JSON object on stdout"),
        out_dir: Optional[Path] = typer.Option(None, "--out", help="write tables (Parquet), figures, report.md, "
                                               "metrics.json and manifest.json into this (new or earlier --out) "
                                               "folder"),
        record: str = typer.Option("auto", "--record", help="which trials' time series to keep: auto (all of a "
                                   f"few trials, else {RECORD_AUTO_MAX} spread over the run), all, ends, none"),
        allow_diverged: bool = typer.Option(False, "--allow-diverged", help="exit 0 even when a robot diverged, "
                                            "left its workspace or was held (its metrics are null either way)")):
    """Run one scenario and print its per-trial metrics.

    Exit codes: 0 ok; 2 bad input (nothing ran); 3 a robot diverged, left its workspace or was held by the
    safety stage (its metrics are null / DIVERGED), unless --allow-diverged; 130 interrupted.
    """
    import dataclasses

    from .outputs import OutputDir, check_out_dir

    sc = _scenario(scenario_id)
    try:
        if record not in ("auto", "all", "ends", "none"):
            raise ConfigError(f"--record must be one of auto, all, ends, none; got {record[:40]!r}")
        if out_dir is not None:
            check_out_dir(out_dir)
        settings = sc.resolve(_parse_sets(set_))
        runs = sc.build_runs(settings)
        for r in runs:
            r.options = dataclasses.replace(
                r.options, record_trials=_record_trials(record, r.options.trials, r.options.record_trials))
    except ConfigError as exc:
        _error(exc)
        raise typer.Exit(EXIT_USAGE) from None
    results = {}
    show_progress = not as_json and sys.stderr.isatty()
    try:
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
    except KeyboardInterrupt:
        err.print(f"interrupted: nothing was written{'' if out_dir is None else f' to {out_dir}'}")
        raise typer.Exit(EXIT_INTERRUPTED) from None
    primary = results[sc.primary][2] if sc.primary in results else next(iter(results.values()))[2]
    status = _status_counts(results)
    failed = _failures(results)
    from .provenance import provenance

    payload = {"scenario": sc.id, "version": sc.version, "settings": settings, "trials": primary,
               "runs": {name: {"label": r.label, "status": status[name], "trials": m}
                        for name, (r, _, m) in results.items()},
               "ok": not failed, "failures": failed,
               "provenance": provenance(sc, settings)}
    extra = sc.summary(results) or {}
    clash = sorted(set(extra) & set(payload))
    if clash:  # a scenario bug, not a user error
        raise RuntimeError(f"{sc.id}: run_summary may not replace the keys {clash}")
    payload |= extra
    if out_dir is not None:
        with OutputDir(out_dir, provenance=payload["provenance"], kind="run") as d:
            for name, (r, res, _) in results.items():
                res.to_parquet(d / f"{name}_trials.parquet")
            from .report.render import write_run_report

            write_run_report(sc, results, d)
            (d / "metrics.json").write_text(json.dumps(payload, indent=1, allow_nan=False) + "\n")
    if as_json:
        sys.stdout.write(json.dumps(payload, allow_nan=False) + "\n")
    else:
        _print_text(sc, results, extra)
        if out_dir is not None:
            err.print(f"wrote {out_dir}/")
    if failed:
        for line in failed[:20]:
            err.print(f"[red]{line}[/red]")
        if len(failed) > 20:
            err.print(f"[red]... and {len(failed) - 20} more[/red]")
        err.print(f"[red]{len(failed)} robot(s) failed: their metrics are null (not results)[/red]"
                  + ("" if allow_diverged else f"; exit code {EXIT_FAILED_ROBOTS} (--allow-diverged to exit 0)"))
        if not allow_diverged:
            raise typer.Exit(EXIT_FAILED_ROBOTS)


def _error(exc) -> None:
    """A one-line error on stderr, without rich markup in the user's text."""
    err.print("[red]error:[/red] ", end="")
    err.print(str(exc), markup=False, highlight=False)


def _print_text(sc, results, extra) -> None:
    for name, (r, res, metrics) in results.items():
        if metrics and "error_end" not in metrics[0]:
            out.print(_generic_table(metrics, f"{sc.id} — {r.label}"))
        else:
            t = Table("trial", "s(T) [rad]", "mean s [rad]", "mean K [N m/rad]", "mean τ_i [N m]", "w",
                      title=f"{sc.id} — {r.label}")
            for m in metrics:
                if m.get("status", "ok") != "ok":
                    t.add_row(str(m["trial"]), _status_cell(m), "–", "–", "–", "–")
                    continue
                K = m.get("stiffness_mean")
                t.add_row(str(m["trial"]), _v(m["error_end"]), _v(m["error_mean"]),
                          "–" if K is None else "[" + "; ".join(_v(row, 3)[1:-1] for row in K) + "]",
                          _v(m["interaction_mean"]), "–" if m["w"] is None else f"{m['w']:.4f}")
            out.print(t)
        events = res.counters.sum(axis=(0, 1))
        if events.any():
            err.print(f"[yellow]safety stage:[/yellow] {dict(zip(res.counter_names, events.tolist()))}")
    for key, rows in extra.items():
        if isinstance(rows, list) and rows and all(isinstance(row, dict) for row in rows):
            out.print(_generic_table(rows, f"{sc.id} — {key}"))


def _status_cell(m: dict) -> str:
    """DIVERGED (or the other failure) with where the robot stopped."""
    st = m["stopped"] or {}
    if m["status"] == "after_fault":
        return f"– (after {st.get('status', 'fault').upper()} in trial {st.get('trial')})"
    when = "" if st.get("time") is None else f" at t = {st['time']:.4g} s"
    return f"{m['status'].upper().replace('_', ' ')}{when}"


def _v(v, nd=4):
    return "[" + ", ".join(f"{x:.{nd}f}" for x in v) + "]"


def _cell(v) -> str:
    if v is None:
        return "–"
    if isinstance(v, bool) or isinstance(v, (int, str)):
        return str(v)
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_cell(x) for x in v) + "]"
    return str(v)


def _generic_table(rows: list[dict], title: str) -> Table:
    """One column per key of the rows (the metrics of a scenario without a table of its own); columns that are
    zero or false throughout (event counters, flags) are left out: --json has them all. A failed row shows
    its status (DIVERGED, ...) and where it stopped instead of numbers; ``status`` shows only if one failed."""
    failed = any(r.get("status", "ok") != "ok" for r in rows)
    keys = [k for k in rows[0] if k != "stopped" and (k != "status" or failed)
            and any(not (isinstance(r.get(k), (bool, int)) and not r.get(k)) for r in rows)]
    t = Table(*(Column(k.replace("_", " "), overflow="fold") for k in keys), title=title)
    for row in rows:
        bad = row.get("status", "ok") != "ok"
        t.add_row(*(_status_cell(row) if (bad and k == "status") else _cell(row.get(k, "–")) for k in keys))
    return t


@app.command()
def reproduce(out_dir: Path = typer.Option(Path("results"), "--out", help="output folder (new, or an earlier "
                                           "aan output: replaced only when the new run is complete)"),
              scenario: List[str] = typer.Option([], "--scenario", help="only these scenario ids")):
    """Run every scenario: figures, per-trial tables and report.md (ours vs the paper).

    Exit codes: 0 done; 2 bad input (nothing ran); 130 interrupted (the --out folder left as it was).
    """
    from .outputs import check_out_dir
    from .report.reproduce import Progress, reproduce as _reproduce, select

    try:
        check_out_dir(out_dir)
        scenarios = select(scenario or None)
    except ConfigError as exc:
        _error(exc)
        raise typer.Exit(EXIT_USAGE) from None
    ids = [sc.id for sc in scenarios]
    t0 = time.perf_counter()
    err.print(f"reproducing {len(ids)} scenario(s) into {out_dir}/ (the first run of each kernel combination "
              "compiles, ~10 s)", markup=False, highlight=False)

    class Lines(Progress):
        """Not a terminal: one line per finished scenario."""

        def scenario_done(self, sc, seconds):
            k = ids.index(sc.id) + 1
            err.print(f"[{k}/{len(ids)}] {sc.id}: {seconds:.1f} s", markup=False, highlight=False)

    try:
        if err.is_terminal:
            from rich.progress import BarColumn, MofNCompleteColumn, Progress as Bar, TextColumn, TimeElapsedColumn

            class Live(Progress):
                """A terminal: a bar over the scenarios and one over the current run's trials."""

                def __init__(self, bar):
                    self.bar = bar
                    self.all = bar.add_task("scenarios", total=len(ids))
                    self.cur = bar.add_task("", total=1, visible=False)

                def scenario_started(self, sc, index, total):
                    self.bar.update(self.all, description=f"scenario {sc.id}")

                def run_started(self, sc, variant, run):
                    self.bar.reset(self.cur, total=run.options.trials, visible=True,
                                   description=f"  {variant} / {run.name} (trials)")

                def trial_done(self, done, total):
                    self.bar.update(self.cur, completed=done, total=total)

                def step(self, sc, text):
                    self.bar.update(self.cur, description=f"  {text}")

                def scenario_done(self, sc, seconds):
                    self.bar.advance(self.all)
                    self.bar.console.print(f"{sc.id}: {seconds:.1f} s", markup=False, highlight=False)

            with Bar(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                     console=err, transient=True) as bar:
                path = _reproduce(out_dir, scenario_ids=ids, progress=Live(bar))
        else:
            path = _reproduce(out_dir, scenario_ids=ids, progress=Lines())
    except ConfigError as exc:
        _error(exc)
        raise typer.Exit(EXIT_USAGE) from None
    except KeyboardInterrupt:
        err.print(f"interrupted: {out_dir} was left as it was (nothing of this run was kept)",
                  markup=False, highlight=False)
        raise typer.Exit(EXIT_INTERRUPTED) from None
    err.print(f"wrote {path} in {time.perf_counter() - t0:.1f} s", markup=False, highlight=False)


@app.command()
def compare(methods: str = typer.Option("cao,mAAN,han,xu,admittance,impedance,zero,full", "--methods",
                                        help="comma-separated methods (cao, cao-gm, mAAN, han, xu, admittance, "
                                        "impedance, zero, full)"),
            robot: str = typer.Option("arm2", "--robot", help="arm2 | sea | hipknee"),
            task: str = typer.Option("reaching", "--task", help="setpoint | reaching | gait (each on the robots it fits)"),
            cohort: int = typer.Option(50, "--cohort", help="training patients (tuning)"),
            test_cohort: int = typer.Option(50, "--test-cohort", help="held-out test patients (evaluation)"),
            seed: int = typer.Option(0, "--seed", help="cohort and tuning seed"),
            budget: int = typer.Option(64, "--budget", help="settings evaluated per method when tuning"),
            tuning: str = typer.Option("sobol", "--tuning", help="sobol | de (differential evolution)"),
            trials: int = typer.Option(8, "--trials", help="trials per patient"),
            dt: float = typer.Option(1e-3, "--dt", help="integration step [s]"),
            objective: Optional[str] = typer.Option(None, "--objective", help="weights of the AAN cost, e.g. "
                                                    "lam=0.2,kappa=1,torque_ref=10"),
            sessions: Optional[int] = typer.Option(None, "--sessions", help="trials per session (fatigue resets, "
                                                   "ability recovers at each new one); default one session"),
            schedule: str = typer.Option("positive", "--schedule", help="the patients' intention levels by trial, "
                                         "e.g. positive,positive,passive,active (the last holds)"),
            patients: str = typer.Option("cohort", "--patients", help="cohort | muscle: muscle patients emitting "
                                         "EMG (hipknee, gait; Xu then estimates tau_h from their EMG)"),
            out_dir: Path = typer.Option(..., "--out", help="output folder: results.parquet, report.md, figures, "
                                         "compare.json, manifest.json"),
            as_json: bool = typer.Option(False, "--json", help="print one JSON object on stdout")):
    """Compare AAN methods on one robot and task with virtual patient cohorts, each tuned the same way.

    Every method is tuned on the training cohort with the same budget and objective, then evaluated with the
    as-published values on a held-out cohort. Exit codes: 0 ok; 2 bad input (nothing ran); 130 interrupted.
    """
    from .outputs import OutputDir, check_out_dir

    try:
        from .compare.harness import CompareSpec, Comparison, Objective

        spec = CompareSpec(methods=tuple(m.strip() for m in methods.split(",") if m.strip()), robot=robot,
                           task=task, n_train=cohort, n_test=test_cohort, seed=seed, budget=budget, tuning=tuning,
                           trials=trials, dt=dt, objective=Objective.parse(objective), trials_per_session=sessions,
                           schedule=tuple(x.strip() for x in schedule.split(",") if x.strip()),
                           patients=patients)
        check_out_dir(out_dir)
        comp = Comparison(spec)
    except ConfigError as exc:
        _error(exc)
        raise typer.Exit(EXIT_USAGE) from None
    say = (lambda msg: None) if as_json else (lambda msg: err.print(msg))
    say(f"aan compare: {len(spec.methods)} methods on {robot}/{task}, {cohort} training + {test_cohort} test "
        f"patients, budget {budget} (the first batch of each method compiles its loop)")
    try:
        res = comp.run(progress=say)
        from .compare.report import write
        from .provenance import provenance

        with OutputDir(out_dir, provenance=provenance(compare=spec.to_json()), kind="compare") as d:
            write(res, d)
    except KeyboardInterrupt:
        err.print(f"interrupted: nothing was written to {out_dir}")
        raise typer.Exit(EXIT_INTERRUPTED) from None
    except ConfigError as exc:
        _error(exc)
        raise typer.Exit(EXIT_USAGE) from None
    if as_json:
        from .compare.report import _clean

        sys.stdout.write(json.dumps(_clean(res.to_json()), allow_nan=False) + "\n")
    else:
        say(f"wrote {out_dir}/ (report.md, results.parquet) in {res.seconds:.0f} s")


@app.command()
def bench(as_json: bool = typer.Option(False, "--json", help="print one JSON object"),
          batch: int = typer.Option(1000, help="batch size for the batched measurement (1 to 10000 robots)"),
          only: str = typer.Option("cao,han,xu,startup", help="the parts to run, comma-separated: cao (with "
                                   "solve_ivp), han, xu, startup")):
    """Measure steps/s of the compiled loops against solve_ivp, and process start-up, in this process."""
    from .bench import check_batch, check_parts, run_benchmarks

    try:
        check_batch(batch)
        parts = check_parts(only)
    except ConfigError as exc:
        _error(f"--{exc}")
        raise typer.Exit(2) from None
    from .bench import ESTIMATE, PARTS

    names = {"cao": "the Cao loop and solve_ivp", "han": "the Han loop", "xu": "the Xu loop",
             "startup": "process start-up"}
    what = ", ".join(names[p] for p in parts)
    took = f"takes {ESTIMATE}" if parts == PARTS else f"a part of the whole bench, which takes {ESTIMATE}"
    err.print(f"benchmarking {what} in this process, batch {batch} (compiles first; {took}) ...")
    res = run_benchmarks(batch=batch, progress=lambda stage, s: err.print(f"  {stage} done in {s:.0f} s"),
                         **{p: p in parts for p in PARTS})
    if as_json:
        keys = [k for k in ("single_steps_per_s", "batch_steps_per_s", "batch_size", "speedup_vs_solve_ivp")
                if k in res]
        sys.stdout.write(json.dumps({k: res[k] for k in keys} | {k: v for k, v in res.items() if k not in keys})
                         + "\n")
        return
    m, prov = res.get("machine"), res.get("provenance")
    caption = None if m is None else (f"on {m['cpu_model']} ({m['cpu']}, {m['vector_bits']}-bit vectors, "
                                      f"{m['cores']} cores)" + (f"; aan {prov['aan']['version']}" if prov else ""))
    t = Table("measure", "value")
    for k, v in res.items():
        if k not in ("machine", "provenance"):
            t.add_row(k, f"{v:.4g}" if isinstance(v, float) else str(v))
    out.print(t)
    if caption:
        out.print(caption)


from .rt.cli import rt_app  # noqa: E402  (typer only; the runtime loads on use)
from .sweep.cli import sweep_app  # noqa: E402  (typer only; dask loads on use)

app.add_typer(rt_app, name="rt")
app.add_typer(sweep_app, name="sweep")


def main():  # pragma: no cover
    app()


if __name__ == "__main__":  # pragma: no cover
    main()
