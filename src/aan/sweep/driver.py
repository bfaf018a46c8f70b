"""The driver: plan checked, folder checked, loops warmed, shards fanned out over dask.distributed, files
written as they come back, the manifest kept up to date.

The driver is the only writer of the sweep folder. Workers return each shard's Parquet bytes; the driver
writes them into ``shards/.ID.parquet.tmp-PID`` and renames that into ``shards/ID.parquet``, so a shard file
exists only when complete. A rerun of the same command skips every shard whose file exists.
"""

from __future__ import annotations

import logging
import os
import time
import traceback
from pathlib import Path
from typing import Callable

from .._validate import ConfigError, MissingExtra
from .plan import MANIFEST, SHARDS, Plan, check_sweep_dir, manifest_of, write_json_atomic

#: what to tell a user without dask.distributed
INSTALL_HINT = "install the sweep extra: pip install 'aan[sweep]'"
#: attempts per shard: the first and one retry
ATTEMPTS = 2


def require_distributed():
    """Import ``dask.distributed`` or raise :class:`MissingExtra` with the install hint."""
    try:
        import distributed  # noqa: F401
        from distributed import Client, LocalCluster  # noqa: F401
    except ImportError as exc:
        raise MissingExtra(f"aan sweep needs dask.distributed ({exc.__class__.__name__}: {exc}); "
                           f"{INSTALL_HINT}") from None
    return distributed


def payload_of(plan: Plan, shard, *, sweep_provenance: dict) -> dict:
    """The plain values a worker needs for ``shard``, with the provenance its file carries."""
    prov = plan.target.provenance(shard.settings, sweep_id=plan.sweep_id, sweep=plan.command, code=plan.code,
                                  point=shard.point, values=plan.points[shard.point]["values"], seed=shard.seed,
                                  shard={"index": shard.index, "id": shard.id, "start": shard.start,
                                         "stop": shard.stop})
    return {"target": plan.target.id, "index": shard.index, "id": shard.id, "point": shard.point,
            "values": plan.points[shard.point]["values"], "seed": shard.seed, "start": shard.start,
            "stop": shard.stop, "settings": shard.settings, "provenance": prov}


def write_shard(out: Path, shard, data: bytes) -> None:
    final = out / shard.file
    tmp = final.with_name(f".{final.name}.tmp-{os.getpid()}")
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, final)


def _error_text(fut) -> str:
    exc = fut.exception()
    text = f"{type(exc).__name__}: {exc}"
    try:
        tb = "".join(traceback.format_tb(fut.traceback()))
        last = [ln for ln in tb.strip().splitlines() if ln.strip().startswith("File")][-1:]
        if last:
            text += f" (at {last[0].strip()})"
    except Exception:  # noqa: BLE001  (a traceback that cannot be fetched is no reason to stop)
        pass
    return text


def _client(scheduler: str, workers: int | None):
    from distributed import Client, LocalCluster

    if scheduler == "local":
        n = workers or os.cpu_count() or 1
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None,
                               silence_logs=logging.ERROR)
        return Client(cluster), cluster
    try:
        client = Client(scheduler, timeout="30s")
    except (OSError, TimeoutError) as exc:
        raise ConfigError(f"--scheduler {scheduler!r}: cannot connect ({exc})") from None
    client.wait_for_workers(1, timeout=300)
    return client, None


def warm_up(client, plan: Plan, log: Callable[[str], None]) -> None:
    """Load the compiled loops once per host before fanning out: one worker of one host at a time compiles (or
    loads) every grid point's loop into the host's cache; the other workers then only read that cache, so no
    two processes compile into one cache folder at once."""
    from .worker import warm

    by_host: dict[str, str] = {}
    for addr, info in sorted(client.scheduler_info(n_workers=-1)["workers"].items()):
        by_host.setdefault(info.get("host", addr), addr)
    settings = []
    seen = set()
    for s in plan.shards:
        if s.point not in seen:
            seen.add(s.point)
            settings.append(s.settings)
    for host, addr in by_host.items():
        t0 = time.perf_counter()
        client.submit(warm, plan.target.id, settings, workers=[addr], pure=False).result()
        log(f"loops ready on {host} ({time.perf_counter() - t0:.1f} s)")


def run_sweep(plan: Plan, out: Path, *, workers: int | None = None, scheduler: str = "local",
              progress: Callable[[int, int, int], None] | None = None,
              log: Callable[[str], None] = lambda s: None, client=None) -> dict:
    """Run (or resume) the sweep of ``plan`` into the folder ``out``.

    ``progress(done, total, failed)`` is called as shards finish; ``log`` gets one-line notes. ``client``: an
    existing ``distributed.Client`` to use (else one is made: a ``LocalCluster`` of ``workers`` processes of
    one thread, or a connection to ``scheduler``). Returns a summary dict; failed shards are listed in it and
    in the manifest (after :data:`ATTEMPTS` attempts), never raised.
    """
    require_distributed()
    t_start = time.perf_counter()
    out = Path(out).expanduser()
    check_sweep_dir(out, plan)
    (out / SHARDS).mkdir(parents=True, exist_ok=True)
    sweep_prov = plan.target.provenance(None, sweep_id=plan.sweep_id, sweep=plan.command, code=plan.code)
    status: dict[str, dict] = {}
    for s in plan.shards:
        if (out / s.file).is_file():
            status[s.id] = {"status": "done", "attempts": 0}
    skipped = len(status)
    todo = [s for s in plan.shards if s.id not in status]
    total = len(plan.shards)
    write_json_atomic(out / MANIFEST, manifest_of(plan, status, sweep_prov, complete=not todo))
    failed: list[dict] = []
    ran = 0

    def counts():
        return sum(1 for v in status.values() if v["status"] == "done"), len(failed)

    if progress:
        progress(skipped, total, 0)
    if todo:
        log(f"{len(todo)} of {total} shards to run ({skipped} already done)")
        own = client is None
        cluster = None
        if own:
            client, cluster = _client(scheduler, workers)
        last_write = time.monotonic()
        try:
            warm_up(client, plan, log)
            from distributed import as_completed

            from .worker import run_shard

            meta = {}
            futures = []
            for s in todo:
                f = client.submit(run_shard, payload_of(plan, s, sweep_provenance=sweep_prov), 1, pure=False,
                                  key=f"aan-shard-{s.id}-1")
                meta[f.key] = (s, 1, [])
                futures.append(f)
            ac = as_completed(futures)
            for fut in ac:
                s, attempt, errors = meta.pop(fut.key)
                if fut.status == "finished":
                    write_shard(out, s, fut.result())
                    status[s.id] = {"status": "done", "attempts": attempt,
                                    **({"errors": errors} if errors else {})}
                    ran += 1
                else:
                    errors = errors + [_error_text(fut)]
                    if attempt < ATTEMPTS:
                        log(f"shard {s.index} failed ({errors[-1][:200]}); retrying")
                        g = client.submit(run_shard, payload_of(plan, s, sweep_provenance=sweep_prov), attempt + 1,
                                          pure=False, key=f"aan-shard-{s.id}-{attempt + 1}")
                        meta[g.key] = (s, attempt + 1, errors)
                        ac.add(g)
                    else:
                        status[s.id] = {"status": "failed", "attempts": attempt, "error": errors[-1],
                                        "errors": errors}
                        failed.append({"index": s.index, "id": s.id, "point": s.point, "seed": s.seed,
                                       "start": s.start, "stop": s.stop, "error": errors[-1]})
                        log(f"shard {s.index} failed after {attempt} attempts: {errors[-1][:300]}")
                fut.release()
                done, nf = counts()
                if progress:
                    progress(done, total, nf)
                if time.monotonic() - last_write > 1.0 or failed and status[s.id]["status"] == "failed":
                    write_json_atomic(out / MANIFEST, manifest_of(plan, status, sweep_prov, complete=False))
                    last_write = time.monotonic()
        finally:
            done, nf = counts()
            write_json_atomic(out / MANIFEST, manifest_of(plan, status, sweep_prov, complete=done == total))
            if own:
                client.close()
                if cluster is not None:
                    cluster.close()
    done, nf = counts()
    return {"out": str(out), "sweep_id": plan.sweep_id, "target": plan.target.id, "shards": total,
            "done": done, "skipped": skipped, "ran": ran, "failed": failed, "complete": done == total,
            "seconds": time.perf_counter() - t_start}
