"""Compare `aan bench --json` between two git revisions on this machine, interleaved.

    .venv/bin/python benchmarks/compare_revisions.py BASE [NEW] [--rounds 2]

Each revision is checked out once into a temporary worktree (``git worktree add --detach``) and run
with the project's virtual environment, its ``src`` first on ``PYTHONPATH``. The runs alternate
(A B A B ...), so slow drifts of a shared machine hit both alike; the best of each revision's rounds
is kept (the machine only ever makes a run slower), and the ratios new/base are printed. Two
revisions cannot share one Python process (one package name), so this is the closest to "measured
in one run" that two revisions allow.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def worktree(rev: str, root: Path) -> Path:
    dest = root / rev.replace("/", "_")
    subprocess.run(["git", "-C", str(REPO), "worktree", "add", "--detach", "-f", str(dest), rev], check=True,
                   capture_output=True)
    return dest


def bench(tree: Path, args: list[str]) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree / "src"))
    out = subprocess.run([sys.executable, "-m", "aan.cli", "bench", "--json", *args], env=env, cwd=tree,
                         capture_output=True, text=True, check=True).stdout
    return json.loads(out[out.index("{"):])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("base")
    ap.add_argument("new", nargs="?", default=None, help="a revision, or the working tree (default)")
    ap.add_argument("--rounds", type=int, default=2)
    a = ap.parse_args(argv)
    extra: list[str] = []
    with tempfile.TemporaryDirectory(prefix="aan-bench-") as tmp:
        trees = {"base": worktree(a.base, Path(tmp)), "new": REPO if a.new is None else worktree(a.new, Path(tmp))}
        try:
            best: dict[str, dict] = {}
            for r in range(a.rounds):
                for name, tree in trees.items():
                    res = bench(tree, extra)
                    print(f"round {r + 1} {name}: " + ", ".join(f"{k}={v:.3g}" for k, v in res.items()
                                                                if k.endswith("steps_per_s")), flush=True)
                    b = best.setdefault(name, res)
                    for k, v in res.items():
                        if k.endswith("steps_per_s"):
                            b[k] = max(b[k], v)
            print(json.dumps({"base": a.base, "new": a.new or "working tree", "rounds": a.rounds,
                              "ratio_new_over_base": {k: best["new"][k] / best["base"][k] for k in best["base"]
                                                      if k.endswith("steps_per_s") and k in best["new"]},
                              "best": best}, indent=1))
        finally:
            for name, tree in trees.items():
                if tree != REPO:
                    subprocess.run(["git", "-C", str(REPO), "worktree", "remove", "--force", str(tree)],
                                   capture_output=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
