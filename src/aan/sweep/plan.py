"""A sweep's plan: grid points, seeds, shards and their identities; the manifest (``sweep.json``).

A **shard** is ``shard_size`` consecutive robots (patients, or replicas) of one grid point and one seed, run
as one batched ``simulate`` call. Its id is the first 20 hex digits of the SHA-256 of (target id and version,
every resolved setting, the seed, the robot range, ``aan.sim.kernel.package_source_hash()`` and the aan
version), so the same shard of the same code has the same file name on any machine and in any run.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .._validate import ConfigError, excerpt

#: the manifest of a sweep folder
MANIFEST = "sweep.json"
#: format version of :data:`MANIFEST`
MANIFEST_VERSION = 1
#: where the shard files live inside a sweep folder
SHARDS = "shards"


def split_values(text: str) -> list[str]:
    """``v1,v2,...`` split at commas outside brackets (``[1,0],[2,0]`` is two values)."""
    out, depth, cur = [], 0, []
    for ch in text:
        if ch in "[{(":
            depth += 1
        elif ch in "]})":
            depth -= 1
        if ch == "," and depth == 0:
            out.append("".join(cur).strip())
            cur = []
        else:
            cur.append(ch)
    out.append("".join(cur).strip())
    return out


def parse_grid(items: list[str]) -> dict[str, list[str]]:
    """``--grid key=v1,v2`` items as {key: [raw values]} (parsed later, per setting)."""
    grid: dict[str, list[str]] = {}
    for item in items:
        k, eq, v = item.partition("=")
        k = k.strip()
        if not eq or not k or not v.strip():
            raise ConfigError(f"--grid expects KEY=V1,V2,..., got {excerpt(item)}")
        if k in grid:
            raise ConfigError(f"--grid {excerpt(k)} given twice; list all its values once: {k}=V1,V2,...")
        values = split_values(v)
        if any(not x for x in values):
            raise ConfigError(f"--grid {excerpt(k)} has an empty value in {excerpt(v)}")
        if len(set(values)) != len(values):
            raise ConfigError(f"--grid {excerpt(k)} repeats a value in {excerpt(v)}")
        grid[k] = values
    return grid


def parse_seeds(text: str | None) -> list[int] | None:
    """``a:b`` as the seeds a, a+1, …, b − 1 (a lone ``a`` is one seed)."""
    if text is None:
        return None
    a, colon, b = text.partition(":")
    try:
        lo = int(a)
        hi = int(b) if colon else lo + 1
    except ValueError:
        raise ConfigError(f"--seeds expects A:B (seeds A … B−1) or one integer, got {excerpt(text)}") from None
    if lo < 0 or hi <= lo:
        raise ConfigError(f"--seeds {excerpt(text)} holds no seed: need 0 <= A < B")
    if hi - lo > 100_000:
        raise ConfigError(f"--seeds {excerpt(text)} holds {hi - lo} seeds; at most 100000")
    return list(range(lo, hi))


def _hash(obj) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True, allow_nan=False).encode()).hexdigest()


@dataclass
class Shard:
    index: int
    id: str
    point: int
    seed: int | None
    start: int
    stop: int
    settings: dict

    @property
    def file(self) -> str:
        return f"{SHARDS}/{self.id}.parquet"

    def to_json(self) -> dict:
        return {"index": self.index, "id": self.id, "point": self.point, "seed": self.seed, "start": self.start,
                "stop": self.stop, "file": self.file}


@dataclass
class Plan:
    """Everything a sweep is, fixed before any work: its identity (:attr:`command`), points and shards."""

    target: Any
    command: dict
    points: list[dict]            # per grid point: {"values": swept {key: value}, "settings": resolved}
    shards: list[Shard]
    code: dict = field(default_factory=dict)

    @property
    def sweep_id(self) -> str:
        return _hash({"command": self.command, "code": self.code})[:20]


def code_version() -> dict:
    """What the numbers depend on besides the settings: the package's sources and version."""
    from .. import __version__
    from ..sim.kernel import package_source_hash

    return {"aan": __version__, "source_sha256": package_source_hash()}


def make_plan(target_name: str, *, grid: dict[str, list[str]] | None = None, sets: dict[str, str] | None = None,
              cohort: int = 1, seeds: list[int] | None = None, shard_size: int | None = None) -> Plan:
    """Validate every grid point (each through the target's own ``resolve``) and cut the shards; builds no run.

    Raises a one-line :class:`ConfigError` naming the setting (and the grid point) at fault.
    """
    from .targets import get_target

    target = get_target(target_name)
    grid = dict(grid or {})
    sets = dict(sets or {})
    if isinstance(cohort, bool) or not isinstance(cohort, int) or cohort < 1:
        raise ConfigError(f"--cohort must be an integer >= 1, got {excerpt(cohort)}")
    shard_size = cohort if shard_size is None else shard_size
    if isinstance(shard_size, bool) or not isinstance(shard_size, int) or shard_size < 1:
        raise ConfigError(f"--shard-size must be an integer >= 1, got {excerpt(shard_size)}")
    both = sorted(set(grid) & set(sets))
    if both:
        raise ConfigError(f"{both[0]} is both in --grid and --set; give it once")
    for k in list(grid) + list(sets):
        if k not in target.settings:
            raise ConfigError(f"unknown setting {excerpt(k)} for {target.id}; valid settings: "
                              f"{', '.join(sorted(target.settings))}")
    seed_key = None
    if seeds is not None:
        seed_key = target.seed_setting()
        if seed_key in grid or seed_key in sets:
            raise ConfigError(f"{seed_key} is set by --seeds; leave it out of --grid and --set")
    keys = list(grid)
    points = []
    for combo in itertools.product(*(grid[k] for k in keys)):
        raw = dict(sets, **dict(zip(keys, combo)))
        where = ", ".join(f"{k}={v}" for k, v in zip(keys, combo))
        try:
            settings = target.resolve(raw)
            if seeds is not None:   # every seed must resolve too
                for s in seeds:
                    target.resolve(dict(raw, **{seed_key: s}))
        except ConfigError as exc:
            raise ConfigError(f"{exc}" + (f" (grid point {where})" if where else "")) from None
        points.append({"values": {k: settings[k] for k in keys}, "settings": settings})
    if cohort > 1:
        b0 = target.robots_per_run(points[0]["settings"])
        if b0 > 1:
            raise ConfigError(f"{target.id}'s run already is a batch of {b0} robots; its cohort is its own: use "
                              "--cohort 1 (and --seeds for other subjects)")
    code = code_version()
    shards = []
    seed_list = seeds if seeds is not None else [None]
    for p, pt in enumerate(points):
        for s in seed_list:
            settings = dict(pt["settings"]) if s is None else target.resolve({**pt["settings"], seed_key: s})
            seed = s if s is not None else (settings.get(target.seed_key) if target.seed_key else None)
            for start in range(0, cohort, shard_size):
                stop = min(cohort, start + shard_size)
                ident = {"target": target.id, "version": target.version, "settings": settings, "seed": seed,
                         "start": start, "stop": stop, "code": code}
                shards.append(Shard(len(shards), _hash(ident)[:20], p, seed, start, stop, settings))
    resolved_grid = {}
    for k in keys:   # the values as parsed: 0.01 and 1e-2 are the same sweep
        seen = []
        for pt in points:
            if pt["values"][k] not in seen:
                seen.append(pt["values"][k])
        resolved_grid[k] = seen
    command = {"target": target.id, "target_version": target.version, "grid": resolved_grid,
               "set": {k: points[0]["settings"][k] for k in sets}, "cohort": cohort, "seeds": [seeds[0], seeds[-1] + 1] if seeds else None,
               "seed_setting": seed_key, "shard_size": shard_size}
    return Plan(target, command, points, shards, code)


# ---------------------------------------------------------------------------------------------- manifest
def write_json_atomic(path: Path, obj: dict) -> None:
    """Write ``obj`` to a temporary file beside ``path`` and rename it into place (never half a file)."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w") as f:
            f.write(json.dumps(obj, indent=1, allow_nan=False) + "\n")
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def read_manifest(folder: Path) -> dict | None:
    try:
        m = json.loads((Path(folder) / MANIFEST).read_text())
    except (OSError, ValueError):
        return None
    return m if isinstance(m, dict) and m.get("kind") == "aan-sweep" else None


def check_sweep_dir(out: Path, plan: Plan) -> dict | None:
    """Validate ``--out`` before any work: a new or empty folder (returns None), or the folder of this very
    sweep (returns its manifest, to resume). Anything else is a one-line :class:`ConfigError`."""
    from ..outputs import check_out_dir

    out = Path(out).expanduser()
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {str(out)!r} is an existing file, not a folder")
    if out.is_dir() and any(out.iterdir()):
        m = read_manifest(out)
        if m is None:
            raise ConfigError(f"--out {str(out)!r} is a non-empty folder that holds no sweep ({MANIFEST}); "
                              "choose an empty or new folder")
        if m.get("sweep_id") != plan.sweep_id:
            if m.get("command") == plan.command:
                raise ConfigError(f"--out {str(out)!r} holds this sweep made by other code (aan "
                                  f"{m.get('code', {}).get('aan')}, sources {str(m.get('code', {}).get('source_sha256'))[:12]}); "
                                  "its shards would not match: choose a new folder")
            diff = sorted(k for k in set(plan.command) | set(m.get("command", {}))
                          if plan.command.get(k) != m.get("command", {}).get(k))
            raise ConfigError(f"--out {str(out)!r} holds another sweep ({m.get('command', {}).get('target')}; "
                              f"differs in {', '.join(diff)}); rerun its own command to resume it, or choose "
                              "a new folder")
        return m
    check_out_dir(out)
    return None


def manifest_of(plan: Plan, status: dict[str, dict], provenance: dict, complete: bool) -> dict:
    shards = []
    for s in plan.shards:
        rec = s.to_json()
        rec.update(status.get(s.id, {"status": "pending"}))
        shards.append(rec)
    counts = {k: sum(1 for r in shards if r["status"] == k) for k in ("done", "failed", "pending")}
    return {"kind": "aan-sweep", "manifest_version": MANIFEST_VERSION, "sweep_id": plan.sweep_id,
            "complete": complete, "command": plan.command, "code": plan.code,
            "points": [{"point": i, "values": p["values"], "settings": p["settings"]}
                       for i, p in enumerate(plan.points)],
            "counts": counts, "shards": shards, "provenance": provenance}
