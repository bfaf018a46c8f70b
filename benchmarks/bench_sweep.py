"""Overhead of ``aan sweep`` on dask.distributed against the same work as direct in-process batched calls.

    .venv/bin/python benchmarks/bench_sweep.py [--patients 10000] [--shard-size 250] [--workers 2]

The work: a Cao cohort study (``compare:cao`` on the planar arm, set-point task, 4 trials × 10 s at 1 ms),
N seeded virtual patients cut into shards. *Direct*: every shard's batched ``simulate`` in this process, one
after the other, with numba's threads over the batch (as many as workers). *Sweep*: ``run_sweep`` on a
``LocalCluster`` of that many one-thread worker processes, from cluster start to the last file written
(warm-up, metrics, Parquet and manifest included). Both run on a warm loop cache (warmed first). Prints
both wall times and their ratio (target ≤ 1.10), and the sweep's time without the cluster's start.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time

if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--patients", type=int, default=10000)
    ap.add_argument("--shard-size", type=int, default=250)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--trials", type=int, default=4)
    ap.add_argument("--trial-period", type=float, default=10.0)
    args = ap.parse_args()

    import numba

    from aan.sim import Workspace
    from aan.sweep import make_plan, run_sweep
    from aan.sweep.worker import warm

    sets = {"trials": str(args.trials), "trial_period": str(args.trial_period)}
    plan = make_plan("compare:cao", sets=sets, cohort=args.patients, shard_size=args.shard_size)
    warm(plan.target.id, [plan.shards[0].settings])   # the loop cache, for both sides

    numba.set_num_threads(min(args.workers, numba.config.NUMBA_NUM_THREADS))
    ws = Workspace()
    t0 = time.perf_counter()
    for s in plan.shards:
        plan.target.simulate(s.settings, s.start, s.stop, workspace=ws)
    direct = time.perf_counter() - t0
    ws.release()

    from distributed import Client, LocalCluster

    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        cluster = LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True, dashboard_address=None)
        client = Client(cluster)
        t_cluster = time.perf_counter() - t0
        res = run_sweep(plan, os.path.join(d, "sweep"), client=client)
        sweep = time.perf_counter() - t0
        client.close()
        cluster.close()
    assert res["complete"], res["failed"]
    robot_steps = args.patients * args.trials * round(args.trial_period / 1e-3)
    out = {"patients": args.patients, "shards": len(plan.shards), "shard_size": args.shard_size,
           "workers": args.workers, "trials": args.trials, "trial_period_s": args.trial_period,
           "direct_s": direct, "sweep_s": sweep, "cluster_start_s": t_cluster, "sweep_without_start_s": sweep - t_cluster,
           "ratio": sweep / direct, "ratio_without_start": (sweep - t_cluster) / direct,
           "direct_robot_steps_per_s": robot_steps / direct}
    print(json.dumps(out, indent=1))
    print(f"{args.patients} patients x {args.trials} x {args.trial_period:g} s: direct {direct:.1f} s, sweep "
          f"{sweep:.1f} s (cluster start {t_cluster:.1f} s): ratio {sweep / direct:.3f} "
          f"({(sweep - t_cluster) / direct:.3f} without the start)")
