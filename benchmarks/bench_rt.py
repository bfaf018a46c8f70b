"""Real-time timing of the runtime: a run at 1 kHz against a simulated device process on loopback, per law.

    .venv/bin/python benchmarks/bench_rt.py [--duration 60] [--scenarios cao2021/3.1,xu2023/subject1]

For each scenario: one trial of ``--duration`` s (Xu: gait cycles of at most 20 s) in ``mode="realtime"``,
no faults, the controller behind the supervisor with SCHED_FIFO and mlockall when granted (root here), the
device in its own process (also SCHED_FIFO when granted). Prints one JSON object: per scenario the compute
latency (wake → command sent: sample read, supervisor, law, write) and the wake-up jitter (wake − deadline),
p50 / p99 / p99.9 / max [µs], the overruns (a cycle that ended after the next deadline), the cycles, what the
OS granted, and how the run ended. Run it on a quiet machine: the figures are this machine's, not the law's.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np


def _sets(scenario: str, duration: float) -> dict:
    """One trial of ``duration`` s (Xu: gait cycles of at most 20 s, the setting's bound)."""
    from aan.rt.demo import _duration_sets

    if scenario.startswith("xu2023/"):
        cycles = max(1, int(-(-duration // 20.0)))
        return {"participation": "[0.5]", "cycles": cycles, "period": duration / cycles}
    return _duration_sets(scenario, duration, None)


def bench(scenario: str, duration: float) -> dict:
    from aan.rt.demo import realtime
    from aan.rt.setup import limits_for_run, scenario_run

    sets = _sets(scenario, duration)
    run = scenario_run(scenario, sets)
    t0 = time.perf_counter()
    rr = realtime(scenario, sets, limits=limits_for_run(run))["result"]
    seq = rr.log.column("seq")
    age = rr.log.column("sample_age_us")
    gaps = np.diff(seq[np.isfinite(seq)])
    wall = time.perf_counter() - t0
    law = rr.log.column("law_called") > 0
    return {"scenario": scenario, "duration_s": duration, "wall_s": wall, "cycles": rr.timing["cycles"],
            "law_calls": int(law.sum()), "latency_us": rr.timing["latency"], "jitter_us": rr.timing["jitter"],
            "overruns": rr.timing["overruns"], "granted": rr.granted, "state": rr.state,
            "new_samples_per_cycle": {str(int(k)): int(v) for k, v in zip(*np.unique(gaps, return_counts=True))},
            "sample_age_us": dict(zip(("p50", "p99", "p999", "max"),
                                      np.nanpercentile(age, [50, 99, 99.9, 100]).round(1).tolist())),
            "trial": rr.trials[0], "events": [e.as_dict() for e in rr.events],
            "commands_over_limit": rr.commands_over_limit(rr.limits["torque_max"], [
                1e300 if v is None else v for v in rr.limits["torque_rate_max"]], 1e-3)}


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--scenarios", default="cao2021/3.1,xu2023/subject1")
    args = ap.parse_args()
    out = {"benchmark": "rt", "runs": [bench(s, args.duration) for s in args.scenarios.split(",")]}
    print(json.dumps(out, indent=1, default=str))
