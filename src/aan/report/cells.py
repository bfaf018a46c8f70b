"""Table cells the report sections share."""

from __future__ import annotations


def status_text(m: dict) -> str:
    """A failed trial's cell: its status in capitals (``DIVERGED``, ``OUT OF WORKSPACE``, ...) and, in the trial
    where the robot stopped, when (time within the trial [s])."""
    st = str(m.get("status") or "failed").upper().replace("_", " ")
    f = m.get("stopped") or {}
    if f.get("trial") == m.get("trial") and f.get("time") is not None:
        st += f" at t = {f['time']:.2f} s"
    return st
