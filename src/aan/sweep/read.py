"""Reading a sweep folder: :func:`load` (a pyarrow table or dataset) and :func:`summarize` (median and IQR per
grid point, plots of each metric against each swept setting)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from .._validate import ConfigError
from .plan import MANIFEST, read_manifest
from .targets import BOOKKEEPING, SETTING_PREFIX


def _manifest(folder: Path) -> dict:
    folder = Path(folder).expanduser()
    m = read_manifest(folder)
    if m is None:
        raise ConfigError(f"{str(folder)!r} holds no sweep ({MANIFEST}); give the --out folder of aan sweep run")
    return m


def shard_files(folder: Path) -> list[Path]:
    """The complete shard files of a sweep, in the plan's order."""
    folder = Path(folder).expanduser()
    m = _manifest(folder)
    return [folder / s["file"] for s in m["shards"] if (folder / s["file"]).is_file()]


def load(folder, *, dataset: bool = False):
    """The rows of every complete shard of the sweep in ``folder``, in the plan's order.

    Returns a ``pyarrow.Table`` (schema metadata ``b"aan"``: the sweep's manifest provenance and command;
    each file keeps its own shard's) or, with ``dataset=True``, a ``pyarrow.dataset.Dataset`` over the files
    (for sweeps larger than memory). Shards not yet run (or failed) are simply absent: see the manifest.
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    from ..provenance import PARQUET_KEY

    folder = Path(folder).expanduser()
    m = _manifest(folder)
    files = shard_files(folder)
    if dataset:
        import pyarrow.dataset as ds

        schemas = [pq.read_schema(f) for f in files]
        schema = pa.unify_schemas(schemas, promote_options="permissive") if schemas else pa.schema([])
        return ds.dataset([str(f) for f in files], schema=schema, format="parquet")
    tables = [pq.read_table(f) for f in files]
    if not tables:
        return pa.table({})
    t = pa.concat_tables([x.replace_schema_metadata(None) for x in tables], promote_options="permissive")
    meta = {"sweep_id": m["sweep_id"], "command": m["command"], "code": m["code"], **m.get("provenance", {})}
    return t.replace_schema_metadata({PARQUET_KEY: json.dumps(meta, allow_nan=False).encode()})


def metric_columns(table) -> list[str]:
    """The float columns that are results (not bookkeeping, not settings)."""
    import pyarrow as pa

    return [f.name for f in table.schema if pa.types.is_floating(f.type) and f.name not in BOOKKEEPING
            and not f.name.startswith(SETTING_PREFIX)]


def _col(table, name):
    import pyarrow.compute as pc

    a = table.column(name)
    if a.type == "string" or str(a.type) == "string":
        return np.asarray(pc.fill_null(a, "").to_pylist(), dtype=object)
    if str(a.type).startswith(("int", "uint")):
        return np.asarray(pc.fill_null(a, -1).to_numpy(), dtype=np.int64)
    return a.to_numpy(zero_copy_only=False).astype(float)


def summary(folder) -> dict:
    """Per grid point (and run): for each metric the median, 25th and 75th percentile over patients of each
    patient's mean over its trials. A patient with any trial whose status is not ``ok`` has no mean (its
    numbers are null): it is left out and counted in ``failed_patients``; seeds of one point are pooled."""
    m = _manifest(folder)
    t = load(folder)
    swept = list(m["command"]["grid"])
    out = {"sweep_id": m["sweep_id"], "target": m["command"]["target"], "swept": swept,
           "counts": m.get("counts", {}), "metrics": [], "points": []}
    if t.num_rows == 0:
        return out
    metrics = metric_columns(t)
    out["metrics"] = metrics
    point = _col(t, "point")
    run = _col(t, "run")
    seed = _col(t, "seed") if "seed" in t.column_names else np.full(t.num_rows, -1)
    patient = _col(t, "patient")
    ok = _col(t, "status") == "ok"
    values = {k: _col(t, k) for k in metrics}
    points = {p["point"]: p["values"] for p in m["points"]}
    runs = sorted(set(run.tolist()))
    for p in sorted(set(point.tolist())):
        for r in runs:
            sel = (point == p) & (run == r)
            if not sel.any():
                continue
            keys = np.stack([seed[sel], patient[sel]], axis=1)
            uniq, inv = np.unique(keys, axis=0, return_inverse=True)
            inv = inv.reshape(-1)
            bad = np.zeros(len(uniq), bool)
            np.logical_or.at(bad, inv, ~ok[sel])
            rec = {"point": int(p), "run": r, "values": points.get(int(p), {}), "patients": int(len(uniq)),
                   "failed_patients": int(bad.sum()), "metrics": {}}
            for k in metrics:
                v = values[k][sel]
                sums = np.zeros(len(uniq))
                cnt = np.zeros(len(uniq))
                fin = np.isfinite(v)
                np.add.at(sums, inv[fin], v[fin])
                np.add.at(cnt, inv[fin], 1)
                use = ~bad & (cnt > 0)
                means = sums[use] / cnt[use]
                if means.size:
                    q25, med, q75 = np.percentile(means, [25, 50, 75])
                    rec["metrics"][k] = {"median": float(med), "q25": float(q25), "q75": float(q75),
                                         "iqr": float(q75 - q25), "n": int(means.size)}
                else:
                    rec["metrics"][k] = {"median": None, "q25": None, "q75": None, "iqr": None, "n": 0}
            out["points"].append(rec)
    return out


def _numeric(values) -> bool:
    return all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)


def plot_summary(s: dict, folder) -> list[str]:
    """One figure per swept setting (``summary_<setting>.png``), a panel per metric: the median with its IQR
    against the setting, one line per combination of the other swept settings and run."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder = Path(folder).expanduser()
    files = []
    metrics = s["metrics"]
    if not metrics or not s["points"]:
        return files
    for key in s["swept"]:
        xs_all = [p["values"][key] for p in s["points"]]
        numeric = _numeric(xs_all)
        cats = sorted({json.dumps(x) for x in xs_all})
        ncol = min(4, len(metrics))
        nrow = math.ceil(len(metrics) / ncol)
        fig, axes = plt.subplots(nrow, ncol, figsize=(4 * ncol, 3 * nrow), squeeze=False)
        groups: dict[str, list] = {}
        for p in s["points"]:
            other = {k: v for k, v in p["values"].items() if k != key}
            label = ", ".join([p["run"]] + [f"{k}={v}" for k, v in other.items()])
            groups.setdefault(label, []).append(p)
        for ax, k in zip(axes.flat, metrics):
            for label, pts in groups.items():
                pts = sorted(pts, key=lambda p: p["values"][key] if numeric else json.dumps(p["values"][key]))
                x = [p["values"][key] if numeric else cats.index(json.dumps(p["values"][key])) for p in pts]
                med = np.array([np.nan if p["metrics"][k]["median"] is None else p["metrics"][k]["median"]
                                for p in pts])
                lo = np.array([np.nan if p["metrics"][k]["q25"] is None else p["metrics"][k]["q25"] for p in pts])
                hi = np.array([np.nan if p["metrics"][k]["q75"] is None else p["metrics"][k]["q75"] for p in pts])
                ax.errorbar(x, med, yerr=[med - lo, hi - med], marker="o", capsize=3, label=label)
            ax.set_title(k, fontsize=9)
            ax.set_xlabel(key)
            if not numeric:
                ax.set_xticks(range(len(cats)), [c.strip('"') for c in cats], fontsize=7)
        for ax in list(axes.flat)[len(metrics):]:
            ax.axis("off")
        handles, labels = axes.flat[0].get_legend_handles_labels()
        if len(labels) > 1:
            fig.legend(handles, labels, loc="lower center", fontsize=7, ncol=min(3, len(labels)))
        fig.suptitle(f"{s['target']}: median and IQR over patients against {key}", fontsize=10)
        fig.tight_layout(rect=(0, 0.06 if len(labels) > 1 else 0, 1, 0.96))
        name = f"summary_{''.join(c if c.isalnum() or c in '-_' else '_' for c in key)}.png"
        fig.savefig(folder / name, dpi=90)
        plt.close(fig)
        files.append(name)
    return files


def summarize(folder) -> dict:
    """:func:`summary`, with its plots written into ``folder`` (listed under ``figures``) and the summary
    itself as ``summary.json``."""
    from .plan import write_json_atomic

    s = summary(folder)
    s["figures"] = plot_summary(s, folder)
    write_json_atomic(Path(folder).expanduser() / "summary.json", s)
    return s
