"""``aan rt device | run | demo``: the real-time runtime from the command line (``docs/rt.md``)."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import List, Optional

import typer

from .._validate import ConfigError

rt_app = typer.Typer(add_completion=False, no_args_is_help=True,
                     help="Run a controller on a wall-clock loop against a device, behind a latched safety supervisor.")

EXIT_USAGE = 2
EXIT_STOPPED = 3
EXIT_INTERRUPTED = 130


def _err():
    from ..cli import _error, err

    return _error, err


def _sets(items: list[str]) -> dict:
    from ..cli import _parse_sets

    return _parse_sets(items)


@rt_app.command("device")
def device_cmd(scenario: str = typer.Option("cao2021/3.1", "--scenario", help="simulate this scenario's robot with "
                                            "its patient and task"),
               set_: List[str] = typer.Option([], "--set", help="override a scenario setting: KEY=VALUE"),
               robot: Optional[str] = typer.Option(None, "--robot", help="instead of a scenario: arm2 | sea | "
                                                   "hipknee, with --patient"),
               patient: str = typer.Option("none", "--patient", help="with --robot: none | constant:T1,T2 [N m]"),
               dt: float = typer.Option(1e-3, "--dt", help="with --robot: integration step [s]"),
               port: int = typer.Option(5555, "--port", help="UDP port to listen on (0: any free port, printed)"),
               host: str = typer.Option("127.0.0.1", "--host", help="address to bind"),
               mode: str = typer.Option("realtime", "--mode", help="realtime (own clock, heartbeat watchdog) | "
                                        "lockstep (one period per command)"),
               period: Optional[float] = typer.Option(None, "--period", help="control period [s] (default the "
                                                      "scenario's dt)"),
               safe_reaction: str = typer.Option("zero", "--safe-reaction", help="zero | damping: the device's own "
                                                 "reaction when its watchdog trips"),
               damping: float = typer.Option(2.0, "--damping", help="B of the damping reaction [N m s/rad]"),
               heartbeat_timeout: float = typer.Option(0.02, "--heartbeat-timeout", help="watchdog time X [s]"),
               fault: List[str] = typer.Option([], "--fault", help="a sensor fault, e.g. nan-sensor@2s, "
                                               "stuck-sensor@1s, spike-sensor=0.5@2s"),
               idle_timeout: float = typer.Option(600.0, "--idle-timeout", help="exit after this long without a "
                                                  "packet [s]")):
    """Serve a simulated device (the scenario's robot and patient, the simulator's kernels) over UDP."""
    from .process import device_main

    _error, err = _err()
    if mode not in ("realtime", "lockstep"):
        _error(f"--mode must be realtime or lockstep, got {mode!r}")
        raise typer.Exit(EXIT_USAGE)
    spec = {"scenario": scenario, "sets": _sets(set_), "robot": robot, "patient": patient, "dt": dt,
            "port": port, "host": host, "mode": mode, "period": period,
            "safe_reaction": safe_reaction, "damping": damping, "heartbeat_timeout": heartbeat_timeout,
            "sensor_faults": list(fault), "idle_timeout": idle_timeout}

    class _Conn:  # device_main reports its port through this
        def send(self, msg):
            if "error" in msg:
                _error(msg["error"])
                raise typer.Exit(EXIT_USAGE)
            err.print(f"aan rt device: {msg['info']['robot']} from {robot and f'--robot {robot}' or scenario} ({mode}), listening on "
                      f"udp://{host}:{msg['port']} (Ctrl-C to stop)")

        def close(self):
            pass

    try:
        stats = device_main(spec, _Conn())
    except KeyboardInterrupt:
        err.print("device stopped")
        raise typer.Exit(EXIT_INTERRUPTED) from None
    err.print(f"device stopped: {stats}")


@rt_app.command("run")
def run_cmd(scenario: str = typer.Argument(..., help="scenario whose controller drives the device, e.g. cao2021/3.1"),
            device: str = typer.Option(..., "--device", help="the device, e.g. udp://127.0.0.1:5555"),
            out_dir: Path = typer.Option(..., "--out", help="output folder: cycles.parquet, rt.json, manifest.json"),
            set_: List[str] = typer.Option([], "--set", help="override a scenario setting: KEY=VALUE"),
            mode: str = typer.Option("realtime", "--mode", help="realtime | lockstep (the device must match)"),
            period: Optional[float] = typer.Option(None, "--period", help="control period [s] (default the "
                                                   "scenario's dt)"),
            limits: Optional[Path] = typer.Option(None, "--limits", help="limits file (TOML or JSON, docs/rt.md); "
                                                  "default: simulation bounds from the scenario"),
            trials: Optional[int] = typer.Option(None, "--trials", help="trials to run (default the scenario's)"),
            fault: List[str] = typer.Option([], "--fault", help="a controller-side fault: stall-controller=50ms@2s, "
                                            "heartbeat-loss@2s"),
            as_json: bool = typer.Option(False, "--json", help="print one JSON object")):
    """Drive a device with a scenario's controller at a fixed period behind the supervisor.

    Exit codes: 0 every trial ran; 2 bad input (nothing ran); 3 the supervisor stopped the run (its log is still
    written, marked as stopped); 130 interrupted.
    """
    from ..outputs import OutputDir, check_out_dir
    from .faults import split_faults
    from .limits import RtLimits
    from .runner import ProcessFault, Runner, RunnerOptions
    from .setup import controller_for_run, limits_for_run, one_robot, period_of, scenario_run
    from .supervisor import Supervisor
    from .udp import UdpDevice

    _error, err = _err()
    try:
        check_out_dir(out_dir)
        if mode not in ("realtime", "lockstep"):
            raise ConfigError(f"--mode must be realtime or lockstep, got {mode!r}")
        run = scenario_run(scenario, _sets(set_))
        p = period_of(run, period)
        lim = RtLimits.from_file(limits) if limits is not None else limits_for_run(run)
        plan = split_faults(list(fault))
        if plan.sensor or plan.needs_proxy or any(f.kind == "kill-device" for f in plan.process):
            raise ConfigError("aan rt run injects controller-side faults only (stall-controller, heartbeat-loss); "
                              "sensor faults belong to the device (aan rt device --fault), link faults to aan rt demo")
        q0, qd0 = one_robot(run)
        n_trials = run.options.trials if trials is None else trials
        ctl = controller_for_run(run, p)
        sup = Supervisor(lim, run.robot.n_dof, p)
        dev = UdpDevice(device, timeout=5.0)
        info = dev.info()
        if info.robot != type(run.robot).__name__:
            raise ConfigError(f"the device at {device} is a {info.robot}; {scenario}'s controller is for a "
                              f"{type(run.robot).__name__}")
        faults = [ProcessFault.from_spec(f) for f in plan.process]
        runner = Runner(dev, ctl, sup, RunnerOptions(period=p, mode=mode), trials=n_trials, q0=q0, qd0=qd0,
                        reset=run.options.reset, faults=faults,
                        progress=None if as_json else (lambda i, n: err.print(f"  trial {i}/{n} done")))
    except ConfigError as exc:
        _error(exc)
        raise typer.Exit(EXIT_USAGE) from None
    if not as_json:
        err.print(f"aan rt run: {scenario} on {info.robot} at {device}, {n_trials} trial(s) of "
                  f"{run.options.trial_period:g} s, period {1e3 * p:g} ms ({mode})")
    try:
        rr = runner.run()
    except KeyboardInterrupt:
        err.print(f"interrupted: nothing was written to {out_dir}; the device's watchdog takes over")
        raise typer.Exit(EXIT_INTERRUPTED) from None
    finally:
        dev.close()
    payload = _payload(rr, lim, scenario, run)
    from ..provenance import provenance

    prov = provenance(rt={"scenario": scenario, "settings": _sets(set_), "device": device, "mode": mode,
                          "period": p, "limits": lim.as_dict()})
    rr.meta["provenance"] = prov
    with OutputDir(out_dir, provenance=prov, kind="rt") as d:
        rr.to_parquet(d / "cycles.parquet")
        (d / "rt.json").write_text(json.dumps(payload, indent=1, allow_nan=False, default=str) + "\n")
    if as_json:
        sys.stdout.write(json.dumps(payload, allow_nan=False, default=str) + "\n")
    else:
        _print(payload, err)
        err.print(f"wrote {out_dir}/")
    if rr.state != "RUNNING":
        err.print(f"[red]the supervisor stopped the run ({rr.state}): {rr.events[-1].cause}[/red]")
        raise typer.Exit(EXIT_STOPPED)


def _payload(rr, lim, scenario, run) -> dict:
    return {"scenario": scenario, "deadline": rr.deadline_json(), "jitter": rr.timing["jitter"],
            "supervisor": {"state": rr.state, "events": [e.as_dict() for e in rr.events]},
            "trials": rr.trials, "counters": rr.counters, "granted": rr.granted,
            "commands_over_limit": rr.commands_over_limit(lim.torque_max, lim.torque_rate_max,
                                                          rr.timing["period_us"] * 1e-6),
            "ok": rr.state == "RUNNING" and all(t["status"] == "ok" for t in rr.trials)}


def _print(payload: dict, err) -> None:
    d = payload["deadline"]
    f = (lambda v: "-" if v is None else f"{v:.0f}")
    err.print(f"compute latency p50 {f(d['p50_us'])} µs, p99 {f(d['p99_us'])} µs, p99.9 {f(d['p999_us'])} µs, "
              f"max {f(d['max_us'])} µs; {d['overruns']} overrun(s)")
    j = payload.get("jitter") or {}
    if j.get("p50_us") is not None:
        err.print(f"wake-up jitter p50 {f(j['p50_us'])} µs, p99 {f(j['p99_us'])} µs, p99.9 {f(j['p999_us'])} µs, "
                  f"max {f(j['max_us'])} µs")
    for e in payload["supervisor"]["events"]:
        err.print(f"  {e['from']} → {e['to']}: {e['cause']}")
    err.print(f"commands over the limits: {payload['commands_over_limit']}")


@rt_app.command("demo")
def demo_cmd(scenario: str = typer.Option("cao2021/3.1", "--scenario", help="the scenario of both ends"),
             fault: List[str] = typer.Option([], "--fault", help="inject a fault (repeatable), e.g. nan-sensor@2s, "
                                             "loss=0.2@1s-3s, delay=5ms~2ms@1s, kill-device@3s, "
                                             "stall-controller=50ms@2s, heartbeat-loss@2s"),
             duration: float = typer.Option(5.0, "--duration", help="length of the real-time trial [s]"),
             period: Optional[float] = typer.Option(None, "--period", help="control period [s] (default dt)"),
             stop_reaction: Optional[str] = typer.Option(None, "--stop-reaction", help="zero | damping"),
             no_equivalence: bool = typer.Option(False, "--no-equivalence", help="skip the lockstep check"),
             seed: int = typer.Option(0, "--seed", help="seed of the link faults"),
             out_dir: Optional[Path] = typer.Option(None, "--out", help="also write cycles.parquet and demo.json"),
             as_json: bool = typer.Option(False, "--json", help="print one JSON object")):
    """Both ends on loopback: a lockstep equivalence check, then a real-time run with the given faults."""
    from ..outputs import OutputDir, check_out_dir
    from .demo import demo
    from .faults import parse_fault

    _error, err = _err()
    try:
        if out_dir is not None:
            check_out_dir(out_dir)
        for f in fault:
            parse_fault(f)
        if not duration > 0:
            raise ConfigError(f"--duration must be > 0 s, got {duration}")
    except ConfigError as exc:
        _error(exc)
        raise typer.Exit(EXIT_USAGE) from None
    say = (lambda m: None) if as_json else (lambda m: err.print(m))
    try:
        res = demo(scenario, faults=fault, duration=duration, period=period, seed=seed, stop_reaction=stop_reaction,
                   check_equivalence=not no_equivalence, progress=say)
    except ConfigError as exc:
        _error(exc)
        raise typer.Exit(EXIT_USAGE) from None
    except KeyboardInterrupt:
        err.print("interrupted")
        raise typer.Exit(EXIT_INTERRUPTED) from None
    results = res.pop("_results")
    if out_dir is not None:
        from ..provenance import provenance

        prov = provenance(rt_demo={"scenario": scenario, "faults": list(fault), "duration": duration,
                                   "period": period, "seed": seed})
        with OutputDir(out_dir, provenance=prov, kind="rt-demo") as d:
            results["realtime"].meta["provenance"] = prov
            results["realtime"].to_parquet(d / "cycles.parquet")
            (d / "demo.json").write_text(json.dumps(res, indent=1, allow_nan=False, default=str) + "\n")
    if as_json:
        sys.stdout.write(json.dumps(res, allow_nan=False, default=str) + "\n")
    else:
        if res["equivalence_max_dq"] is not None:
            err.print(f"equivalence: max |dq| = {res['equivalence_max_dq']:.3g} rad")
        _print(res, err)
        err.print(f"supervisor ends in {res['supervisor']['state']}")
