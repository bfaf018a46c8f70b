"""Output folders that are either complete or plainly not there.

A command that writes a folder of results (``aan run --out``, ``aan reproduce --out``) writes into a
staging folder beside the target, ``.NAME.partial-PID``. Only when every file is written does it add
``manifest.json`` (every file with its size and SHA-256, the provenance, ``"complete": true``) and move
the folder into place; an earlier complete run in the target is replaced in the same step. An
interrupted run (Ctrl-C, a crash, a diverged robot) leaves the target as it was and no staging folder
(or, after a hard kill, a staging folder whose name says ``partial``).

>>> check_out_dir(Path("results"))                                  # doctest: +SKIP
>>> with OutputDir(Path("results"), provenance=provenance()) as d:  # doctest: +SKIP
...     (d / "report.md").write_text("...")
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

from ._validate import ConfigError

MANIFEST = "manifest.json"
#: manifest format version
MANIFEST_VERSION = 1


def check_out_dir(target: Path) -> Path:
    """Validate an output folder before any work starts; returns it resolved.

    Raises :class:`ConfigError` (one line, naming the path) when ``target`` is an existing file, an
    existing non-empty folder that is not an earlier aan output (no ``manifest.json``: we never delete a
    user's files), or when its parent cannot be created or written.
    """
    target = Path(target).expanduser()
    if target.exists() and not target.is_dir():
        raise ConfigError(f"--out {str(target)!r} is an existing file, not a folder")
    if target.is_dir() and any(target.iterdir()) and not (target / MANIFEST).is_file():
        raise ConfigError(f"--out {str(target)!r} is a non-empty folder that holds no earlier aan output "
                          f"({MANIFEST}); choose an empty or new folder")
    parent = target.resolve().parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"--out {str(target)!r}: cannot create {str(parent)!r} ({exc.strerror})") from None
    if not parent.is_dir():
        raise ConfigError(f"--out {str(target)!r}: {str(parent)!r} is not a folder")
    try:  # a real write, not os.access: access() says yes to root on a read-only mount
        fd, probe = tempfile.mkstemp(prefix=f".{target.name}.probe-", dir=parent)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise ConfigError(f"--out {str(target)!r}: cannot write in {str(parent)!r} ({exc.strerror})") from None
    return target


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def read_manifest(folder: Path) -> dict | None:
    """The manifest of a complete output folder, or ``None`` (missing, unreadable or incomplete)."""
    try:
        m = json.loads((Path(folder) / MANIFEST).read_text())
    except (OSError, ValueError):
        return None
    return m if isinstance(m, dict) and m.get("complete") is True else None


def verify(folder: Path) -> list[str]:
    """Problems with a complete output folder: files missing, changed, or not listed ([] when it is intact)."""
    folder = Path(folder)
    m = read_manifest(folder)
    if m is None:
        return [f"{folder}: no complete {MANIFEST}"]
    problems = []
    listed = {f["path"]: f for f in m["files"]}
    for rel, f in listed.items():
        p = folder / rel
        if not p.is_file():
            problems.append(f"missing {rel}")
        elif p.stat().st_size != f["bytes"] or _sha256(p) != f["sha256"]:
            problems.append(f"changed {rel}")
    for p in folder.rglob("*"):
        rel = p.relative_to(folder).as_posix()
        if p.is_file() and rel != MANIFEST and rel not in listed:
            problems.append(f"not listed {rel}")
    return problems


class OutputDir:
    """Context manager: a staging folder that becomes ``target`` only when the block completes.

    Parameters
    ----------
    target : Path
        The folder the user asked for (validated with :func:`check_out_dir`).
    provenance : dict
        Written into the manifest (:func:`aan.provenance.provenance`).
    kind : str
        What wrote it, e.g. ``"run"`` or ``"reproduce"`` (in the manifest).
    """

    def __init__(self, target: Path, *, provenance: dict[str, Any], kind: str):
        self.target = check_out_dir(target)
        self.provenance = provenance
        self.kind = kind
        self.staging: Path | None = None

    def __enter__(self) -> Path:
        parent = self.target.resolve().parent
        self.staging = Path(tempfile.mkdtemp(prefix=f".{self.target.name}.partial-", dir=parent))
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(self.staging, 0o777 & ~umask)  # mkdtemp makes it 0700; the result is an ordinary folder
        return self.staging

    def __exit__(self, exc_type, exc, tb) -> bool:
        assert self.staging is not None
        if exc_type is not None:
            shutil.rmtree(self.staging, ignore_errors=True)
            return False
        files = sorted(p for p in self.staging.rglob("*") if p.is_file())
        manifest = {
            "manifest_version": MANIFEST_VERSION,
            "kind": self.kind,
            "complete": True,
            "files": [{"path": p.relative_to(self.staging).as_posix(), "bytes": p.stat().st_size,
                       "sha256": _sha256(p)} for p in files],
            "provenance": self.provenance,
        }
        (self.staging / MANIFEST).write_text(json.dumps(manifest, indent=1, allow_nan=False) + "\n")
        target = self.target
        old = None
        if target.exists():
            old = target.with_name(f".{target.name}.old-{os.getpid()}")
            os.replace(target, old)
        os.replace(self.staging, target)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
        return False
